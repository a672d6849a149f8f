"""The benchmark's instance set: the same QPs for every solver.

Per controller: the linear terms g met in a closed-loop run of the reference
controller on the nonlinear plant (start off centre, noise, a disturbance pulse
on every channel: the run of :func:`ofmpc_gen.certify.closed_loop.envelope_run`),
plus :func:`ofmpc_gen.certify.instances.sample_instances` (operating envelope, saturating
states, constructed constraint-active and degenerate cases).  The measurements
y of the closed-loop run drive the whole-``step`` benchmark.  Every g has its
exact reference solution (:func:`ofmpc_gen.certify.instances.exact_solutions`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from ..certify.instances import QpProblem, exact_solutions, problem_from_design, sample_instances
from ..design.reference import ReferenceController
from ..certify.closed_loop import envelope_run, run_gradients
from ..design.build import build_design
from ..design.record import DesignRecord


@dataclass
class InstanceSet:
    """QP instances of one controller.

    Attributes
    ----------
    label : str
        Row label, e.g. ``amb_cone M=2``.
    design : DesignRecord
    problem : QpProblem
        Solver spec and sampling data (``problem.spec.G()``, ``h()``, ``H``).
    gs : (n, nv) array
        Linear terms, closed-loop ones first.
    z_ref : (n, nv) array
        Exact solutions.
    ys : (m, ny) array
        Measurements of the closed-loop run (inputs of the ``step`` benchmark).
    n_closed_loop : int
        How many rows of ``gs`` come from the closed-loop run.
    """

    label: str
    design: DesignRecord
    problem: QpProblem
    gs: np.ndarray
    z_ref: np.ndarray
    ys: np.ndarray
    n_closed_loop: int
    extra: Dict[str, object] = field(default_factory=dict)

    @property
    def nu(self) -> int:
        """Inputs per move."""
        return self.problem.spec.nu

    @property
    def active(self) -> np.ndarray:
        """Per instance: does the exact solution have an active constraint (1e-9 A)?"""
        G, h = self.problem.spec.G(), self.problem.spec.h()
        return np.any(self.z_ref @ G.T - h > -1e-9, axis=1)

    @property
    def active_fraction(self) -> float:
        """Fraction of instances whose exact solution has an active constraint."""
        return float(np.mean(self.active))


def closed_loop(design: DesignRecord, steps: int, seed: int = 1):
    """(g rows, y rows) of the certificate's closed-loop run (:func:`generate.envelope_run`:
    lift-up from 40 % of the clearance, impacts at full reach, noise) with the reference
    controller, cut at the first period whose measurement leaves the physical range."""
    res = envelope_run(design, ReferenceController(design), steps, seed)
    gs = run_gradients(design, res)[0]
    ys = np.asarray(res.y, float)
    scale = design.plant.output_scale if design.plant.output_scale is not None \
        else np.full(ys.shape[1], np.inf)
    out = np.any(np.abs(ys) > scale, axis=1)
    n = int(np.argmax(out)) if out.any() else len(ys)
    return gs[:n], ys[:n]


def make_instances(plant: str, overrides: Optional[dict] = None, *, n_random: int = 2000,
                   closed_loop_steps: int = 500, seed: int = 2026,
                   label: Optional[str] = None) -> InstanceSet:
    """Design ``plant`` with ``overrides`` and draw its instance set."""
    overrides = dict(overrides or {})
    design = build_design(plant, overrides)
    problem = problem_from_design(design)
    g_cl, ys = closed_loop(design, closed_loop_steps)
    gs = np.vstack([g_cl * problem.spec.z_scale, sample_instances(problem, n_random, seed)])
    refs = exact_solutions(problem, gs)
    z_ref = np.array([r.z for r in refs])
    if label is None:
        label = plant + (f" M={design.M}" if plant == "amb_cone" else "")
    return InstanceSet(label=label, design=design, problem=problem, gs=gs, z_ref=z_ref,
                       ys=ys, n_closed_loop=len(g_cl), extra={"refs": refs})


def default_cases(plants: Optional[List[str]] = None, Ms: Optional[List[int]] = None):
    """(plant, overrides) pairs of the issue's table: amb_cone M = 2..5 and amb_1dof."""
    plants = plants or ["amb_cone", "amb_1dof"]
    Ms = Ms or [2, 3, 4, 5]
    out = []
    for p in plants:
        if p == "amb_cone":
            out += [(p, {"M": m, "name": f"amb_cone_m{m}"} if m != 2 else {})
                    for m in Ms]
        else:
            out.append((p, {}))
    return out
