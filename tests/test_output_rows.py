"""Output constraints (y_min / y_max) of the Python design: soft rows of their own in the
QP, on the predictions k = 1..y_horizon, feasible from every state."""
import collections

import numpy as np
import pytest

from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.exact_qp import soften, solve_exact, solve_soft
from ofmpc_gen.design.record import DesignRecord
from ofmpc_gen.design.reference import HARD_ROW_TOL, ReferenceController
from ofmpc_gen.errors import DesignError
from ofmpc_gen.sim.simulate import simulate

BAND = {"y_max": 1e-4, "y_min": -1e-4, "N": 12, "M": 4}


def test_the_output_rows_are_marked_soft_and_survive_design_json():
    d = build_design("amb_1dof", BAND)
    a, b = d.qp.y_rows
    assert (a, b) == (2 * d.M, 2 * d.M + 2 * d.N)     # after the input rows: 2 per output step
    back = DesignRecord.from_json(d.to_json()).qp
    assert back.y_rows == (a, b)
    np.testing.assert_array_equal(back.soft, d.qp.soft)
    assert np.all(d.qp.soft[:a] == 0.0) and np.all(d.qp.soft[a:b] > 0.0)
    # one softness per output: y_soft times the largest row diagonal of G H^-1 G'
    G = d.qp.G[a:b]
    diag = np.einsum("ij,ji->i", G, np.linalg.solve(d.qp.H, G.T))
    np.testing.assert_allclose(d.qp.soft[a:b], d.options.constraints.y_soft * diag.max(), rtol=1e-12)
    assert build_design("amb_1dof").qp.y_rows == (0, 0)
    assert build_design("amb_1dof", {**BAND, "y_horizon": 5}).qp.y_rows == (a, a + 10)


def test_a_lone_active_soft_row_gives_way_by_the_stated_share():
    """The semantics y_soft names: one active row yields y_soft / (1 + y_soft) of the
    violation the unconstrained minimiser has (its own softness: delta = y_soft a'H^-1 a)."""
    rng = np.random.default_rng(3)
    A = rng.standard_normal((4, 4))
    H = A @ A.T + 4 * np.eye(4)
    g, a = rng.standard_normal(4), rng.standard_normal(4)
    zu = -np.linalg.solve(H, g)
    b = float(a @ zu) - 0.5                    # the unconstrained point violates by 0.5
    for y_soft in (0.01, 0.05, 0.5):
        delta = y_soft * float(a @ np.linalg.solve(H, a))
        sol = solve_soft(H, g, a[None, :], np.array([b]), np.array([delta]))
        z = sol.z
        assert float(a @ z) - b == pytest.approx(0.5 * y_soft / (1 + y_soft), rel=1e-9)
        # the row's multiplier: its violation over its softness
        assert sol.lam[0] == pytest.approx((float(a @ z) - b) / delta, rel=1e-7)
    # the augmented hard QP is what is solved: its first entries are the soft minimiser
    Ha, ga, Ga, ha = soften(H, g, a[None, :], np.array([b]), np.array([delta]))
    np.testing.assert_allclose(solve_exact(Ha, ga, Ga, ha).z[:4], z, atol=1e-12)


def test_a_rotor_outside_the_band_is_brought_back_every_qp_solved():
    """Starting at 3e-4 m with |y| <= 1e-4 m asked, no input can meet the rows at once: a
    hard QP would be infeasible.  The soft rows keep every QP solvable; the rotor comes
    back and stays inside the band."""
    d = build_design("amb_1dof", BAND)
    res = simulate(d.plant, ReferenceController(d), d.Ts, 300, x0=np.array([3e-4, 0.0]))
    assert set(collections.Counter(res.qp_status)) == {"Solved"}
    assert np.max(np.abs(res.y)) <= 3.01e-4
    inside = int(np.argmax(np.abs(res.y) <= 1e-4))
    assert 0 < inside < 100 and np.max(np.abs(res.y[inside + 10:])) <= 1e-4


def test_a_reference_beyond_the_band_is_held_at_the_band():
    """r = 1.5e-4 m beyond y_max = 1e-4 m: without output rows y goes to r; with them it
    settles at the band, giving way by under 1 % of it."""
    ref = lambda t: np.array([1.5e-4])    # noqa: E731
    free = build_design("amb_1dof", {"N": 12, "M": 4})
    res = simulate(free.plant, ReferenceController(free), free.Ts, 600, reference=ref)
    assert res.y[-1, 0] == pytest.approx(1.5e-4, rel=1e-3)
    d = build_design("amb_1dof", BAND)
    res = simulate(d.plant, ReferenceController(d), d.Ts, 600, reference=ref)
    assert 0.99e-4 <= res.y[-1, 0] <= 1e-4 and np.max(res.y) <= 1.01e-4


def test_rows_that_are_met_do_not_change_the_command():
    d, free = build_design("amb_1dof", BAND), build_design("amb_1dof", {"N": 12, "M": 4})
    c, cf = ReferenceController(d), ReferenceController(free)
    rng = np.random.default_rng(1)
    for _ in range(50):
        y = 2e-6 * rng.standard_normal(1)
        (u, info), (uf, _) = c.step(y), cf.step(y)
        assert info.qp_status == "Solved"
        assert np.max(np.abs(u - uf)) <= 1e-9
    np.testing.assert_allclose(d.qp.h[:2 * d.M], 1.5)


@pytest.mark.parametrize("sets, field", [({"y_soft": 0.0}, "y_soft"),
                                         ({"y_soft": 2.0}, "y_soft"),
                                         ({"y_horizon": 13}, "y_horizon"),
                                         ({"y_horizon": 0}, "y_horizon")])
def test_bad_output_row_settings_name_themselves(sets, field):
    with pytest.raises(DesignError) as e:
        build_design("amb_1dof", {**BAND, **sets})
    assert e.value.field == field


def test_a_lost_plant_still_gets_commands_inside_the_input_limits():
    """The cart-pole with |p| <= 0.3 m and a step to 0.29 m: at the band the cart may not
    move right to catch the pole leaning right (soft rows on 5 steps are myopic on a plant
    that is not minimum phase), so the pole falls.  The states then grow to 1e5 and the
    exact QP fails (Clarabel: PrimalInfeasible, or an answer beyond the input limits);
    the reference controller commands the shrunk unconstrained plan instead (status
    Fallback), inside the limits, as the C does after NOT_CONVERGED."""
    from conftest import CARTPOLE
    d = build_design(CARTPOLE, {"y_horizon": 5, "y_min": [-0.3, -0.1],
                                "y_max": [0.3, 0.1]})
    res = simulate(d.plant, ReferenceController(d), d.Ts, 1150,
                   reference=lambda t: np.array([0.29]))
    assert "Fallback" in res.qp_status
    # inside the limits as far as the controller checks them (the exact QP's accuracy)
    assert np.max(np.abs(res.u)) <= 20.0 + HARD_ROW_TOL * (1.0 + 20.0)
