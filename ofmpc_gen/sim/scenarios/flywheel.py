"""Run-up of the gyroscopic flywheel with an unbalance: ``rotor-runup``.

``amb_flywheel`` (Jp / Jd = 0.88) is run up from standstill to ``rpm_max`` in ``ramp_s``
seconds and held for ``dwell_s``, on the nonlinear plant, with an ISO 21940 static
unbalance of grade ``balance_grade_mm_s`` (e = G / Omega_max, force m e Omega^2 at the
rotor's phase).  Three controllers:

1. ``standstill``: the OF-MPC designed at 0 rpm (the seed's approach);
2. ``scheduled``: the speed-scheduled OF-MPC (:mod:`ofmpc_gen.design.speed_grid`: cells from
   the model error and the closed loop; :mod:`ofmpc_gen.design.scheduled`);
3. ``scheduled+unbalance``: the same with unbalance rejection (``unbalance=true``:
   rotating disturbance states turning at the measured speed,
   :mod:`ofmpc_gen.design.synchronous`).

``--c DIR`` runs a generated scheduled folder (``generate amb_flywheel --schedule omega``,
with or without ``--set unbalance=true``) in place of the matching Python case.

Metrics: the synchronous orbit (the largest amplitude of the sensors' component at the
rotor's phase, over windows of ``window_s``) against speed, its largest value on the ramp
from ``rpm_from`` up and its value over the last ``top_s`` of the dwell (top speed, steady),
the speed at which the standstill design touches down (|y| beyond the backup clearance
``backup_um``), each grid's sensitivity peak against speed (the probes), and the cells.
"""
from __future__ import annotations

import math

import numpy as np

from ...design.scheduled import ScheduledReference
from ...design.speed_grid import choose_grid
from ...errors import DesignError
from ..simulate import simulate
from .common import design, figure, positive, progress, reference, savefig
from .result import Claim, ScenarioResult

UM = 1e6
RPM = 30.0 / math.pi
RUNUP_PARAMS = {"plant": "amb_flywheel", "rpm_max": 30000.0, "ramp_s": 2.0, "dwell_s": 0.4,
                "balance_grade_mm_s": 2.5, "backup_um": 250.0, "window_s": 0.02,
                "top_s": 0.1, "rpm_from": 5000.0, "cert_offset": 0.2}


def _profile(ramp: float, w_max: float):
    """(Omega(t), phase(t)): a linear ramp from standstill, then constant."""
    def omega(t):
        return w_max * min(t / ramp, 1.0)

    def phase(t):
        return 0.5 * w_max * t * t / ramp if t <= ramp else 0.5 * w_max * ramp + w_max * (t - ramp)
    return omega, phase


def _amplitude(t: np.ndarray, y: np.ndarray, phase) -> float:
    """The largest synchronous amplitude over the columns of ``y`` (mean removed) [m]: the
    DFT line at the rotor's phase."""
    ph = np.exp(-1j * np.array([phase(tk) for tk in t]))
    yy = y - y.mean(axis=0)
    return float(max(2 * abs(np.mean(yy[:, c] * ph)) for c in range(y.shape[1])))


def _orbit(res, phase, window: float, Ts: float):
    """(window centre speeds [rad/s], synchronous amplitude [m]) of x1, y1, x2, y2."""
    n = max(int(round(window / Ts)), 8)
    w, amp = [], []
    for k in range(0, len(res.t) - n + 1, n):
        sl = slice(k, k + n)
        amp.append(_amplitude(res.t[sl], res.y_true[sl, 1:5], phase))
        w.append(float(np.mean(res.w[sl, 0])))
    return np.array(w), np.array(amp)


def _top_orbit(res, phase, seconds: float) -> float:
    """The synchronous amplitude over the last ``seconds`` of the run (constant speed) [um]."""
    keep = res.t >= res.t[-1] - seconds
    return _amplitude(res.t[keep], res.y_true[keep, 1:5], phase) * UM


def _controllers(plant, ov, w_max, c_dir, cert_offset):
    """name -> (controller, grid or None) of the three cases; --c replaces its match."""
    base = {"cert_offset": cert_offset, **ov}
    out = {"standstill": (reference(design(plant, {}, ov)), None)}
    for tag, extra in (("scheduled", {}), ("scheduled+unbalance", {"unbalance": True})):
        progress("rotor-runup", f"{tag}: choosing the grid")
        grid, designs = choose_grid(plant, {**base, **extra}, "omega", 0.0, w_max)
        out[tag] = (ScheduledReference(grid, designs), grid)
    if c_dir:
        from ...design.scheduled import load_schedule
        from ...toolchain.scheduled import ScheduledCController, build_scheduled
        settings, grid, _ = load_schedule(c_dir)
        tag = "scheduled+unbalance" if settings.overrides.get("unbalance") else "scheduled"
        if settings.plant != plant or abs(grid.hi - w_max) > 1e-9 * w_max:
            raise DesignError("--c", f"{c_dir!r} schedules {settings.plant} to "
                                     f"{grid.hi * RPM:.0f} rpm; this run is {plant} to "
                                     f"{w_max * RPM:.0f} rpm")
        build_scheduled(c_dir)
        out[tag] = (ScheduledCController(c_dir), grid)
    return out


def runup_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """The run-up of the module docstring."""
    name = "rotor-runup"
    plant = str(par["plant"])
    ramp = positive("ramp_s", par["ramp_s"], name) * (0.5 if quick else 1.0)
    dwell = float(par["dwell_s"])
    w_max = positive("rpm_max", par["rpm_max"], name) / RPM
    e = float(par["balance_grade_mm_s"]) * 1e-3 / w_max          # ISO 21940: G = e Omega_max
    omega, phase = _profile(ramp, w_max)
    cases = _controllers(plant, ov, w_max, c_dir, float(par["cert_offset"]))
    d0 = design(plant, {}, ov)
    m_rotor = float(d0.plant.params["m"])
    backup = float(par["backup_um"]) / UM
    n = int(round((ramp + dwell) / d0.Ts))
    runs, m = {}, {"rpm_max": w_max * RPM, "unbalance_e_um": e * UM, "ramp_s": ramp,
                   "rpm_from": float(par["rpm_from"])}
    for tag, (ctrl, grid) in cases.items():
        progress(name, f"{tag}: {n} steps")
        res = simulate(d0.plant, ctrl, d0.Ts, n, schedule=lambda t: np.array([omega(t)]),
                       disturbance=lambda t: _unbalance(m_rotor * e * omega(t) ** 2, phase(t)),
                       noise=1e-7, seed=5,
                       stop=lambda t, y, x: bool(np.any(np.abs(y - d0.info.y0) > backup)))
        w, amp = _orbit(res, phase, float(par["window_s"]), d0.Ts)
        runs[tag] = (res, w, amp, grid)
        lost = not np.isnan(res.stopped_at)
        m[f"{tag}_touchdown_rpm"] = float(omega(res.stopped_at) * RPM) if lost else None
        m[f"{tag}_top_orbit_um"] = None if lost else _top_orbit(res, phase, float(par["top_s"]))
        ramp_part = (w >= float(par["rpm_from"]) / RPM) & (w < 0.999 * w_max)
        m[f"{tag}_ramp_orbit_um"] = float(amp[ramp_part].max() * UM) \
            if np.any(ramp_part) and not lost else None
        if grid is not None:
            m[f"{tag}_cells"] = len(grid.cells)
            m[f"{tag}_worst_peak_dB"] = max(c.worst_peak_dB for c in grid.cells)
            m[f"{tag}_switches"] = int(getattr(ctrl, "switches", 0)
                                       or np.count_nonzero(np.diff(getattr(ctrl, "cells", [0]))))
    for key in ("top", "ramp"):
        a, b = m[f"scheduled_{key}_orbit_um"], m[f"scheduled+unbalance_{key}_orbit_um"]
        m[f"{key}_orbit_ratio"] = (a / b) if a and b else None
    m["c_controller_cases"] = 1 if c_dir else 0
    return ScenarioResult(name, m, _claims(m), lambda out: _plot(runs, m, out))


def _unbalance(force: float, ph: float) -> np.ndarray:
    return np.array([0.0, force * math.cos(ph), force * math.sin(ph), 0.0, 0.0])


def _claims(m):
    top = m["rpm_max"]
    td = m["standstill_touchdown_rpm"]
    ratio = m["top_orbit_ratio"]
    return [
        Claim("run-up: standstill design", f"the standstill design does not carry the flywheel to {top:.0f} "
              "rpm", f"touchdown at {td:.0f} rpm" if td else "no touchdown", td is not None),
        Claim("run-up: scheduled", "the scheduled OF-MPC stays stable in ISO zone A over the whole "
              "run-up", f"{m['scheduled_cells']} cells, largest probe peak "
              f"{m['scheduled_worst_peak_dB']:.2f} dB, no touchdown, top-speed orbit "
              f"{m['scheduled_top_orbit_um']:.3g} um",
              m["scheduled_touchdown_rpm"] is None and m["scheduled_worst_peak_dB"] < 9.5),
        Claim("run-up: unbalance rejection", "unbalance rejection cuts the synchronous orbit at the top speed "
              "by at least 10x", f"{m['scheduled_top_orbit_um']:.3g} um -> "
              f"{m['scheduled+unbalance_top_orbit_um']:.3g} um ({ratio:.0f}x); on the ramp "
              f"from {m['rpm_from']:.0f} rpm the largest orbit {m['scheduled_ramp_orbit_um']:.3g}"
              f" -> {m['scheduled+unbalance_ramp_orbit_um']:.3g} um "
              f"({m['ramp_orbit_ratio']:.1f}x)" if ratio else "no top-speed orbit",
              bool(ratio and ratio >= 10.0)),
    ]


def _plot(runs, m, out):
    fig, ax = figure(2, 2, w=11, h=3.4)
    cols = {"standstill": "C3", "scheduled": "C0", "scheduled+unbalance": "C2"}
    for tag, (res, w, amp, grid) in runs.items():
        ax[0, 0].semilogy(w * RPM, np.maximum(amp, 1e-12) * UM, color=cols[tag], label=tag)
        if grid is not None:
            pk = sorted((p.value * RPM, p.peak_dB) for c in grid.cells for p in c.probes)
            ax[0, 1].plot(*zip(*pk), ".-", color=cols[tag], label=tag, ms=3)
    ax[0, 0].set(xlabel="speed [rpm]", ylabel="synchronous orbit [um]",
                 title="run-up with a G2.5 unbalance (touchdown ends a run)")
    ax[0, 0].legend(fontsize=6)
    for lim, z in ((9.5, "A/B"), (12.0, "B/C"), (14.0, "C/D")):
        ax[0, 1].axhline(lim, color="k", lw=0.6, ls="--")
        ax[0, 1].text(0, lim + 0.1, z, fontsize=6)
    ax[0, 1].set(xlabel="speed [rpm]", ylabel="max |S_jj| [dB]",
                 title="sensitivity peak at the grid's probes (ISO 14839-3 zones)")
    ax[0, 1].legend(fontsize=6)
    for k, tag in enumerate(("scheduled", "scheduled+unbalance")):
        res = runs[tag][0]
        keep = res.t >= res.t[-1] - 0.05
        ax[1, k].plot(res.y_true[keep, 1] * UM, res.y_true[keep, 2] * UM, color=cols[tag],
                      lw=0.6)
        ax[1, k].set(xlabel="x1 [um]", ylabel="y1 [um]", aspect="equal",
                     title=f"orbit at {m['rpm_max']:.0f} rpm, {tag}")
    return [savefig(fig, out, "rotor_runup.png")]


SCENARIOS = {"rotor-runup": (runup_scenario, RUNUP_PARAMS)}
