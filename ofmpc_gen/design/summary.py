"""Human-readable summaries for the command line."""
from __future__ import annotations

import numpy as np

from .record import DesignRecord
from .plants.base import PlantSpec


def _fmt_matrix(a: np.ndarray, width: int = 10, prec: int = 4) -> str:
    a = np.atleast_2d(a)
    rows = []
    for row in a:
        rows.append("  " + " ".join(f"{v:>{width}.{prec}g}" for v in row))
    return "\n".join(rows)


def plant_table(spec: PlantSpec) -> str:
    """The parameters of a plant, one line each: name, default, unit, meaning; then its design
    defaults."""
    lines = [f"{spec.name}: {spec.description}"]
    for p in spec.params:
        lines.append(f"  {p.name:<11} = {p.default:<12.6g} {p.unit:<8} {p.doc}")
    dd = ", ".join(f"{k}={v}" for k, v in spec.design_defaults.items()
                   if not isinstance(v, (list, tuple)))
    lines.append(f"  design defaults: {dd}")
    for var, (lo, hi) in (spec.schedule_ranges or {}).items():
        lines.append(f"  schedule range: {var} {lo:g} .. {hi:g} {spec.param(var).unit} "
                     f"(generate --schedule {var})")
    return "\n".join(lines)


def _unit(units) -> str:
    u = set(units)
    return u.pop() if len(u) == 1 and "" not in u else "output units"


def design_summary(d: DesignRecord) -> str:
    """A readable summary of a design: sizes, spectral radii, QP size and conditioning, limits, K,
    L and the PD read-off."""
    m, qp = d.model, d.qp
    cond_h = float(np.linalg.cond(qp.H))
    du = qp.Gp is not None
    lines = [
        f"controller {d.name!r} for plant {d.info.name}",
        f"  Ts = {d.Ts:g} s, N = {d.N}, M = {d.M}, nx = {m.nx}, nu = {m.nu}, "
        f"nd = {m.nd}, ny = {m.ny}" + ("" if d.sync is None else
                                       f" (+ {d.sync.ns} unbalance states turning at "
                                       f"{d.sync.omega:.6g} rad/s)"),
        f"  states: {', '.join(m.state_names)}",
        f"  open-loop spectral radius {max(abs(np.linalg.eigvals(m.A))):.6f}, "
        f"closed loop ({'on [x; u_prev]' if du else 'A - BK'}) {d.closed_loop_radius:.6f}",
        f"  estimator: {d.est.form} form, rho = {d.est.rho:g}, spectral radius "
        f"{d.est.spectral_radius:.6f}, observer = {d.options.estimation.observer}",
        f"  QP: {qp.nv} variables, {qp.nc} constraints, cond(H) = {cond_h:.4g}, "
        f"terminal weight P = {d.options.weights.P if isinstance(d.options.weights.P, str) else 'given'}",
    ]
    if du:
        lines.append("  formulation delta_u (seed 2.6): R weighs the moves u_k - u_(k-1), "
                     "Bd = B, Cd = 0")
    if d.coil is not None:
        lo = "none (coil switches off)" if d.coil.i_min is None else f"{d.coil.i_min:g} A"
        lines.append(f"  coil limits: {lo} <= i0 + Ku u <= {d.coil.i_max:g} A, "
                     f"i0 = {float(np.max(d.coil.i0)):g} A, {d.coil.Ku.shape[0]} coils")
    unit, yunit = d.info.input_unit(), _unit(d.info.output_units)
    if d.limits is not None and d.limits.u_min is not None:
        lines.append(f"  input limits [{unit}]: {d.limits.u_min.tolist()} <= u <= "
                     f"{d.limits.u_max.tolist()}")
    ctrl = [d.info.output_names[i] for i in np.argmax(d.targets.Hsel, axis=1)]
    lines.append(f"  controlled outputs: {', '.join(ctrl)}; measurement range |y - y0| <= "
                 + ("off" if d.y_range is None else f"{d.y_range.tolist()} {yunit}"))
    if np.any(d.info.u0) or np.any(d.info.y0):
        lines.append(f"  operating point: u0 = {d.info.u0.tolist()} {unit}, y0 = "
                     f"{d.info.y0.tolist()} {yunit}")
    from .region import default_region
    reg = default_region(d)
    lines.append("  certified region (half-widths; region_x / region_d / region_r): xhat "
                 + ", ".join(f"{v:.3g}" for v in reg.x) + "; dhat "
                 + ", ".join(f"{v:.3g}" for v in reg.d) + "; r "
                 + ", ".join(f"{v:.3g}" for v in reg.r))
    if du:
        from .condense import previous_input_gain
        lines.append("  first-move gains (du0 = -K (x - xt) - Kp (u_prev - ut) + ut): K")
        lines.append(_fmt_matrix(d.K))
        lines.append("  Kp")
        lines.append(_fmt_matrix(previous_input_gain(qp)))
    else:
        lines.append("  first-move gain K (du0 = -K (x - xt) + ut):")
        lines.append(_fmt_matrix(d.K))
    lines.append("  predictor gain L (rows [x; d]):")
    lines.append(_fmt_matrix(d.est.L))
    if d.pd is not None:
        lines.append(f"  decentralised PD read off K: Kp [{unit}/{yunit}] = "
                     + ", ".join(f"{v:.5g}" for v in d.pd.Kp)
                     + f"; Kd [{unit} s/{yunit}] = " + ", ".join(f"{v:.4g}" for v in d.pd.Kd)
                     + f"; dropped coupling {100 * d.pd.coupling:.1f} % of max Kp")
    return "\n".join(lines)
