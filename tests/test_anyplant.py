"""Any plant (issue 13): non-bearing user plants with controlled outputs, input limits and a
nonzero operating point design, generate, build, verify and simulate with the compiled C."""
import os
import shutil

import numpy as np
import pytest

from conftest import CARTPOLE, MAGLEV, SERVO
from ofmpc_gen.certify.certificate import fixed_schedule
from ofmpc_gen.codegen.writer import write_tree
from ofmpc_gen.design import build_design
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.pipeline import generate, render_all
from ofmpc_gen.sim.scenarios import run
from ofmpc_gen.toolchain.build import build_controller


def test_two_outputs_one_input_controls_the_chosen_output():
    d = build_design(CARTPOLE)
    assert d.targets.Hsel.tolist() == [[1.0, 0.0]]          # p controlled, theta measured
    assert d.model.ny == 2 and d.model.nu == 1 and d.pd is None
    xt, ut = d.targets(np.zeros(d.aug.nd_const), np.array([0.3]))
    assert np.isclose((d.model.C @ xt)[0], 0.3) and abs(ut[0]) < 1e-12


def test_fewer_controlled_outputs_than_inputs_take_the_least_effort_targets():
    d = build_design("amb_cone", {"controlled": ["z", "x1", "y1"]})
    m = d.model
    nx, nu = m.nx, m.nu
    Mt = np.block([[m.A - np.eye(nx), m.B], [d.targets.Hsel @ m.C, np.zeros((3, nu))]])
    rhs = np.block([[-d.aug.Bd, np.zeros((nx, 3))], [-d.targets.Hsel @ d.aug.Cd, np.eye(3)]])
    assert np.allclose(Mt @ d.targets.T, rhs, atol=1e-8 * np.abs(rhs).max())


def test_operating_point_input_is_commanded_around_u0():
    d = build_design(MAGLEV)
    u0 = d.info.u0
    assert u0[0] > 0.5
    u, info = ReferenceController(d).step(d.info.y0.copy())
    assert np.allclose(u, u0, rtol=0, atol=1e-12) and np.allclose(info.z, 0.0, atol=1e-12)


@pytest.mark.parametrize("plant", [SERVO, MAGLEV, CARTPOLE])
def test_generic_scenario_is_offset_free_within_limits(plant):
    res = run(plant, {}, None, quick=True)
    assert all(c.holds for c in res.claims), [(c.statement, c.ours) for c in res.claims]


def test_two_output_one_input_plant_generates_builds_verifies_and_simulates_in_c(tmp_path):
    from ofmpc_gen.certify.verify import verify
    out = str(tmp_path / "servo2")
    _, cert = generate(SERVO, {}, out)
    assert cert.data["double"]["max_du0"] <= 1e-6
    for prec in ("double", "float"):
        build_controller(out, prec)
    rep = verify(out, n=2000)
    assert rep["ok"], rep
    res = run(SERVO, {}, out, quick=True)
    assert res.metrics["c_controller_cases"] == 1 and all(c.holds for c in res.claims)


def test_the_c_commands_u0_plus_du_for_a_nonzero_operating_point(tmp_path):
    from ofmpc_gen.toolchain.binding import CController
    d = build_design(MAGLEV)
    out = str(tmp_path / "maglev")
    write_tree(out, render_all(d, fixed_schedule(d, 8, method="ipm")))
    build_controller(out, "double", example=False)
    c, ref = CController(out), ReferenceController(d)
    rng = np.random.default_rng(2)
    for _ in range(40):
        y = d.info.y0 + rng.normal(scale=2e-4, size=1)
        uc, _ = c.step(y)
        ur, _ = ref.step(y)
        assert abs(uc[0] - ur[0]) <= 1e-6
        assert 0.0 <= uc[0] <= 3.0


@pytest.mark.parametrize("M", list(range(1, 13)))
def test_single_input_compiles_strictly_at_every_number_of_moves(M, tmp_path):
    d = build_design("amb_1dof", {"M": M})
    out = str(tmp_path / f"m{M}")
    write_tree(out, render_all(d, fixed_schedule(d, 4, method="ipm")))
    for prec in ("double", "float"):
        build_controller(out, prec, example=False)
    shutil.rmtree(os.path.join(out, "build"))


def test_the_example_starts_at_the_operating_point_and_prints_the_plants_units(tmp_path):
    """thermal2 (y0 = 20 K, u0 = 4 W): the example program starts next to the operating
    point, settles back to it and prints K and W (it printed um and A, and started at 0)."""
    import subprocess
    from conftest import THERMAL
    d = build_design(THERMAL)
    out = str(tmp_path / "thermal2")
    write_tree(out, render_all(d, fixed_schedule(d, 8, method="das")))
    b = build_controller(out, "double")
    run = subprocess.run([b.example], capture_output=True, text=True, timeout=60)
    lines = run.stdout.strip().splitlines()
    assert run.returncode == 0 and " K " in lines[0] and " W " in lines[0]
    assert float(lines[0].split("y0 =")[1].split("K")[0]) == pytest.approx(24.0, abs=0.5)
    assert float(lines[-1].split("=")[1].split("K")[0]) == pytest.approx(20.0, abs=0.01)
