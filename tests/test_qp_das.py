"""The dual active-set QP method (das): render, strict compile at every size (gcc and clang
bit for bit alike), the histories certification reads off the C, exact against the
reference QP solution, bad input, fixed cost, and the
certification of its iteration count."""
from __future__ import annotations

import dataclasses
import os
import shutil

import numpy as np
import pytest

from ofmpc_gen.certify.compare import compare, run_instances
from ofmpc_gen.certify.das_run import (ADD, EXCHANGE, NOTHING, REMOVE, DasResult, DasRun,
                                       step_of)
from ofmpc_gen.certify.das_schedule import certify_das
from ofmpc_gen.certify.instances import (QpProblem, exact_solutions, reference_problem,
                                         sample_instances)
from ofmpc_gen.codegen.qp import QpSolverSpec, Schedule, get_method
from ofmpc_gen.codegen.qp.das.model import NV_MAX, build_model
from ofmpc_gen.codegen.render import render_solver
from ofmpc_gen.errors import DesignError
from ofmpc_gen.toolchain.binding import build_solver

DAS = get_method("das")
OK, NOT_CONVERGED, BAD_INPUT = 0, 1, 2
#: Counts at or above the certified ones (generated/*/certificate.json: 20, 12).
K_CONE, K_1DOF = 20, 14


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("qp_das"))


@pytest.fixture(scope="module")
def cone_solvers(cone, workdir):
    out = {}
    for p in ("double", "float"):
        s = build_solver(cone.spec, os.path.join(workdir, "cone"), p, method=DAS, tunable=True)
        s.set_counts({"iterations": K_CONE})
        out[p] = s
    return out


@pytest.fixture(scope="module")
def cone_instances(cone):
    gs = sample_instances(cone, 300, seed=11)
    return gs, exact_solutions(cone, gs)


def _run(solver, gs):
    res = [solver.solve(g) for g in gs]
    return (np.array([r[0] for r in res]), np.array([r[1] for r in res]),
            np.array([r[2]["polished"] for r in res]))


def _odd_spec():
    """One-sided rows (no lower bounds), one pair of opposite rows, unequal row norms."""
    rng = np.random.default_rng(1)
    L = rng.standard_normal((6, 6))
    return QpSolverSpec(name="odd", H=L @ L.T + 0.5 * np.eye(6),
                        Ku=np.array([[1.0, 0.5], [-1.0, -0.5], [0.3, 1.0]]),
                        b_up=np.array([1.0, 2.0, 0.7]), b_lo=None, M=3)


# ----------------------------------------------------------------------------- rendering
def test_render_is_deterministic_and_the_digest_ignores_the_count(cone):
    a = render_solver(cone.spec, DAS, Schedule("das", {"iterations": 5}, {"iterations": 6}))
    b = render_solver(cone.spec, DAS, Schedule("das", {"iterations": 5}, {"iterations": 6}))
    assert sorted(a) == sorted(DAS.files("amb_cone") + ("amb_cone_config.h",))
    assert a == b and a["amb_cone_qp_das.inc"] == b["amb_cone_qp_das.inc"]
    other = render_solver(cone.spec, DAS, Schedule("das", {"iterations": 7}, {"iterations": 6}))
    assert other["amb_cone_qp.h"] != a["amb_cone_qp.h"]
    assert DAS.render(cone.spec, None) != DAS.render(cone.spec, DAS.default_schedule())
    assert "amb_cone_qp_das_solve" in a["amb_cone_qp.h"] and DAS.entry("amb_cone") == \
        "amb_cone_qp_das_solve"


def test_rows_pair_by_construction(cone, onedof):
    m = build_model(cone.spec)
    assert m.m == m.m2 == 8 * cone.spec.M and np.array_equal(m.A, np.kron(np.eye(2), cone.spec.Ku))
    one = build_model(onedof.spec)          # Ku = [1; -1], no lower rows: one two-sided row
    assert one.m == one.m2 == onedof.spec.M
    odd = build_model(_odd_spec())
    assert (odd.m, odd.m2) == (6, 3) and not np.all(odd.scale == 1.0)


def test_too_large_a_qp_is_refused():
    spec = reference_problem("amb_cone", M=9).spec
    assert spec.nv > NV_MAX
    with pytest.raises(DesignError, match="M"):
        DAS.check(spec)


# ----------------------------------------------------------------------------- compile
@pytest.mark.parametrize("M", list(range(1, 13)))
def test_strict_compile_every_size_of_the_single_axis(M, workdir):
    """gcc and clang, both precisions, -Werror with the strict set, M = 1..N (nu = 1); the
    fixed-count builds of both compilers equal the tunable host build certification runs
    (certify.das_run), bit for bit at every size."""
    p = reference_problem("amb_1dof", M=M)
    gs = np.vstack([np.zeros(p.spec.nv), sample_instances(p, 20, seed=M)])
    for cc in ("gcc", "clang"):
        if shutil.which(cc) is None:
            continue
        for prec in ("double", "float"):
            s = build_solver(p.spec, os.path.join(workdir, f"size{M}_{cc}"), prec, method=DAS,
                             cc=cc, counts={"iterations": M + 2})
            z, st, w = _run(s, gs)
            assert st[0] == OK and np.all(z[0] == 0.0)
            ref = DasRun(p.spec, prec, M + 2).solve(gs)
            assert np.array_equal(z, ref.z) and np.array_equal(st, ref.status), (cc, prec)


# ----------------------------------------------------------------------------- histories
@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_histories_read_off_the_c(cone, cone_solvers, cone_instances, precision):
    """DasRun (the tunable build with the working-set harness) answers as the fixed build
    does, and the history it reads step by step is one change per counted iteration: the
    changes first, then nothing; adds into free slots, removals of taken ones."""
    gs = np.vstack([cone_instances[0], np.full(cone.spec.nv, np.nan), np.full(cone.spec.nv, 1e30)])
    z, st, work = _run(cone_solvers[precision], gs)
    res = DasRun(cone.spec, precision, K_CONE).solve(gs, histories=True)
    assert np.array_equal(z, res.z)
    assert np.array_equal(st, res.status) and np.array_equal(work, res.work)
    changed = res.modes != NOTHING
    assert np.array_equal(work, changed.sum(axis=1))
    # the shortcut (instances re-run only while they still change) against the plain
    # reading: every instance solved with k = 1..K iterations
    run, free = DasRun(cone.spec, precision, K_CONE), build_model(cone.spec).m
    before = (np.full((len(gs), run.nsl), free), np.zeros((len(gs), run.nsl), int))
    for k in range(1, K_CONE + 1):
        after = run._run(np.asarray(gs, float), k)[3:]
        mode, row = step_of(before, after, free)
        assert np.array_equal(mode, res.modes[:, k - 1]), k
        assert np.array_equal(row, res.rows[:, k - 1]), k
        before = after
    assert np.all(changed == (np.arange(K_CONE)[None, :] < work[:, None]))
    assert {ADD, REMOVE} <= set(np.unique(res.modes[changed]))
    # the working set's size after each iteration from the history: never above the slots
    model = build_model(cone.spec)
    size = np.cumsum(np.where(res.modes == ADD, 1, np.where(res.modes == REMOVE, -1, 0)), 1)
    assert size.min() >= 0 and size.max() <= model.nsl
    added, slot = res.rows[res.modes == ADD], res.rows[np.isin(res.modes, (REMOVE, EXCHANGE))]
    assert added.min() >= 0 and added.max() < model.m
    assert slot.min() >= 0 and slot.max() < model.nsl


def test_one_sided_and_scaled_rows(workdir):
    spec = _odd_spec()
    prob = QpProblem(spec=spec, F=np.eye(spec.nv), x_box=np.ones(spec.nv))
    gs = 5.0 * np.random.default_rng(2).standard_normal((300, spec.nv))
    refs = exact_solutions(prob, gs)
    for prec, tol in (("double", 1e-9), ("float", 1e-3)):
        s = build_solver(spec, os.path.join(workdir, "odd"), prec, method=DAS,
                         counts={"iterations": 20})
        c = compare(s, prob, gs, refs)
        assert c.max_dz <= tol and c.max_violation <= 1e-9 and c.n_not_ok == 0, c
        z, st, _ = _run(s, gs)
        ref = DasRun(spec, prec, 20).solve(gs)       # the tunable build: the same answers
        assert np.array_equal(z, ref.z) and np.array_equal(st, ref.status)


def test_wide_refinement_of_an_ill_conditioned_float_build(workdir, monkeypatch):
    """dc_motor at M = 4 (cond(H) 1.2e3, limits 24 V): the float build refines in double-float.
    gcc and clang agree bit for bit (strict flags), and the refinement cuts the first-move
    error against the exact solution (against the same solver rendered without it)."""
    p = reference_problem(os.path.join(os.path.dirname(__file__), "plants", "dc_motor.py"),
                          M=4)
    model = build_model(p.spec)
    assert model.wide_refine
    gs = np.vstack([np.zeros(p.spec.nv), sample_instances(p, 400, seed=3),
                    np.full(p.spec.nv, np.nan)])
    for cc in ("gcc", "clang"):
        if shutil.which(cc) is None:
            continue
        s = build_solver(p.spec, os.path.join(workdir, f"wide_{cc}"), "float", method=DAS,
                         cc=cc, counts={"iterations": 12})
        z, st, _ = _run(s, gs)
        ref = DasRun(p.spec, "float", 12).solve(gs)
        assert np.array_equal(z, ref.z) and np.array_equal(st, ref.status), cc
    exact = np.array([r.z for r in exact_solutions(p, gs[1:-1])])
    import ofmpc_gen.codegen.qp.das as das_package
    monkeypatch.setattr(das_package, "build_model",
                        lambda spec: dataclasses.replace(build_model(spec), wide_refine=False))
    narrow = build_solver(p.spec, os.path.join(workdir, "narrow"), "float", method=DAS,
                          counts={"iterations": 12})
    zn, stn, _ = _run(narrow, gs[1:-1])
    assert not np.array_equal(zn, ref.z[1:-1])            # it is another build
    rn = DasResult(z=zn, status=stn, work=stn)
    s = p.spec.z_scale[0]                     # the QP measures volts in units of 32
    e_wide = np.abs(ref.z[1:-1, 0] - exact[:, 0]) * s
    e_narrow = np.abs(rn.z[:, 0] - exact[:, 0]) * s
    # measured [V]: 90th percentile 2.2e-4 against 4.9e-4; wrong with OK 0 against 3
    assert np.quantile(e_wide, 0.9) < 0.6 * np.quantile(e_narrow, 0.9)
    assert not np.any((e_wide > 1e-3) & (ref.status[1:-1] == 0))
    assert np.any((e_narrow > 1e-3) & (rn.status == 0))


# ----------------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("precision,tol", [("double", 1e-6), ("float", 1e-3)])
def test_matches_the_exact_reference(cone, cone_solvers, cone_instances, precision, tol):
    gs, refs = cone_instances
    c = compare(cone_solvers[precision], cone, gs, refs)
    assert c.max_du0 <= tol and c.max_violation <= 1e-9 and c.n_not_ok == 0, c
    if precision == "double":
        assert c.max_dz <= 1e-6


def test_single_axis_matches_the_exact_reference(onedof, workdir):
    gs = sample_instances(onedof, 300, seed=5)
    refs = exact_solutions(onedof, gs)
    for prec, tol in (("double", 1e-6), ("float", 1e-3)):
        s = build_solver(onedof.spec, os.path.join(workdir, "onedof"), prec, method=DAS,
                         counts={"iterations": K_1DOF})
        c = compare(s, onedof, gs, refs)
        assert c.max_du0 <= tol and c.max_violation <= 1e-9 and c.n_not_ok == 0, c


def test_info_measures_the_returned_z(cone, cone_solvers, cone_instances):
    """res_prim, res_dual, gap and the error bound are those of the returned z."""
    gs, refs = cone_instances
    for g, r in zip(gs[:100], refs[:100]):
        z, st, info = cone_solvers["double"].solve(g)
        assert st == OK and info["iterations"] == K_CONE and 0 <= info["polished"] <= K_CONE
        assert info["res_prim"] == 0.0 and info["res_dual"] <= 1e-6 * max(1.0, np.abs(g).max())
        assert np.linalg.norm(z - r.z) <= info["err_bound"] + 1e-9


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_bad_input(cone, cone_solvers, bad):
    g_ok = sample_instances(cone, 1, seed=9)[0]
    for s in cone_solvers.values():
        z_before, _, _ = s.solve(g_ok)
        g = g_ok.copy()
        g[3] = bad
        z, st, info = s.solve(g)
        assert st == BAD_INPUT and info["status"] == BAD_INPUT and np.all(z == 0.0)
        assert info["res_dual"] == 0.0 and info["gap"] == 0.0
        z_after, _, _ = s.solve(g_ok)
        assert np.array_equal(z_before, z_after)  # no state carried between calls


@pytest.mark.parametrize("scale", [1e8, 1e20, 1e36])
def test_extreme_g_gives_a_feasible_finite_output(cone, cone_solvers, scale):
    G, h = cone.spec.G(), cone.spec.h()
    g = scale * np.random.default_rng(2).standard_normal(cone.spec.nv)
    for s in cone_solvers.values():
        z, st, _ = s.solve(g)
        assert st in (OK, NOT_CONVERGED)
        assert np.all(np.isfinite(z)) and np.max(G @ z - h) <= 1e-9


def test_too_few_iterations_are_flagged_and_feasible(cone, cone_instances, workdir):
    gs, refs = cone_instances
    for prec, tol in (("double", 1e-6), ("float", 1e-3)):
        s = build_solver(cone.spec, os.path.join(workdir, "short"), prec, method=DAS,
                         counts={"iterations": 3})
        e = run_instances(s, cone, gs, refs)
        assert np.all(e.viol <= 1e-9)
        assert np.any(e.not_ok) and not np.any(e.not_ok & (e.du0 <= tol) & (e.step < 3))
        assert not np.any(~e.not_ok & (e.du0 > tol))   # a wrong answer is never OK


# ----------------------------------------------------------------------------- certification
def test_an_optimal_working_set_is_kept(cone, cone_solvers, cone_instances, workdir):
    """The scan's premise: at any K >= the working-set changes w of an instance the result
    is that of K = 60; and the tunable build equals the shipped one (-D..._ITERATIONS)."""
    gs = cone_instances[0]
    s = cone_solvers["double"]
    s.set_counts({"iterations": 60})
    z60, st60, w = _run(s, gs)
    assert w.max() < 60
    for k in (8, 12, 17):
        s.set_counts({"iterations": k})
        zk, stk, _ = _run(s, gs)
        done = w <= k
        assert np.array_equal(zk[done], z60[done]) and np.array_equal(stk[done], st60[done])
    fixed = build_solver(cone.spec, os.path.join(workdir, "fixed"), "double", method=DAS,
                         counts={"iterations": 17})
    s.set_counts({"iterations": 17})
    assert np.array_equal(_run(fixed, gs)[0], _run(s, gs)[0])
    s.set_counts({"iterations": K_CONE})


def test_certify_picks_the_smallest_count_with_every_larger_one_passing(onedof, workdir):
    gs = sample_instances(onedof, 200, seed=8)
    refs = exact_solutions(onedof, gs)
    cert = certify_das(onedof, gs, refs, workdir=os.path.join(workdir, "cert"))
    k = cert.iterations
    assert k is not None and 1 <= k <= cert.max_work
    assert [c.iterations for c in cert.scan if c.iterations >= k] == [k, k + 1, k + 2]
    assert all(c.passes(1e-6, 1e-9) for c in cert.scan if c.iterations >= k)
    assert all(not c.passes(1e-6, 1e-9) for c in cert.scan if c.iterations < k)
    if k > 1:
        s = build_solver(onedof.spec, os.path.join(workdir, "cert1"), "double", method=DAS,
                         counts={"iterations": k - 1})
        assert not compare(s, onedof, gs, refs).passes(1e-6, 1e-9)
    # a first run too short for some instance is repeated at twice the count
    again = certify_das(onedof, gs, refs, workdir=os.path.join(workdir, "cert2"), k_max=3)
    assert again.iterations == k and again.max_work == cert.max_work
    assert certify_das(onedof, gs, refs, workdir=os.path.join(workdir, "cert3"), k_max=3,
                       k_cap=3).iterations is None


# ----------------------------------------------------------------------------- fixed cost
def test_instruction_count_does_not_depend_on_the_data(cone, cone_instances, workdir):
    """callgrind: every solve (unconstrained, active, degenerate, bad input) executes the
    same instructions to within 1 % (-O2, double and float)."""
    from ofmpc_gen.bench.harness import compile_program, run_callgrind
    if shutil.which("valgrind") is None or not os.path.isfile("/usr/include/valgrind/callgrind.h"):
        pytest.skip("valgrind (callgrind.h) not installed")
    from ofmpc_gen.codegen.writer import write_tree
    src = write_tree(os.path.join(workdir, "cg_src"), render_solver(cone.spec, DAS, Schedule(
        "das", {"iterations": 17}, {"iterations": 17})))
    adapter = os.path.join(workdir, "cg_adapter.c")
    with open(adapter, "w", encoding="utf-8") as fh:
        fh.write('#include "amb_cone_qp.h"\nstatic amb_cone_qp_work ws;\n'
                 'static amb_cone_qp_info info;\nstatic amb_cone_real g[AMB_CONE_QP_NV], '
                 'z[AMB_CONE_QP_NV];\nint bench_init(void) { return 0; }\n'
                 'void bench_prepare(int i, const double *in) { int k; (void)i;\n'
                 '  for (k = 0; k < AMB_CONE_QP_NV; k++) g[k] = (amb_cone_real)in[k]; }\n'
                 'int bench_solve(void) { return amb_cone_qp_das_solve(&ws, g, z, &info); }\n'
                 'void bench_result(int i, double *out) { int k; (void)i;\n'
                 '  for (k = 0; k < AMB_CONE_QP_NV; k++) out[k] = (double)z[k]; }\n')
    gs = np.vstack([np.zeros(cone.spec.nv), cone_instances[0][:40],
                    np.full(cone.spec.nv, np.nan)])
    for defs in ([], ["AMB_CONE_USE_FLOAT"]):
        prog = compile_program("cg" + "".join(defs), os.path.join(workdir, "cg"),
                               [adapter] + [p for p in src if p.endswith(".c")], cone.spec.nv,
                               includes=[os.path.dirname(src[0])], defines=defs, flags=("-O2",))
        ir = run_callgrind(prog, gs, os.path.join(workdir, "cg"))
        assert (ir.max() - ir.min()) / np.median(ir) < 0.01, (defs, ir.min(), ir.max())


def test_cost_models_match_the_cortex_m4f(cone, tmp_path):
    """Both cost models (what generate compares) against QEMU counts of the M4F build."""
    from ofmpc_gen.bench.qp_cost import measure
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        pytest.skip("arm-none-eabi-gcc / qemu-system-arm not installed")
    gs = sample_instances(cone, 4, seed=3)
    das = measure(cone.spec, "das", [(17, 0)], gs, str(tmp_path / "das"))[(17, 0)]
    ipm = measure(cone.spec, "ipm", [(4, 4)], gs, str(tmp_path / "ipm"))[(4, 4)]
    assert (das[2] - das[1]) / das[0] < 0.01                    # fixed work on the target too
    assert abs(DAS.cost(cone.spec, {"iterations": 17}) / das[0] - 1) < 0.05, das
    assert abs(get_method("ipm").cost(cone.spec, {"iterations": 4, "polish_steps": 4})
               / ipm[0] - 1) < 0.05, ipm


def test_batch_loop_equals_one_call_per_instance(cone, cone_solvers, cone_instances, workdir):
    """solve_many (the C loop certification uses) gives what solve gives, for both methods."""
    gs = np.vstack([cone_instances[0][:60], np.full(cone.spec.nv, np.nan)])
    ipm = build_solver(cone.spec, os.path.join(workdir, "batch_ipm"), "float", method=get_method("ipm"))
    for s in (cone_solvers["double"], cone_solvers["float"], ipm):
        assert s._batch is not None
        z, st, pol = s.solve_many(gs)
        z1, st1, pol1 = _run(s, gs)
        assert np.array_equal(z, z1) and np.array_equal(st, st1) and np.array_equal(pol, pol1)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_compact_build_returns_the_same_bits(cone, cone_solvers, cone_instances, workdir,
                                                 precision):
    """-D<NAME>_QP_COMPACT keeps the loops rolled: the same operations in the same order, so
    z, status and info are bit for bit those of the certified (unrolled) build."""
    gs = cone_instances[0]
    compact = build_solver(cone.spec, os.path.join(workdir, "compact"), precision, method=DAS,
                           tunable=True, defines=[f"{cone.spec.name.upper()}_QP_COMPACT"])
    compact.set_counts({"iterations": K_CONE})
    z0, s0, w0 = _run(cone_solvers[precision], gs)
    z1, s1, w1 = _run(compact, gs)
    assert np.array_equal(z0.view(np.uint64), z1.view(np.uint64))
    assert np.array_equal(s0, s1) and np.array_equal(w0, w1)
