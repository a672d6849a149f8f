"""Machinery of the fault scenarios (faults.py, faults_mc.py): the faulty cone plant,
a lean closed loop that stops at touchdown, controller snapshots and shared metrics.

The faulty plant is the amb_cone model (its own force law ``_accelerations``, air gaps
and sensor matrix) with three changes, all on the *simulated* plant only:

- the scheduling input is w = [Omega, i0_actual]: the bias current the amplifiers
  really add can differ from (drift away from) the model's i0;
- an amplifier limit: the coil currents the plant receives are clipped to
  [0, i_sat] (the controller still believes in i_max);
- a per-coil force factor: coil j pulls with ``coil_gain[j]`` times its nominal force.
  Force is K i^2 / gap^2, so this is done by scaling coil j's current by
  sqrt(coil_gain[j]) inside the force law (identical to a coil whose winding or
  amplifier delivers 1/sqrt(2) of the current when coil_gain = 0.5).
"""
from __future__ import annotations

import ctypes
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, List, Optional

import numpy as np

from ...errors import DesignError
from ...design.plants.amb_cone import KU, _accelerations
from ..simulate import simulate
from .common import c_controller, design, figure, positive, progress, reference, savefig
from .result import Claim, ScenarioResult

#: The shared metrics every fault case reports.
CASE_KEYS = ("max_dev_um", "final_offset_um", "touchdown", "touchdown_s", "survived",
             "n_bad_measurement", "n_out_of_range", "n_not_converged")

UM = 1e6


def fault_plant(base, coil_gain=None, i_sat: Optional[float] = None, mismatch: bool = False):
    """``base`` (an amb_cone PlantModel without current loop) with w = [Omega, i0_actual],
    coil currents clipped to [0, i_sat] and per-coil force factors ``coil_gain``.
    ``mismatch``: w = [Omega, i0_actual, a, c] with force_scale x a and air gap x c
    (one plant, one integrator for every draw of the Monte Carlo)."""
    import casadi as ca
    p = dict(base.params)
    if p.get("f_cl", 0.0) > 0:
        raise DesignError("f_cl", "the fault scenarios simulate ideal coil currents (f_cl = 0)")
    gain = np.ones(8) if coil_gain is None else np.asarray(coil_gain, float)
    x, u, d = base.x, base.u, base.d
    w = ca.SX.sym("w", 4 if mismatch else 2)
    w0 = [p["omega"], p["i0"]] + ([1.0, 1.0] if mismatch else [])
    if mismatch:
        p.update(force_scale=p.get("force_scale", 1.0) * w[2], g0=p["g0"] * w[3])
    coil = ca.fmax(w[1] + ca.mtimes(ca.DM(KU), u), 0.0)
    if i_sat is not None and math.isfinite(i_sat):
        coil = ca.fmin(coil, float(i_sat))
    coil_eff = [math.sqrt(gain[j]) * coil[j] for j in range(8)]
    acc = _accelerations(p, x[0:5], x[5:10], coil_eff, d, w[0])
    return dataclasses.replace(base, w=w, xdot=ca.vertcat(x[5:10], acc), w0=np.array(w0))


def controller(c_dir: Optional[str], d):
    """The compiled controller in ``c_dir`` (must match ``d``) or the Python reference."""
    return c_controller(c_dir, d) if c_dir else reference(d)


def snapshot(ctrl):
    """The controller's whole state (C workspace bytes, or the reference's arrays)."""
    if hasattr(ctrl, "ws"):
        return bytes(ctrl.ws.raw)
    return {k: (None if v is None else np.array(v, copy=True))
            for k, v in ((k, getattr(ctrl, k)) for k in ("xa", "u_prev", "y_prev", "v_filt"))}


def restore(ctrl, snap) -> None:
    """Put a controller back into the state of :func:`snapshot`."""
    if hasattr(ctrl, "ws"):
        ctypes.memmove(ctrl.ws, snap, len(snap))
        ctrl.statuses = []
    else:
        for k, v in snap.items():
            setattr(ctrl, k, None if v is None else v.copy())


@dataclass
class Run:
    """A fault case: the shared signals of the metrics, from :class:`SimResult`."""

    t: np.ndarray                   # [s]
    pos: np.ndarray                 # true (noise-free) sensor positions [m]
    u: np.ndarray                   # commanded control currents [A]
    coils: np.ndarray               # commanded coil currents i0 + Ku u (model i0) [A]
    coils_actual: np.ndarray        # what the amplifiers deliver (actual i0, clipping) [A]
    dhat: np.ndarray
    status: np.ndarray              # C status per step
    x_end: np.ndarray = field(repr=False, default=None)
    touchdown_s: float = float("nan")   # first time a position passed the backup clearance


def run_loop(plant, ctrl, d, steps: int, x0, *, corrupt: Optional[Callable] = None,
             dist: Optional[Callable] = None, sched: Optional[Callable] = None,
             noise: float = 5e-6, seed: int = 1, backup_m: float = 200e-6, t0: float = 0.0,
             i_sat: float = float("inf"), substeps: int = 2) -> Run:
    """:func:`ofmpc_gen.sim.simulate` of a fault case, stopping at touchdown (|position| >
    ``backup_m``) or divergence; ``corrupt(k, y) -> y`` changes what the controller
    receives (sensor faults); the actual coil currents are clipped to ``i_sat``."""
    res = simulate(plant, ctrl, d.Ts, steps, x0=x0, t0=t0, disturbance=dist, schedule=sched,
                   sensor=corrupt, noise=noise, seed=seed, substeps=substeps,
                   stop=lambda t, y, x: bool(np.max(np.abs(y)) > backup_m))
    Ku, i0 = d.coil.Ku, d.coil.i0
    actual = np.clip(np.maximum(res.w[:, 1:2] + res.u @ Ku.T, 0.0), None, i_sat)
    return Run(t=res.t, pos=res.y_true, u=res.u, coils=i0 + res.u @ Ku.T,
               coils_actual=actual.reshape(-1, 8), dhat=res.dhat.reshape(-1, 5),
               status=res.status, x_end=res.x_end, touchdown_s=res.stopped_at)


def levitate(plant, ctrl, d, pre_s: float, noise: float = 5e-6, seed: int = 11):
    """From the centre, ``pre_s`` with the nominal plant so that the weight is estimated;
    returns (plant state, controller snapshot) to start fault runs from."""
    r = run_loop(plant, ctrl, d, int(round(pre_s / d.Ts)), plant.x0, noise=noise, seed=seed)
    if not math.isnan(r.touchdown_s):
        raise DesignError("pre_s", "the rotor did not levitate with these settings")
    return r.x_end, snapshot(ctrl)


def run_metrics(r: Run, d, tail_s: float = 0.05) -> dict:
    """Shared metrics of one fault run (positions after the fault onset)."""
    n_tail = max(1, int(round(tail_s / d.Ts)))
    st = r.status
    return {
        "touchdown": bool(not math.isnan(r.touchdown_s)), "touchdown_s": r.touchdown_s,
        "t_end_s": float(r.t[-1] + d.Ts) if len(r.t) else 0.0,
        "max_dev_um": float(np.max(np.abs(r.pos))) * UM if len(r.pos) else float("nan"),
        "final_offset_um": float(np.max(np.abs(r.pos[-n_tail:].mean(axis=0)))) * UM,
        "coil_cmd_min_A": float(r.coils.min()), "coil_cmd_max_A": float(r.coils.max()),
        "coil_actual_max_A": float(r.coils_actual.max()),
        "n_bad_measurement": int(np.sum(st & 2 > 0)), "n_out_of_range": int(np.sum(st & 8 > 0)),
        "n_not_converged": int(np.sum(st & 1 > 0)), "statuses_seen": sorted({int(s) for s in st}),
    }


def inside_limits(coils: np.ndarray, d, tol: float = 1e-9) -> bool:
    """Whether commanded coil currents stay inside [i_min, i_max] (within ``tol``)."""
    return bool(coils.min() >= d.coil.i_min - tol and coils.max() <= d.coil.i_max + tol)


def collect(cases: List[dict], keys) -> dict:
    """Per-case lists of the shared metrics plus the extremes over all cases."""
    out = {k: [c[k] for c in cases] for k in keys}
    out["coil_cmd_min_A"] = min(c["coil_cmd_min_A"] for c in cases)
    out["coil_cmd_max_A"] = max(c["coil_cmd_max_A"] for c in cases)
    out["statuses_seen"] = sorted({s for c in cases for s in c["statuses_seen"]})
    return out


class Bench:
    """Design, controller and the levitated snapshot shared by a scenario's cases."""

    def __init__(self, name, par, ov, c_dir, quick):
        self.name, self.par = name, par
        self.d = design("amb_cone", {}, ov)
        self.nominal = fault_plant(self.d.plant)
        self.ctrl = controller(c_dir, self.d)
        self.c_cases = 1 if c_dir else 0
        pre = positive("pre_s", par["pre_s"], name) * (0.5 if quick else 1.0)
        progress(name, f"levitating {pre:g} s on the healthy plant")
        self.x_lev, self.snap = levitate(self.nominal, self.ctrl, self.d, pre,
                                         noise=par["noise_um"] / UM)
        self.runs, self.verbose = [], True

    def case(self, label, dur_s, plant=None, **kw):
        """Run one fault case from the levitated snapshot for ``dur_s``; returns its metrics and
        keeps the run for the plots."""
        restore(self.ctrl, self.snap)
        n = max(1, int(round(dur_s / self.d.Ts)))
        kw.setdefault("noise", self.par["noise_um"] / UM)
        kw.setdefault("seed", int(self.par["seed"]))
        r = run_loop(plant or self.nominal, self.ctrl, self.d, n, self.x_lev,
                     backup_m=self.par["backup_um"] / UM, **kw)
        m = run_metrics(r, self.d)
        m["survived"] = bool(not m["touchdown"] and m["final_offset_um"] < self.par["ok_um"])
        self.runs.append((label, r))
        if self.verbose:
            progress(self.name, f"{label}: max {m['max_dev_um']:.1f} um, "
                                f"{'touchdown' if m['touchdown'] else 'no touchdown'}")
        return m

    def result(self, cases, extra, claims_text):
        """The scenario result of the cases run: shared metrics, ``extra`` and the coil-limit
        claim."""
        m = collect(cases, CASE_KEYS)
        m.update(extra)
        m["coils_inside_limits"] = all(inside_limits(r.coils, self.d) for _, r in self.runs)
        m["c_controller_cases"] = self.c_cases
        claim = Claim("faults: coil limits", "the controller never commands coil currents outside [0, i_max]",
                      f"[{m['coil_cmd_min_A']:.3g}, {m['coil_cmd_max_A']:.4g}] A; {claims_text}",
                      m["coils_inside_limits"])
        return ScenarioResult(self.name, m, [claim], lambda out: _plot(self.name, self.runs, out))


def _plot(name, runs, out):
    fig, ax = figure(2, len(runs), w=3.2 * len(runs), h=2.2)
    for col, (label, r) in enumerate(runs):
        ax[0, col].plot(r.t, r.pos * UM, lw=0.7)
        ax[0, col].set_title(f"{label}: q [um]", fontsize=7)
        ax[1, col].plot(r.t, r.coils, lw=0.6)
        ax[1, col].set_title("commanded coil currents [A]", fontsize=7)
        ax[1, col].set_xlabel("t after fault onset [s]", fontsize=7)
    return [savefig(fig, out, f"{name}.png")]




def impact(F, t0, width=1e-3, k=1):
    """A rectangular force pulse F [N] on disturbance channel k from t0 for ``width`` s."""
    def dist(t):
        out = np.zeros(5)
        if t0 <= t < t0 + width - 1e-12:
            out[k] = F
        return out
    return dist
