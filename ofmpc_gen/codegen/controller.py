"""Render context of the controller proper (estimator, targets, step) from a DesignRecord.

All arithmetic happens here; the templates only substitute names and printed numbers.
The QP solver files come from the QP method (:mod:`ofmpc_gen.codegen.qp`), the plant
files from :mod:`ofmpc_gen.codegen.plant`; :mod:`ofmpc_gen.codegen.render` puts the
folder together.
"""
from __future__ import annotations

import hashlib
import weakref
from typing import Dict, List

import numpy as np

from .. import fixedla
from ..design.record import DesignRecord
from ..design.region import qp_unit_text
from ..errors import DesignError
from .abi import STEP_FLAGS
from .env import render
from .fallback import fallback_code
from .literals import CArray, c_array, c_literal, nonzeros, product_body
from .qp.das.model import check_spec
from .qp.spec import spec_from_record
from .targets import has_target_qp, target_kernels, target_prefix

#: Generated dimensions are bounded so that the stack use of step() stays small.
MAX_DIM = {"nxa": 64, "nv": 64, "nc": 512}


#: Records that passed :func:`check_generatable` (generate checks before certifying, the
#: render again: the second time is free).
_GENERATABLE: "weakref.WeakSet" = weakref.WeakSet()


def check_generatable(design: DesignRecord) -> None:
    """Refuse designs the C generator does not implement (and say which option)."""
    if design in _GENERATABLE:
        return
    _check_generatable(design)
    _GENERATABLE.add(design)


def _check_generatable(design: DesignRecord) -> None:
    o = design.options
    if design.limits is None:
        raise DesignError("u_max", "the C generator needs input limits: a coil map, or u_min "
                                   "and u_max")
    if o.constraints.target == "constrained":
        design.target_qp          # refuses an integrator or missing limits
    spec = spec_from_record(design)      # refuses a one-sided output band
    if spec.has_outputs:
        check_spec(spec)                 # the output rows' working-set slots (y_horizon)
    if not design.closed_loop_radius < 1.0:
        raise DesignError("check_stability", f"the unconstrained loop is not stable (spectral "
                                             f"radius {design.closed_loop_radius:.6g}): such a "
                                             "design cannot be generated")
    nxa, nv, nc = design.aug.Aaug.shape[0], design.qp.nv, design.qp.nc
    for key, val in (("nxa", nxa), ("nv", nv), ("nc", nc)):
        if val > MAX_DIM[key]:
            raise DesignError("M" if key != "nxa" else "plant",
                              f"{key} = {val} exceeds the generator's limit {MAX_DIM[key]}")
    ev = fixedla.eigvalsh(spec.H)     # in the QP's units: inputs of alike size
    if ev[0] <= 1e-10 * ev[-1]:
        raise DesignError("R", f"QP is not strictly convex enough to generate (cond(H) = "
                               f"{ev[-1] / max(ev[0], 1e-300):.3g}): give a larger input "
                               "weight R (a smaller alpha)")


def data_arrays(design: DesignRecord, pid: bool = False) -> List[CArray]:
    """The constant arrays of ``<name>_data.c``: measurement and reference ranges, and the
    operating point when it is not zero (the maps themselves are straight-line code)."""
    Hsel = design.targets.Hsel
    lim = y_limit(design)
    out = [c_array("y_limit", "physical range of each measurement: |y - y0| beyond it is a "
                              "sensor fault (design.json y_range)", lim),
           c_array("r_limit", "range of each reference, |r - r0| (the controlled outputs' "
                              "y_limit)", Hsel @ lim)]
    if design.options.estimation.observer == "reduced" or pid:
        out.append(c_array("df_a", "reduced observer: derivative-filter pole exp(-Ts / tau_f) "
                                   "per output (design.json dfilter_a)", design.dfilter.a))
    if has_offsets(design):
        out += [c_array("y0", "operating point output h(x0) (design.json y0)", design.info.y0),
                c_array("r0", "operating point of the controlled outputs", Hsel @ design.info.y0),
                c_array("u0", "operating point input (design.json u0)", design.info.u0)]
    return out


def has_offsets(design: DesignRecord) -> bool:
    """Whether the operating point's y0 or u0 is not zero (then the C adds them)."""
    return bool(np.any(design.info.y0 != 0.0) or np.any(design.info.u0 != 0.0))


def kernels(design: DesignRecord, pid: bool = False) -> dict:
    """The straight-line products of the step (``kern``: the statements of each function
    of ``templates/controller_kernels.c.j2``) and their multiply-adds (``pid``: the PD
    read-off's command instead of the QP's linear term)."""
    aug, est, qp = design.aug, design.est, design.qp
    nu, M = design.model.nu, design.M
    Hu = fixedla.matmul(qp.H, np.kron(np.ones((M, 1)), np.eye(nu)))
    kern: Dict[str, object] = {"predicted": product_body("e", [(aug.Caug, "xa")]),
                               "targets": product_body("tu", [(design.targets.T, "dr")]),
                               "free_response": None, "free_unused": []}
    mats = [aug.Caug, design.targets.T, aug.Aaug, aug.Baug]
    A0 = aug.Aaug
    if design.sync is not None:      # the rotating block turns at ws->rot (set_speed)
        n, ns = A0.shape[0], design.sync.ns
        A0 = A0.copy()
        A0[n - ns:, n - ns:] = 0.0
    if est.form == "current":
        kern["correct"] = product_body("out", [(np.eye(aug.Aaug.shape[0]), "xa"), (est.Lc, "e")])
        kern["time_update"] = product_body("next", [(A0, "xa"), (aug.Baug, "u")])
        mats.append(est.Lc)
    else:
        kern["time_update"] = product_body("next", [(A0, "xa"), (est.L, "e"), (aug.Baug, "u")])
        mats.append(est.L)
    if design.sync is not None:
        kern["time_update"] += rotation(A0.shape[0] - design.sync.ns, design.sync.ns)
    if pid:
        Kpd = np.hstack([np.diag(design.pd.Kp), np.diag(design.pd.Kd)])
        kern["pd"] = product_body("du", [(-Kpd, "dx"), (np.eye(nu), "ut")])
        mats.append(Kpd)
    else:
        kern["gradient"], extra = _gradient_kernel(design, Hu)
        mats += extra + [qp.F.T, Hu]
        if qp.y_rows != (0, 0):
            kern["free_response"], kern["free_unused"], extra = _free_response_kernel(design)
            mats += extra
    return {"kern": kern, "macs": nonzeros(*mats)}


def _gradient_kernel(design: DesignRecord, Hu: np.ndarray):
    """(statements, their matrices beyond F' and Hu) of the QP term g = F'(x - xt) - Hu ut,
    plus Gp (u_prev - ut) in the delta-u form or Gs s with the rotating unbalance states."""
    qp = design.qp
    base = [(qp.F.T, "dx"), (-Hu, "ut")]
    if qp.Gp is not None:
        return product_body("g", base + [(qp.Gp, "dp")]), [qp.Gp]
    if design.sync is not None:
        return product_body("g", base + [(design.sync.Gs, "s")]), [design.sync.Gs]
    return product_body("g", base), []


def _free_response_kernel(design: DesignRecord):
    """(statements, the operands without a term, matrices) of the output rows' free
    responses yfree = Fx xq + Fd dhat + Fu ut: the constrained predictions y_k with every
    move at the operating point (the part of the prediction z does not move; design.json
    E of the output rows)."""
    F = design.qp.free_response_map(design.model.ny)
    nx, nu = design.model.nx, design.model.nu
    Fx, Fd, Fu, Fp = F[:, :nx], F[:, nx:-2 * nu], F[:, -2 * nu:-nu], F[:, -nu:]
    if np.any(Fp):
        raise DesignError("qp", "the output rows' free response depends on u_prev")
    terms = [(Fx, "xq"), (Fd, "dh"), (Fu, "ut")]
    unused = [v for Fm, v in terms if not np.any(Fm)]
    return product_body("yf", terms), unused, [Fx, Fd, Fu]


def rotation(first: int, ns: int) -> List[Dict[str, str]]:
    """next[s] += R(rot) s for each rotating pair, s = xa[first ...]: rot = (cos, sin)."""
    out = []
    for j in range(first, first + ns, 2):
        out += [{"at": f"next[{j}]", "op": "+=", "expr": f"rot[0] * xa[{j}] - rot[1] * xa[{j + 1}]"},
                {"at": f"next[{j + 1}]", "op": "+=",
                 "expr": f"rot[1] * xa[{j}] + rot[0] * xa[{j + 1}]"}]
    return out


def speed_context(design: DesignRecord) -> dict:
    """The run-time rotation of unbalance rejection: the rotating states, the workspace's
    rotation at init and ``<name>_set_speed`` (``sync`` 0 without it)."""
    if design.sync is None:
        return {"speed_function": "", "sync": 0}
    from ..design.synchronous import THETA_MAX
    rot = design.sync.Rs          # [[cos, -sin], [sin, cos]](omega Ts), from the design
    fn = render("set_speed.c.j2", {"name": design.name, "Ts": c_literal(design.Ts),
                                   "theta_max": c_literal(THETA_MAX)})
    return {"sync": 1, "sync_ns": design.sync.ns, "speed_function": fn,
            "rot_cos": c_literal(rot[0, 0]), "rot_sin": c_literal(rot[1, 0]),
            "omega": f"{design.sync.omega:.6g}"}


def y_limit(design: DesignRecord) -> np.ndarray:
    """|y_i - y0_i| above this is physically impossible (rotor beyond its gap): a sensor fault.

    The design's y_range (by default the plant's output_scale, the nominal air gap); without
    one, only non-finite values are rejected (the largest finite float)."""
    if design.y_range is None:
        return np.full(design.model.ny, float(np.finfo(np.float32).max))
    return np.asarray(design.y_range, float) * np.ones(design.model.ny)


def _names(seq) -> str:
    """Comma-separated names."""
    return ", ".join(seq)


def controller_context(design: DesignRecord, design_json: str, pid: bool = False) -> dict:
    """Names, sizes and arrays of the controller templates (header, data, step); ``pid``:
    the PD read-off controller (no QP)."""
    m = design.model
    spec = spec_from_record(design)
    digest = hashlib.sha256(design_json.encode()).hexdigest()[:16]
    return {
        "name": design.name, "NAME": design.name.upper(), "plant": design.info.name,
        "step_flags": STEP_FLAGS,
        "digest": digest, "Ts": c_literal(design.Ts), "N": design.N, "y_horizon": design.options.constraints.y_horizon or design.N,
        "estimator": design.est.form, "current_form": 1 if design.est.form == "current" else 0,
        "nx": m.nx, "nu": m.nu, "ny": m.ny, "nd": design.aug.nd,
        "nr": design.targets.Hsel.shape[0],
        "nxa": design.aug.Aaug.shape[0], "nm": design.M, "nv": design.qp.nv,
        "nc": design.qp.nc, "ncoil": design.limits.A.shape[0],
        "state_names": _names(m.state_names), "input_names": _names(design.info.input_names),
        "output_names": _names(design.info.output_names),
        "dist_names": _names(design.disturbance_state_names),
        "arrays": data_arrays(design, pid), "has_offsets": 1 if has_offsets(design) else 0,
        "reduced": 1 if design.options.estimation.observer == "reduced" or pid else 0,
        "pid": 1 if pid else 0, "delta_u": 0 if pid or design.qp.Gp is None else 1,
        "rate": 1 if design.options.constraints.du_max is not None and not pid else 0,
        "nout": 0 if pid else spec.n_out,
        "qp_args": "" if pid else _qp_args(spec),
        "qp_unit": [] if pid else _qp_unit(spec),
        "tg": "targets_and_pd" if pid else "targets_and_gradient",
        **kernels(design, pid), **speed_context(design),
        "fallback": fallback_code(spec, design.name.upper(),
                                  qp_unit_text(design), plan=not pid),
        "y_limit_doc": "design.json y_range" if design.y_range is not None
        else "none given: only non-finite values are rejected",
        "rate_hz": f"{1.0 / design.Ts:g}", "limit_macros": limit_macros(design),
        "input_units": _units(design.info.input_units),
        "output_units": _units(design.info.output_units),
        "controlled_names": "(" + _names(np.array(design.info.output_names)[
            np.argmax(design.targets.Hsel, axis=1)]) + ")",
        **_target_context(design, pid),
        "exports": ["workspace_size", "init", "step", *([] if pid else ["qp_solve"]),
                    "get_estimate", "get_targets",
                    *(["set_speed"] if design.sync is not None else [])],
    }


def _qp_args(spec) -> str:
    """The run-time bound arguments of the QP call: the last command (rate rows; in the
    QP's units ``uq`` where they are not the design's) and the free responses of the output
    rows, both kept in the workspace."""
    last = "uq, " if spec.u_scale is not None else "ws->u_prev, "
    return (last if spec.has_rate else "") + ("ws->yfree, " if spec.has_outputs else "")


def _qp_unit(spec) -> List[str]:
    """The literals of the QP's input units (:func:`~ofmpc_gen.design.region.qp_input_scale`);
    empty where every input keeps its own."""
    return [] if spec.u_scale is None else [f"LIT({c_literal(v)})" for v in spec.u_scale]


def _target_context(design: DesignRecord, pid: bool) -> dict:
    """The constrained targets' kernels and solver names (``ctarget`` 0 without them)."""
    if pid or not has_target_qp(design):
        return {"ctarget": 0}
    pre = target_prefix(design.name)
    return {"ctarget": 1, "tq": pre, "TQ": pre.upper(), "tq_entry": f"{pre}_qp_das_solve",
            "target_kernels": target_kernels(design)}


def _units(units) -> str:
    u = sorted(set(units))
    return u[0] if len(u) == 1 and u[0] else ", ".join(x or "-" for x in units)


def _init_list(m) -> str:
    """A C initialiser list of ``m`` (a vector or a matrix), literals round-trip exact."""
    m = np.asarray(m, float)
    if m.ndim == 1:
        return "{ " + ", ".join(c_literal(v) for v in m) + " }"
    return "{ " + ", ".join(_init_list(row) for row in m) + " }"


def limit_macros(design: DesignRecord) -> List[Dict[str, str]]:
    """The header's limit macros (``controller.h.j2`` writes ``#define <NAME>_<name>
    <value>  /* <comment> */``): coil map and limits, input limits, operating point."""
    coil, unit = design.coil, design.info.input_unit()

    def macro(name: str, value, comment: str = "") -> Dict[str, str]:
        text = value if isinstance(value, str) else _init_list(value)
        return {"name": name, "value": text, "comment": comment}
    out = []
    if coil is not None:
        out += [macro("KU", coil.Ku, "coil j current = I0[j] + KU[j] . u"),
                macro("I0", coil.i0, "bias current per coil [A]"),
                macro("I_MAX", c_literal(coil.i_max), "coil current limit [A]")]
        if coil.i_min is not None:
            out.append(macro("I_MIN", c_literal(coil.i_min), "lower coil current limit [A]"))
    lim = design.limits
    if lim is not None and lim.u_min is not None:
        out += [macro("U_MIN", lim.u_min, f"input limits [{unit}]"), macro("U_MAX", lim.u_max)]
    if design.options.constraints.du_max is not None:
        du = np.broadcast_to(np.asarray(design.options.constraints.du_max, float), (design.model.nu,))
        out.append(macro("DU_MAX", du, f"rate limit: |u_k - u_(k-1)| per period [{unit}]"))
    if has_offsets(design):
        out += [macro("U0", design.info.u0, f"operating input [{unit}]"),
                macro("Y0", design.info.y0, "operating output h(x0)")]
    return out

__all__ = ["MAX_DIM", "check_generatable", "controller_context", "data_arrays", "y_limit"]
