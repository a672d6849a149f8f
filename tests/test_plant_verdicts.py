"""Defaults and verdicts that do not assume a bearing (issue 27): the disturbance variances in
the outputs' terms, output disturbances where a plant has too few, the sensor-range notice,
the certification run's refusal naming the event it was lost after, the generic scenario's
recovery and status verdicts, and the search's worst at the certified counts."""
import json
import os

import numpy as np
import pytest

from ofmpc_gen.certify.closed_loop import envelope_run
from ofmpc_gen.certify.search import SearchResult
from ofmpc_gen.design import build_design
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.errors import DesignError
from ofmpc_gen.sim.scenarios import generic

HERE = os.path.join(os.path.dirname(__file__), "plants")
CSTR = os.path.join(HERE, "cstr.py")
CARTPOLE = os.path.join(HERE, "cartpole.py")
ROTOR = os.path.join(HERE, "flex_rotor.json")
AFTI = os.path.join(HERE, "afti16.json")


def _rotor_in(tmp_path, factor: float) -> str:
    """The flexible rotor with its disturbance forces in units of ``factor`` newtons."""
    data = json.load(open(ROTOR))
    data["Bdf"] = (factor * np.asarray(data["Bdf"], float)).tolist()
    path = str(tmp_path / f"rotor_{factor:g}.json")
    json.dump(data, open(path, "w"))
    return path


def test_disturbance_units_do_not_change_the_controller(tmp_path):
    newton, kilo = build_design(_rotor_in(tmp_path, 1.0)), build_design(_rotor_in(tmp_path, 1e3))
    nx = newton.model.nx
    assert np.allclose(kilo.K, newton.K, rtol=1e-9, atol=0.0)
    # the same estimator: its disturbance rows in kN are the newton ones / 1000
    assert np.allclose(kilo.est.L[:nx], newton.est.L[:nx], rtol=0.0,
                       atol=1e-6 * np.abs(newton.est.L[:nx]).max())
    assert np.allclose(1e3 * kilo.est.L[nx:], newton.est.L[nx:], rtol=0.0,
                       atol=1e-6 * np.abs(newton.est.L[nx:]).max())


def test_too_few_disturbances_get_output_disturbances_and_a_notice():
    d = build_design(CSTR)                        # measures CA and T, controls T
    assert d.aug.nd_const == d.model.ny == 2
    assert d.disturbance_state_names == ("dCAi", "dy_T")
    assert any(n.startswith("Bd/Cd:") and "added on T" in n for n in d.notices)
    own = build_design(CSTR, {"Bd": d.model.Bd.tolist()})     # the plant's own model, as given
    assert own.aug.nd_const == 1 and not any(n.startswith("Bd/Cd:") for n in own.notices)
    # the cart-pole's controlled p is an integrator (the rank test refuses a bias on it) and
    # its measured-only angle takes none: the model stays short, and the notice says so
    cp = build_design(CARTPOLE)
    assert cp.aug.nd_const == 1 and any("give Bd and Cd with nd = 2" in n for n in cp.notices)


def test_a_scalar_var_wd_covers_the_plants_channels_and_the_added_ones_take_the_default():
    d = build_design(CSTR, {"var_wd": 0.5})
    wd = np.diag(d.est.W)[d.model.nx:]
    default = np.diag(build_design(CSTR).est.W)[d.model.nx:]
    assert wd[0] == 0.5 and wd[1] == default[1] and 0.0 < wd[1] < 0.5
    assert np.array_equal(np.diag(build_design(CSTR, {"var_wd": [0.5, 0.25]}).est.W)[2:],
                          [0.5, 0.25])


def test_the_generic_scenario_fails_offset_free_without_enough_disturbances():
    """The reactor measured in CA and T, controlled in T: with its one feed disturbance the
    load step leaves T off (the estimator cannot explain both measurements); with the
    default model (an output disturbance added) it is offset-free."""
    par = dict(generic.GENERIC_PARAMS)
    d = build_design(CSTR)
    own = generic.generic_scenario(par, {"Bd": d.model.Bd.tolist()}, None, True, plant=CSTR)
    full = generic.generic_scenario(par, {}, None, True, plant=CSTR)
    verdict = lambda r: {c.ref: c.holds for c in r.claims}  # noqa: E731
    assert not verdict(own)["offset-free"]
    assert all(verdict(full).values()), [(c.ref, c.ours) for c in full.claims]


def test_generic_claims_fail_a_lost_loop_and_a_fault_status():
    m = {"offset_tol_rel": [1e-3], "ref_error_rel": [1e-5], "load_error_rel": [1e-5],
         "recovery_error_rel": [float("nan")], "statuses_seen": [0, 8, 9],
         "limit_margin": -1.0}
    claims = {c.ref: c for c in generic._claims(None, m)}
    assert claims["offset-free"].holds and not claims["recovery"].holds
    assert not claims["statuses"].holds and "OUT_OF_RANGE" in claims["statuses"].ours
    assert "NOT_CONVERGED" in claims["statuses"].ours


def test_sensor_range_from_output_scale_is_a_notice():
    assert any(n.startswith("y_range:") for n in build_design(CSTR).notices)
    assert not build_design("amb_cone").notices             # the air gap is declared
    assert not any(n.startswith("y_range:")
                   for n in build_design(CSTR, {"y_range": [3.0, 20.0]}).notices)


def test_a_plant_file_declares_its_sensor_range(tmp_path):
    data = json.load(open(ROTOR))
    data["sensor_range"] = [5e-4] * len(data["output_scale"])
    path = str(tmp_path / "rotor.json")
    json.dump(data, open(path, "w"))
    d = build_design(path)
    assert np.allclose(d.y_range, 5e-4) and not d.notices
    data["sensor_range"] = [0.0] * len(data["output_scale"])
    json.dump(data, open(path, "w"))
    with pytest.raises(DesignError) as exc:
        build_design(path)
    assert exc.value.field == "sensor_range"


def test_a_run_lost_after_a_pulse_names_cert_pulse_and_lowering_it_works():
    """The aircraft with its inputs rate-limited holds its initial offset but not the
    full-reach pulse: the refusal names the pulse (not the offset, which does not help),
    and the remedy it names works."""
    d = build_design(AFTI, {"precision": "double", "du_max": 3})
    with pytest.raises(DesignError) as exc:
        envelope_run(d, ReferenceController(d))
    assert exc.value.field == "cert_pulse" and "after the pulse" in str(exc.value)
    assert "du_max" in str(exc.value)
    d = build_design(AFTI, {"precision": "double", "du_max": 3, "cert_pulse": 0.1})
    assert np.isnan(envelope_run(d, ReferenceController(d)).stopped_at)


def test_the_search_worst_is_rescored_at_the_raised_counts():
    from ofmpc_gen.cli.commands import _worst_text
    g = np.arange(6.0).reshape(3, 2)
    s = SearchResult(g=g, worst_g=g[2], worst_theta=np.ones(2), worst_score=3.5, evaluations=9,
                     score="ipm: first-move error / 1e-06", population_theta=-g)
    r = s.rescored(lambda gs: np.array([0.2, 0.9, 0.4]))
    assert r.worst_score == 0.9 and r.before_raise == 3.5
    assert np.array_equal(r.worst_g, g[1]) and np.array_equal(r.worst_theta, -g[1])
    text = _worst_text(r.to_dict())
    assert text.startswith("0.9") and "before they were raised: 3.5" in text
    assert "worst_before_raise" not in s.to_dict() and _worst_text(s.to_dict()) == "3.5"


def test_the_run_reach_says_inside_outside_or_far_wider():
    from ofmpc_gen.certify.closed_loop import reach_text, run_reach
    from ofmpc_gen.design.region import Region
    region = Region(x=np.array([1.0, 10.0]), d=np.array([2.0]), r=np.zeros(1), source={})
    inside = run_reach(np.array([[0.5, -3.0, 0.1], [-0.2, 1.0, -0.4]]), region)
    assert inside["xhat"] == [0.5, 0.3] and inside["dhat"] == [0.2]
    assert reach_text(inside, ("p", "v"), ("f",)).startswith(
        "the certification run uses at most 0.5 of the declared region")
    out = run_reach(np.array([[0.5, -30.0, 0.1]]), region)
    text = reach_text(out, ("p", "v"), ("f",))
    assert "leaves the declared region (v 3 of its half-widths" in text and "region_x" in text
    small = run_reach(np.array([[0.01, 0.05, 0.01]]), region)
    assert "region_x=[0.02,0.1]" in reach_text(small, ("p", "v"), ("f",))
    blind = run_reach(np.array([[0.5, -3.0, 0.1]]), region, blind=32)
    assert blind["out_of_range_periods"] == 32
    assert "in 32 periods a measurement was beyond y_range" in reach_text(blind, (), ())


def _afti_in_radians(tmp_path) -> str:
    data = json.load(open(AFTI))
    c = np.pi / 180.0
    Tx, Tu, Ty = np.diag([1.0, c, c, c]), np.diag([c, c]), np.diag([c, c])
    A, B, C = (np.asarray(data[k], float) for k in "ABC")
    data.update(name="afti16_rad", A=(Tx @ A @ np.linalg.inv(Tx)).tolist(),
                B=(Tx @ B @ np.linalg.inv(Tu)).tolist(), C=(Ty @ C @ np.linalg.inv(Tx)).tolist(),
                u_min=(c * np.asarray(data["u_min"])).tolist(),
                u_max=(c * np.asarray(data["u_max"])).tolist(),
                input_units="rad", output_units="rad")
    path = str(tmp_path / "afti16_rad.json")
    json.dump(data, open(path, "w"))
    return path


def test_a_plant_without_output_scale_is_told_its_size_and_units_then_do_not_matter(tmp_path):
    """The aircraft in degrees declares no output_scale: the note says 1 deg is taken as the
    outputs' size; written in radians with that size given (y_scale = 1 deg in rad), the
    controller is the same in consistent units (the weights, noise, disturbance variances
    and region all follow the scales)."""
    deg = build_design(AFTI, {"precision": "double"})
    assert any(n.startswith("y_scale:") and "taken as 1 deg" in n for n in deg.notices)
    c = np.pi / 180.0
    rad = build_design(_afti_in_radians(tmp_path), {"precision": "double", "y_scale": c})
    assert not any(n.startswith("y_scale:") for n in rad.notices)
    K = np.linalg.inv(np.diag([c, c])) @ rad.K @ np.diag([1.0, c, c, c])
    assert np.allclose(K, deg.K, rtol=0.0, atol=1e-9 * np.abs(deg.K).max())
    assert (rad.N, rad.M) == (deg.N, deg.M)
    # the region: airspeed V (not measured) over the nominal loop's reach, in ft/s either way
    from ofmpc_gen.design.region import default_region
    rd, rr = default_region(deg), default_region(rad)
    assert np.allclose(rr.x, np.array([1.0, c, c, c]) * rd.x, rtol=1e-6, atol=0.0)
    assert np.allclose(rr.d, c * rd.d, rtol=1e-6) and np.allclose(rr.r, c * rd.r, rtol=1e-9)
    assert "nominal loop's reach" in rd.source["xhat"]


def test_an_active_set_holding_both_sides_of_a_box_is_not_a_solution():
    """The aircraft in radians met a QP whose DAQP answer (on the equilibrated QP) held both
    sides of one input's box: the equality QP's least-squares point sat between them, and
    the multipliers on the two opposite rows made it look stationary, so z = 0 was taken as
    exact (25 deg off).  One variable, |z| <= 1, g = -5: the optimum is z = 1."""
    from ofmpc_gen.design.exact_qp import solution_on, solve_exact
    H, g = np.array([[1.0]]), np.array([-5.0])
    G, h = np.array([[1.0], [-1.0]]), np.array([1.0, 1.0])
    assert solution_on(H, g, G, h, np.array([True, True])) is None
    assert np.allclose(solution_on(H, g, G, h, np.array([True, False])).z, [1.0])
    assert np.allclose(solve_exact(H, g, G, h).z, [1.0])


def test_a_long_unstable_tail_is_named_as_the_first_remedy():
    from ofmpc_gen.certify.certificate import _horizon_remedy
    long = build_design("amb_cone", {"N": 60})          # M = 2: 58 frozen steps
    text = _horizon_remedy(long)
    assert text.startswith("a shorter horizon N (default ") and "58 steps" in text
    assert _horizon_remedy(build_design("amb_cone")) == ""   # N = 30: 28 steps, 5.4-fold


def test_generate_prints_the_design_notes_for_a_pid_read_off_too(tmp_path):
    import subprocess
    import sys
    root = os.path.dirname(HERE)
    out = subprocess.run([sys.executable, os.path.join(os.path.dirname(root), "cli.py"),
                          "generate", os.path.join(HERE, "maglev.py"), "--controller", "pid",
                          "--out", str(tmp_path / "pid")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "note: y_range: the plant declares no sensor range" in out.stderr


def test_the_certificate_tolerances_and_stress_draws_follow_the_plants_own_sizes(tmp_path):
    """The aircraft in degrees and in radians: the tolerances are 1e-6 / 1e-3 of the inputs'
    size (25 deg, or 25 deg in rad), and the stress sampler's physical draws use the
    declared region's xhat box (not a bearing's constants) and the constructed cases'
    multipliers the size that moves the minimiser by the inputs' size, so both give the
    same instances up to the units."""
    from ofmpc_gen.certify.instances import problem_from_design, sample_instances
    from ofmpc_gen.certify.schedules import _tolerance, _violation_tolerance
    from ofmpc_gen.design.region import default_region
    c = np.pi / 180.0
    deg = build_design(AFTI, {"precision": "double"})
    rad = build_design(_afti_in_radians(tmp_path), {"precision": "double", "y_scale": c})
    pd, pr = problem_from_design(deg), problem_from_design(rad)
    # the QP measures 25 deg in units of 32 deg, 25 deg in rad (0.436) in radians: the
    # tolerances are 1e-6 / 1e-3 of the inputs' size in either
    sd, sr = pd.spec.z_scale[0], pr.spec.z_scale[0]
    assert (sd, sr) == (32.0, 1.0)
    assert pd.scale == 25.0 / 32.0 and np.isclose(pr.scale, 25.0 * c, rtol=1e-12)
    assert _tolerance("double", None, pd.scale) * sd == 25.0 * 1e-6
    assert np.isclose(_tolerance("float", None, pr.scale), 25.0 * c * 1e-3, rtol=1e-12)
    assert np.isclose(_violation_tolerance(None, pr.scale), 25.0 * c * 1e-9, rtol=1e-12)
    assert np.array_equal(pd.x_box, default_region(deg).x)
    gd, gr = sample_instances(pd, 200, 3) / sd, sample_instances(pr, 200, 3) / sr
    # g in the design's units: in radians every entry is the degree one / c (the cost's
    # units): the physical draws, the vertices and the multipliers (scale / diag(G H^-1 G'))
    # scale alike
    assert np.allclose(gr * c, gd, rtol=0.0, atol=1e-9 * np.abs(gd).max())


def test_a_heater_in_w_kw_or_mw_beside_a_valve_gets_the_same_qp_in_its_units():
    """The QP measures each input in a power-of-two unit near its size
    (design.region.qp_input_scale): the tank's heater in W, kW or MW beside a valve opening
    gives the same QP up to that rounding (cond(H) 7.6e10 in W without it, refused), the
    scaled QP's exact answers are the design's QP's, and the das C on it
    flags no correct answer (the row scaling keeps its tolerances in the QP's units)."""
    from ofmpc_gen.certify.das_run import DasRun
    from ofmpc_gen.certify.instances import exact_solutions, problem_from_design, \
        sample_instances
    from ofmpc_gen.codegen.controller import check_generatable
    from ofmpc_gen.design.exact_qp import solve_soft
    from ofmpc_gen.design.region import qp_input_scale
    mixer = os.path.join(HERE, "mixer.py")
    conds = {}
    for unit, power in ((1.0, 17), (1e3, 7), (1e6, -3)):
        d = build_design(mixer, {"plant.P_unit": unit})
        assert qp_input_scale(d).tolist() == [1.0, 2.0 ** power]
        check_generatable(d)
        problem = problem_from_design(d)
        spec = problem.spec
        assert 0.25 <= problem.scale <= 4.0
        conds[unit] = np.linalg.cond(spec.H)
        gs = sample_instances(problem, 60, 1)
        refs = exact_solutions(problem, gs)
        for p, r in zip(gs, refs):          # the design's own QP, in its units
            sol = solve_soft(d.qp.H, p[:spec.nv] / spec.z_scale, d.qp.G,
                             np.asarray(d.qp.h, float).reshape(-1), np.zeros(d.qp.nc))
            assert np.allclose(sol.z / spec.z_scale, r.z, rtol=0, atol=1e-9)
        res = DasRun(spec, "float", 10).solve(gs)
        assert np.all(res.status == 0)
    assert np.linalg.cond(build_design(mixer, {"plant.P_unit": 1.0}).qp.H) > 1e10
    assert max(conds.values()) < 2.0 * min(conds.values()) < 20.0


def test_a_heater_in_watts_generates_certifies_and_its_c_scales_exactly(tmp_path):
    """End to end on the tank with its heater in W (inputs 2e5-fold apart): generate
    certifies both precisions, the C's qp_solve scales into the QP's units and back (the
    closed loop matches the Python reference in the design's units) and verify passes."""
    import subprocess
    import sys
    out = tmp_path / "mixer_w"
    cli = os.path.join(os.path.dirname(HERE), "..", "cli.py")
    gen = subprocess.run([sys.executable, cli, "generate", os.path.join(HERE, "mixer.py"),
                          "--set", "plant.P_unit=1", "--out", str(out)],
                         capture_output=True, text=True)
    assert gen.returncode == 0, gen.stderr[-2000:]
    c = (out / "mixer.c").read_text()
    assert "static const real_t qp_unit[NU] = { LIT(1.0), LIT(131072.0) };" in c
    assert "to_qp_units(ws->g, ws->g);" in c and "from_qp_units(ws->z);" in c
    # the header states the accuracy in the design's units, input by input
    assert "valve 1.05e-06 / 0.00105 -, heater 0.137 / 137 W" in (out / "mixer.h").read_text()
    ver = subprocess.run([sys.executable, cli, "verify", str(out)], capture_output=True,
                         text=True)
    assert ver.returncode == 0, ver.stdout[-2000:] + ver.stderr[-2000:]
    assert "closed loop vs Python reference" in ver.stdout and ": ok" in ver.stdout
    from ofmpc_gen.api import Controller                 # qp_solve in the design's units
    from ofmpc_gen.design.exact_qp import solve_soft
    ctrl = Controller(str(out), "double")
    d = ctrl.record
    from ofmpc_gen.design.region import input_box
    size = np.tile(input_box(d), d.M)                     # unconstrained answers 0-2x beyond
    active = 0
    for w in np.random.default_rng(3).standard_normal((20, d.qp.nv)):
        g = -d.qp.H @ (2.0 * w * size)
        z, status = ctrl.qp(g)
        active += int(np.any(np.abs(z) > 0.99 * size))
        ref = solve_soft(d.qp.H, g, d.qp.G, np.asarray(d.qp.h, float).reshape(-1),
                         np.zeros(d.qp.nc)).z
        assert status == 0 and np.allclose(z, ref, rtol=1e-9, atol=1e-9 * 1.4e5)
    assert active >= 5


def test_rate_limited_inputs_of_different_units_compile_strictly_and_match_the_reference(
        tmp_path):
    """The tank in W with rate limits: the step passes the last command to the QP in the
    QP's units (uq), both precisions compile under the strict flags, and the compiled
    closed loop (double, a fixed 30 iterations) is the Python reference's."""
    from ofmpc_gen.certify.certificate import fixed_schedule
    from ofmpc_gen.certify.verify import closed_loop_agreement
    from ofmpc_gen.codegen.writer import write_tree
    from ofmpc_gen.pipeline import render_all
    from ofmpc_gen.toolchain.build import build_controller
    d = build_design(os.path.join(HERE, "mixer.py"),
                     {"plant.P_unit": 1.0, "du_max": [0.05, 1e4]})
    out = str(tmp_path / "mixer_rate")
    write_tree(out, render_all(d, fixed_schedule(d, 30, method="das")))
    c = open(os.path.join(out, "mixer.c")).read()
    assert "to_qp_units(ws->g, ws->u_prev, uq, ws->g);" in c and "fallback(ws->g, uq, ws->z)" in c
    for prec in ("double", "float"):
        build_controller(out, prec, example=False)
    cl = closed_loop_agreement(d, out, steps=400)
    assert cl["replay_max_du"] <= 1e-9 * 1.4e5 and cl["limit_margin"] <= 1e-9, cl


def test_forces_in_n_or_kn_give_the_same_qp_and_name_its_unit(tmp_path):
    """The flexible rotor with force inputs (ki = 50 N/A folded into Bf) in N (limits
    150 N) and in kN (0.15 kN): the QP measures both in units near their size (128 N,
    0.125 kN), so its data agree to the power-of-two rounding (1000 / 1024) and the
    certificate's figures are labelled in that unit."""
    from ofmpc_gen.certify.instances import problem_from_design
    from ofmpc_gen.design.region import qp_unit_text
    data = json.load(open(ROTOR))
    specs, units = [], []
    for unit, per_newton in (("N", 1.0), ("kN", 1e-3)):
        rotor = dict(data, input_units=unit, input_names=["F_A", "F_B"],
                     Bf=(np.asarray(data["Bf"]) / 50.0 / per_newton).tolist(),
                     u_min=[-150.0 * per_newton] * 2, u_max=[150.0 * per_newton] * 2)
        path = str(tmp_path / f"rotor_{unit}.json")
        json.dump(rotor, open(path, "w"))
        d = build_design(path)
        specs.append(problem_from_design(d).spec)
        units.append(qp_unit_text(d))
    assert units == ["x128 N", "x0.125 kN"]
    n, k = specs
    ratio = (1000.0 / 1024.0)          # 128 N against 0.125 kN = 125 N
    assert np.allclose(k.H, n.H * ratio ** 2, rtol=1e-9, atol=0.0)
    assert np.allclose(k.b_up, n.b_up / ratio, rtol=1e-12)
    assert np.isclose(np.linalg.cond(k.H), np.linalg.cond(n.H), rtol=1e-9)


def test_the_hessian_verdict_is_taken_in_the_qps_units():
    """The delta-u form of the tank with its heater in W: H is 1e12-fold ill-conditioned in
    watts (refused as not positive definite before), of cond < 1e3 in the QP's units; the
    design and the generator take it, as in MW."""
    from ofmpc_gen.codegen.controller import check_generatable
    from ofmpc_gen.codegen.qp import spec_from_record
    conds = []
    for unit in (1.0, 1e6):
        d = build_design(os.path.join(HERE, "mixer.py"),
                         {"plant.P_unit": unit, "formulation": "delta_u"})
        check_generatable(d)
        conds.append(np.linalg.cond(spec_from_record(d).H))
    ev = np.linalg.eigvalsh(build_design(os.path.join(HERE, "mixer.py"),
                                         {"plant.P_unit": 1.0, "formulation": "delta_u"}).qp.H)
    assert ev[0] <= 1e-12 * ev[-1]                 # the design's own H: refused by scale
    assert max(conds) < 1e3 and max(conds) < 2.0 * min(conds)
