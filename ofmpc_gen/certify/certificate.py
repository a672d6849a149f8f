"""certificate.json: which schedule of which QP method is certified, on what, with what errors.

Every QP method that applies to the design (:meth:`ofmpc_gen.codegen.qp.QpMethod.check`) is
certified on the same instances against the same exact reference, in both precisions
(the interior point by :func:`.schedules.certify_schedule`, the dual active set by
:func:`.das_schedule.certify_das`); the certified method of least cost
(:meth:`~ofmpc_gen.codegen.qp.QpMethod.cost` of its float counts: estimated Cortex-M4F
instructions per solve) is chosen.  certificate.json records the chosen ``method``, its
counts and errors per precision, and under ``alternatives`` every other method's result
(its certified counts and cost, or why it was not certified) with the digest of its
rendered solver.

The certificate's input digest (:func:`certificate_digest`) is computed from what it
certifies: the design.json text, the certification scheme, and the chosen QP solver *as
rendered* without its counts (every constant, kernel, template and static source of the
method, :meth:`ofmpc_gen.codegen.qp.QpMethod.digest`).  :func:`certificate_current` also
checks that the alternatives' solvers and the costs are unchanged (else the choice may
be), so a change to any of them makes ``generate`` re-certify and ``generate --all
--check`` report the folder out of date.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

import numpy as np

from ..codegen.qp import (PRECISIONS, QpMethod, QpSolverSpec, Schedule, get_method, methods,
                          spec_from_record)
from ..codegen.qp.ipm.context import DEFAULT_POLISH_STEPS
from ..design.record import DesignRecord
from ..design.region import qp_unit_text
from ..codegen.qp.das.model import NV_MAX
from ..errors import DesignError
from .cert_set import certification_set
from .instances import active_fraction, problem_from_design
from .targets import certify_targets, targets_current
from .jobs import (CERT_ITERATIONS, CERT_STEPS, COST_PRECISION, cost_precision, job_summary,
                   run_jobs, why_not)

CERT_INSTANCES = 10000
CERT_SEED = 2020
#: The target QP's draws (target=constrained) use CERT_SEED plus this.
TARGET_SEED_OFFSET = 100
#: Bump when the certification instances or criteria change (it is part of the digest).
CERT_SCHEME = ("region v1: envelope_run v2 + region_instances v1 + sample_instances v4 "
               "(physical draws in the region's xhat box, constructed multipliers that move the "
               "minimiser by the inputs' size) + "
               "adversarial climb v1, each precision cross-checked on the other's search, "
               "validation on fresh region draws; tolerances 1e-6 / 1e-9 / 1e-3 of the "
               "inputs' size (the largest |u_i| the limits allow); ipm: schedule (k, s) of "
               "least work, k <= 20, s <= 10; das: smallest K with every larger count "
               "passing; the certified method of least cost (float counts)")
#: What the exact reference is (recorded in certificate.json).
REFERENCE = ("DAQP active set (else Clarabel), equality QP on it, KKT-checked "
             "(ofmpc_gen.design.exact_qp)")
#: What the recorded costs are.
COST_UNIT = "estimated Cortex-M4F instructions per float solve (QpMethod.cost)"
#: Keys of an older generator that named every plant's input unit "A" (now unit-free, with
#: the plant's unit in ``input_unit``): such a certificate is out of date.
LEGACY_KEYS = ("max_du0_A", "tol_du0_A", "max_violation_A", "tol_violation_A", "max_dz_A")


def legacy_keys(data: dict) -> List[str]:
    """The :data:`LEGACY_KEYS` that certificate ``data`` still uses (empty: none)."""
    entries = [data.get(p, {}) for p in PRECISIONS]
    return sorted({k for e in entries if isinstance(e, dict) for k in e if k in LEGACY_KEYS})


def read_certificate(folder: str) -> "Certification":
    """The certificate.json of generated folder ``folder``; a missing one, or one from an
    older generator (:data:`LEGACY_KEYS`), is refused with the remedy."""
    path = os.path.join(folder, "certificate.json")
    if not os.path.isfile(path):
        raise DesignError("DIR", f"{folder!r} has no certificate.json; generate it first")
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    old = legacy_keys(data)
    if old:
        raise DesignError("certificate.json", f"{path} has the keys of an older generator "
                                              f"({', '.join(old)}: every input unit named A); "
                                              f"regenerate the folder (cli.py generate PLANT "
                                              f"--out {folder})")
    return Certification(data)


@dataclass(frozen=True)
class Certification:
    """The content of certificate.json."""

    data: dict

    @property
    def method(self) -> QpMethod:
        """The certified QP method (a certificate that names none is refused: regenerate)."""
        if "method" not in self.data:
            raise DesignError("certificate.json", "names no QP method (\"method\"): it is "
                                                  "from an older generator; regenerate the "
                                                  "folder")
        return get_method(self.data["method"])

    @property
    def precisions(self) -> Tuple[str, ...]:
        """The precisions certified: both, or ("double",) (``--set precision=double``: the
        float build stops with #error)."""
        return tuple(self.data.get("precisions", PRECISIONS))

    def schedule(self) -> Schedule:
        """The certified counts of both precisions (a double-only certificate renders its
        double counts in the float branch too, which the header refuses to compile)."""
        m = self.method
        return Schedule(m.name, *({c: int(self.data[p if p in self.data else "double"][c])
                                   for c in m.counts} for p in PRECISIONS))

    @property
    def digest(self) -> str:
        """The input digest this certificate was made for."""
        return str(self.data["input_digest"])

    @classmethod
    def uncertified(cls, record: DesignRecord, schedule: Schedule, why: str) -> "Certification":
        """A certificate.json that records a schedule nobody certified (benchmarks with
        forced counts): it says so, and its digest matches nothing."""
        data = {"controller": record.name, "method": schedule.method, "input_digest": "none",
                "uncertified": why}
        for p in PRECISIONS:
            data[p] = dict(schedule.of(p))
        return cls(data)

    def to_json(self) -> str:
        """certificate.json: sorted keys, one space indent, no NaN."""
        return json.dumps(self.data, sort_keys=True, indent=1, allow_nan=False) + "\n"


def fixed_schedule(record: DesignRecord, iterations: int,
                   polish_steps: Optional[Mapping[str, int]] = None, *,
                   method: str) -> Certification:
    """An uncertified certificate with ``iterations`` in both precisions (benchmarks with
    forced counts, tests) of ``method``: the interior point ("ipm", with the default
    polish steps unless given) or the dual active set ("das")."""
    if method == "ipm":
        steps = polish_steps or DEFAULT_POLISH_STEPS
        sched = Schedule("ipm", *({"iterations": int(iterations), "polish_steps": int(steps[p])}
                                  for p in PRECISIONS))
    else:
        m = get_method(method)
        sched = Schedule(m.name, *({"iterations": int(iterations)} for _ in PRECISIONS))
    return Certification.uncertified(record, sched, "fixed schedule, not certified")


def precisions_of(record: DesignRecord) -> Tuple[str, ...]:
    """The precisions a design is certified in: its ``precision`` option ("both": double
    and float; "double": double alone)."""
    return PRECISIONS if record.options.certification.precision == "both" else ("double",)


def certificate_digest(record: DesignRecord, design_json: str, method: QpMethod) -> str:
    """SHA-256 over the design.json text, :data:`CERT_SCHEME` and the rendered solver."""
    h = hashlib.sha256(design_json.encode())
    h.update(CERT_SCHEME.encode())
    h.update(method.digest(spec_from_record(record)).encode())
    return h.hexdigest()


def applicable_methods(spec: QpSolverSpec) -> Dict[str, Optional[str]]:
    """Every method by name: None if it applies to ``spec``, else why not."""
    out: Dict[str, Optional[str]] = {}
    for name, m in methods().items():
        try:
            m.check(spec)
            out[name] = None
        except DesignError as exc:
            out[name] = str(exc)
    return out


def method_costs(spec: QpSolverSpec, data: dict) -> Dict[str, float]:
    """Cost of every certified method recorded in certificate ``data`` (recomputed from
    its counts with the present cost models)."""
    out = {}
    entries = {data["method"]: data, **data.get("alternatives", {})}
    prec = cost_precision(tuple(data.get("precisions", PRECISIONS)))
    for name, entry in entries.items():
        if entry.get("certified", True) and prec in entry:
            m = get_method(name)
            out[name] = m.cost(spec, {c: int(entry[prec][c]) for c in m.counts})
    return out


def certificate_current(record: DesignRecord, design_json: str, data: dict) -> bool:
    """Whether certificate ``data`` still holds for ``record``: the input digest of its
    method, the solvers of the alternatives (and which methods apply) and the recorded
    costs are unchanged, and its method is still the cheapest certified one."""
    try:
        if legacy_keys(data):
            return False
        method = get_method(data["method"])
        if data.get("input_digest") != certificate_digest(record, design_json, method):
            return False
        if not targets_current(record, data):
            return False
        if tuple(data.get("precisions", PRECISIONS)) != precisions_of(record):
            return False
        if "method_request" in data:     # generate --method: the one asked for, certified
            return data["method_request"] == [method.name]
        spec = spec_from_record(record)
        alternatives = data.get("alternatives", {})
        if set(methods()) != {method.name, *alternatives}:
            return False
        why = applicable_methods(spec)
        for name, entry in alternatives.items():
            if "solver_digest" not in entry:
                if why[name] is None:
                    return False
            elif why[name] is not None or entry["solver_digest"] != get_method(name).digest(spec):
                return False
        costs = method_costs(spec, data)
        recorded = {method.name: data.get("cost"),
                    **{n: e.get("cost") for n, e in alternatives.items()}}
        if any(recorded.get(n) != c for n, c in costs.items()):
            return False
        return min(costs, key=lambda n: (costs[n], n)) == method.name
    except (DesignError, KeyError, TypeError, ValueError):
        return False


def schedule_text(entry: dict) -> str:
    """'17 iterations' or '4 iterations + 7 polish steps' of one precision's entry."""
    if entry.get("polish_steps") is None:
        return f"{entry['iterations']} iterations"
    return f"{entry['iterations']} iterations + {entry['polish_steps']} polish steps"


def choice_text(data: dict) -> str:
    """One line: the chosen method, its cost, and every alternative's result."""
    parts = [f"method {data['method']}"
             + (f" (cost {data['cost']:.0f})" if "cost" in data else "")]
    for name, e in sorted(data.get("alternatives", {}).items()):
        if e.get("certified"):
            precs = [p for p in PRECISIONS if p in e]
            parts.append(f"{name}: {' / '.join(schedule_text(e[p]) for p in precs)} "
                         f"({' / '.join(precs)}), cost {e['cost']:.0f}")
        else:
            parts.append(f"{name}: not certified ({e.get('why', '?')})")
    return "; ".join(parts)


def _method_entries(spec: QpSolverSpec, why: Dict[str, Optional[str]], results: dict,
                    precisions: Tuple[str, ...] = PRECISIONS
                    ) -> Tuple[Dict[str, dict], Dict[str, float]]:
    """certificate.json's entry of every method (certified counts, or why not) and the
    cost of each certified one."""
    entries: Dict[str, dict] = {}
    costs: Dict[str, float] = {}
    for name in why:
        m = get_method(name)
        entry: dict = {}
        if why[name] is not None:
            entry.update(certified=False, why=why[name])
        else:
            entry["solver_digest"] = m.digest(spec)
            bad = [w for w in (why_not(results[(name, p)]) for p in precisions) if w]
            if bad:
                entry.update(certified=False, why="; ".join(bad))
            else:
                entry.update({p: job_summary(results[(name, p)]) for p in precisions})
                prec = cost_precision(precisions)
                costs[name] = m.cost(spec, {c: int(entry[prec][c]) for c in m.counts})
                entry.update(certified=True, cost=costs[name])
        entries[name] = entry
    return entries, costs


#: Unit roundoff of float, for the conditioning estimate of a float refusal.
FLOAT_EPS = 2.0 ** -24


def _float_cause(record: DesignRecord, spec, only_float: bool) -> str:
    """The leading cause of a refusal where double certifies and float does not, when the
    QP's conditioning alone explains it: float's rounding of the first move, about
    eps cond(H) |u| (H equilibrated, |u| the inputs' reach), above float's tolerance."""
    if not only_float:
        return ""
    from ..design.region import input_box
    from .schedules import _tolerance
    H = np.asarray(spec.H, float)
    D = 1.0 / np.sqrt(np.diag(H))
    ev = np.linalg.eigvalsh(H * D[:, None] * D[None, :])
    cond = float(ev[-1] / ev[0])
    reach = float(np.max(input_box(record) / spec.z_scale[:spec.nu]))   # the QP's units
    est, tol = FLOAT_EPS * cond * reach, _tolerance("float", None, reach)
    if est <= tol:
        return ""
    unit = qp_unit_text(record)
    return (f"float is ruled out by the QP's conditioning: cond(H) = {cond:.3g} (equilibrated), "
            f"so float's rounding alone moves the first move by about {est:.3g} {unit} "
            f"(2^-24 x cond x the inputs' reach {reach:.3g}) against float's tolerance "
            f"{tol:g} {unit}: precision=double certifies it for a double-precision FPU; ")


def _horizon_remedy(record: DesignRecord) -> str:
    """The horizon as a remedy, first, where an unstable mode grows more than
    :data:`~ofmpc_gen.design.plant_defaults.TAIL_GROWTH`-fold over the steps after the last
    move (the inputs frozen there: the QP's conditioning grows with its square); else ""."""
    from ..design.plant_defaults import TAIL_GROWTH, default_horizon
    radius = float(np.max(np.abs(np.linalg.eigvals(record.model.A))))
    tail = record.N - record.M
    if not radius > 1.0 or tail <= 0 or radius ** tail <= TAIL_GROWTH:
        return ""
    return (f"a shorter horizon N (default {default_horizon(radius, record.M)}: the inputs "
            f"are frozen after move {record.M}, and the unstable mode grows "
            f"{radius ** tail:.3g}-fold over the last {tail} steps), ")


def run_certification(record: DesignRecord, design_json: Optional[str] = None,
                      n: int = CERT_INSTANCES, seed: int = CERT_SEED,
                      only: Optional[List[str]] = None) -> Certification:
    """Certify every applicable QP method of ``record`` (or those in ``only``) on ``n``
    instances (the closed-loop run's, then sampled ones) against the exact reference, in
    both precisions, and choose the certified one of least cost.

    The (method, precision) jobs run in worker processes (:mod:`ofmpc_gen.workers`); a
    method that fails to build or to certify is recorded with the reason.

    Raises
    ------
    DesignError
        When no method certifies (the message has each method's reason).
    """
    design_json = record.to_json() if design_json is None else design_json
    precisions = precisions_of(record)
    problem = problem_from_design(record)
    spec = problem.spec
    cs = certification_set(record, problem, n, seed)
    active = active_fraction(problem, cs.refs)
    why = {k: v for k, v in applicable_methods(spec).items() if only is None or k in only}
    names = [k for k, v in why.items() if v is None]
    results = run_jobs(names, problem, cs, precisions)
    entries, costs = _method_entries(spec, why, results, precisions)
    if not costs:
        only_float = "float" in precisions and any(   # a method double certifies alone
            why_not(results[(k, "double")]) is None for k in names)
        raise DesignError("certificate", _float_cause(record, spec, only_float)
                          + "no QP method certifies: " + "; ".join(
            f"{k}: {e['why']}" for k, e in entries.items()) + " (remedies: "
            + _horizon_remedy(record) + f"fewer moves M "
            f"(NV = M x nu = {spec.nv}; das applies up to {NV_MAX}), a smaller declared region "
            "(region_x / region_d / region_r), or a better conditioned design (R, alpha)"
            + ("; with output rows a larger give y_soft or fewer constrained steps "
               "y_horizon" if spec.has_outputs else "")
            + ("; or, for a target with a double-precision FPU, precision=double "
               "(certifies double alone)" if only_float else "") + ")")
    chosen = min(costs, key=lambda k: (costs[k], k))
    best = entries.pop(chosen)
    best.pop("solver_digest")
    out = {"controller": record.name, "method": chosen,
           "input_digest": certificate_digest(record, design_json, get_method(chosen)),
           "instances": len(cs.gs), "closed_loop_instances": cs.n_closed_loop,
           "instance_kinds": cs.counts(), "region": cs.region.to_dict(),
           "region_run_reach": cs.run_reach,
           "active_fraction": active, "seed": seed, "reference": REFERENCE,
           "input_unit": qp_unit_text(record),
           "cost": best["cost"], "cost_unit": COST_UNIT,
           **{p: best[p] for p in precisions}, "alternatives": entries}
    if precisions != PRECISIONS:
        out["precisions"] = list(precisions)
    if only is not None:
        out["method_request"] = sorted(only)
    targets = certify_targets(record, seed + TARGET_SEED_OFFSET, precisions)
    if targets is not None:
        out["targets"] = targets
    return Certification(out)


__all__ = ["CERT_INSTANCES", "CERT_ITERATIONS", "CERT_SCHEME", "CERT_SEED", "CERT_STEPS",
           "COST_PRECISION", "COST_UNIT", "Certification", "applicable_methods",
           "certificate_current", "certificate_digest", "fixed_schedule",
           "method_costs", "precisions_of", "run_certification"]
