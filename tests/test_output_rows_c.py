"""Output constraints in C (``y_min`` / ``y_max``): soft rows of the das solver whose bounds
are the band less the free response yfree, a run-time argument (ofmpc_gen/codegen/qp/spec.py,
templates/qp_das.c: SOFT in S's diagonal, NSL = NV + N_OUT slots).

Checked: the generator's QP is the design's for every theta, the compiled solver against
the exact soft QP in both precisions, the defined status for a non-finite yfree, a
generated, certified and verified folder, strict compiles at every M for one input, and
what is refused.
"""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from ofmpc_gen.certify.certificate import fixed_schedule
from ofmpc_gen.certify.instances import exact_of, problem_from_design, sample_instances
from ofmpc_gen.certify.instances import violations
from ofmpc_gen.certify.region import region_instances
from ofmpc_gen.codegen.qp import get_method, spec_from_record
from ofmpc_gen.codegen.writer import write_tree
from ofmpc_gen.design.build import build_design
from ofmpc_gen.errors import DesignError
from ofmpc_gen.pipeline import render_all
from ofmpc_gen.toolchain.binding import build_solver
from ofmpc_gen.toolchain.build import build_controller

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BAND = {"y_min": -2e-4, "y_max": 2e-4}
TOL = {"double": 1e-6, "float": 1e-3}


@pytest.mark.parametrize("plant, sets", [("amb_1dof", BAND),
                                         ("amb_1dof", {**BAND, "du_max": 0.3, "y_horizon": 4}),
                                         ("amb_cone", {**BAND, "y_horizon": 2})])
def test_the_generated_qp_is_the_designs_for_every_theta(plant, sets):
    d = build_design(plant, sets)
    spec = spec_from_record(d)
    assert np.array_equal(spec.G(), d.qp.G) and np.array_equal(spec.h(), d.qp.h)
    np.testing.assert_array_equal(spec.soft(), d.qp.soft_rows)
    F = d.qp.free_response_map(d.model.ny)
    rng = np.random.default_rng(2)
    nu = d.model.nu
    for _ in range(20):
        theta = rng.standard_normal(d.qp.E.shape[1])
        s = np.concatenate([theta[-nu:] if spec.has_rate else np.zeros(0), F @ theta])
        np.testing.assert_allclose(spec.h(s), d.qp.rhs(theta), rtol=0, atol=1e-15)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_solver_matches_the_exact_soft_qp(precision, tmp_path):
    """Region draws and stress instances (states three times the band included, where the
    rows cannot be met and the inputs saturate): the first move within the certificate's
    tolerance of the soft QP's exact minimiser, the input rows met exactly."""
    d = build_design("amb_1dof", BAND)
    problem = problem_from_design(d)
    spec = problem.spec
    ps = np.vstack([region_instances(d, 300, 5).g, sample_instances(problem, 300, 5)])
    lib = build_solver(spec, str(tmp_path), precision, method=get_method("das"),
                       counts={"iterations": 30})
    zs, st, _ = lib.solve_many(ps)
    ref = np.array([exact_of(spec, p).z for p in ps])
    du0 = np.max(np.abs(zs[:, :spec.nu] - ref[:, :spec.nu]), axis=1)
    assert du0.max() <= TOL[precision], du0.max()
    assert np.mean(st == 0) >= 0.99
    assert np.max(violations(spec, zs, ps)) == 0.0
    # the rows mattered: some output row is beyond its band at the exact answer
    G, soft = spec.G(), spec.soft() > 0
    assert sum(np.any((G @ z - spec.rhs(p))[soft] > 1e-9) for z, p in zip(ref, ps)) > 30


def test_a_non_finite_free_response_is_bad_input_and_the_move_stays_feasible(tmp_path):
    d = build_design("amb_1dof", BAND)
    spec = spec_from_record(d)
    lib = build_solver(spec, str(tmp_path), "double", method=get_method("das"),
                       counts={"iterations": 30})
    p = np.concatenate([d.qp.F.T @ np.array([1e-4, 0.0]), np.zeros(spec.n_out)])
    for bad in (np.nan, np.inf):
        q = p.copy()
        q[spec.nv + 3] = bad
        z, status, _ = lib.solve(q)
        assert status == 2 and np.all(np.isfinite(z))
        assert violations(spec, z, np.where(np.isfinite(q), q, 0.0))[0] == 0.0


def test_generate_certifies_and_verify_passes(tmp_path):
    out = str(tmp_path / "band")
    cmd = [sys.executable, os.path.join(ROOT, "cli.py")]
    gen = subprocess.run(cmd + ["generate", "amb_1dof", "--set", "y_min=-2e-4", "--set",
                                "y_max=2e-4", "--out", out], capture_output=True, text=True)
    assert gen.returncode == 0, gen.stderr
    assert "float:" in gen.stdout and "method das" in gen.stdout
    header = open(os.path.join(out, "amb_1dof.h")).read()
    assert "output limits y_min <= y_k <= y_max" in header
    qp_h = open(os.path.join(out, "amb_1dof_qp.h")).read()
    assert "#define AMB_1DOF_QP_N_OUT 12" in qp_h and "yfree[]" in qp_h
    ver = subprocess.run(cmd + ["verify", out], capture_output=True, text=True)
    assert ver.returncode == 0, ver.stdout + ver.stderr
    assert ver.stdout.count(": ok") == 3, ver.stdout


@pytest.mark.parametrize("M", list(range(1, 13)))
def test_output_rows_compile_strictly_at_every_M_for_one_input(M, tmp_path):
    sets = {**BAND, "M": M, **({"du_max": 0.3} if M % 3 == 0 else {}),
            **({"y_horizon": 1} if M == 12 else {})}
    d = build_design("amb_1dof", sets)
    out = str(tmp_path / f"m{M}")
    write_tree(out, render_all(d, fixed_schedule(d, 4, method="das")))
    for prec in ("double", "float"):
        build_controller(out, prec, example=False)
    shutil.rmtree(os.path.join(out, "build"))


def test_the_interior_point_refuses_output_rows():
    with pytest.raises(DesignError) as e:
        get_method("ipm").check(spec_from_record(build_design("amb_1dof", BAND)))
    assert e.value.field == "y_max"
