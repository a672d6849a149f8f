"""certificate.json's ``"exact"`` entry: the das solver's proven worst case over the region.

:func:`exact_certificate` runs the exact certification (:mod:`.exact`) of each precision's
decisions over the declared region with a time budget, in worker processes
(:func:`ofmpc_gen.workers.parallel_map`), and records per precision the proven count of
working-set changes, the pieces, the time and sample points of the pieces (their
centres, with the count each stops at).  Where it does not finish, it says so and why
(pieces reached, time spent), and the sampled certificate stands alone.  A proven count
above the sampled one raises the shipped count (:func:`apply_exact`).

:func:`check_samples` is ``verify``'s re-check: the solver itself (the generated C built for
this host, :class:`~.das_run.DasRun`) run at the sample points must change its working
set exactly as many times as the piece says (double) and at most the proven count (float).
"""
from __future__ import annotations

import time
from typing import Dict, Optional, Sequence

import numpy as np

from ..codegen.qp import spec_from_record
from ..codegen.qp.das.model import build_model
from ..design.record import DesignRecord
from ..design.region import default_region, gradient_map

#: Bump when the exact certification's rules change (recorded with the entry).
EXACT_SCHEME = ("exact v3: the das decisions on affine maps of the normalised region, margin "
                "64 double ulps of the row values' scale (a multiplier's: that over its "
                "row's S_kk), tolp / told between their smallest "
                "and largest values followed both ways, pieces holding no ball of radius "
                "1e-9 of the normalised box dropped")
#: Sample points kept per precision.
N_SAMPLES = 48
#: Working-set changes after which a piece is taken as cycling (the certification stops).
MAX_WORK_FACTOR = 6
#: Subtrees per core where the engine has more cores than precisions.
PARTS_PER_CORE = 4
#: Uniform parameters whose histories an unfinished certificate counts (its ``why``).
N_HISTORY_SAMPLES = 20000
#: Knuth's estimate of an unfinished partition's size (:func:`estimate_partition`): walks,
#: and the time after which they stop (how far out of reach, for the certificate's ``why``).
ESTIMATE_PROBES = 400
ESTIMATE_SECONDS = 120.0


def applies(record: DesignRecord) -> Optional[str]:
    """None where exact certification applies to the design, else why not."""
    if record.uses_u_prev:
        return "the QP depends on the previous input (du_max or the delta-u form)"
    if record.qp.y_rows != (0, 0):
        return "output rows (y_min / y_max) move with the free response"
    if record.sync is not None:
        return "unbalance rejection: the rotating states' part of g is not in the region box"
    return None


def _region(design_json: str):
    """(record, model, g = Gt theta's Gt, the region's half-widths) of a design."""
    record = DesignRecord.from_json(design_json)
    Gt, _ = gradient_map(record)
    return record, build_model(spec_from_record(record)), Gt, default_region(record).half_widths


def _certifier(precision: str, design_json: str):
    """(record, model, half-widths, DasCertifier) of one precision of a design."""
    from .exact import DasCertifier
    record, model, Gt, half = _region(design_json)
    return record, model, half, DasCertifier(model, Gt, half, precision)


def _part(item: tuple, design_json: str, deadline: float):
    """One task of the engine: follow the pieces of one precision (None: the whole region)
    until they stop or the deadline (``time.time()``); ``until_open`` > 0 splits instead."""
    from .exact import explore, root_piece
    precision, pieces, until_open = item
    _, model, half, cert = _certifier(precision, design_json)
    return explore(cert, pieces or [root_piece(half.size)], deadline - time.time(),
                   MAX_WORK_FACTOR * model.nv + 20, max_samples=4 * N_SAMPLES,
                   until_open=until_open)


def _parts_per_precision(n_precisions: int) -> int:
    """Subtrees per precision: one where the engine has no more cores than precisions
    (each precision's partition runs on its own core), else PARTS_PER_CORE per core."""
    from ..workers import dask_client, engine, workers
    kind = engine()
    cores = 1 if kind == "serial" else \
        sum(dask_client().nthreads().values()) if kind == "dask" else workers()
    return 1 if cores <= n_precisions else PARTS_PER_CORE * cores // n_precisions


def _merge(head, parts: list, seconds: float):
    """One precision's result from its split (``head``) and its subtrees' results."""
    from .exact import ExactResult
    if not parts:
        return head
    every = [head] + parts
    worst = max(every, key=lambda r: r.iterations)
    undone = [r for r in parts if not r.finished]
    hard = [r for r in undone if not r.why.startswith("time budget")]
    why = hard[0].why if hard else "" if not undone else (
        f"time budget of {seconds:.0f} s spent, {sum(len(r.open) for r in undone)} pieces "
        "still open")
    return ExactResult(worst.iterations, sum(r.pieces for r in every), 0.0, not undone, why,
                       [x for r in every for x in r.samples], worst.worst_trail, worst.worst_t)


def explore_region(precisions: Sequence[str], design_json: str, seconds: float,
                   parts: Optional[int] = None) -> Dict[str, dict]:
    """Each precision's exact certification over the region within ``seconds``: its pieces
    split into ``parts`` independent subtrees (default: by the engine's cores) that run as
    tasks of :func:`ofmpc_gen.workers.parallel_map` (a Dask cluster where that is the
    engine).  A finished result is the same for any split."""
    from ..workers import parallel_map
    t0 = time.time()
    deadline = t0 + seconds
    n = _parts_per_precision(len(precisions)) if parts is None else parts
    heads = {p: _part((p, None, n), design_json, deadline) for p in precisions} if n > 1 \
        else {}
    items = [(p, None, 0) for p in precisions] if n <= 1 else \
        [(p, heads[p].open[i::n], 0) for i in range(n) for p in precisions
         if heads[p].open[i::n]]
    results = parallel_map(_part, items, design_json, deadline, min_chunk=1,
                           desc="exact certification")
    seconds_spent = time.time() - t0         # the partition's time (the entries' extras not)
    out = {}
    for p in precisions:
        mine = [r for (q, _, _), r in zip(items, results) if q == p]
        res = mine[0] if n <= 1 else _merge(heads[p], mine, seconds)
        out[p] = _entry(p, res, design_json, seconds_spent)
    return out


def _entry(precision: str, res, design_json: str, seconds: float) -> dict:
    """certificate.json's entry of one precision from its result."""
    record, model, _, half = _region(design_json)
    step = max(1, len(res.samples) // N_SAMPLES)
    samples = [{"theta": (half * np.asarray(s["t"])).tolist(), "work": int(s["work"])}
               for s in res.samples[::step][:N_SAMPLES]]
    out = {"proven": bool(res.finished), "pieces": int(res.pieces),
           "seconds": round(float(seconds), 1), "samples": samples}
    if res.worst_t is not None:          # a parameter that needs the largest count found
        out["worst_theta"] = (half * np.asarray(res.worst_t)).tolist()
    if res.finished:
        out["iterations"] = int(res.iterations)
        out["worst_sequence"] = " ".join(res.worst_trail)
    else:
        out.update(why=res.why, iterations_reached=int(res.iterations),
                   histories=sampled_histories(record, precision, MAX_WORK_FACTOR * model.nv),
                   estimate=estimate_partition(design_json, precision, ESTIMATE_PROBES, 0,
                                               ESTIMATE_SECONDS))
    return out


def _job(precision: str, design_json: str, seconds: float) -> dict:
    """One precision's entry, its partition followed in this process."""
    from ..workers import use_engine
    with use_engine("serial"):
        return explore_region([precision], design_json, seconds)[precision]


def sampled_histories(record: DesignRecord, precision: str, iterations: int,
                      samples: int = N_HISTORY_SAMPLES) -> dict:
    """How many distinct working-set histories (the sequence of changes the solver
    makes) uniform parameters of the region take: a lower bound on the partition's
    pieces (each history is one piece or more), for an unfinished certificate's ``why``.
    Only a lower bound: most pieces are thin (amb_1dof's proven partition has about 4,000
    pieces, of which 20,000 uniform draws meet 35)."""
    from .das_run import DasRun
    spec = spec_from_record(record)
    Gt, _ = gradient_map(record)
    half = default_region(record).half_widths
    rng = np.random.default_rng(0)
    run = DasRun(spec, precision, iterations)
    counts: Dict[tuple, int] = {}
    for start in range(0, samples, 5000):
        t = rng.uniform(-1.0, 1.0, (min(5000, samples - start), half.size)) * half
        res = run.solve(t @ Gt.T, histories=True)
        for m, r, w in zip(res.modes, res.rows, res.work):
            key = (tuple(m[:w]), tuple(r[:w]))
            counts[key] = counts.get(key, 0) + 1
    return {"samples": int(samples), "distinct": len(counts)}


def estimate_partition(design_json: str, precision: str, probes: int = 400,
                       seed: int = 0, seconds: Optional[float] = None) -> dict:
    """Knuth's estimate of the number of pieces (leaves) of a design's exact partition,
    without building it (D. E. Knuth, "Estimating the efficiency of backtrack programs",
    Math. Comp. 1975): ``probes`` random walks from the region to a piece that stops,
    each choosing uniformly among the children of every piece on the way; the product of
    the branching factors is an unbiased estimate of the leaves.  Heavy-tailed where the
    tree is uneven (the mean is unbiased, the median typical); for telling whether a
    certification is within reach, not a count.  With ``seconds`` the walks stop when that
    time is spent, a walk under way is dropped (``probes`` says how many finished; none:
    no ``mean``)."""
    from .exact import root_piece
    _, model, half, cert = _certifier(precision, design_json)
    rng = np.random.default_rng(seed)
    t0 = time.monotonic()
    est, depth = [], []
    late = (lambda: False) if seconds is None else \
        (lambda: time.monotonic() - t0 > seconds)
    for _ in range(probes):
        pc, w, d, cut = root_piece(half.size), 1.0, 0, False
        while d <= MAX_WORK_FACTOR * model.nv + 20:
            if late():
                cut = True
                break
            children, stop = cert.step(pc)
            opts = list(children) + ([None] if stop is not None else [])
            w *= len(opts)
            if not opts:                  # every part of the piece was dropped: no leaf
                break
            pick = opts[int(rng.integers(len(opts)))]
            if pick is None:
                break
            pc, d = pick, d + 1
        if cut:
            break
        est.append(w)
        depth.append(d)
    e = np.array(est)
    if not e.size:
        return {"probes": 0, "seed": int(seed), "seconds": round(time.monotonic() - t0, 1)}
    return {"probes": int(e.size), "seed": int(seed), "mean": float(e.mean()),
            "median": float(np.median(e)), "stderr": float(e.std() / np.sqrt(e.size)),
            "deepest_walk": int(max(depth)), "seconds": round(time.monotonic() - t0, 1)}


def exact_certificate(record: DesignRecord, design_json: str, input_digest: str,
                      precisions: Sequence[str], seconds: float) -> dict:
    """The ``"exact"`` entry of certificate.json for the das solver of ``record``."""
    why = applies(record)
    base = {"scheme": EXACT_SCHEME, "input_digest": input_digest,
            "covers": "the declared region (certificate.json \"region\": the boxes of xhat, "
                      "dhat and r), cold start, the solver's own decisions and tolerances"}
    if why is not None:
        return {**base, "applies": False, "why": why}
    return {**base, "applies": True, "seconds_budget": seconds,
            **explore_region(list(precisions), design_json, seconds)}


def apply_exact(data: dict, exact: dict, precisions: Sequence[str]) -> dict:
    """Certificate ``data`` with its ``"exact"`` entry; where a precision's proven count is
    above its sampled count, the shipped count follows the proof (the sampled one kept as
    ``sampled_iterations``)."""
    out = dict(data)
    out["exact"] = exact
    for p in precisions:
        e = exact.get(p, {})
        if e.get("proven") and e["iterations"] > int(data[p]["iterations"]):
            entry = dict(data[p])
            entry["sampled_iterations"] = int(data[p]["iterations"])
            entry["iterations"] = int(e["iterations"])
            out[p] = entry
    return out


def exact_current(data: dict) -> bool:
    """Whether certificate ``data`` holds an exact entry made for its own input digest."""
    e = data.get("exact")
    return bool(e) and e.get("input_digest") == data.get("input_digest") \
        and e.get("scheme") == EXACT_SCHEME


def exact_text(data: dict) -> list:
    """Lines on the exact certification of certificate ``data`` (empty without one): per
    precision the proven count against the sampled one, or how far it got."""
    e = data.get("exact")
    if not e:
        return []
    if not e.get("applies"):
        return [f"exact certification: does not apply ({e['why']}); the count is sampled"]
    out = []
    for p in ("double", "float"):
        x = e.get(p)
        if not x:
            continue
        sampled = data[p].get("sampled_iterations", data[p]["iterations"])
        if x["proven"]:
            out.append(f"exact ({p}): proven worst case {x['iterations']} working-set changes "
                       f"over the region ({x['pieces']} pieces, {x['seconds']:.0f} s); "
                       f"sampled {sampled}")
        else:
            out.append(f"exact ({p}): not finished ({x['why']}; {x['pieces']} pieces "
                       f"closed, worst so far {x['iterations_reached']}); the count "
                       f"{sampled} is sampled, not a bound")
            h = x.get("histories")
            if h:
                out.append(f"  the partition has at least {h['distinct']} pieces: the "
                           f"distinct working-set histories of {h['samples']} uniform "
                           f"draws of the region")
            est = x.get("estimate")
            if est and est["probes"]:
                out.append(f"  and about {est['mean']:.2g} (Knuth's estimate, {est['probes']} "
                           f"random walks; median walk {est['median']:.2g}): "
                           f"{est['mean'] / max(x['pieces'], 1):.2g} times the pieces "
                           f"closed in {x['seconds']:.0f} s")
    return out


def check_samples(record: DesignRecord, data: dict) -> Dict[str, dict]:
    """verify's re-check of the exact entry: per precision, the sample points run through
    the solver's C (built for this host) with the shipped count; ``ok`` when every point's
    working-set changes equal the piece's (double) or stay within the proven count (float)
    and every status is OK."""
    from .das_run import DasRun
    exact = data.get("exact") or {}
    if not exact.get("applies"):
        return {}
    spec = spec_from_record(record)
    Gt, _ = gradient_map(record)
    out: Dict[str, dict] = {}
    for p in ("double", "float"):
        e = exact.get(p)
        if not e or not e.get("proven") or not e.get("samples"):
            continue
        theta = np.array([s["theta"] for s in e["samples"]], float)
        claim = np.array([s["work"] for s in e["samples"]], int)
        res = DasRun(spec, p, int(data[p]["iterations"])).solve(theta @ Gt.T)
        if p == "double":
            ok = res.work == claim
        else:
            ok = res.work <= int(e["iterations"])
        out[p] = {"points": int(claim.size), "agree": int(np.sum(ok)),
                  "status_ok": int(np.sum(res.status == 0)),
                  "ok": bool(np.all(ok) and np.all(res.status == 0))}
    return out


__all__ = ["EXACT_SCHEME", "N_HISTORY_SAMPLES", "N_SAMPLES", "PARTS_PER_CORE", "applies",
           "apply_exact", "check_samples", "estimate_partition", "exact_certificate",
           "exact_current",
           "exact_text", "explore_region",
           "sampled_histories"]
