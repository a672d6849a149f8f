"""Faults in the loop on the amb_cone rig: sensor stuck / NaN / out of range, an
amplifier saturating below its rating, a coil losing half its force, bias-current drift,
and (faults_mc.py) a Monte Carlo of plant-model mismatch.

The controller is the plant's default design (alpha 0.5, rho 1), i.e. the checked-in
``generated/amb_cone``: ``--c DIR`` runs the compiled C (the tests do), otherwise the
Python reference.  Runs start levitated: ``pre_s`` at the centre on the healthy plant
(the weight is estimated), then the controller's state is snapshotted and every case
starts from it with the fault switched on at t = 0.  A run stops at touchdown (a
position beyond ``backup_um``, the backup-bearing clearance).  Every run records the
coil currents the controller commanded (i0 + Ku u) and the C status flags.
"""
from __future__ import annotations

import numpy as np

from ...errors import DesignError
from .result import ScenarioResult
from .common import positive
from .faults_loop import Bench, fault_plant, impact

CHANNELS = ("z", "x1", "y1", "x2", "y2")
SENSOR = {"channel": "x1", "pre_s": 1.0, "after_s": 0.2, "noise_um": 5.0, "seed": 5,
          "backup_um": 200.0, "ok_um": 20.0}


def _channel(name: str, scenario: str) -> int:
    if name not in CHANNELS:
        raise DesignError("channel", f"scenario {scenario}: one of {', '.join(CHANNELS)}, "
                                     f"got {name!r}")
    return CHANNELS.index(name)




# ----------------------------------------------------------------------------- sensors
STUCK_PARAMS = dict(SENSOR, stuck_s=[0.005, 0.02, 0.1, 0.5])
DROP_PARAMS = dict(SENSOR, drop_ms=[1.0, 5.0, 20.0, 50.0, 200.0])
RANGE_PARAMS = dict(DROP_PARAMS, value_mm=0.6)


def _sensor_runs(name, par, ov, c_dir, quick, durations, corrupt_for):
    b = Bench(name, par, ov, c_dir, quick)
    cases = []
    for dur in durations:
        n_fault = int(round(dur / b.d.Ts))
        cases.append(b.case(f"{dur * 1e3:g} ms", dur + par["after_s"],
                            corrupt=corrupt_for(n_fault)))
    ok = [dur for dur, c in zip(durations, cases) if c["survived"]]
    extra = {"fault_ms": [dur * 1e3 for dur in durations], "channel": par["channel"],
             "longest_survived_ms": max(ok) * 1e3 if ok else 0.0,
             "shortest_failed_ms": min([dur for dur, c in zip(durations, cases)
                                        if not c["survived"]], default=float("nan")) * 1e3}
    return b.result(cases, extra, f"survives up to {extra['longest_survived_ms']:g} ms")


def stuck_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """The channel freezes at its last measured value for stuck_s, then works again."""
    j = _channel(par["channel"], "fault-sensor-stuck")

    def corrupt_for(n_fault):
        held = {}

        def corrupt(k, y):
            if k == 0:
                held["v"] = float(y[j])
            if k < n_fault:
                y = y.copy()
                y[j] = held["v"]
            return y
        return corrupt
    return _sensor_runs("fault-sensor-stuck", par, ov, c_dir, quick, par["stuck_s"], corrupt_for)


def _replacing(j, value):
    def corrupt_for(n_fault):
        def corrupt(k, y):
            if k < n_fault:
                y = y.copy()
                y[j] = value
            return y
        return corrupt
    return corrupt_for


def nan_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """A sensor channel reads NaN for drop_ms (status BAD_MEASUREMENT): does the rotor stay up?"""
    j = _channel(par["channel"], "fault-sensor-nan")
    return _sensor_runs("fault-sensor-nan", par, ov, c_dir, quick,
                        [t * 1e-3 for t in par["drop_ms"]], _replacing(j, float("nan")))


def range_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """A sensor channel reads beyond the air gap for drop_ms (OUT_OF_RANGE): does the rotor stay
    up?"""
    j = _channel(par["channel"], "fault-sensor-range")
    v = positive("value_mm", par["value_mm"], "fault-sensor-range") * 1e-3
    return _sensor_runs("fault-sensor-range", par, ov, c_dir, quick,
                        [t * 1e-3 for t in par["drop_ms"]], _replacing(j, v))


# ----------------------------------------------------------------------------- actuators

AMP_PARAMS = dict(SENSOR, i_sat_A=[5.0, 3.5, 2.5, 2.0], duration_s=0.6, impact_s=0.3, F_r_N=30.0)


def amp_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Amplifiers clip the coil currents at i_sat while the controller believes i_max; a
    30 N radial impact on x at impact_s."""
    name = "fault-amp-saturation"
    b = Bench(name, par, ov, c_dir, quick)
    dur = positive("duration_s", par["duration_s"], name) * (0.5 if quick else 1.0)
    t_imp = par["impact_s"] * (0.5 if quick else 1.0)
    cases = []
    for i_sat in par["i_sat_A"]:
        if not 0 < i_sat:
            raise DesignError("i_sat_A", f"scenario {name}: must be > 0, got {i_sat!r}")
        plant = fault_plant(b.d.plant, i_sat=i_sat)
        m = b.case(f"i_sat {i_sat:g} A", dur, plant, dist=impact(par["F_r_N"], t_imp), i_sat=i_sat)
        r = b.runs[-1][1]
        m["above_sat_ms"] = float(np.sum(np.any(r.coils > i_sat + 1e-9, axis=1))) * b.d.Ts * 1e3
        cases.append(m)
    extra = {"i_sat_A": list(par["i_sat_A"]), "above_sat_ms": [c["above_sat_ms"] for c in cases]}
    return b.result(cases, extra, "impact with clipped amplifiers")


COIL_PARAMS = dict(SENSOR, coils=[7.0, 8.0, 3.0], gain=0.5, duration_s=0.6, impact_s=0.3,
                   F_r_N=30.0)


def coil_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Coil j (1..8, numbering of amb_cone.KU: 7 = x1+, 8 = x1-, 3 = y1+) pulls with
    ``gain`` times its force from t = 0; a 30 N impact on x at impact_s."""
    name = "fault-coil-half"
    b = Bench(name, par, ov, c_dir, quick)
    dur = positive("duration_s", par["duration_s"], name) * (0.5 if quick else 1.0)
    t_imp = par["impact_s"] * (0.5 if quick else 1.0)
    if not 0 <= par["gain"] <= 1:
        raise DesignError("gain", f"scenario {name}: must be in [0, 1], got {par['gain']!r}")
    cases, shifts = [], []
    for c in par["coils"]:
        if not (float(c).is_integer() and 1 <= c <= 8):
            raise DesignError("coils", f"scenario {name}: coil numbers 1..8, got {c!r}")
        gain = np.ones(8)
        gain[int(c) - 1] = par["gain"]
        m = b.case(f"coil {int(c)} x{par['gain']:g}", dur, fault_plant(b.d.plant, coil_gain=gain),
                   dist=impact(par["F_r_N"], t_imp))
        r = b.runs[-1][1]
        shifts.append([float(v) for v in r.dhat[-1] - r.dhat[0]])
        cases.append(m)
    extra = {"coils": [int(c) for c in par["coils"]], "dhat_shift_N": shifts}
    return b.result(cases, extra, f"coil force x{par['gain']:g}")


DRIFT_PARAMS = dict(SENSOR, i0_end_A=[1.0, 1.2, 1.8, 2.0], ramp_s=0.5, dwell_s=0.3, mode="ramp")


def drift_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """The amplifiers' bias current ramps (or steps, mode=step) from the model's i0 to
    i0_end in ramp_s, then dwells."""
    name = "fault-bias-drift"
    b = Bench(name, par, ov, c_dir, quick)
    k = 0.5 if quick else 1.0
    ramp, dwell = positive("ramp_s", par["ramp_s"], name) * k, float(par["dwell_s"]) * k
    if par["mode"] not in ("ramp", "step"):
        raise DesignError("mode", f"scenario {name}: 'ramp' or 'step', got {par['mode']!r}")
    i0 = b.d.plant.params["i0"]
    cases = []
    for i_end in par["i0_end_A"]:
        if not 0 < i_end < b.d.coil.i_max:
            raise DesignError("i0_end_A", f"scenario {name}: must be in (0, i_max), got {i_end!r}")

        def sched(t, i_end=i_end):
            frac = 1.0 if par["mode"] == "step" else min(t / ramp, 1.0)
            return np.array([0.0, i0 + frac * (i_end - i0)])
        cases.append(b.case(f"i0 -> {i_end:g} A", ramp + dwell, sched=sched))
    extra = {"i0_end_A": list(par["i0_end_A"]), "i0_model_A": i0,
             "coil_actual_max_A": [c["coil_actual_max_A"] for c in cases]}
    return b.result(cases, extra, f"bias {par['mode']} from {i0:g} A")



SCENARIOS = {
    "fault-sensor-stuck": (stuck_scenario, STUCK_PARAMS),
    "fault-sensor-nan": (nan_scenario, DROP_PARAMS),
    "fault-sensor-range": (range_scenario, RANGE_PARAMS),
    "fault-amp-saturation": (amp_scenario, AMP_PARAMS),
    "fault-coil-half": (coil_scenario, COIL_PARAMS),
    "fault-bias-drift": (drift_scenario, DRIFT_PARAMS),
}
