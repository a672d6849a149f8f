"""Cone-rig scenarios: lift-up, impacts, run-up (seed 4.6, 4.7.5), shortened runs.

Margins from our quick-run measurements: lift-up offset 0.27 um, coils [0, 3.14] A,
weight estimate 0.29 % off; P spread 78 % (Q) vs 2 % (DARE); impact estimate error
6.39 / 2.14 / 2.85 um and u noise 62 / 193 / 424 mA for rho^2 = 0 / 1 / 10; run-up
max deviation 3.6 um, unbalance response up to 2.2 um.
"""
import math

import numpy as np
import pytest

from ofmpc_gen.sim.scenarios import run
from ofmpc_gen.sim.scenarios.cone import FullStateMPC, full_state_plant, _speed_profile
from ofmpc_gen.design.reference import ExactQP
from ofmpc_gen.sim.scenarios.common import design, reference
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.sim.simulate import simulate


@pytest.fixture(scope="module")
def liftup():
    return run("cone-liftup", {}, None, quick=True)


@pytest.fixture(scope="module")
def impact():
    return run("cone-impact", {}, None, quick=True)


def test_liftup_offset_free_inside_coil_limits(liftup):
    m = liftup.metrics
    assert m["final_offset_um"] < 0.6
    assert m["coil_min_A"] >= -1e-9 and m["coil_max_A"] <= 5.0 + 1e-9
    assert m["coil_min_A"] < 1e-6          # the lower limit is reached (constraint active)
    assert m["weight_est_err_pct"] < 1.0


def test_liftup_dare_terminal_weight_removes_alpha_tuning(liftup):
    m = liftup.metrics
    assert m["pq_t10_spread_pct"] > 50.0
    assert m["dare_t10_spread_pct"] < 10.0


def test_impact_rho_trade_off(impact):
    e, un = impact.metrics["est_err_rms_um"], impact.metrics["u_noise_rms_A"]
    assert e[0] > 2.0 * e[1]             # rho = 0 estimates poorly
    assert un[2] > 1.8 * un[1] > 1.8 * un[0]   # rho^2 = 10 lets noise into u
    assert all(c.holds for c in impact.claims)


def test_runup_to_20000_rpm_is_stable():
    res = run("cone-runup", {}, None, quick=True)
    m = res.metrics
    assert m["stable"] is True
    assert m["max_dev_um"] < 6.0
    assert len(m["unbalance_um"]) == 10 and 1.5 < max(m["unbalance_um"]) < 3.5
    assert m["unbalance_um"][0] < m["unbalance_um"][5]     # grows with speed (Omega^2)


def test_speed_profile_phase_is_integral_of_speed():
    omega, phase = _speed_profile(0.1, 0.5, 2000.0)
    t = np.linspace(0, 0.8, 80001)
    num = np.cumsum([omega(x) for x in t]) * (t[1] - t[0])
    assert phase(0.8) == pytest.approx(num[-1], rel=1e-3)
    assert omega(0.05) == 0.0 and omega(0.7) == 2000.0


def test_fast_qp_equals_reference_qp():
    d = design("amb_cone", {"alpha": 0.2}, {})
    x0 = np.zeros(10)
    x0[1:3] = -0.2e-3 * math.sqrt(0.5)
    a = simulate(d.plant, reference(d), d.Ts, 300, x0=x0)
    b = simulate(d.plant, ReferenceController(d), d.Ts, 300, x0=x0)
    np.testing.assert_allclose(a.u, b.u, atol=1e-7)


def test_full_state_mpc_sees_the_state_in_sensor_coordinates():
    d = design("amb_cone", {"alpha": 0.2}, {})
    p = full_state_plant(d.plant)
    assert p.ny == 10
    u, info = FullStateMPC(d).step(np.zeros(10))
    np.testing.assert_allclose(u, 0.0, atol=1e-12)
    assert isinstance(ExactQP(d.qp.H, d.qp.G, fast=True).solve(np.zeros(10), d.qp.h).z, np.ndarray)


def test_runup_with_a_coil_current_loop_the_design_ignores():
    """--set f_cl_sim_Hz=1000: eq. (4.6) in the simulated plant only (quick: 3.7 um)."""
    m = run("cone-runup", {"f_cl_sim_Hz": 1000.0}, None, quick=True).metrics
    assert m["stable"] and m["max_dev_um"] < 6.0
