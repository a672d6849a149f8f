"""Rate limits in C (``du_max``): the das solver's rows |u_k - u_{k-1}| <= du_max with
u_{-1} = u_prev, a run-time argument (ofmpc_gen/codegen/qp/spec.py, templates/qp_das.c).

Checked: the generator's QP is the design's (h(theta) for every u_prev), the compiled
solver against the exact reference on instances [g; u_prev] (saturated u_prev included) in
both precisions, the defined statuses for a non-finite or out-of-range u_prev, the C
controller against its Python statement with the solver cut to one iteration (the rate-
aware fallback), a generated, certified and verified folder whose closed loop hits the
limit, strict compiles at every M for one input, and the refusals that remain.
"""
import os
import shutil

import numpy as np
import pytest

from conftest import CARTPOLE

from ofmpc_gen.certify.instances import (exact_of, problem_from_design, sample_instances,
                                         violations)
from ofmpc_gen.codegen.fallback import fallback_plan
from ofmpc_gen.codegen.qp import get_method, spec_from_record
from ofmpc_gen.pipeline import render_all
from ofmpc_gen.codegen.writer import write_tree
from ofmpc_gen.certify.certificate import fixed_schedule
from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.reference import QPSolution, ReferenceController
from ofmpc_gen.errors import DesignError
from ofmpc_gen.toolchain.binding import CController, build_solver
from ofmpc_gen.toolchain.build import build_controller

TOL = {"double": 1e-6, "float": 1e-3}


def test_the_generated_qp_is_the_designs_for_every_previous_input():
    from conftest import THERMAL
    d = build_design(THERMAL, {"du_max": 5.0})
    spec = spec_from_record(d)
    assert spec.has_rate and spec.n_param == spec.nv + d.model.nu
    # its heater powers (limits 8 W from u0) in the QP's units of 8: every row of the QP
    # is the design's row in z = S z~, divided by a power of two (exactly)
    assert spec.u_scale.tolist() == [8.0, 8.0]
    GS = d.qp.G * spec.z_scale[None, :]
    ratio = np.abs(GS).max(axis=1) / np.abs(spec.G()).max(axis=1)
    assert np.all(np.frexp(ratio)[0] == 0.5)
    assert np.array_equal(spec.G() * ratio[:, None], GS)
    rng = np.random.default_rng(0)
    for _ in range(20):
        theta = rng.normal(size=d.qp.E.shape[1])
        u_prev = theta[-d.model.nu:]
        p = spec.to_qp(np.concatenate([rng.normal(size=spec.nv), u_prev]))
        assert np.allclose(spec.rhs(p) * ratio, d.qp.rhs(theta), rtol=0, atol=1e-13)


@pytest.mark.parametrize("plant,du", [("amb_1dof", 0.2), ("thermal2", 5.0),
                                      ("amb_cone", 0.6)])
def test_c_solver_meets_the_exact_reference(plant, du, tmp_path):
    """On 1,500 instances (a third with u_prev on a limit) at a generous K, both
    precisions: first move within the certificate's tolerance, no row violated."""
    from conftest import THERMAL
    d = build_design(THERMAL if plant == "thermal2" else plant, {"du_max": du})
    problem = problem_from_design(d)
    spec = problem.spec
    ps = sample_instances(problem, 1500, seed=11)
    refs = [exact_of(spec, p) for p in ps]
    for prec in ("double", "float"):
        solver = build_solver(spec, str(tmp_path / prec), prec, method=get_method("das"),
                              tunable=True)
        solver.set_counts({"iterations": 4 * spec.nv + 10})
        zs, status, _ = solver.solve_many(ps)
        du0 = np.max(np.abs(zs[:, :spec.nu] - np.array([r.z[:spec.nu] for r in refs])), 1)
        assert du0.max() <= TOL[prec], (prec, du0.max())
        assert violations(spec, zs, ps).max() <= 1e-9
        assert np.all(status == 0)


def test_rate_rows_move_with_u_prev_and_bad_u_prev_is_defined(tmp_path):
    d = build_design("amb_1dof", {"du_max": 0.2})
    spec = spec_from_record(d)
    solver = build_solver(spec, str(tmp_path), "double", method=get_method("das"))
    g = np.zeros(spec.nv)                       # the unconstrained answer is u = 0
    for u_prev in (1.5, 0.7, -1.5):             # on a limit, inside, on the other limit
        p = np.concatenate([g, [u_prev]])
        z, st, _ = solver.solve(p)
        assert st == 0 and abs(z[0] - (u_prev - np.sign(u_prev) * 0.2)) <= 1e-12
        assert np.max(np.abs(np.diff(np.concatenate([[u_prev], z])))) <= 0.2 + 1e-12
    z, st, _ = solver.solve(np.concatenate([g, [np.nan]]))
    assert st == 2 and np.all(np.isfinite(z)) and violations(spec, z, np.concatenate(
        [g, [0.0]]))[0] <= 1e-12                 # taken as 0: a feasible plan around 0
    z, st, _ = solver.solve(np.concatenate([g, [40.0]]))   # no solve returns this
    assert st in (0, 1) and np.all(np.isfinite(z))
    assert np.all(spec.G()[:2 * spec.M] @ z <= spec.h()[:2 * spec.M] + 1e-12)
    assert abs(z[0] - 1.5) <= 0.2 + 1e-12       # around u_prev shrunk into the limits


class _CutSolver:
    """The compiled das QP at K = 1 plus the step's fallback: what the cut C step does."""

    def __init__(self, spec, solver, controller):
        self.spec, self.solver, self.ctl = spec, solver, controller
        self.flagged = self.replaced = 0

    def solve(self, g, h):
        u_prev = self.ctl.u_prev
        z, st, _ = self.solver.solve(np.concatenate([g, u_prev]))
        if st != 0:
            self.flagged += 1
            zf = fallback_plan(self.spec, g, z, u_prev=u_prev)
            self.replaced += int(not np.array_equal(zf, z))
            z = zf
        return QPSolution(z=z, status=str(st), polished=True)


def test_c_step_passes_u_prev_and_applies_the_rate_fallback(tmp_path):
    d = build_design("amb_1dof", {"du_max": 0.2})
    spec = spec_from_record(d)
    out = str(tmp_path / "amb_1dof")
    write_tree(out, render_all(d, fixed_schedule(d, 24, method="das")))
    build_controller(out, "double", extra_defines=["AMB_1DOF_QP_ITERATIONS=1"], example=False)
    c = CController(out, "double")
    solver = build_solver(spec, str(tmp_path / "qp"), "double", method=get_method("das"),
                          counts={"iterations": 1})
    py = ReferenceController(d)
    cut = _CutSolver(spec, solver, py)
    py.qp_solver = cut
    scale = float(d.y_range[0])
    rng = np.random.default_rng(5)
    prev = 0.0
    for k in range(80):
        y = d.info.y0 - 0.4 * scale * np.exp(-k / 25.0) + 0.01 * scale * rng.normal(size=1)
        uc, _ = c.step(y)
        up, _ = py.step(y)
        assert np.allclose(uc, up, rtol=0, atol=1e-9), (k, uc - up)
        du = float(uc[0] - d.info.u0[0])
        assert abs(du - prev) <= 0.2 + 1e-12 and -1.5 - 1e-12 <= du <= 1.5 + 1e-12
        prev = du
    assert cut.flagged > 0 and cut.replaced > 0


@pytest.fixture(scope="module")
def rate_folder(tmp_path_factory):
    from ofmpc_gen.pipeline import generate
    out = str(tmp_path_factory.mktemp("rate") / "amb_1dof")
    _, cert = generate("amb_1dof", {"du_max": 0.2}, out)
    build_controller(out, "double", example=False)
    return out, cert


def test_generated_rate_folder_certifies_and_verifies(rate_folder):
    from ofmpc_gen.certify.verify import verify
    out, cert = rate_folder
    assert cert.method.name == "das"
    header = open(os.path.join(out, "amb_1dof_qp.h")).read()
    assert "AMB_1DOF_QP_HAS_RATE 1" in header and "u_prev[]" in header
    assert "#define AMB_1DOF_DU_MAX { 0.2 }" in open(os.path.join(out, "amb_1dof.h")).read()
    rep = verify(out)
    assert rep["ok"], rep
    cl = rep["closed_loop"]
    assert cl["replay_max_du"] <= 1e-9 and cl["max_du"] <= 1e-6, cl


def test_the_closed_loop_hits_the_rate_limit(rate_folder):
    """The certification run (lift-up and impacts) with the compiled controller: the
    command moves by du_max in some periods and never by more."""
    from ofmpc_gen.certify.closed_loop import envelope_run
    from ofmpc_gen.design.record import load_record
    out, _ = rate_folder
    rec = load_record(out)
    res = envelope_run(rec, CController(out, "double"))
    steps = np.abs(np.diff(res.u[:, 0]))
    assert steps.max() <= 0.2 + 1e-12
    assert np.sum(steps >= 0.2 - 1e-9) >= 5


@pytest.mark.parametrize("M", [1, 2, 5, 12])
def test_rate_limited_single_input_compiles_strictly(M, tmp_path):
    d = build_design("amb_1dof", {"M": M, "du_max": 0.2})
    out = str(tmp_path / f"m{M}")
    write_tree(out, render_all(d, fixed_schedule(d, 4, method="das")))
    for prec in ("double", "float"):
        build_controller(out, prec, example=False)
    shutil.rmtree(os.path.join(out, "build"))


@pytest.mark.parametrize("overrides,field", [
    ({"du_max": 0.2, "y_max": 1e-4}, "y_min"),     # a one-sided output band
])
def test_what_is_still_refused_names_the_setting(overrides, field):
    from ofmpc_gen.codegen.controller import check_generatable
    with pytest.raises(DesignError) as e:
        check_generatable(build_design("amb_1dof", overrides))
    assert e.value.field == field


def test_the_pid_read_off_refuses_a_rate_limit():
    from ofmpc_gen.design.pid import require_pd
    with pytest.raises(DesignError) as e:
        require_pd(build_design("amb_1dof", {"du_max": 0.2}))
    assert e.value.field == "du_max"


def test_the_interior_point_refuses_rate_rows():
    spec = spec_from_record(build_design("amb_1dof", {"du_max": 0.2}))
    with pytest.raises(DesignError) as e:
        get_method("ipm").check(spec)
    assert e.value.field == "du_max"



class _IndexedSpec:
    """A QP spec whose instances carry their index as one extra entry (for _FakeDas)."""

    def __init__(self, spec):
        self._spec = spec

    def __getattr__(self, name):
        return getattr(self._spec, name)

    @property
    def n_param(self):
        return self._spec.nv + 1

    def split(self, p):
        return np.asarray(p, float)[:self._spec.nv], np.zeros(0)

    def rhs(self, p):
        return self._spec.h()


class _FakeDas:
    """A stand-in for a tunable das build: the exact answer once an instance's working set
    has settled (``settle[i]`` changes), 1 A off before; the ``cycling`` instances change it
    at every count (polished = K) while their answer is ``drift`` off."""

    precision = "double"

    def __init__(self, refs, settle, cycling, drift):
        self.z = np.array([r.z for r in refs])
        self.settle, self.cycling, self.drift, self.k = settle, cycling, drift, 0

    def set_counts(self, counts):
        self.k = int(counts["iterations"])

    def solve_many(self, ps):
        idx = np.asarray(ps)[:, -1].astype(int)
        z = self.z[idx].copy()
        cyc = np.isin(idx, self.cycling)
        pol = np.where(cyc, self.k, np.minimum(self.settle[idx], self.k))
        z[(pol < self.settle[idx]) & ~cyc] += 1.0
        z[cyc, 0] += self.drift
        return z, np.zeros(len(idx), int), pol


@pytest.mark.parametrize("drift,certified", [(5e-7, True), (5e-6, False)])
def test_das_certificate_runs_unsettled_instances_at_every_count(drift, certified):
    """An instance still changing its working set at the cap (float, degenerate vertex) has
    no shortcut: it is run at every count scanned and counted in the certificate; the
    count certifies only if its answer is within tolerance there."""
    from ofmpc_gen.certify.das_schedule import certify_das
    from ofmpc_gen.certify.instances import QpProblem
    from ofmpc_gen.codegen.qp import QpSolverSpec
    spec = QpSolverSpec(name="t", H=np.eye(2), Ku=np.eye(1), b_up=1.0, b_lo=1.0, M=2)
    gs = np.array([[0.3, -0.2], [-2.0, 0.5], [0.1, 4.0], [1.0, 1.0]])
    refs = [exact_of(spec, g) for g in gs]
    fake = _FakeDas(refs, settle=np.array([1, 3, 2, 6]), cycling=[2], drift=drift)
    problem = QpProblem(spec=_IndexedSpec(spec), F=np.zeros((1, 2)), x_box=np.ones(1))
    ps = np.hstack([gs, np.arange(len(gs))[:, None]])
    cert = certify_das(problem, ps, refs, k_max=8, k_cap=16, solver=fake)
    assert cert.unsettled == 1
    assert (cert.iterations is not None) == certified
    if certified:
        assert cert.iterations == 6 and cert.max_work == 16


@pytest.mark.parametrize("precision", ["double", "float"])
def test_fuzzing_the_rate_folder_finds_nothing(rate_folder, precision):
    """ASan + UBSan and the harness's properties, the rate limit among them."""
    from ofmpc_gen.toolchain import fuzz
    if not fuzz.fuzzer_available():
        pytest.skip("clang with libFuzzer not available")
    r = fuzz.run_fuzzer(rate_folder[0], 20000, 30, precision)
    assert r["returncode"] == 0 and not r["crashes"], fuzz.summary(r) + r["log_tail"]


def test_the_fuzzer_catches_a_rate_violation(rate_folder, tmp_path):
    """The step passing the target instead of its last command as u_prev: the coil limits
    hold, the rate does not."""
    from ofmpc_gen.toolchain import fuzz
    if not fuzz.fuzzer_available():
        pytest.skip("clang with libFuzzer not available")
    out = str(tmp_path / "amb_1dof")
    shutil.copytree(rate_folder[0], out, ignore=shutil.ignore_patterns("build"))
    src = os.path.join(out, "amb_1dof.c")
    text = open(src, encoding="utf-8").read()
    assert "ws->g, ws->u_prev, ws->z" in text
    open(src, "w", encoding="utf-8").write(text.replace("ws->g, ws->u_prev, ws->z",
                                                        "ws->g, ws->ut, ws->z"))
    r = fuzz.run_fuzzer(out, 20000, 20, "double")
    assert r["crashes"] and any("rate limit" in v for v in r["violations"]), r["violations"]


#: Float instances of amb_cone (du_max = 0.6 A, omega = 1047.2 rad/s) on which the das lost
#: its working set: the ratio test took a slot on 1e-6 rounding noise (0.5 A off), and a
#: REMOVE-mode iteration found no eligible slot, as lam < 0 there (0.7 A off, stuck).
DEGENERATE = {
    "ratio-noise": [4.002844512122932, 1.7259419750710532, -20.920600321529243,
                    2.471756715113813, -19.506624098775525, 3.8034446732923457,
                    1.6461207090291718, -19.470148133543457, 2.342396651009937,
                    -18.141488030263865, -0.6330053806304932, -0.9252803921699524,
                    -0.6966631412506104, -0.7625211477279663, -0.20920468866825104],
    "remove-stuck": [3.741690723270097, -32.26239581107362, -0.26702882966767827,
                     -32.23563991104409, -4.924356978811118, 3.496125305217463,
                     -29.96527666636207, -0.25414290884448376, -29.904967600728853,
                     -4.558179550655839, 0.5962638258934021, 0.6050516963005066,
                     -0.9037310481071472, 0.7687113881111145, -0.5643919110298157],
}


def test_float_das_keeps_its_working_set_at_degenerate_vertices(tmp_path):
    d = build_design("amb_cone", {"du_max": 0.6, "omega": 1047.1975511965977})
    spec = spec_from_record(d)
    solver = build_solver(spec, str(tmp_path), "float", method=get_method("das"),
                          tunable=True)
    for name, p in DEGENERATE.items():
        p = np.asarray(p)
        ref = exact_of(spec, p)
        for k in (30, 60, 120):
            solver.set_counts({"iterations": k})
            z, st, _ = solver.solve(p)
            assert np.max(np.abs(z[:spec.nu] - ref.z[:spec.nu])) <= 1e-3, (name, k)


def test_float_das_ignores_the_leaving_slots_residue(tmp_path):
    """cart-pole, du_max = 2 N, float: an exchange left the leaving slot's multiplier at
    -3.8e-6 (rounding of ~100 down to 0), counted as the minimum; REMOVE-mode then dropped a
    slot whose multiplier was 87 (0.028 N off, NOT_CONVERGED at every count)."""
    d = build_design(CARTPOLE, {"du_max": 2.0})
    spec = spec_from_record(d)
    solver = build_solver(spec, str(tmp_path), "float", method=get_method("das"),
                          tunable=True)
    p = spec.to_qp(np.array([88.51204575, 83.82663513, 79.35340599, -14.08613777]))
    ref = exact_of(spec, p)
    for k in (8, 16, 32):
        solver.set_counts({"iterations": k})
        z, st, _ = solver.solve(p)
        assert st == 0 and np.max(np.abs(z[:1] - ref.z[:1])) <= 1e-3, k


@pytest.fixture(scope="module")
def cone_rate_folder(tmp_path_factory):
    """amb_cone with du_max (five inputs: NSHIFT = 5), rendered at a fixed count."""
    d = build_design("amb_cone", {"du_max": 0.6})
    out = str(tmp_path_factory.mktemp("cone_rate") / "amb_cone")
    write_tree(out, render_all(d, fixed_schedule(d, 24, method="das")))
    return out


@pytest.mark.parametrize("which", ["amb_1dof", "amb_cone"])
@pytest.mark.parametrize("tool", ["gcc", "clang", "cppcheck"])
def test_static_checks_of_the_rate_folder(rate_folder, cone_rate_folder, tool, which):
    """Strict gcc / clang warnings, cppcheck (MISRA deviations within the documented set:
    `#if NSHIFT` with NSHIFT = 5 broke 20.8) and static stack frames (a seventh argument to
    k_primal had made them dynamic)."""
    from ofmpc_gen.toolchain import staticcheck
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} not installed (CI installs it: .ci/run)")
    folder = rate_folder[0] if which == "amb_1dof" else cone_rate_folder
    r = staticcheck.run_static_checks(folder, tools=(tool,))
    assert r["ok"], staticcheck.summary(r)
    if tool == "gcc":
        assert all(s["qualifier"] == "static" for p in r["stack"].values() for s in p.values())
    if tool == "cppcheck" and not any("MISRA" in s for s in r["skipped"]):
        assert set(r["deviations"]) <= set(staticcheck.MISRA_DEVIATIONS)


def test_simulate_with_the_compiled_rate_controller_states_the_rate_claim(rate_folder):
    from ofmpc_gen.sim.scenarios import run
    res = run("amb_1dof", {"du_max": 0.2}, rate_folder[0], quick=True)
    rate = [c for c in res.claims if c.ref == "rate"]
    assert res.metrics["c_controller_cases"] == 1 and len(rate) == 1 and rate[0].holds
    assert all(c.holds for c in res.claims), [(c.statement, c.ours) for c in res.claims]
    assert res.metrics["rate_margin"] <= 1e-9


def test_unbalance_rejection_takes_a_rate_limit():
    """The rotating disturbance states enter g only: the QP rows' theta takes the plant's
    disturbances (it took all of dhat, and the rows' E did not fit)."""
    d = build_design("amb_cone", {"unbalance": True, "omega": 1047.1975511965977,
                                  "du_max": 1.0})
    assert d.sync is not None and spec_from_record(d).has_rate
    py = ReferenceController(d)
    scale = np.asarray(d.y_range, float)
    prev = np.zeros(d.model.nu)
    for k in range(40):
        u, _ = py.step(d.info.y0 - 0.3 * scale * np.exp(-k / 10.0))
        du = u - d.info.u0
        assert np.all(np.abs(du - prev) <= 1.0 + 1e-9)
        prev = du


def test_no_stress_draws_give_an_empty_rate_set():
    """n = 0 stress instances of a rate-limited design (a certification set that the
    closed loop and the region fill) is an empty (0, nv + nu) array, not a crash."""
    d = build_design(CARTPOLE, {"du_max": 2.0})
    p = problem_from_design(d)
    assert sample_instances(p, 0, 1).shape == (0, p.spec.n_param)
    assert sample_instances(p, 3, 1).shape == (3, p.spec.n_param)
