"""Cone-shaped rig scenarios (seed sections 4.6, 4.7.2, 4.7.5) on the amb_cone plant.

Runs that need the rotor levitated start at the centre and spend ``pre_s`` there
first, so that the weight is estimated (and compensated) before the events; the
plots and metrics start at the end of that lead-in.
"""
from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from ...design.reference import ExactQP, StepInfo
from ...errors import DesignError
from ..simulate import simulate
from .result import Claim, ScenarioResult
from .common import Picker, design, figure, positive, progress, sensor_positions, weight, \
    rms, savefig, settle_time, sim_plant

UM = 1e6
CONE = {"alpha": 0.2, "rho": 1.0}


# ----------------------------------------------------------------------------- lift-up
class FullStateMPC:
    """Seed 4.6.1: the QP fed with the true state, targets at zero (no estimator)."""

    def __init__(self, d):
        self.d, self.qp = d, ExactQP(d.qp.H, d.qp.G, d.qp.soft, fast=True)

    def step(self, y, r=None):
        """One period with the measured full state (no estimator, targets at zero)."""
        d, x = self.d, np.asarray(y, float)
        nu, nd = d.model.nu, d.aug.nd
        theta = np.concatenate([x, np.zeros(nd), np.zeros(nu), np.zeros(nu)])
        sol = self.qp.solve(d.qp.gradient(x, np.zeros(nu)), d.qp.rhs(theta))
        u = sol.z[:nu].copy()
        return u, StepInfo(xhat=x, dhat=np.zeros(nd), xt=np.zeros_like(x), ut=np.zeros(nu),
                           qp_status=sol.status, z=sol.z)


def full_state_plant(plant):
    """The plant with the whole state, in sensor coordinates, as its output."""
    Tx = plant.state_transform
    return dataclasses.replace(plant, y=ca.mtimes(ca.DM(Tx), plant.x))


def _p_comparison(par, ov, quick):
    """Fig. 4.5: x1 and z lift-up with full state for alpha 0.1..0.5, P = Q and P = DARE."""
    out = {}
    n = int(round((0.05 if quick else 0.1) / 2.5e-4))
    for P in ("Q", "dare"):
        for a in par["alphas"]:
            d = design("amb_cone", {"alpha": a, "P": P}, {k: v for k, v in ov.items() if k != "alpha"})
            y0 = np.zeros(5)
            y0[1] = -0.2e-3
            x0 = d.plant.x0.copy()
            x0[:5] = np.linalg.solve(d.plant.state_transform[:5, :5], y0)
            res = simulate(full_state_plant(d.plant), FullStateMPC(d), d.Ts, n, x0=x0)
            pos = sensor_positions(d, res.x)
            t10 = settle_time(res.t, pos[:, 1], 0.0, 0.1 * 0.2e-3)
            out[(P, a)] = (res.t, pos, res.coil_currents(d.coil), t10)
    return out


def _spread(v) -> float:
    """(max - min) / mean [%]."""
    return float((max(v) - min(v)) / np.mean(v) * 100)


LIFT_PARAMS = {"duration_s": 1.5, "noise_um": 5.0, "seed": 7, "alphas": [0.1, 0.2, 0.3, 0.4, 0.5],
               "f_cl_sim_Hz": 0.0}


def _plot_liftup(t, pos, coils, dhat, cmp, par, out):
    fig, ax = figure(3)
    ax[0, 0].plot(t, pos * UM)
    ax[0, 0].legend(["z", "x1", "y1", "x2", "y2"], fontsize=6, ncol=5)
    ax[0, 0].set_ylabel("position [um]", fontsize=7)
    ax[1, 0].plot(t, coils)
    ax[1, 0].set_ylabel("coil currents [A]", fontsize=7)
    ax[2, 0].plot(t, dhat)
    ax[2, 0].set_ylabel("d estimate [N, N m]", fontsize=7)
    ax[2, 0].set_xlabel("t [s]")
    f1 = savefig(fig, out, "cone_liftup.png")
    fig, ax = figure(2, 2, w=9)
    for col, P in enumerate(("Q", "dare")):
        for a in par["alphas"]:
            tt, pp, _, _ = cmp[(P, a)]
            ax[0, col].plot(tt, pp[:, 1] * UM, label=f"alpha={a}")
            ax[1, col].plot(tt, pp[:, 0] * UM)
        ax[0, col].set_title(f"P = {P}: x1 [um]", fontsize=8)
        ax[1, col].set_title(f"P = {P}: z [um]", fontsize=8)
    ax[0, 0].legend(fontsize=6)
    return [f1, savefig(fig, out, "cone_liftup_P.png")]


def liftup_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Seed Fig. 4.5, 4.6, 4.14: lift-up from the backup bearings with gravity; P = Q against P =
    DARE."""
    d = design("amb_cone", CONE, ov)
    dur = positive("duration_s", par["duration_s"], "cone-liftup")
    n = int(round(dur / d.Ts))
    plant = sim_plant(d, par["f_cl_sim_Hz"])
    x0 = plant.x0.copy()
    x0[1:3] = -0.2e-3 * math.sqrt(0.5)  # resting on the backup bearing (0.2 mm) under the weight
    progress("cone-liftup", f"lift-up, {n} steps")
    pick = Picker(c_dir)
    res = simulate(plant, pick(d), d.Ts, n, x0=x0, noise=par["noise_um"] / UM,
                   seed=int(par["seed"]))
    pos = sensor_positions(d, res.x)
    coils = res.coil_currents(d.coil)
    tail = res.t >= 0.8 * dur
    w = weight(d)
    est = res.dhat[tail].mean(axis=0)
    settle = max(settle_time(res.t, pos[:, j], 0.0, 5e-6, 0.0) for j in range(5))
    lift = max(settle_time(res.t, pos[:, j], 0.0, 50e-6, 0.0) for j in range(5))
    progress("cone-liftup", "P = Q vs P = DARE (full state, Fig. 4.5)")
    cmp = _p_comparison(par, ov, quick)
    spread = {}
    for P in ("Q", "dare"):
        t10 = [cmp[(P, a)][3] for a in par["alphas"]]
        spread[P] = t10
    m = {"final_offset_um": float(np.max(np.abs(pos[tail].mean(axis=0)))) * UM, "settle_s": settle,
         "lift_s": lift,
         "coil_min_A": float(coils.min()), "coil_max_A": float(coils.max()),
         "weight_est_err_pct": float(max(abs(est[1] + w), abs(est[2] + w)) / w * 100),
         "Fx_est_N": float(est[1]), "Fy_est_N": float(est[2]), "weight_share_N": w,
         "alphas": list(par["alphas"]), "pq_x1_t10_s": spread["Q"], "dare_x1_t10_s": spread["dare"],
         "pq_t10_spread_pct": _spread(spread["Q"]), "dare_t10_spread_pct": _spread(spread["dare"])}
    pick.done(m)
    i_max = d.coil.i_max
    claims = [
        Claim("Fig. 4.6, 4.14", "lift-up from the backup bearings to the centre without offset",
              f"offset {m['final_offset_um']:.3f} um, within 5 um after {m['settle_s']:.3f} s",
              m["final_offset_um"] < 0.5),
        Claim("sec. 4.6.2, Fig. 4.14", "coil currents kept within [0, i_max] by the QP, no clipping",
              f"[{m['coil_min_A']:.2g}, {m['coil_max_A']:.4f}] A",
              m["coil_min_A"] >= -1e-9 and m["coil_max_A"] <= i_max + 1e-9),
        Claim("sec. 4.6.2", "F_x, F_y estimates equal sqrt(2)/2 m g",
              f"error {m['weight_est_err_pct']:.2f} % ({-m['Fx_est_N']:.3f} N vs {w:.3f} N)",
              m["weight_est_err_pct"] < 2.0),
        Claim("Fig. 4.5 c, d", "with P = DARE varying alpha no longer tunes the response",
              f"spread of the x1 10 % time over alpha 0.1-0.5: P=Q {m['pq_t10_spread_pct']:.0f} %, "
              f"P=DARE {m['dare_t10_spread_pct']:.0f} %",
              m["dare_t10_spread_pct"] < 0.5 * m["pq_t10_spread_pct"]),
    ]

    return ScenarioResult("cone-liftup", m, claims,
                          lambda out: _plot_liftup(res.t, pos, coils, res.dhat, cmp, par, out))


# ----------------------------------------------------------------------------- impact
IMPACT_PARAMS = {"rho2": [0.0, 1.0, 10.0], "noise_um": 5.0, "seed": 3, "pre_s": 1.0,
                 "F_z_N": 10.0, "F_r_N": 30.0, "impact_ms": 1.0, "window_s": 0.25, "f_cl_sim_Hz": 0.0}


def _impacts(par, pre):
    w = par["impact_ms"] * 1e-3
    events = ((0.025, 0, par["F_z_N"]), (0.1, 1, par["F_r_N"]), (0.15, 2, par["F_r_N"]))

    def dist(t):
        out = np.zeros(5)
        for t0, k, F in events:
            if pre + t0 <= t < pre + t0 + w - 1e-12:
                out[k] = F
        return out
    return dist


def impact_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Seed Fig. 4.7-4.9: impacts on z, x and y with sensor noise for rho^2 = 0, 1, 10."""
    pre = positive("pre_s", par["pre_s"], "cone-impact")
    win = positive("window_s", par["window_s"], "cone-impact")
    rhos = [float(r) for r in par["rho2"]]
    if any(r < 0 for r in rhos):
        raise DesignError("rho2", "rho^2 values must be >= 0")
    dist, cases, m, pick = _impacts(par, pre), {}, {"rho2": rhos}, Picker(c_dir)
    for k, r2 in enumerate(rhos):
        progress("cone-impact", f"rho^2 = {r2:g} ({k + 1}/{len(rhos)})")
        d = design("amb_cone", dict(CONE, rho=math.sqrt(r2)), ov)
        n = int(round((pre + win) / d.Ts))
        runs = [simulate(sim_plant(d, par["f_cl_sim_Hz"]), pick(d), d.Ts, n, disturbance=dist, noise=nz,
                         seed=int(par["seed"])) for nz in (par["noise_um"] / UM, 0.0)]
        res, clean = runs
        sel = res.t >= pre
        pos = sensor_positions(d, res.x)
        est = res.xhat[:, :5]
        tag = f"rho2_{r2:g}".replace(".", "p")
        m[f"est_err_rms_um_{tag}"] = rms(est[sel] - pos[sel]) * UM
        m[f"u_noise_rms_A_{tag}"] = rms(res.u[sel] - clean.u[sel])
        m[f"peak_dev_um_{tag}"] = float(np.max(np.abs(pos[sel] - pos[sel][0]))) * UM
        cases[r2] = (res.t[sel] - pre, pos[sel], est[sel], res.u[sel])
    tags = [f"rho2_{r:g}".replace(".", "p") for r in rhos]
    e = [m[f"est_err_rms_um_{t}"] for t in tags]
    un = [m[f"u_noise_rms_A_{t}"] for t in tags]
    m.update({"est_err_rms_um": e, "u_noise_rms_A": un,
              "peak_dev_um": [m[f"peak_dev_um_{t}"] for t in tags]})
    pick.done(m)
    claims = []
    if rhos[:3] == [0.0, 1.0, 10.0]:
        claims = [
            Claim("Fig. 4.8 vs 4.7", "rho = 0 gives poorer state estimates than rho = 1",
                  f"estimate error RMS {e[0]:.2f} um (rho=0) vs {e[1]:.2f} um (rho=1)", e[0] > e[1]),
            Claim("Fig. 4.9 vs 4.7", "rho^2 = 10 lets more measurement noise into u",
                  f"u noise RMS {un[2] * 1e3:.1f} mA (rho^2=10) vs {un[1] * 1e3:.1f} mA (rho=1)",
                  un[2] > un[1]),
        ]

    def plot(out):
        fig, ax = figure(3, len(cases), w=4 * len(cases), h=2.0)
        for col, (r2, (t, pos, est, u)) in enumerate(cases.items()):
            ax[0, col].plot(t, pos * UM, lw=0.8)
            ax[0, col].set_title(f"rho^2 = {r2:g}: q [um]", fontsize=8)
            ax[1, col].plot(t, (est - pos) * UM, lw=0.6)
            ax[1, col].set_title("estimate error [um]", fontsize=8)
            ax[2, col].plot(t, u, lw=0.6)
            ax[2, col].set_title("u [A]", fontsize=8)
            ax[2, col].set_xlabel("t [s]")
        return [savefig(fig, out, "cone_impact.png")]

    return ScenarioResult("cone-impact", m, claims, plot)


# ----------------------------------------------------------------------------- run-up
RUNUP_PARAMS = {"rpm_max": 20000.0, "ramp_s": 1.0, "dwell_s": 0.2, "pre_s": 1.5,
                "balance_grade_mm_s": 2.5, "bins": 10, "backup_um": 250.0, "f_cl_sim_Hz": 0.0}


def _speed_profile(pre, ramp, w_max):
    """(Omega(t), phase(t)): standstill for ``pre``, linear ramp, then constant."""
    def omega(t):
        return w_max * min(max(t - pre, 0.0) / ramp, 1.0)

    def phase(t):
        tr = max(t - pre, 0.0)
        if tr <= ramp:
            return 0.5 * w_max * tr ** 2 / ramp
        return 0.5 * w_max * ramp + w_max * (tr - ramp)
    return omega, phase


def _plot_runup(t, rpm, pos, centres, amp, out):
    fig, ax = figure(3)
    ax[0, 0].plot(t, rpm)
    ax[0, 0].set_ylabel("speed [rpm]", fontsize=7)
    ax[1, 0].plot(t, pos * UM, lw=0.6)
    ax[1, 0].set_ylabel("position [um]", fontsize=7)
    ax[1, 0].legend(["z", "x1", "y1", "x2", "y2"], fontsize=6, ncol=5)
    ax[2, 0].plot(centres, amp, "o-")
    ax[2, 0].set_xlabel("speed [rpm]")
    ax[2, 0].set_ylabel("unbalance response [um]", fontsize=7)
    return [savefig(fig, out, "cone_runup.png")]


def runup_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Seed section 4.7.5: run-up to 20 000 rpm with an unbalance, the design at standstill."""
    name = "cone-runup"
    d = design("amb_cone", CONE, ov)
    if abs(d.plant.params["omega"]) > 0:
        progress(name, "note: the controller is designed at the given omega, not at standstill")
    pre = positive("pre_s", par["pre_s"], name) * (0.5 if quick else 1)
    ramp = positive("ramp_s", par["ramp_s"], name) * (0.4 if quick else 1)
    dwell = float(par["dwell_s"])
    w_max = positive("rpm_max", par["rpm_max"], name) * 2 * math.pi / 60
    e = float(par["balance_grade_mm_s"]) * 1e-3 / w_max   # ISO 1940: G = e * Omega_max
    omega, phase = _speed_profile(pre, ramp, w_max)
    m_rotor = d.plant.params["m"]

    def unbalance(t):
        F = m_rotor * e * omega(t) ** 2
        ph = phase(t)
        return np.array([0.0, F * math.cos(ph), F * math.sin(ph), 0.0, 0.0])
    n = int(round((pre + ramp + dwell) / d.Ts))
    progress(name, f"ramp to {par['rpm_max']:g} rpm in {ramp:g} s, {n} steps")
    pick = Picker(c_dir)
    res = simulate(sim_plant(d, par["f_cl_sim_Hz"]), pick(d), d.Ts, n, disturbance=unbalance,
                   schedule=lambda t: np.array([omega(t)]))
    sel = res.t >= pre
    pos = sensor_positions(d, res.x)[sel]
    pos = pos - pos[0]
    rpm = np.array([omega(t) for t in res.t[sel]]) * 60 / (2 * math.pi)
    edges = np.linspace(0, float(par["rpm_max"]), max(int(par["bins"]), 1) + 1)
    centres, amp = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        b = (rpm >= lo) & (rpm < hi) if hi < edges[-1] else (rpm >= lo)
        if np.any(b):
            centres.append(float((lo + hi) / 2))
            amp.append(float(np.max(np.abs(pos[b, 1:] - pos[b, 1:].mean(axis=0)))) * UM)
    from .sensitivity import loop, spectral_radius
    d_fast = design("amb_cone", dict(CONE, omega=w_max), ov)
    radius = spectral_radius(loop(d, model=d_fast.model))
    radius0 = spectral_radius(loop(d))   # ~0.999 already: the slow disturbance-estimate modes
    max_dev = float(np.max(np.abs(pos))) * UM
    m = {"rpm_max": float(par["rpm_max"]), "unbalance_e_um": e * UM, "max_dev_um": max_dev,
         "stable": bool(np.all(np.isfinite(pos)) and max_dev < par["backup_um"] and radius < 1),
         "linear_radius_at_max_speed": radius, "linear_radius_at_standstill": radius0,
         "unbalance_rpm": centres, "unbalance_um": amp}
    pick.done(m)
    claims = [Claim("sec. 4.7.5", "OF-MPC designed at standstill runs up to 20 000 rpm properly",
                    f"max deviation {max_dev:.1f} um; linear loop spectral radius {radius:.5f} at "
                    f"speed ({radius0:.5f} at standstill)",
                    m["stable"])]

    t = res.t[sel] - pre
    return ScenarioResult(name, m, claims, lambda out: _plot_runup(t, rpm, pos, centres, amp, out))


SCENARIOS = {
    "cone-liftup": (liftup_scenario, LIFT_PARAMS),
    "cone-impact": (impact_scenario, IMPACT_PARAMS),
    "cone-runup": (runup_scenario, RUNUP_PARAMS),
}
