"""The instances a certification runs on, and the held-back draws that validate it.

Over the design's declared region (:func:`ofmpc_gen.design.region.default_region`):

- the closed-loop run (:func:`.closed_loop.scenario_gradients`): what the controller meets
  on the nonlinear plant lifting off from ``cert_offset`` with impacts and noise;
- :data:`N_REGION` region draws (:func:`.region.region_instances`: uniform, vertices,
  faces, critical-region boundaries);
- the rest up to ``n``: constructed stress cases (:func:`.instances.sample_instances`:
  weakly and strictly active, degenerate vertices, near-degenerate);
- per method and precision, the population of an adversarial climb (:mod:`.search`),
  added by the job itself.

The validation draws (:data:`N_VALIDATION`, another seed) are not used to choose the
counts: the certified counts are run on them afterwards, and the statistical statement of
certificate.json is about them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from ..design.exact_qp import ExactSolution
from ..design.record import DesignRecord
from ..design.region import Region, default_region, parameter_map, qp_unit_text
from .closed_loop import certification_run, run_reach
from .instances import QpProblem, exact_solutions, sample_instances
from .region import region_instances

#: Region draws among the certification instances, and validation draws after it.
N_REGION = 6000
N_VALIDATION = 4000


@dataclass(frozen=True)
class CertSet:
    """Certification instances with their exact solutions, and the validation draws."""

    gs: np.ndarray
    refs: List[ExactSolution]
    n_closed_loop: int
    n_region: int
    n_stress: int
    region: Region
    Gt: np.ndarray
    region_theta: np.ndarray
    validation_g: np.ndarray
    validation_refs: List[ExactSolution]
    seed: int
    unit: str = "A"
    #: How much of the region the closed-loop run uses (:func:`.closed_loop.run_reach`).
    run_reach: Optional[dict] = None

    def counts(self) -> dict:
        """How many instances of each kind (certificate.json)."""
        return {"closed_loop": self.n_closed_loop, "region": self.n_region,
                "stress": self.n_stress, "validation": len(self.validation_g)}


def certification_set(record: DesignRecord, problem: QpProblem, n: int, seed: int,
                      n_region: int = N_REGION, n_validation: int = N_VALIDATION) -> CertSet:
    """The instances of a certification of ``record`` (module docstring), from ``seed``."""
    region = default_region(record)
    g_cl, estimates, blind = certification_run(record)
    n_region = min(n_region, max(0, n - len(g_cl)))
    draws = region_instances(record, n_region, seed, region)
    n_stress = max(0, n - len(g_cl) - n_region)
    gs = np.vstack([g_cl, draws.g, sample_instances(problem, n_stress, seed)])
    val = region_instances(record, n_validation, seed + 1, region)
    refs = exact_solutions(problem, np.vstack([gs, val.g]))
    return CertSet(gs=gs, refs=refs[:len(gs)], n_closed_loop=len(g_cl), n_region=n_region,
                   n_stress=n_stress, region=region, Gt=parameter_map(record),
                   region_theta=draws.theta, validation_g=val.g,
                   validation_refs=refs[len(gs):], seed=seed, unit=qp_unit_text(record),
                   run_reach=run_reach(estimates, region, blind))


__all__ = ["CertSet", "N_REGION", "N_VALIDATION", "certification_set"]
