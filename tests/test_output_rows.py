"""Output constraints (y_min / y_max) of the Python design: rows of their own in the QP,
relaxed by the least uniform violation when the state makes them impossible."""
import collections

import numpy as np

from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.record import DesignRecord
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.sim.simulate import simulate

BAND = {"y_max": 1e-4, "y_min": -1e-4, "N": 12, "M": 4}


def test_the_output_rows_are_marked_and_survive_design_json():
    d = build_design("amb_1dof", BAND)
    a, b = d.qp.y_rows
    assert (a, b) == (2 * d.M, 2 * d.M + 2 * d.N)     # after the input rows: 2 per output step
    assert DesignRecord.from_json(d.to_json()).qp.y_rows == (a, b)
    assert build_design("amb_1dof").qp.y_rows == (0, 0)


def test_a_rotor_outside_the_band_is_brought_back_not_dropped():
    """Starting at 3e-4 m with |y| <= 1e-4 m asked, no input can meet the rows at once: the
    hard QP is infeasible (before: the controller applied its garbage, u ~ 1e-13 A, and the
    rotor fell to 1 m).  Relaxed, the rotor comes back and then stays inside the band."""
    d = build_design("amb_1dof", BAND)
    res = simulate(d.plant, ReferenceController(d), d.Ts, 300, x0=np.array([3e-4, 0.0]))
    count = collections.Counter(res.qp_status)
    assert count["OutputRowsRelaxed"] > 0 and set(count) <= {"Solved", "OutputRowsRelaxed"}
    assert np.max(np.abs(res.y)) <= 3.01e-4
    assert np.max(np.abs(res.y[-100:])) <= 1e-4
    last = max(i for i, s in enumerate(res.qp_status) if s == "OutputRowsRelaxed")
    assert np.max(np.abs(res.y[last + 10:])) <= 1e-4 + 1e-7    # hard again once feasible


def test_the_relaxation_is_not_used_where_the_rows_can_be_met():
    d = build_design("amb_1dof", BAND)
    c = ReferenceController(d)
    rng = np.random.default_rng(1)
    for _ in range(50):
        _, info = c.step(2e-5 * rng.standard_normal(1))
        assert info.qp_status == "Solved"
