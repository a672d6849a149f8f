"""The gyroscopic rotor against speed (issue 14, part 1): amb_flywheel, the scenario
rotor-speed.  Measured (13 speeds to 30,000 rpm): the standstill design leaves ISO zone A at
12,500 rpm and is unstable from 15,000 rpm (spectral radius 1.002, 1.117 at 30,000); a design
at each speed keeps the radius at 0.9989 and the peak at or below 5.78 dB; the cone rotor's
standstill design holds 4.94 dB over the whole range."""
import numpy as np
import pytest

from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.plants import get_plant
from ofmpc_gen.sim.scenarios import run


def test_the_flywheel_is_the_cone_with_a_gyroscopic_rotor():
    fly = get_plant("amb_flywheel")
    p = {q.name: q.default for q in fly.params}
    assert 0.8 <= p["Jp"] / p["Jd"] <= 1.0
    assert abs(p["m"] - 0.755) < 0.01                       # the bearings carry the same weight
    d0, d1 = build_design("amb_flywheel", {}), build_design("amb_cone", {})
    assert np.array_equal(d0.coil.Ku, d1.coil.Ku) and d0.coil.i_max == d1.coil.i_max
    assert d0.model.A.shape == d1.model.A.shape            # same bearings, same states
    fast = build_design("amb_flywheel", {"omega": 2000.0})  # the speed couples the tilt axes
    assert np.max(np.abs(fast.model.A - d0.model.A)) > 1e-3


@pytest.fixture(scope="module")
def result():
    return run("rotor-speed", {}, None, quick=True)


def test_the_standstill_design_fails_at_speed_and_a_design_per_speed_holds(result):
    m = result.metrics
    assert m["rotor_standstill_unstable_rpm"] is not None
    assert m["rotor_standstill_unstable_rpm"] <= 22500
    assert m["rotor_scheduled_max_peak_dB"] < 9.5 and m["rotor_scheduled_max_radius"] < 1.0
    assert m["ref_standstill_max_peak_dB"] < 9.5 and m["ref_standstill_unstable_rpm"] is None
    assert all(c.holds for c in result.claims)


@pytest.fixture(scope="module")
def runup():
    return run("rotor-runup", {}, None, quick=True)


def test_runup_standstill_touches_down_scheduled_holds_unbalance_rejection_cuts_the_orbit(runup):
    # issue 14, parts 2-3: measured (full run, 2 s ramp): touchdown at 17,070 rpm; scheduled
    # top-speed orbit 0.94 um; with unbalance rejection 0.0086 um (110x)
    m = runup.metrics
    assert m["standstill_touchdown_rpm"] is not None and m["standstill_touchdown_rpm"] < 25000
    assert m["scheduled_touchdown_rpm"] is None
    assert m["scheduled+unbalance_touchdown_rpm"] is None
    assert m["scheduled_worst_peak_dB"] < 9.5 and m["scheduled+unbalance_worst_peak_dB"] < 9.5
    assert m["scheduled_switches"] == m["scheduled_cells"] - 1
    assert m["top_orbit_ratio"] >= 10.0
    assert all(c.holds for c in runup.claims)


def test_runup_plots(runup, tmp_path):
    paths = runup.plot(str(tmp_path))
    assert len(paths) == 1 and paths[0].endswith("rotor_runup.png")
