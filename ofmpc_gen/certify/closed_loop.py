"""The closed-loop run every certificate and verification contains: a lift-up and impacts.

:func:`envelope_run` simulates the nonlinear plant with a controller from 40 % of the
output scale with noise and full-reach disturbance pulses; :func:`scenario_gradients`
gives the QP linear terms the reference controller meets in it.
"""
from __future__ import annotations

from typing import Tuple

import numpy as np

from ..errors import DesignError

from ..design.record import DesignRecord
from ..design.region import disturbance_reach, run_scale
from ..design.reference import ReferenceController
from ..sim.simulate import simulate
from ..codegen.qp import spec_from_record
from .instances import valid_u_prev


#: The run's measurement noise, as a share of each output's range (the estimator's
#: default var_wn assumes the same, ofmpc_gen.design.build.NOISE_SHARE).
NOISE_SHARE = 0.01
#: Without a declared range (no y_range, no output_scale) an output this many y_scales off
#: its operating point has diverged: the run stops there (with one, at twice the range).
DIVERGED_SCALES = 100.0
#: The end of the run that must be settled (after the last pulse, which ends by 90 %) ...
SETTLE_SHARE = 0.05
#: ... its mean |y - y0| within this share of each output's range: a loop stuck away from
#: its set point or cycling at large amplitude fails, a loop that a design tuned for less
#: noise than the run's 1 % keeps wandering (tests/plants/servo2.py: a mean of 0.1 - 0.2)
#: does not.
SETTLED = 0.5


def lost_limit(design: DesignRecord) -> np.ndarray:
    """Per output, the |y - y0| at which a run counts as lost: twice the declared range
    (y_range or the plant's output_scale), else :data:`DIVERGED_SCALES` y_scales."""
    if design.y_range is not None:
        return 2.0 * np.asarray(design.y_range, float)
    return DIVERGED_SCALES * np.asarray(design.y_scale, float)


def unsettled(design: DesignRecord, res):
    """(output index, mean |y - y0| / range) of the end of a run that has not settled
    (:data:`SETTLE_SHARE`, :data:`SETTLED`; the controlled outputs, whose references are
    the operating point), else None."""
    n = len(res.t)
    tail = np.asarray(res.y_true, float)[n - max(1, int(round(SETTLE_SHARE * n))):]
    if tail.size == 0:
        return None
    err = np.mean(np.abs(tail - design.info.y0), axis=0) / np.asarray(run_scale(design), float)
    err = np.where(np.any(design.targets.Hsel != 0, axis=0), err, 0.0)
    k = int(np.argmax(err))
    return (k, float(err[k])) if err[k] > SETTLED or not np.isfinite(err[k]) else None


def _offset_state(design: DesignRecord, y_off: np.ndarray) -> np.ndarray:
    """A design-coordinate state deviation with output deviation ``y_off`` (exact when C
    selects states, least squares otherwise)."""
    C = design.model.C
    dq = np.zeros(design.model.nx)
    if np.all(np.sum(C != 0, axis=1) == 1) and np.all(np.abs(C[C != 0]) == 1.0):
        cols = np.argmax(np.abs(C), axis=1)
        dq[cols] = y_off * np.sign(C[np.arange(C.shape[0]), cols])
        return dq
    return np.linalg.lstsq(C, y_off, rcond=None)[0]


#: The certification run's length [periods]; a shorter run (the benchmarks' 300) ends
#: before its last pulse has settled, so only a run this long is checked for settling.
RUN_STEPS = 1500


def envelope_run(design: DesignRecord, controller, steps: int = RUN_STEPS, seed: int = 1, *,
                 strict: bool = True):
    """The certification run: a lift-up and impacts on the nonlinear plant (``strict``
    False: a run that leaves twice the range ends there, ``stopped_at`` set, no error).

    Every output starts ``cert_offset`` (default 40 %) of its range off the operating point,
    all to the same (random) side as when resting on a backup bearing, with measurement
    noise of 1 % of the range, and one 2-period pulse per disturbance channel at
    ``cert_pulse`` (default all) of its static reach.

    Raises
    ------
    DesignError
        When the loop leaves twice the range (the design cannot hold the plant): naming
        ``cert_offset`` when it was lost from the initial offset, ``cert_pulse`` when after
        a pulse (and which); or, for a run of full length, ``cert_offset`` when it has not
        settled at its end.
    """
    plant, o = design.plant, design.options
    rng = np.random.default_rng(seed)
    scale = run_scale(design)
    dq = _offset_state(design, -o.certification.cert_offset * scale * rng.choice([-1.0, 1.0]))
    Tx = design.info.state_transform
    x0 = plant.x0 + (np.linalg.solve(Tx, dq) if Tx is not None else dq)
    reach = o.certification.cert_pulse * disturbance_reach(design)
    pulse = np.zeros((steps, plant.nd))
    starts = [int(steps * (0.3 + 0.6 * j / max(1, plant.nd))) for j in range(plant.nd)]
    for j, k0 in enumerate(starts):
        pulse[k0:k0 + 2, j] = reach[j] * rng.choice([-1.0, 1.0])
    y0 = design.info.y0
    limit = lost_limit(design)
    res = simulate(plant, controller, design.Ts, steps, x0=x0,
                   disturbance=lambda t: pulse[min(int(round(t / design.Ts)), steps - 1)],
                   noise=NOISE_SHARE * np.asarray(scale, float), seed=seed,
                   stop=lambda t, y, x: bool(np.any(np.abs(y - y0) > limit)))
    if strict:
        _check_run(design, res, [k * design.Ts for k in starts], steps)
    return res


def _lost_after(design: DesignRecord, t_lost: float, pulse_times) -> Tuple[str, str]:
    """(setting, what the loop was lost after) for a run lost at ``t_lost``: the last event
    before it, the initial offset or a disturbance pulse (its channel)."""
    o, c = design.options, design.options.certification
    before = [(t, j) for j, t in enumerate(pulse_times) if t <= t_lost]
    if not before:
        return "cert_offset", (f"from the initial offset ({c.cert_offset:g} of the range), "
                               "before the first pulse")
    t, j = max(before)
    names = design.info.dist_names
    name = names[j] if j < len(names) else f"d[{j}]"
    rate = (" with the input rates limited to du_max" if o.constraints.du_max is not None else "")
    return "cert_pulse", (f"{t_lost - t:.4g} s after the pulse on disturbance {name} at "
                          f"t = {t:.4g} s ({c.cert_pulse:g} of its static reach){rate}")


def _check_run(design: DesignRecord, res, pulse_times, steps: int) -> None:
    """Refuse a certification run that was lost, naming the event it was lost after and the
    setting that lowers it; or one of full length that has not settled at its end."""
    c = design.options.certification
    what = (f"the certification run (every output {c.cert_offset:g} of its range off the "
            f"operating point, pulses at {c.cert_pulse:g} of the actuators' reach)")
    if not np.isnan(res.stopped_at):
        where = "twice the range" if design.y_range is not None else \
            f"{DIVERGED_SCALES:g} times y_scale (the plant declares no range)"
        key, after = _lost_after(design, float(res.stopped_at), pulse_times)
        raise DesignError(key, f"{what} leaves {where} at t = {res.stopped_at:.4g} s, "
                               f"{after}: the controller cannot hold the plant from there; "
                               f"lower {key}, or retune the design")
    off = unsettled(design, res) if steps >= RUN_STEPS else None
    if off is not None:
        raise DesignError("cert_offset", f"{what} has not settled at its end: output "
                                         f"{design.info.output_names[off[0]]} is {off[1]:.3g} "
                                         f"{'ranges' if design.y_range is not None else 'y_scales'} "
                                         f"off its operating point on average over the last "
                                         f"{SETTLE_SHARE:.0%} of the run (at most "
                                         f"{SETTLED:g}): the loop is lost or limit-cycling; "
                                         "retune the design (alpha, var_wd), or lower "
                                         "cert_offset or cert_pulse")


def run_gradients(design: DesignRecord, res) -> Tuple[np.ndarray, np.ndarray]:
    """(g rows, u_prev rows) of the QPs a reference-controller run ``res`` met: u_prev the
    command of the period before as a deviation from u0 (0 at the start), inside the input
    limits as the certification reads it."""
    nr = design.targets.Hsel.shape[0]
    du = np.asarray(res.u, float) - design.info.u0
    spec = spec_from_record(design)
    s = spec.z_scale[:spec.nu]          # shrunk and rounded in the QP's units
    u_prev = valid_u_prev(spec, np.vstack([np.zeros((1, du.shape[1])), du[:-1]]) / s) * s
    xt = np.array([design.targets(dh, np.zeros(nr))[0] for dh in res.dhat])
    gs = np.array([design.gradient(x - t, u, dh, up)
                   for x, t, u, dh, up in zip(res.xhat, xt, res.ut, res.dhat, u_prev)])
    return gs, u_prev


def run_free_responses(design: DesignRecord, res, u_prev: np.ndarray) -> np.ndarray:
    """The output rows' free responses f = F theta of every period of run ``res`` (rows;
    theta = [xhat; dhat; u_t; u_prev] as the QP's E reads it), (n, 0) without output rows."""
    F = design.qp.free_response_map(design.model.ny)
    theta = np.hstack([np.asarray(res.xhat, float), np.asarray(res.dhat, float),
                       np.asarray(res.ut, float), u_prev])
    return theta @ F.T


def scenario_gradients(design: DesignRecord, steps: int = 1500, seed: int = 1) -> np.ndarray:
    """QP instances met in :func:`envelope_run` with the reference controller: rows
    [g; u_prev; f], the linear terms g (:func:`run_gradients`), with a rate limit u_prev,
    with output rows their free responses f (:func:`run_free_responses`)."""
    return certification_run(design, steps, seed)[0]


#: The step status bit of a measurement beyond y_range (the C's OUT_OF_RANGE).
OUT_OF_RANGE_BIT = 8


def certification_run(design: DesignRecord, steps: int = 1500, seed: int = 1
                      ) -> Tuple[np.ndarray, np.ndarray, int]:
    """(the instances of :func:`scenario_gradients`, the run's estimates [xhat, dhat] as
    rows, the periods in which a measurement was beyond y_range and not read): the second
    says how much of the declared region the loop uses (:func:`run_reach`)."""
    res = envelope_run(design, ReferenceController(design), steps, seed)
    gs, u_prev = run_gradients(design, res)
    parts = [gs]
    if design.options.constraints.du_max is not None:
        parts.append(u_prev)
    if design.qp.y_rows != (0, 0):
        parts.append(run_free_responses(design, res, u_prev))
    blind = int(np.sum((np.asarray(res.status, int) & OUT_OF_RANGE_BIT) != 0))
    return spec_from_record(design).to_qp(np.hstack(parts)), np.hstack([np.asarray(res.xhat, float),
                                        np.asarray(res.dhat, float)]), blind


#: A region whose every part is this many times what the certification run reaches is
#: reported as wide (draws mostly far from what the loop meets: most of them at limits).
WIDE_REGION = 10.0


def run_reach(estimates: np.ndarray, region, blind: int = 0) -> dict:
    """How much of ``region`` the certification run's ``estimates`` ([xhat, dhat] rows)
    use: per part, max |.| / half-width (above 1: the run leaves the region there; its own
    instances are certified all the same, the region's statement is not about them), and
    ``blind``, the periods whose measurement was beyond y_range (not read)."""
    nx = region.x.size
    peak = np.max(np.abs(estimates), axis=0) if len(estimates) else np.zeros(
        nx + region.d.size)

    def share(v, w):
        return np.where(w > 0, v / np.where(w > 0, w, 1.0), 0.0)
    return {"xhat": share(peak[:nx], region.x).tolist(),
            "dhat": share(peak[nx:nx + region.d.size], region.d).tolist(),
            "xhat_peak": peak[:nx].tolist(), "dhat_peak": peak[nx:nx + region.d.size].tolist(),
            "out_of_range_periods": int(blind)}


def reach_text(reach: dict, state_names, dist_names) -> str:
    """One line on the run's reach: inside, outside (where), or the region far wider; and
    the periods in which it ran on its prediction alone (a measurement beyond y_range)."""
    blind = int(reach.get("out_of_range_periods", 0))
    text = _reach_line(reach, state_names, dist_names)
    if blind:
        text += (f"; in {blind} periods a measurement was beyond y_range and the controller "
                 "ran on its prediction alone (status OUT_OF_RANGE): if the sensors read "
                 "further, set y_range to their range")
    return text


def _reach_line(reach: dict, state_names, dist_names) -> str:
    x, dd = np.asarray(reach["xhat"]), np.asarray(reach["dhat"])
    top = max(float(np.max(x, initial=0.0)), float(np.max(dd, initial=0.0)))
    names = list(state_names) + list(dist_names)
    both = np.concatenate([x, dd])
    names = names if len(names) == both.size else \
        [f"xhat[{i}]" for i in range(x.size)] + [f"dhat[{i}]" for i in range(dd.size)]
    if top > 1.0:
        out = [f"{n} {v:.3g}" for n, v in zip(names, both) if v > 1.0]
        return (f"the certification run leaves the declared region ({', '.join(out)} of its "
                "half-widths; its own instances are certified, the region's statement is "
                "not about them): widen region_x / region_d")
    text = (f"the certification run uses at most {top:.3g} of the declared region "
            f"(xhat {float(np.max(x, initial=0.0)):.3g}, dhat "
            f"{float(np.max(dd, initial=0.0)):.3g})")
    if top > 0 and top * WIDE_REGION < 1.0:
        wx = 2.0 * np.asarray(reach["xhat_peak"])
        text += (f"; the region is over {WIDE_REGION:g}x wider than the loop's own reach: "
                 "region_x=[" + ",".join(f"{v:.3g}" for v in wx) + "] (twice the run's) "
                 "would draw closer to what the loop meets")
    return text


__all__ = ["DIVERGED_SCALES", "NOISE_SHARE", "OUT_OF_RANGE_BIT", "SETTLED", "SETTLE_SHARE",
           "WIDE_REGION", "certification_run", "envelope_run", "lost_limit", "reach_text", "run_free_responses",
           "run_gradients", "run_reach", "scenario_gradients", "unsettled"]
