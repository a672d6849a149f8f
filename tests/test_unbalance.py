"""Unbalance rejection (issue 14, part 3): rotating disturbance states in the estimator, the
regulator-equation targets and the QP's rotation term.  The construction is exact (regulator
equations, the rotating input's exact discretisation), the synchronous orbit of the flywheel
at speed drops by well over 10x against the plain OF-MPC, the generated C equals the Python
reference, and the options it cannot combine with are refused with one line."""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.linear import linearise
from ofmpc_gen.design.record import DesignRecord
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.errors import DesignError
from ofmpc_gen.sim.simulate import simulate

RPM = math.pi / 30.0
TOP = 30000 * RPM


@pytest.fixture(scope="module")
def top():
    sets = {"omega": TOP}
    return build_design("amb_flywheel", sets), build_design("amb_flywheel",
                                                            {**sets, "unbalance": True})


def test_the_rotating_states_are_exact_and_the_targets_solve_the_regulator_equations(top):
    _, d = top
    s = d.sync
    assert s.ns == 4 and d.aug.ns == 4 and d.aug.nd == d.model.nd + 4
    th = TOP * d.Ts
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    assert np.allclose(s.Rs, np.kron(np.eye(2), rot), atol=1e-14)
    # Bs against a fine Riemann sum of the rotating force through the continuous model
    lin = linearise(d.plant)
    Tx = d.info.state_transform
    n = 4000
    tau = (np.arange(n) + 0.5) * d.Ts / n
    i, j = s.pairs[0]
    Bs0 = sum(expm(lin.A * (d.Ts - t)) @ (lin.Bd[:, i] * math.cos(TOP * t)
                                          + lin.Bd[:, j] * math.sin(TOP * t)) for t in tau)
    assert np.allclose(Tx @ Bs0 * d.Ts / n, s.Bs[:, 0], rtol=1e-6, atol=1e-12)
    A, B, C = d.model.A, d.model.B, d.model.C
    assert np.max(np.abs(s.Pi @ s.Rs - A @ s.Pi - B @ s.Gamma - s.Bs)) < 1e-12
    assert np.max(np.abs(d.targets.Hsel @ C @ s.Pi)) < 1e-12
    nd = d.aug.nd_const
    assert np.array_equal(d.targets.T[:d.model.nx, nd:nd + 4], s.Pi)


def test_design_json_round_trips_with_the_rotating_states(top):
    _, d = top
    text = d.to_json()
    back = DesignRecord.from_json(text)
    assert back.to_json() == text
    assert np.array_equal(back.aug.Aaug, d.aug.Aaug) and back.aug.ns == 4
    g = back.gradient(np.ones(d.model.nx), np.ones(d.model.nu), np.ones(d.aug.nd))
    assert np.array_equal(g, d.gradient(np.ones(d.model.nx), np.ones(d.model.nu),
                                        np.ones(d.aug.nd)))


def test_the_rotation_term_is_what_a_rotating_input_target_costs(top):
    # g of the rotating target = g of the time-varying input target stack over the moves
    _, d = top
    s, nu, M = d.sync, d.model.nu, d.M
    rng = np.random.default_rng(1)
    dhat = rng.normal(size=d.aug.nd)
    xt, ut = d.targets(dhat, np.zeros(d.targets.Hsel.shape[0]))
    sv = dhat[-s.ns:]
    stack = np.concatenate([ut + s.Gamma @ (np.linalg.matrix_power(s.Rs, k) - np.eye(4)) @ sv
                            for k in range(M)])
    dx = rng.normal(size=d.model.nx)
    assert np.allclose(d.gradient(dx, ut, dhat), d.qp.F.T @ dx - d.qp.H @ stack, atol=1e-9)
    assert stack.shape == (nu * M,)


def _synchronous_orbit(d, rpm, seconds=1.2, grade=2.5):
    """Largest synchronous amplitude of x1, y1, x2, y2 over the last 0.3 s [m], with a
    G2.5 static unbalance (grade at the top speed) on the flywheel."""
    w = rpm * RPM
    force = 0.757 * (grade * 1e-3 / TOP) * w * w
    n = int(round(seconds / d.Ts))
    res = simulate(d.plant, ReferenceController(d), d.Ts, n, noise=1e-7, seed=3,
                   disturbance=lambda t: np.array([0.0, force * math.cos(w * t),
                                                   force * math.sin(w * t), 0.0, 0.0]))
    keep = res.t >= seconds - 0.3
    ph = np.exp(-1j * w * res.t[keep])
    return max(2 * abs(np.mean(res.y_true[keep, c] * ph)) for c in range(1, 5))


def test_unbalance_rejection_cuts_the_synchronous_orbit_by_more_than_10x(top):
    plain, unb = top
    a, b = _synchronous_orbit(plain, 30000), _synchronous_orbit(unb, 30000)
    assert a > 1e-7                       # the plain OF-MPC leaves a visible orbit
    assert a / b > 10.0, (a, b)


@pytest.mark.parametrize("sets,needle", [
    ({"omega": TOP, "unbalance": True, "y_max": 2e-4}, "drop y_max"),
    ({"omega": TOP, "unbalance": True, "target": "constrained"}, "drop target"),
    ({"unbalance": True}, "nothing rotates"),
])
def test_settings_that_rule_it_out_are_refused(sets, needle):
    with pytest.raises(DesignError) as e:
        build_design("amb_flywheel", sets)
    assert e.value.field == "unbalance" and needle in e.value.message


def test_a_plant_without_synchronous_pairs_is_refused():
    with pytest.raises(DesignError) as e:
        build_design("amb_1dof", {"unbalance": True})
    assert "synchronous" in e.value.message or "omega" in e.value.message


def test_generated_c_with_unbalance_equals_the_python_reference(tmp_path):
    from ofmpc_gen.certify.verify import closed_loop_agreement
    from ofmpc_gen.pipeline import render_all
    from ofmpc_gen.certify.certificate import fixed_schedule
    from ofmpc_gen.codegen.writer import write_tree
    from ofmpc_gen.toolchain.build import build_controller
    d = build_design("amb_flywheel", {"omega": TOP, "unbalance": True, "name": "fw_unb"})
    cert = fixed_schedule(d, 40, method="das")   # generous: certification is tested apart
    out = str(tmp_path / "fw_unb")
    write_tree(out, render_all(d, cert))
    for prec in ("double", "float"):
        build_controller(out, prec, example=False)
    with open(f"{out}/fw_unb.c") as fh:
        assert "the rotating ones" in fh.read()
    cl = closed_loop_agreement(d, out, steps=600)
    assert cl["max_du"] <= 1e-6 and cl["max_dx"] <= 1e-9, cl
