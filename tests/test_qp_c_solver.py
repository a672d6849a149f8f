"""Generated fixed-iteration QP solver: render, strict compile, run against the exact reference.

Tiers: rendered text (deterministic) -> compiles warning-free in both precisions
(gcc, and clang when installed) -> runs and matches Clarabel + active-set polish.
"""
from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest

from ofmpc_gen.toolchain.compile import STRICT_FLAGS
from ofmpc_gen.certify.compare import compare
from ofmpc_gen.certify.instances import exact_solutions, reference_problem, sample_instances
from ofmpc_gen.codegen.literals import c_literal
from ofmpc_gen.codegen.qp import QpSolverSpec, get_method
from ofmpc_gen.codegen.render import render_solver
from ofmpc_gen.errors import DesignError
from ofmpc_gen.toolchain.binding import build_solver

IPM = get_method("ipm")

OK, NOT_CONVERGED, BAD_INPUT = 0, 1, 2


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("qp_c"))


@pytest.fixture(scope="module")
def cone_double(cone, workdir):
    return build_solver(cone.spec, os.path.join(workdir, "cone"), "double", method=IPM)


@pytest.fixture(scope="module")
def cone_float(cone, workdir):
    return build_solver(cone.spec, os.path.join(workdir, "cone"), "float", method=IPM)


@pytest.fixture(scope="module")
def cone_instances(cone):
    gs = sample_instances(cone, 300, seed=11)
    return gs, exact_solutions(cone, gs)


# ----------------------------------------------------------------------------- rendering
def test_render_is_deterministic(cone):
    a = render_solver(cone.spec, IPM)
    b = render_solver(QpSolverSpec(**{f: getattr(cone.spec, f) for f in (
        "name", "H", "Ku", "b_up", "b_lo", "M")}), IPM)
    assert sorted(a) == sorted(IPM.files("amb_cone") + ("amb_cone_config.h",))
    assert {k: v.encode() for k, v in a.items()} == {k: v.encode() for k, v in b.items()}


def test_render_changes_with_data(cone):
    spec = cone.spec
    other = QpSolverSpec(name=spec.name, H=spec.H * (1 + 1e-15), Ku=spec.Ku, b_up=spec.b_up,
                         b_lo=spec.b_lo, M=spec.M)
    assert render_solver(other, IPM)["amb_cone_qp.c"] != render_solver(spec, IPM)["amb_cone_qp.c"]


def test_constants_printed_round_trip_exact(cone):
    rng = np.random.default_rng(0)
    for x in list(rng.standard_normal(200) * 10.0 ** rng.integers(-300, 300, 200)) + \
            [0.0, -0.0, 1.0, 5e-324, 1.7976931348623157e308, 0.1]:
        assert float(c_literal(x)) == x
    with pytest.raises(DesignError):
        c_literal(float("inf"))
    text = render_solver(cone.spec, IPM)["amb_cone_qp.c"]
    assert c_literal(cone.spec.H[0, 1]) in text


def test_exported_symbols_prefixed_and_no_libcalls(cone_double):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm not installed")
    out = subprocess.run([nm, "-D", "--defined-only", cone_double.lib._name],
                         capture_output=True, text=True, check=True).stdout
    syms = [ln.split()[-1] for ln in out.splitlines() if " T " in ln]
    assert syms and all(s.startswith("amb_cone_qp_") for s in syms), syms
    undef = subprocess.run([nm, "-D", "--undefined-only", cone_double.lib._name],
                           capture_output=True, text=True, check=True).stdout
    calls = {ln.split()[-1].split("@")[0] for ln in undef.splitlines() if ln.strip()}
    allowed = {"sqrt", "sqrtf", "memcpy", "memset", "__cxa_finalize", "_ITM_registerTMCloneTable",
               "_ITM_deregisterTMCloneTable", "__gmon_start__"}
    assert calls <= allowed, calls - allowed


# ----------------------------------------------------------------------------- compile
@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_strict_compile(onedof, workdir, cc, precision):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed")
    s = build_solver(onedof.spec, os.path.join(workdir, "strict_" + cc), precision,
                     method=IPM, cc=cc)
    z, st, _ = s.solve(np.zeros(onedof.spec.nv))
    assert st == OK and np.all(z == 0.0)
    assert "-Werror" in STRICT_FLAGS and "-Wconversion" in STRICT_FLAGS


# ----------------------------------------------------------------------------- accuracy
def test_double_matches_exact_reference(cone, cone_double, cone_instances):
    gs, refs = cone_instances
    c = compare(cone_double, cone, gs, refs)
    assert c.max_du0 <= 1e-6, c
    assert c.max_dz <= 1e-6, c
    assert c.max_violation <= 1e-9, c
    assert c.n_not_ok == 0


def test_single_axis_double_and_float(onedof, workdir):
    gs = sample_instances(onedof, 200, seed=5)
    refs = exact_solutions(onedof, gs)
    for prec, tol in (("double", 1e-6), ("float", 1e-3)):
        s = build_solver(onedof.spec, os.path.join(workdir, "onedof"), prec, method=IPM)
        c = compare(s, onedof, gs, refs)
        assert c.max_du0 <= tol and c.max_violation <= 1e-9, c


def test_float_matches_exact_reference(cone, cone_float, cone_instances):
    gs, refs = cone_instances
    c = compare(cone_float, cone, gs, refs)
    assert c.max_du0 <= 1e-3, c
    assert c.max_violation <= 1e-9, c


def test_instances_exercise_constraints(cone, cone_instances):
    gs, refs = cone_instances
    G, h = cone.spec.G(), cone.spec.h()
    active = [int(np.sum(r.active)) for r in refs]
    assert np.mean([a > 0 for a in active]) > 0.5
    # degenerate: a tight row with zero multiplier, or more tight rows than rank
    degenerate = 0
    for r in refs:
        tight = h - G @ r.z <= 1e-9
        if np.any(tight & (r.lam <= 1e-12)) or \
                (tight.any() and np.linalg.matrix_rank(G[tight]) < tight.sum()):
            degenerate += 1
    assert degenerate >= 30


def test_output_feasible_even_when_not_converged(cone, workdir):
    rng = np.random.default_rng(3)
    gs = np.vstack([sample_instances(cone, 100, seed=4), 1e3 * rng.standard_normal((20, 10))])
    G, h = cone.spec.G(), cone.spec.h()
    for prec in ("double", "float"):
        s = build_solver(cone.spec, os.path.join(workdir, "short"), prec, method=IPM, counts={"iterations": 1},
                         polish=False)
        statuses = []
        for g in gs:
            z, st, info = s.solve(g)
            assert np.all(np.isfinite(z))
            assert np.max(G @ z - h) <= 1e-9
            assert info["res_prim"] == 0.0 and info["iterations"] == 1
            statuses.append(st)
        assert NOT_CONVERGED in statuses and set(statuses) <= {OK, NOT_CONVERGED}


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_bad_input(cone, cone_double, cone_float, bad):
    G, h = cone.spec.G(), cone.spec.h()
    g_ok = sample_instances(cone, 1, seed=9)[0]
    for s in (cone_double, cone_float):
        z_before, _, _ = s.solve(g_ok)
        g = g_ok.copy()
        g[3] = bad
        z, st, info = s.solve(g)
        assert st == BAD_INPUT and info["status"] == BAD_INPUT
        assert np.all(np.isfinite(z)) and np.max(G @ z - h) <= 0.0
        z_after, _, _ = s.solve(g_ok)
        assert np.array_equal(z_before, z_after)  # no state carried between calls


def test_solver_is_deterministic(cone, cone_double, cone_instances):
    gs, _ = cone_instances
    for g in gs[:20]:
        a, _, ia = cone_double.solve(g)
        b, _, ib = cone_double.solve(g)
        assert np.array_equal(a, b) and ia == ib


def test_polish_off_still_converges_in_double(cone, workdir, cone_instances):
    """Without the polish the interior point alone needs many more iterations."""
    gs, refs = cone_instances
    s = build_solver(cone.spec, os.path.join(workdir, "nopolish"), "double", method=IPM, counts={"iterations": 30},
                     polish=False)
    c = compare(s, cone, gs, refs, polish=False)
    assert c.n_polished == 0 and c.max_violation <= 1e-9
    assert c.max_du0 <= 1e-3, c


def test_spec_validation(cone):
    spec = cone.spec
    with pytest.raises(DesignError, match="name"):
        QpSolverSpec(name="amb-cone", H=spec.H, Ku=spec.Ku, b_up=spec.b_up, b_lo=spec.b_lo,
                     M=spec.M)
    with pytest.raises(DesignError, match="i0"):
        QpSolverSpec(name="x", H=spec.H, Ku=spec.Ku, b_up=spec.b_up - 6.0, b_lo=spec.b_lo,
                     M=spec.M)
    with pytest.raises(DesignError, match="H"):
        QpSolverSpec(name="x", H=-spec.H, Ku=spec.Ku, b_up=spec.b_up, b_lo=spec.b_lo,
                     M=spec.M)


def test_certify_picks_smallest_passing_count(onedof, workdir):
    from ofmpc_gen.certify.schedules import certify, certify_schedule
    gs = sample_instances(onedof, 150, seed=8)
    refs = exact_solutions(onedof, gs)
    cert = certify(onedof, gs=gs, refs=refs, iterations=range(1, 8), workdir=workdir)
    c = cert.certified
    assert cert.iterations is not None and c is not None
    assert c.max_du0 <= 1e-6 and c.max_violation <= 1e-9
    # every count scanned before the certified one failed, the certified one and the
    # next two passed
    for s in cert.scan:
        if s.iterations < cert.iterations:
            assert not s.passes(1e-6, 1e-9)
    assert [s.passes(1e-6, 1e-9) for s in cert.scan[-3:]] == [True] * 3
    sched = certify_schedule(onedof, gs=gs, refs=refs, steps=(2, 3, 4, 5),
                             iterations=range(1, 6), workdir=workdir)
    assert sched.iterations is not None and sched.polish_steps in (3, 4, 5)
    assert sched.certified.max_du0 <= 1e-6


@pytest.mark.parametrize("scale", [1e8, 1e20, 1e36])
def test_extreme_g_gives_feasible_finite_output(cone, cone_double, cone_float, scale):
    """Far outside the certified data range the solver may not converge, but it says
    so and still returns a finite, feasible z."""
    G, h = cone.spec.G(), cone.spec.h()
    g = scale * np.random.default_rng(2).standard_normal(cone.spec.nv)
    for s in (cone_double, cone_float):
        z, st, info = s.solve(g)
        assert st in (OK, NOT_CONVERGED)
        assert np.all(np.isfinite(z)) and np.max(G @ z - h) <= 1e-9


# ----------------------------------------------------------------------------- polish and kernels
DATA = os.path.join(os.path.dirname(__file__), "data")
ROOT_GEN = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "generated")


def test_polish_does_not_cycle_at_a_degenerate_vertex(workdir):
    """A certification instance of amb_cone M = 5 whose solution is a degenerate vertex
    (24 active rows of rank 21): the full primal-dual active-set update once cycled through
    4 sets there (no candidate accepted in 30 steps, 5.8e-3 A off at k = 9); the single-drop
    steps after PDAS_FULL_STEPS break such a cycle, and the solver must solve the vertex
    exactly at k = 5 and 9.  (Whether the full-step update alone cycles on it depends on the
    last bits of the solver's constants; with today's, rendered from the checked-in
    design.json, it does not, so that is not asserted.)"""
    import json
    from ofmpc_gen.certify.instances import problem_from_design
    from ofmpc_gen.design.record import load_record
    m5 = problem_from_design(load_record(os.path.join(ROOT_GEN, "amb_cone_m5")))
    with open(os.path.join(DATA, "degenerate_vertex_amb_cone_m5.json"), encoding="utf-8") as fh:
        g = np.array(json.load(fh))
    ref = exact_solutions(m5, g[None, :])[0]
    G, h = m5.spec.G(), m5.spec.h()
    act = np.abs(G @ ref.z - h) < 1e-9
    assert act.sum() > np.linalg.matrix_rank(G[act])  # degenerate: dependent active rows
    fixed = build_solver(m5.spec, os.path.join(workdir, "m5"), "double", method=IPM, tunable=True)
    for k in (5, 9):
        fixed.set_schedule(k, 10)
        z, st, info = fixed.solve(g)
        assert info["polished"] > 0 and st == OK
        assert np.max(np.abs(z - ref.z)) <= 1e-9


@pytest.mark.parametrize("M", [2, 5])
def test_unrolled_and_block_kernels_agree(M, workdir, tmp_path):
    """Both Newton-matrix kernels (<NAME>_QP_UNROLL 1 / 0) give the same solutions."""
    p = reference_problem("amb_cone", M=M)
    gs = sample_instances(p, 200, seed=4)
    up = p.spec.name.upper()
    a = build_solver(p.spec, str(tmp_path), "double", method=IPM, defines=[f"{up}_QP_UNROLL=1"])
    b = build_solver(p.spec, str(tmp_path), "double", method=IPM, defines=[f"{up}_QP_UNROLL=0"])
    for g in gs:
        za, sa, _ = a.solve(g)
        zb, sb, _ = b.solve(g)
        assert np.max(np.abs(za - zb)) <= 1e-9 and sa == sb


def test_schedule_grid_prefix_property(onedof, workdir):
    """ScheduleGrid's merge equals a real run with fewer polish steps (its premise)."""
    from ofmpc_gen.certify.compare import run_instances
    from ofmpc_gen.certify.schedules import ScheduleGrid
    gs = sample_instances(onedof, 120, seed=21)
    refs = exact_solutions(onedof, gs)
    grid = ScheduleGrid(onedof, gs, refs, "double", os.path.join(workdir, "grid"), 6)
    for k, s in ((1, 1), (1, 3), (2, 2)):
        merged = grid.comparison(k, s)
        grid.solver.set_schedule(k, s)
        direct = run_instances(grid.solver, onedof, gs, refs).comparison("double", k, True, s)
        assert merged.max_du0 == direct.max_du0 and merged.n_polished == direct.n_polished
