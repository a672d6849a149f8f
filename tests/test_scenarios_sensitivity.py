"""Output sensitivity (seed 4.7.3-4.7.4): the linear closed loops against the Python
reference controller, the ISO zones, and the scenario's headline numbers.

Measured: rho = 1 peaks 3.63-5.00 dB (zone A); alpha = 0.2 peaks 10.80 / 4.02 / 3.15 dB
for rho^2 = 0 / 1 / 10; RO vs PID within 1.21 dB; stepped sine on the nonlinear loop
within 0.65 dB of the linear |S| (the low-frequency part is the weight-carrying
operating point; 0.34 dB without gravity).
"""
import numpy as np
import pytest

from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.sim.scenarios import run
from ofmpc_gen.sim.scenarios.common import design
from ofmpc_gen.sim.scenarios.pid import TAU_INV, PIDController
from ofmpc_gen.sim.scenarios.sensitivity import controller_ss, zone


@pytest.fixture(scope="module")
def sens():
    return run("cone-sensitivity", {}, None, quick=True)


def _compare(d, ctrl, kind):
    """Drive the controller and its state-space form with the same small measurements."""
    Ak, Bk, Ck, Dk = controller_ss(d, kind)
    rng = np.random.default_rng(0)
    xk = np.zeros(Ak.shape[0])
    for k in range(60):
        y = rng.normal(0, 2e-7, 5)   # small: no coil limit becomes active
        if k == 0 and kind == "pid" or d.options.estimation.observer == "reduced" and k == 0:
            xk[-5:] = y          # the reference starts its derivative filter with y_prev = y
        u_ref, _ = ctrl.step(y)
        u_ss = Ck @ xk + Dk @ y
        xk = Ak @ xk + Bk @ y
        np.testing.assert_allclose(u_ss, u_ref, atol=1e-10, rtol=1e-7)


@pytest.mark.parametrize("opts", [{"observer": "full"}, {"observer": "full", "estimator": "current"},
                                  {"observer": "reduced", "pid_tau_inv": TAU_INV}])
def test_state_space_controller_equals_reference(opts):
    d = design("amb_cone", dict({"alpha": 0.5, "rho": 1.0, "grav": 0.0}, **opts), {})
    _compare(d, ReferenceController(d), "ofmpc")


def test_state_space_pid_equals_pid_controller():
    d = design("amb_cone", {"alpha": 0.2, "rho": 1.0, "observer": "reduced",
                            "pid_tau_inv": TAU_INV}, {})
    _compare(d, PIDController(d), "pid")


def test_iso_zones():
    assert [zone(v) for v in (3.0, 9.49, 9.5, 11.9, 13.9, 14.0)] == ["A", "A", "B", "B", "C", "D"]


def test_sensitivity_headlines(sens):
    m = sens.metrics
    rho1 = [v for k, v in m.items() if k.startswith("peak_dB_") and "_rho2_1_" in k]
    assert len(rho1) == 15 and max(rho1) < 9.5 - 3.0
    a02 = [max(m[f"peak_dB_a0p2_rho2_{r}_{c}"] for c in ("z", "x1", "y1", "x2", "y2"))
           for r in ("0", "1", "10")]
    assert a02[0] > a02[1] > a02[2]
    assert m["zone_a0p2_rho2_0"] == "B"       # rho = 0, alpha = 0.2 leaves zone A (10.8 dB)
    assert m["s10Hz_dB_a0p2_rho2_1"] > m["s10Hz_dB_a0p5_rho2_1"] + 2.0
    assert m["ro_vs_pid_max_diff_dB"] < 2.0
    assert m["sweep_max_err_dB"] < 1.0
