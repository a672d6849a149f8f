"""Faults in the loop (issue 6): sensor stuck / NaN / out of range, amplifier saturation,
half-force coil, bias drift, model-mismatch Monte Carlo; all with the compiled controller.

Margins are taken from the runs recorded in docs/faults.md (quick settings)."""
import argparse
import json
import os

import numpy as np
import pytest

from ofmpc_gen.cli import sim as cli_sim
from ofmpc_gen.toolchain.build import build_controller
from ofmpc_gen.design.build import build_design
from ofmpc_gen.errors import DesignError
from ofmpc_gen.certify.certificate import Certification, fixed_schedule
from ofmpc_gen.pipeline import render_all
from ofmpc_gen.design.linear import linearise, plant_discrete_model
from ofmpc_gen.design.plants import get_plant
from ofmpc_gen.sim.scenarios import SCENARIOS, run
from ofmpc_gen.sim.scenarios.faults_loop import fault_plant
from ofmpc_gen.sim.scenarios.faults_mc import linear_radius, mismatch_params
from ofmpc_gen.sim.scenarios.sensitivity import loop, spectral_radius
from ofmpc_gen.codegen.writer import write_tree

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
I_MIN, I_MAX, TOL = 0.0, 5.0, 1e-9


@pytest.fixture(scope="module")
def c_dir(tmp_path_factory):
    """The plant-default amb_cone controller (= generated/amb_cone), rendered and built."""
    folder = str(tmp_path_factory.mktemp("faults") / "amb_cone")
    cert_path = os.path.join(ROOT, "generated", "amb_cone", "certificate.json")
    if os.path.isfile(cert_path):
        with open(cert_path, encoding="utf-8") as fh:
            cert = Certification(json.load(fh))
    else:
        cert = fixed_schedule(build_design("amb_cone", {}), 14, method="ipm")
    write_tree(folder, render_all(build_design("amb_cone", {}), cert))
    build_controller(folder, "double", example=False)
    return folder


def _coils_inside(m):
    assert m["coils_inside_limits"] is True
    assert m["coil_cmd_min_A"] >= I_MIN - TOL and m["coil_cmd_max_A"] <= I_MAX + TOL
    assert m["c_controller_cases"] == 1


def test_scenarios_registered():
    assert {"fault-sensor-stuck", "fault-sensor-nan", "fault-sensor-range", "fault-amp-saturation",
            "fault-coil-half", "fault-bias-drift", "fault-mismatch-mc"} <= set(SCENARIOS)


@pytest.mark.parametrize("ri,rs", [(0.8, 0.7), (1.2, 1.3), (0.8, 1.3), (1.2, 0.7), (1.05, 0.9)])
def test_mismatch_mapping_scales_ki_and_ks(ri, rs):
    """force_scale a = ri c^2, g0 c g0 with c = ri / rs give k_i' = ri k_i, k_s' = rs k_s."""
    spec = get_plant("amb_cone")
    nom = linearise(spec.instantiate({}))
    mis = linearise(spec.instantiate(mismatch_params(spec.defaults(), ri, rs)))
    np.testing.assert_allclose(mis.B[5:10], ri * nom.B[5:10], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mis.A[5:10, :5], rs * nom.A[5:10, :5], rtol=1e-9, atol=1e-9)


def test_parametrised_mismatch_plant_and_linear_radius():
    """The Monte Carlo's one plant with w = [Omega, i0, a, c] equals the instantiated plant
    with those parameters; its linear radius equals the linearised mismatched plant's."""
    spec = get_plant("amb_cone")
    base = spec.instantiate({})
    mp = mismatch_params(spec.defaults(), 1.15, 0.8)
    f_par = fault_plant(base, mismatch=True).f_function()
    f_ins = fault_plant(spec.instantiate(mp)).f_function()
    x = np.array([1e-5, -2e-5, 3e-5, 1e-4, -2e-4, 0.01, 0.0, -0.02, 0.1, 0.0])
    u = np.array([0.3, -0.2, 0.5, 0.1, -0.4])
    a, c = mp["force_scale"], mp["g0"] / spec.defaults()["g0"]
    np.testing.assert_allclose(np.array(f_par(x, u, np.zeros(5), [0.0, 1.5, a, c])).ravel(),
                               np.array(f_ins(x, u, np.zeros(5), [0.0, 1.5])).ravel(), rtol=1e-12)
    d = build_design("amb_cone", {})
    direct = spectral_radius(loop(d, model=plant_discrete_model(spec.instantiate(mp), d.Ts)))
    assert abs(linear_radius(d, 1.15, 0.8) - direct) < 1e-9


def test_fault_plant_coil_gain_and_clip():
    """Coil force factor 0.5 on coil 7 (x1+) and the amplifier clip, at the centre."""
    base = get_plant("amb_cone").instantiate({"grav": 0.0})
    x, d = np.zeros(10), np.zeros(5)
    f_nom = fault_plant(base).f_function()
    gain = np.ones(8)
    gain[6] = 0.5
    f_half = fault_plant(base, coil_gain=gain).f_function()
    a_nom = np.array(f_nom(x, np.zeros(5), d, [0.0, 1.5])).ravel()
    a_half = np.array(f_half(x, np.zeros(5), d, [0.0, 1.5])).ravel()
    assert abs(a_nom[6]) < 1e-9 and a_half[6] < -1.0     # x pulled towards coil 8 (x1-)
    u = np.array([0.0, 3.0, 0.0, 0.0, 0.0])              # coil 7 asks for 4.5 A
    f_clip = fault_plant(base, i_sat=2.0).f_function()
    a_clip = np.array(f_clip(x, u, d, [0.0, 1.5])).ravel()
    a_full = np.array(f_nom(x, u, d, [0.0, 1.5])).ravel()
    assert 0 < a_clip[6] < 0.3 * a_full[6]


@pytest.fixture(scope="module")
def nan_run(c_dir):
    return run("fault-sensor-nan", {}, c_dir, quick=True).metrics


def test_sensor_nan_flags_and_limits(nan_run):
    m = nan_run
    _coils_inside(m)
    assert 2 in m["statuses_seen"] and 8 not in m["statuses_seen"]
    assert m["n_bad_measurement"][0] == 4           # 1 ms = 4 periods flagged
    assert m["survived"][:2] == [True, True]        # 1 and 5 ms: the prediction bridges it
    assert m["max_dev_um"][1] < 80.0
    assert m["touchdown"][-1] is True               # 200 ms: touchdown (measured 11.75 ms)
    assert 5.0 <= m["longest_survived_ms"] < 20.0


def test_sensor_range_flags(c_dir):
    m = run("fault-sensor-range", {"drop_ms": [1.0, 50.0]}, c_dir, quick=True).metrics
    _coils_inside(m)
    assert 8 in m["statuses_seen"] and 2 not in m["statuses_seen"]
    assert m["n_out_of_range"][0] == 4
    assert m["survived"] == [True, False]


def test_sensor_stuck_is_not_flagged(c_dir):
    m = run("fault-sensor-stuck", {"stuck_s": [0.005, 0.1]}, c_dir, quick=True).metrics
    _coils_inside(m)
    assert m["statuses_seen"] == [0]                # a frozen value looks valid
    assert m["survived"] == [True, False]


def test_amplifier_saturation(c_dir):
    m = run("fault-amp-saturation", {"i_sat_A": [5.0, 2.0]}, c_dir, quick=True).metrics
    _coils_inside(m)
    assert m["survived"] == [True, True]
    assert m["above_sat_ms"][0] == 0.0 and m["above_sat_ms"][1] > 10.0
    assert m["max_dev_um"][1] > m["max_dev_um"][0]


def test_coil_half_force(c_dir):
    m = run("fault-coil-half", {}, c_dir, quick=True).metrics
    _coils_inside(m)
    assert all(m["survived"]) and not any(m["touchdown"])
    assert max(m["max_dev_um"]) < 100.0
    assert m["dhat_shift_N"][0][1] < -2.0           # coil 7 (x1+) weaker: estimate takes it


def test_bias_drift(c_dir):
    m = run("fault-bias-drift", {}, c_dir, quick=True).metrics
    _coils_inside(m)
    assert all(m["survived"]) and max(m["max_dev_um"]) < 40.0
    assert m["coil_actual_max_A"][-1] > m["coil_actual_max_A"][0]


def test_mismatch_monte_carlo(c_dir):
    m = run("fault-mismatch-mc", {}, c_dir, quick=True).metrics
    _coils_inside(m)
    assert m["n_draws"] >= 200
    assert m["stability_fraction"] == 1.0 and m["max_radius"] < 1.0
    assert m["n_long"] == 6 and m["zero_offset_fraction"] == 1.0
    assert 0 < m["worst_overshoot_pct"] < 80.0
    assert m["failed_mode"] == [] and m["statuses_seen"] == [0]


def test_compiled_and_python_agree_in_a_faulty_run(c_dir, nan_run):
    py = run("fault-sensor-nan", {"drop_ms": [1.0, 5.0]}, None, quick=True).metrics
    assert py["statuses_seen"] == [0, 2] and py["c_controller_cases"] == 0
    np.testing.assert_allclose(py["max_dev_um"], nan_run["max_dev_um"][:2], rtol=0.02)


def _parse(argv):
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command", required=True)
    cli_sim.add_parsers(sub)
    return p.parse_args(argv)


def test_cli_json(c_dir, capsys):
    args = _parse(["simulate", "fault-sensor-range", "--quick", "--json", "--c", c_dir,
                   "--set", "drop_ms=[1]"])
    assert cli_sim.COMMANDS["simulate"](args) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["statuses_seen"] == [0, 8] and m["survived"] == [True]


@pytest.mark.parametrize("sets,field", [
    ({"channel": "x9"}, "channel"), ({"value_mm": -1.0}, "value_mm"), ({"f_cl": 1000.0}, "f_cl")])
def test_bad_values(sets, field):
    with pytest.raises(DesignError) as e:
        run("fault-sensor-range", dict(sets, drop_ms=[1.0]), None, quick=True)
    assert e.value.field == field
