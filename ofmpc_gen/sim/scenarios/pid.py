"""Decentralised PID controllers read off the OF-MPC design (seed 4.6.3, Fig. 4.10 b, Table 4.4)
and the axial-disturbance comparison of Fig. 4.11, 4.19-4.21.

PID law per output j (same estimator, targets and derivative filter as the OF-MPC with
the reduced observer, Fig. 4.10: "the integral action is identical in both"):

    u_j = ut_j - Kp_j (y_j - yt_j) - Kd_j (v_j - vt_j),    v = filtered dy/dt

Coil saturation.  The plant input is the five control currents, and the eight coil
currents i = i0 + Ku u cannot be clipped per coil by any input vector (Ku is 8 x 5).
So :func:`saturated_plant` builds a variant of the amb_cone plant whose coil currents
are clip(i0 + Ku u, 0, i_max) inside the CasADi model (the physics of amb_cone is
reused).  Both controllers run on it: the OF-MPC never commands beyond the limits,
but the disturbance current added to u_z does drive the coils into saturation.

Third controller, ``ofmpcu``: the same OF-MPC with only the upper coil limit in the QP
(:func:`upper_only_spec`), which shows that the lower limit 0 <= i of eq. (4.20e) is what
costs the seed's formulation its axial authority here (docs/scenarios.md).
"""
from __future__ import annotations

import copy
import dataclasses

import casadi as ca
import numpy as np

from ...design.pid import PidController
from ...errors import DesignError
from ...design.plants import amb_cone
from ...design.plants.base import rk4_step
from ..simulate import simulate
from .result import Claim, ScenarioResult
from .common import Picker, design, figure, positive, progress, reference, savefig, sensor_positions

UM = 1e6
TAU_INV = [2000.0, 2500.0, 2500.0, 2500.0, 2500.0]   # Table 4.4


class PIDController(PidController):
    """Decentralised PIDs of Table 4.4 behind the controller interface: the PD read-off
    (:class:`ofmpc_gen.design.pid.PidController`, the statement of ``generate --controller
    pid``) without its shrink, on a plant whose coils saturate physically
    (:func:`saturated_plant`)."""

    def __init__(self, design):
        super().__init__(design, saturate=False)


def saturated_plant(base):
    """amb_cone with every coil current clipped to [0, i_max] (ideal current loops)."""
    p = base.params
    if p["f_cl"] > 0:
        raise DesignError("f_cl", "cone-axial-vs-pid models ideal coil currents; use f_cl=0")
    x, u, d, w = (ca.SX.sym(n, k) for n, k in (("x", 10), ("u", 5), ("d", 5), ("w", 1)))
    i_ref = p["i0"] + ca.mtimes(ca.DM(amb_cone.KU), u)
    coil = ca.fmin(ca.fmax(i_ref, 0.0), p["i_max"])
    acc = amb_cone._accelerations(p, x[0:5], x[5:10], [coil[j] for j in range(8)], d, w[0])
    y = ca.mtimes(ca.DM(amb_cone.sensor_matrix(p)), x[0:5])
    return dataclasses.replace(base, x=x, u=u, d=d, w=w, xdot=ca.vertcat(x[5:10], acc), y=y)


def upper_only_spec():
    """amb_cone whose QP keeps only the upper coil limit (i <= i_max); a coil asked for a
    negative current simply switches off, as it does for the clipped PIDs."""
    def build(p):
        pm = amb_cone.build(p)
        return dataclasses.replace(pm, coil=dataclasses.replace(pm.coil, i_min=None))
    return dataclasses.replace(amb_cone.SPEC, build=build)


TUNINGS = {"a0p2": [0.2] * 5, "az0p4_ar0p2": [0.4, 0.2, 0.2, 0.2, 0.2],
           "az0p4_ar0p3": [0.4, 0.3, 0.3, 0.3, 0.3]}
KINDS = ("ofmpc", "ofmpcu", "pid")   # QP limits [0, i_max]; QP upper limit only; PIDs
AXIAL_PARAMS = {"pulses_A": [4.0, 5.0], "pulse_ms": 2.0, "pre_s": 0.6, "window_s": 0.08,
                "lead_ms": 5.0, "backup_um": 250.0, "tunings": list(TUNINGS)}


def _prerolled(d, ctrl, plant, n):
    """Levitate ``n`` periods at the centre (weight estimated); returns the final plant state."""
    res = simulate(plant, ctrl, d.Ts, n)
    step = rk4_step(plant, d.Ts)
    return np.array(step(res.x[-1], res.u[-1], res.d[-1], plant.w0), dtype=float).reshape(-1)


def _run_case(d, ctrl, plant, x0, amp, lead, width, n, backup):
    def offset(t):
        return np.array([amp if lead <= t < lead + width - 1e-12 else 0.0, 0, 0, 0, 0])
    res = simulate(plant, ctrl, d.Ts, n, x0=x0, input_offset=offset)
    pos = sensor_positions(d, res.x)
    pos = pos - pos[0]
    hit = np.nonzero(np.max(np.abs(pos[:, 1:]), axis=1) > backup)[0]
    k = hit[0] + 1 if hit.size else len(res.t)      # metrics up to the touchdown
    i_pre = d.coil.i0 + (res.u + np.array([offset(t) for t in res.t])) @ d.coil.Ku.T
    sat = np.any(i_pre[:k] > d.coil.i_max + 1e-9, axis=1)
    return dict(t=res.t[:k], pos=pos[:k], coils=np.clip(i_pre[:k], 0, d.coil.i_max),
                peak_ax=float(np.max(np.abs(pos[:k, 0]))) * UM,
                peak_rad=float(np.max(np.abs(pos[:k, 1:]))) * UM,
                sat_ms=float(np.sum(sat)) * d.Ts * 1e3, touchdown=bool(hit.size))


def _controllers(tag, ov, pick):
    o = {"alpha": TUNINGS[tag], "rho": 1.0, "observer": "reduced", "pid_tau_inv": TAU_INV}
    d = design("amb_cone", o, ov)
    du = design(upper_only_spec(), o, ov)
    return d, {"ofmpc": (d, lambda: pick(d)),
               "ofmpcu": (du, lambda: reference(du)), "pid": (d, lambda: PIDController(d))}


def axial_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Seed Fig. 4.11, 4.19-4.21: axial disturbance-current pulses, OF-MPC (reduced observer)
    against the PIDs."""
    name = "cone-axial-vs-pid"
    pre = positive("pre_s", par["pre_s"], name) * (0.4 if quick else 1)
    width = positive("pulse_ms", par["pulse_ms"], name) * 1e-3
    win = positive("window_s", par["window_s"], name)
    lead = positive("lead_ms", par["lead_ms"], name) * 1e-3
    backup = positive("backup_um", par["backup_um"], name) / UM
    unknown = [t for t in par["tunings"] if t not in TUNINGS]
    if unknown:
        raise DesignError("tunings", f"unknown tuning {unknown[0]!r}; known: {', '.join(TUNINGS)}")
    m, cases, pick = {"pulse_ms": width * 1e3}, {}, Picker(c_dir)
    for j, tag in enumerate(par["tunings"]):
        d, ctrls = _controllers(tag, ov, pick)
        plant = saturated_plant(d.plant)
        n_pre, n = int(round(pre / d.Ts)), int(round(win / d.Ts))
        for kind in KINDS:
            dk, make = ctrls[kind]
            progress(name, f"{tag}: {kind} ({j + 1}/{len(par['tunings'])})")
            base = make()
            x0 = _prerolled(dk, base, plant, n_pre)
            for amp in par["pulses_A"]:
                try:
                    ctrl, xs = copy.deepcopy(base), x0
                except (TypeError, ValueError):          # compiled controller: levitate again
                    ctrl = make()
                    xs = _prerolled(dk, ctrl, plant, n_pre)
                r = _run_case(dk, ctrl, plant, xs, float(amp), lead, width, n, backup)
                cases[(tag, amp, kind)] = r
                key = f"{tag}_{amp:g}A".replace(".", "p")
                m[f"{kind}_peak_axial_um_{key}"] = r["peak_ax"]
                m[f"{kind}_peak_radial_um_{key}"] = r["peak_rad"]
                m[f"{kind}_saturated_ms_{key}"] = r["sat_ms"]
                m[f"{kind}_touchdown_{key}"] = r["touchdown"]
    claims = _claims(m, par)
    pick.done(m)
    return ScenarioResult(name, m, claims, lambda out: _plot(cases, par, out))


LABEL = {"ofmpc": "OF-MPC, QP coil limits [0, i_max]", "ofmpcu": "OF-MPC, QP upper limit only",
         "pid": "PIDs (clipped)"}


# (figure, tuning, pulse index, quantity, seed statement)
CHECKS = (
    ("Fig. 4.19 c, d", "a0p2", -1, "axial", "larger pulse: OF-MPC axial overshoot more contained"),
    ("Fig. 4.20 a, b", "az0p4_ar0p2", 0, "radial", "radial deviations 50 % / 20 % larger with PIDs"),
    ("Fig. 4.11, 4.20 c, d", "az0p4_ar0p2", -1, "radial",
     "larger pulse: PIDs near backup contact (0.22 mm), OF-MPC within 0.15 mm"),
    ("Fig. 4.21 a, b", "az0p4_ar0p3", 0, "radial", "OF-MPC radial deviation about 70 % of the PIDs'"),
    ("Fig. 4.21 c, d", "az0p4_ar0p3", -1, "radial", "larger pulse: PID radial deviation almost double"),
)


def _claims(m, par):
    out = []
    for fig, tag, ia, qty, text in CHECKS:
        if tag not in par["tunings"] or not par["pulses_A"]:
            continue
        amp = par["pulses_A"][ia]
        k = f"{tag}_{amp:g}A".replace(".", "p")
        p = m[f"pid_peak_{qty}_um_{k}"]
        for kind in ("ofmpc", "ofmpcu"):
            o = m[f"{kind}_peak_{qty}_um_{k}"]
            td = ", touchdown" if m[f"{kind}_touchdown_{k}"] else ""
            out.append(Claim(fig, f"{tag}, {amp:g} A: {text} [{LABEL[kind]}]",
                             f"peak {qty} {o:.0f} um (OF-MPC) vs {p:.0f} um (PID){td}",
                             o < 0.9 * p and not td))   # clearly smaller, not a tie
    k = f"az0p4_ar0p2_{par['pulses_A'][-1]:g}A".replace(".", "p") if par["pulses_A"] else ""
    if f"pid_saturated_ms_{k}" in m:
        sp = m[f"pid_saturated_ms_{k}"]
        for kind in ("ofmpc", "ofmpcu"):
            so = m[f"{kind}_saturated_ms_{k}"]
            out.append(Claim("Fig. 4.20", f"upper coil saturation lasts longer with the PIDs "
                                          f"[{LABEL[kind]}]",
                             f"{so:.2f} ms (OF-MPC) vs {sp:.2f} ms (PID)",
                             sp > so and not m[f"{kind}_touchdown_{k}"]))
    return out


def _plot(cases, par, out):
    paths = []
    amps = par["pulses_A"]
    for tag in par["tunings"]:
        fig, ax = figure(2 * len(amps), len(KINDS), w=10, h=1.9)
        for col, kind in enumerate(KINDS):
            for row, amp in enumerate(amps):
                r = cases[(tag, amp, kind)]
                a = ax[2 * row, col]
                a.plot(r["t"] * 1e3, r["pos"] * UM, lw=0.8)
                a.set_title(f"{LABEL[kind]}, {amp:g} A: q [um]", fontsize=7)
                ax[2 * row + 1, col].plot(r["t"] * 1e3, r["coils"], lw=0.6)
                ax[2 * row + 1, col].set_title("coil currents [A]", fontsize=7)
            ax[-1, col].set_xlabel("t [ms]")
        ax[0, 0].legend(["z", "x1", "y1", "x2", "y2"], fontsize=6)
        paths.append(savefig(fig, out, f"cone_axial_vs_pid_{tag}.png"))
    return paths


SCENARIOS = {
    "cone-axial-vs-pid": (axial_scenario, AXIAL_PARAMS),
}
