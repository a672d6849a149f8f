"""Constrained target selection and the reduced observer."""
import numpy as np
import pytest

from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.design.build import build_design
from ofmpc_gen.sim.simulate import simulate
from ofmpc_gen.design.targets import constrained_target


@pytest.fixture(scope="module")
def cone():
    return build_design("amb_cone", {"target": "constrained"})


def test_constrained_target_equals_exact_when_reachable(cone):
    d = np.array([1.0, -5.0, -5.0, 0.01, 0.0])
    xt, ut = constrained_target(cone.target_qp, cone.targets, d, np.zeros(5))
    xe, ue = cone.targets(d, np.zeros(5))
    np.testing.assert_array_equal(ut, ue)
    np.testing.assert_array_equal(xt, xe)


def test_constrained_target_keeps_coils_inside_limits_beyond_reach(cone):
    d = np.array([60.0, 0.0, 0.0, 0.0, 0.0])   # axial force beyond the cone's reach
    xe, ue = cone.targets(d, np.zeros(5))
    Gu, hu = cone.limits.rows
    assert np.max(Gu @ ue - hu) > 0.1          # the exact target violates the limits
    xt, ut = constrained_target(cone.target_qp, cone.targets, d, np.zeros(5))
    assert np.max(Gu @ ut - hu) <= 1e-8
    m = cone.model
    np.testing.assert_allclose(m.A @ xt + m.B @ ut + m.Bd @ d, xt, atol=1e-9)
    # the axial reach ends when four coils reach 0 A: |u_z| = i0 = 1.5 A
    assert abs(ut[0]) == pytest.approx(1.5, rel=1e-6)


def test_reduced_observer_closed_loop_is_offset_free():
    d = build_design("amb_cone", {"alpha": 0.2, "observer": "reduced",
                                  "pid_tau_inv": [2000, 2500, 2500, 2500, 2500]})
    x0 = np.zeros(10)
    x0[1:3] = -2e-5
    res = simulate(d.plant, ReferenceController(d), d.Ts, 4000, x0=x0, noise=1e-6, seed=1)
    assert np.all(np.abs(res.y[-400:].mean(axis=0)) < 0.5e-6)
    i = res.coil_currents(d.coil)
    assert i.min() >= -1e-9 and i.max() <= 5 + 1e-9
