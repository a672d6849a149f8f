"""generate: design -> certify the QP iteration count -> render -> write (atomically).

The checked-in controllers (``generated/``) are listed in :data:`CHECKED_IN`.
``check`` re-renders them and compares byte for byte; it reuses the iteration
counts of each folder's certificate.json when the certificate's input digest
(design + solver templates) still matches, and reports the folder as out of
date otherwise (``cli.py verify`` re-runs the certification itself).
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

import numpy as np

from .certify import certify, exact_solutions, problem_from_design, sample_instances
from .codegen import check_generatable, qp_spec, render_controller
from .controller import ReferenceController
from .design import ControllerDesign, build_design
from .errors import DesignError
from .paths import templates_dir
from .plantgen import plant_sources
from .sim import simulate
from .writer import differences, write_tree

#: name -> (plant, --set overrides) of the controllers kept in generated/.
CHECKED_IN: Dict[str, Tuple[str, Dict[str, object]]] = {
    "amb_1dof": ("amb_1dof", {}),
    "amb_cone": ("amb_cone", {}),
    "amb_cone_m5": ("amb_cone", {"M": 5, "name": "amb_cone_m5"}),
}

CERT_INSTANCES = 10000
CERT_SEED = 2020


def certificate_digest(design_json: str) -> str:
    """What the certificate depends on: the design and the QP solver templates."""
    h = hashlib.sha256(design_json.encode())
    for tpl in ("qp_solver.h.j2", "qp_solver.c.j2"):
        with open(templates_dir() / tpl, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()


def scenario_gradients(design: ControllerDesign, steps: int = 1500, seed: int = 1) -> np.ndarray:
    """QP linear terms g met in a closed-loop run of the reference controller on the
    nonlinear plant: start 40 % of the clearance off centre on every output, noise,
    and disturbance pulses on every channel (lift-up + impacts)."""
    plant = design.plant
    rng = np.random.default_rng(seed)
    x0 = plant.x0.copy()
    scale = plant.output_scale if plant.output_scale is not None else np.ones(plant.ny)
    x0[:plant.ny] = -0.4 * scale * np.sign(rng.standard_normal(plant.ny))
    pulse = np.zeros((steps, plant.nd))
    lin_bd = np.abs(design.linear.Bd).max(axis=0)
    lin_b = np.abs(design.linear.B).max()
    for j in range(plant.nd):           # one pulse per channel, about 2 A worth of force
        k0 = int(steps * (0.3 + 0.6 * j / max(1, plant.nd)))
        pulse[k0:k0 + 8, j] = 2.0 * lin_b / max(lin_bd[j], 1e-30) * rng.choice([-1, 1])
    ctrl = ReferenceController(design)
    res = simulate(plant, ctrl, design.Ts, steps, x0=x0,
                   disturbance=lambda t: pulse[min(int(round(t / design.Ts)), steps - 1)],
                   noise=0.01 * float(np.min(scale)), seed=seed)
    xt = np.array([design.targets(dh, np.zeros(design.targets.Hsel.shape[0]))[0]
                   for dh in res.dhat])
    return np.array([design.qp.gradient(x - t, u) for x, t, u in zip(res.xhat, xt, res.ut)])


@dataclass(frozen=True)
class Certification:
    data: dict

    @property
    def iterations(self) -> int:
        return int(self.data["double"]["iterations"])

    @property
    def iterations_float(self) -> int:
        return int(self.data["float"]["iterations"])

    def to_json(self) -> str:
        return json.dumps(self.data, sort_keys=True, indent=1, allow_nan=False) + "\n"


def _summary(cert) -> dict:
    c = cert.certified
    if c is None:
        raise DesignError("certificate", f"no iteration count up to {cert.scan[-1].iterations} "
                                         f"meets |du0| <= {cert.tol_du0:g} A ({cert.precision}); "
                                         f"best {min(s.max_du0 for s in cert.scan):.3g} A")
    return {"iterations": c.iterations, "tol_du0_A": cert.tol_du0,
            "tol_violation_A": cert.tol_violation, "max_du0_A": c.max_du0, "max_dz_A": c.max_dz,
            "max_violation_A": c.max_violation, "n_not_ok_status": c.n_not_ok,
            "n_polished": c.n_polished,
            "scan": [{"iterations": s.iterations, "max_du0_A": s.max_du0,
                      "max_violation_A": s.max_violation} for s in cert.scan]}


def run_certification(design: ControllerDesign, digest: str, n: int = CERT_INSTANCES,
                      seed: int = CERT_SEED) -> Certification:
    problem = problem_from_design(design)
    g_cl = scenario_gradients(design)
    gs = np.vstack([g_cl, sample_instances(problem, max(0, n - len(g_cl)), seed)])
    refs = exact_solutions(problem, gs)
    G, h = problem.spec.G(), problem.spec.h()
    active = float(np.mean([np.any(G @ r.z - h > -1e-9) for r in refs]))
    out = {"controller": design.name, "input_digest": digest, "instances": len(gs),
           "closed_loop_instances": len(g_cl), "active_fraction": active, "seed": seed,
           "reference": "Clarabel + active-set KKT polish (ofmpc_gen.qp_exact)"}
    for prec in ("double", "float"):
        out[prec] = _summary(certify(problem, gs=gs, refs=refs, precision=prec))
    return Certification(out)


def render_all(design: ControllerDesign, cert: Certification) -> Dict[str, str]:
    design_json = design.to_json()
    spec = qp_spec(design, cert.iterations, cert.iterations_float)
    plant_files, pctx = plant_sources(design)
    ctx = dict(pctx)
    x_init = [0.0] * design.plant.nx
    scale = design.plant.output_scale
    x_init[0] = 0.2 * float(scale[0]) if scale is not None else 1e-3
    ctx.update({"x_init": [repr(float(v)) for v in x_init],
                "init_doc": "the first state 20 % of its scale off centre",
                "example_steps": 2000, "example_every": 200})
    files = render_controller(design, spec, design_json, plant_files, ctx)
    files["design.json"] = design_json
    files["certificate.json"] = cert.to_json()
    return files


def _existing_certificate(out_dir: str, digest: str) -> Optional[Certification]:
    path = os.path.join(out_dir, "certificate.json")
    if not os.path.isfile(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    return Certification(data) if data.get("input_digest") == digest else None


def generate(plant: str, overrides: Mapping[str, object], out_dir: str, *,
             recertify: bool = False) -> Tuple[List[str], Certification]:
    """Design, certify (or reuse a matching certificate in ``out_dir``), render, write."""
    design = build_design(plant, overrides)
    check_generatable(design)
    digest = certificate_digest(design.to_json())
    cert = None if recertify else _existing_certificate(out_dir, digest)
    if cert is None:
        cert = run_certification(design, digest)
    return write_tree(out_dir, render_all(design, cert)), cert


def check(root: str) -> List[str]:
    """Problems with the checked-in controllers under ``root`` (empty: up to date)."""
    problems = []
    for name, (plant, sets) in CHECKED_IN.items():
        out_dir = os.path.join(root, name)
        design = build_design(plant, sets)
        digest = certificate_digest(design.to_json())
        cert = _existing_certificate(out_dir, digest)
        if cert is None:
            problems.append(f"{name}: certificate.json missing or out of date")
            continue
        problems += [f"{name}/{d}" for d in differences(out_dir, render_all(design, cert))]
    return problems
