"""A scenario for any plant: reference step, load step and disturbance pulse, with noise.

``cli.py simulate PLANT_OR_PATH`` runs it (a registered plant name, a ``.py`` path defining
``SPEC``, or ``module:ATTR``), with the Python reference or, with ``--c DIR``, the compiled
controller.  From the operating point, on the nonlinear plant:

1. at ``t_ref``: the controlled outputs step by ``ref_frac`` of their range;
2. at ``t_load``: the disturbance channels step by ``load_frac`` of the actuators' static
   reach, shared between the channels (a load the controller must hold without offset);
3. at ``t_pulse``: a pulse of ``pulse_frac`` of the reach (shared) for ``pulse_periods``;

Gaussian measurement noise with the design's own variance (var_wn, times ``noise_scale``).  Metrics (in the plant's units): the
steady-state tracking error after the reference step and after the load step (offset-free:
below 0.1 % of the range), the recovery after the pulse (back within 2 % of the range at
the end of the run), that no fault status was seen (a lost loop or a rejected sensor fails), peak
deviations, settling times, the input extremes and the
limit margin, and the status flags seen.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ...errors import DesignError
from ...design.region import disturbance_reach, run_scale
from ..simulate import simulate
from .common import Picker, figure, progress, savefig, settle_time
from .result import Claim, ScenarioResult

GENERIC_PARAMS = {"duration_s": 0.0, "t_ref_frac": 0.1, "t_load_frac": 0.4,
                  "t_pulse_frac": 0.7, "ref_frac": 0.2, "load_frac": 0.3, "pulse_frac": 1.0,
                  "pulse_periods": 2, "noise_scale": 1.0, "seed": 3}
#: Steady-state error of an offset-free loop, as a fraction of the output range.
OFFSET_TOL = 1e-3
#: After the pulse, the run must end back within this share of the range (the settling
#: band): a loop that was lost, or sits elsewhere, fails; one still converging does not.
RECOVERY_TOL = 0.02


def _duration(d, par) -> float:
    """The run's length: given, else 400 periods or 40 time constants of the slowest mode of
    the nominal loop (controller and estimator), so that each phase settles."""
    if par["duration_s"] > 0:
        return float(par["duration_s"])
    rad = min(max(d.closed_loop_radius, d.est.spectral_radius), 1.0 - 1e-6)
    tau = -d.Ts / np.log(rad)
    return float(min(max(400 * d.Ts, 40.0 * tau), 40000 * d.Ts))


def _signals(d, par, T, reach, scale):
    Hsel, nd = d.targets.Hsel, d.plant.nd
    r_step = par["ref_frac"] * (Hsel @ scale)
    r0 = Hsel @ d.info.y0
    t_ref, t_load, t_pulse = (par[k] * T for k in ("t_ref_frac", "t_load_frac", "t_pulse_frac"))
    width = int(par["pulse_periods"]) * d.Ts
    d0 = np.asarray(d.info.d0, float)

    def reference(t):
        return r0 + (r_step if t >= t_ref else 0.0)

    # every channel takes its share: together they use load_frac (pulse_frac) of the reach
    share = reach / nd

    def disturbance(t):
        out = d0 + (par["load_frac"] * share if t >= t_load else 0.0)
        if t_pulse <= t < t_pulse + width - 1e-12:
            out = out + par["pulse_frac"] * share * np.where(np.arange(nd) % 2 == 0, 1.0, -1.0)
        return out
    return reference, disturbance, (t_ref, t_load, t_pulse), r_step


def _window_error(res, sel, target, Hsel, y0) -> np.ndarray:
    """Mean controlled-output error over the samples ``sel`` (noise-free outputs)."""
    yc = res.y_true[sel] @ Hsel.T
    return np.abs(yc.mean(axis=0) - target)


def generic_scenario(par, ov, c_dir, quick, plant: Optional[str] = None) -> ScenarioResult:
    """Reference step, load step and pulse on any plant (module docstring)."""
    from .common import design
    if plant is None:
        raise DesignError("PLANT", "give a plant: cli.py simulate PLANT_OR_PATH")
    name = f"generic:{plant}"
    d = design(plant, {}, ov)
    scale = run_scale(d)
    for k in ("ref_frac", "load_frac", "noise_scale", "pulse_frac"):
        if not 0.0 <= par[k] <= 10.0:
            raise DesignError(k, f"scenario {name}: must lie in [0, 10], got {par[k]!r}")
    T = _duration(d, par)
    if quick:   # shortened only where it is long: every phase must still settle
        T = min(T, max(0.5 * T, 4000 * d.Ts))
    n = int(round(T / d.Ts))
    reference, disturbance, times, r_step = _signals(d, par, T, disturbance_reach(d), scale)
    pick = Picker(c_dir)
    progress(name, f"{n} periods of {d.Ts:g} s")
    res = simulate(d.plant, pick(d), d.Ts, n, reference=reference, disturbance=disturbance,
                   noise=par["noise_scale"] * np.sqrt(np.diag(d.est.V)), noise_kind="gaussian",
                   seed=int(par["seed"]))
    m = _metrics(d, res, times, r_step, scale, par["noise_scale"])
    pick.done(m)
    claims = _claims(d, m)
    return ScenarioResult(name, m, claims, lambda out: _plot(d, res, times, out, plant))


def _metrics(d, res, times, r_step, scale, noise_scale: float = 1.0) -> dict:
    Hsel, y0 = d.targets.Hsel, d.info.y0
    t = res.t
    t_ref, t_load, t_pulse = times
    span = lambda a, b: (t >= a + 0.6 * (b - a)) & (t < b)  # noqa: E731  the last 40 %
    r0 = Hsel @ y0
    err_ref = _window_error(res, span(t_ref, t_load), r0 + r_step, Hsel, y0)
    err_load = _window_error(res, span(t_load, t_pulse), r0 + r_step, Hsel, y0)
    err_pulse = _window_error(res, span(t_pulse, float(t[-1]) + d.Ts), r0 + r_step, Hsel, y0)
    Gu, hu = d.limits.rows if d.limits is not None else (np.zeros((0, d.plant.nu)), np.zeros(0))
    margin = float(np.max((res.u - d.info.u0) @ Gu.T - hu)) if hu.size else float("-inf")
    rng_c = Hsel @ scale
    yc = res.y_true @ Hsel.T
    settle = [settle_time(t, yc[:, i], t_ref, 0.02 * abs(r_step[i]) + 1e-300,
                          final=(r0 + r_step)[i]) for i in range(len(r_step))]
    # the mean over a noisy window is only this good: 3 standard errors of the noise
    n_win = max(1, int(np.sum(span(t_load, t_pulse))))
    noise_tol = 3.0 * noise_scale * np.sqrt(np.diag(Hsel @ d.est.V @ Hsel.T) / n_win) / rng_c
    out = {"duration_s": float(t[-1] + d.Ts), "offset_tol_rel": (OFFSET_TOL + noise_tol).tolist(), "controlled": [d.info.output_names[i] for i in
                                                              np.argmax(Hsel, axis=1)],
            "ref_step": r_step.tolist(), "ref_error_rel": (err_ref / rng_c).tolist(),
            "load_error_rel": (err_load / rng_c).tolist(),
            "recovery_error_rel": (err_pulse / rng_c).tolist(),
            "settle_2pct_s": settle,
            "peak_dev_rel": (np.max(np.abs(res.y_true - y0), axis=0) / scale).tolist(),
            "u_min": res.u.min(axis=0).tolist(), "u_max": res.u.max(axis=0).tolist(),
            "limit_margin": margin, "statuses_seen": sorted({int(s) for s in res.status})}
    if d.options.constraints.du_max is not None:   # the first move from u0: the controller starts there
        du = np.abs(np.diff(np.vstack([d.info.u0, res.u]), axis=0))
        out["rate_margin"] = float(np.max(du - np.broadcast_to(d.options.constraints.du_max, du.shape[1:])))
    return out


#: Status bits of a fault the run must not show: the QP not converged, a measurement
#: rejected (not finite, or beyond y_range), a reference rejected (the C's statuses).
FAULT_BITS = {1: "NOT_CONVERGED", 2: "BAD_MEASUREMENT", 4: "BAD_REFERENCE", 8: "OUT_OF_RANGE"}


def _within(errors, tols) -> bool:
    """Every error below its tolerance (a NaN, a lost run, is not)."""
    return all(bool(e < t) for e, t in zip(errors, tols))


def _claims(d, m) -> list:
    tol = m["offset_tol_rel"]
    worst = max(m["load_error_rel"] + m["ref_error_rel"])
    ok = _within(m["ref_error_rel"], tol) and _within(m["load_error_rel"], tol)
    rec = max(m["recovery_error_rel"])
    faults = sorted({name for s in m["statuses_seen"] for bit, name in FAULT_BITS.items()
                     if s & bit})
    return [Claim("offset-free", "no steady-state error after a reference step and under a "
                                 "constant load (below 0.1 % of the range, plus 3 standard "
                                 "errors of the noise)",
                  f"worst {100 * worst:.3g} % of the range (tolerance "
                  f"{100 * min(tol):.3g} %)", bool(ok)),
            Claim("recovery", f"back at the reference after the disturbance pulse: within "
                              f"{100 * RECOVERY_TOL:g} % of the range at the end of the run",
                  f"worst {100 * rec:.3g} % of the range",
                  _within(m["recovery_error_rel"], [RECOVERY_TOL] * len(tol))),
            Claim("statuses", "no fault status in the run (the QP converged and every "
                              "measurement was read)",
                  "none" if not faults else "seen: " + ", ".join(faults), not faults),
            Claim("limits", "the commanded inputs stay inside the limits",
                  f"margin {m['limit_margin']:.3g} (<= 0: inside)",
                  bool(m["limit_margin"] <= 1e-9))] + ([
            Claim("rate", "consecutive commands differ by at most du_max",
                  f"margin {m['rate_margin']:.3g} (<= 0: within)",
                  bool(m["rate_margin"] <= 1e-9))] if "rate_margin" in m else [])


def _plot(d, res, times, out, plant) -> list:
    fig, ax = figure(2)
    ax[0, 0].plot(res.t, res.y_true)
    ax[0, 0].legend(list(d.info.output_names), fontsize=6)
    ax[0, 0].set_ylabel("outputs", fontsize=7)
    ax[1, 0].plot(res.t, res.u)
    ax[1, 0].set_ylabel("inputs", fontsize=7)
    ax[1, 0].set_xlabel("t [s]")
    for t in times:
        for a in ax[:, 0]:
            a.axvline(t, lw=0.5, color="grey")
    stem = "".join(ch if ch.isalnum() else "_" for ch in plant.rsplit("/", 1)[-1])
    return [savefig(fig, out, f"generic_{stem}.png")]


__all__ = ["GENERIC_PARAMS", "generic_scenario"]
