"""QP instances over a design's declared region, and the search for its worst one.

Every QP the controller meets inside the region is g = Gt theta with theta = [xhat; dhat; r]
in the box of :func:`ofmpc_gen.design.region.default_region` (where the QP depends on the
previous input, rate rows or the delta-u form, theta also holds u_prev, kept inside the
input limits by :func:`feasible_theta`; with rate rows the instance is p = [g; u_prev] =
P theta).  :func:`region_instances` draws theta (its seed fixes them):

- uniformly in the box;
- at vertices (every coordinate at a bound) and on faces (some at a bound);
- on the boundaries between critical regions: between two draws whose exact solutions have
  different active sets the segment is bisected to where the active set changes, so that a
  constraint is active with a zero multiplier there (a degenerate instance: the hard ones).

:func:`worst_search` then climbs from the worst instances found: it perturbs theta inside
the box (steps shrinking from a quarter of the box) and keeps a perturbation when the
score (the solver's error against the exact reference, or the work it needs) grows, within
an evaluation budget.  What it finds is recorded, not hidden: certificate.json lists the
worst instance and its score.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from ..codegen.qp import QpSolverSpec, spec_from_record
from ..design.exact_qp import active_set
from ..design.record import DesignRecord
from ..design.region import Region, default_region, parameter_map
from ..workers import parallel_map
from .instances import exact_data, valid_u_prev

#: Shares of the draws: uniform, vertices, faces, critical-region boundaries.
MIX = (0.5, 0.15, 0.15, 0.2)
#: Rounds of the adversarial climb without a new best before its step halves.
PATIENCE = 4
#: Bisection steps to a critical-region boundary (segment length / 2^steps).
BISECT_STEPS = 18


@dataclass(frozen=True)
class RegionInstances:
    """Region draws: theta (rows), the instances g = P theta (rows: g, and u_prev with
    rate rows) and the kind of each draw."""

    theta: np.ndarray
    g: np.ndarray
    kind: np.ndarray        # 0 uniform, 1 vertex, 2 face, 3 boundary
    region: Region


def feasible_theta(spec: QpSolverSpec, theta: np.ndarray, region: Region) -> np.ndarray:
    """``theta`` (rows) with its u_prev part (the last nu entries, where ``region`` has one)
    shrunk toward 0 into the input rows and rounded toward 0 to float32 (a previous input
    the controller can have applied, the same in both precisions); else unchanged."""
    theta = np.array(theta, float)
    if not region.u.size:
        return theta
    flat = theta.reshape(-1, theta.shape[-1])
    s = spec.z_scale[:spec.nu]          # theta's u_prev in the design's units
    flat[:, -spec.nu:] = valid_u_prev(spec, flat[:, -spec.nu:] / s) * s
    return flat.reshape(theta.shape)


def _active(theta: np.ndarray, P, spec: QpSolverSpec, G) -> np.ndarray:
    """The exact active set of theta's instance (the soft QP's with output rows)."""
    return active_set(*exact_data(spec, P @ theta, G))


def _boundary(pair, P, spec: QpSolverSpec) -> np.ndarray:
    """The point of segment [a, b] where the exact active set changes (a if it does not)."""
    a, b = pair
    G = spec.G()
    act_a = _active(a, P, spec, G)
    if np.array_equal(act_a, _active(b, P, spec, G)):
        return a
    lo, hi = 0.0, 1.0
    for _ in range(BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        if np.array_equal(_active(a + mid * (b - a), P, spec, G), act_a):
            lo = mid
        else:
            hi = mid
    return a + hi * (b - a)


def region_instances(record: DesignRecord, n: int, seed: int,
                     region: Optional[Region] = None) -> RegionInstances:
    """``n`` draws over the region (module docstring), reproducible from ``seed``."""
    region = region or default_region(record)
    return draw_instances(parameter_map(record), region, spec_from_record(record), n, seed)


def draw_instances(P: np.ndarray, region: Region, spec: QpSolverSpec, n: int,
                   seed: int) -> RegionInstances:
    """``n`` draws of theta over ``region`` for the QP of ``spec`` with instance p = P theta
    (module docstring), reproducible from ``seed``."""
    w = region.half_widths
    rng = np.random.default_rng(seed)
    counts = np.floor(np.array(MIX) * n).astype(int)
    counts[0] += n - counts.sum()
    uni = rng.uniform(-1.0, 1.0, (counts[0], w.size)) * w
    vert = rng.choice([-1.0, 1.0], (counts[1], w.size)) * w
    face = rng.uniform(-1.0, 1.0, (counts[2], w.size))
    on = rng.random(face.shape) < 0.3
    face = np.where(on, np.sign(face), face) * w
    ends = feasible_theta(spec, rng.uniform(-1.0, 1.0, (counts[3], 2, w.size)) * w, region)
    bnd = np.array(parallel_map(_boundary, list(ends), P, spec, min_chunk=50)) \
        if counts[3] else np.zeros((0, w.size))
    theta = feasible_theta(spec, np.vstack([uni, vert, face, bnd.reshape(-1, w.size)]),
                           region)
    kind = np.repeat(np.arange(4), counts)
    return RegionInstances(theta=theta, g=theta @ P.T, kind=kind, region=region)


@dataclass(frozen=True)
class Worst:
    """The worst instance a search found (its theta, g and score) and the final population."""

    theta: np.ndarray
    g: np.ndarray
    score: float
    evaluations: int
    population: np.ndarray
    scores: np.ndarray


def worst_search(Gt: np.ndarray, region: Region, score: Callable[[np.ndarray], np.ndarray],
                 starts: np.ndarray, budget: int, seed: int,
                 spec: Optional[QpSolverSpec] = None) -> Worst:
    """Climb from ``starts`` (theta rows) on ``score`` (instances theta Gt' rows -> scores)
    inside ``region`` (and, with ``spec``, its u_prev inside the input limits).

    Each round perturbs every current point by a random step (a fraction of the box, halved
    after :data:`PATIENCE` rounds without a new best, back to a quarter when it reaches
    1/1024), clips it to the box, and keeps it where the score grew or stayed (a walk on
    plateaus: iteration counts are integers).  Stops after ``budget`` evaluations.
    """
    w = region.half_widths
    rng = np.random.default_rng(seed)
    pts = np.array(starts, float).reshape(-1, w.size)
    vals = np.asarray(score(pts @ Gt.T), float)
    used, step, stale, best = len(pts), 0.25, 0, float(np.max(vals))
    while used + len(pts) <= budget:
        trial = np.clip(pts + step * w * rng.uniform(-1.0, 1.0, pts.shape), -w, w)
        trial = feasible_theta(spec, trial, region) if spec is not None else trial
        tv = np.asarray(score(trial @ Gt.T), float)
        used += len(trial)
        keep = tv >= vals
        pts[keep], vals[keep] = trial[keep], tv[keep]
        if float(np.max(vals)) > best:
            best, stale = float(np.max(vals)), 0
        else:
            stale += 1
        if stale >= PATIENCE:
            step, stale = (step * 0.5 if step > 0.25 / 1024 else 0.25), 0
    i = int(np.argmax(vals))
    return Worst(theta=pts[i], g=Gt @ pts[i], score=float(vals[i]), evaluations=used,
                 population=pts, scores=vals)


def failure_bound(n: int, beta: float = 1e-3) -> float:
    """With ``n`` independent draws and no failure, the failure probability under the same
    distribution is below this, at confidence 1 - ``beta``: ln(1/beta) / n."""
    return float(np.log(1.0 / beta) / max(n, 1))


def statement(n: int, failures: int, beta: float = 1e-3) -> str:
    """The statistical statement a sample of ``n`` draws supports (certificate.json)."""
    if failures:
        return (f"{failures} of {n} region draws failed: no probability bound; the schedule "
                "is not certified on this region")
    return (f"0 failures in {n} independent region draws: the failure probability of a draw "
            f"from the same distribution is below {failure_bound(n, beta):.3g} with "
            f"confidence {1 - beta:g} (ln(1/beta)/N); this is not a bound on the worst case")


__all__ = ["BISECT_STEPS", "MIX", "PATIENCE", "RegionInstances", "Worst", "draw_instances",
           "failure_bound", "feasible_theta", "region_instances", "statement", "worst_search"]
