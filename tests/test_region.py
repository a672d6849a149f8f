"""The declared region of a certificate (issue 12): derived from the plant, overridable,
drawn over its box, vertices, faces and critical-region boundaries, searched for the worst,
stated in certificate.json and the header, and checked out of sample (verify --held-out)."""
import json
import math
import os

import numpy as np
import pytest

from ofmpc_gen.certify.heldout import _row, held_out
from ofmpc_gen.certify.region import (MIX, failure_bound, region_instances, statement,
                                      worst_search)
from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.exact_qp import active_set
from ofmpc_gen.design.record import load_record
from ofmpc_gen.design.region import Region, default_region, disturbance_reach, gradient_map
from ofmpc_gen.errors import DesignError
from ofmpc_gen.pipeline import checked_in_root

HERE = os.path.dirname(__file__)


@pytest.fixture(scope="module")
def cone():
    return load_record(os.path.join(checked_in_root(), "amb_cone"))


def test_default_region_follows_the_plant(cone):
    reg = default_region(cone)
    rng = np.asarray(cone.y_range, float) * np.ones(cone.model.ny)
    # the cone's outputs select its position states: those span the air gap
    cols = np.argmax(np.abs(cone.model.C), axis=1)
    assert np.allclose(reg.x[cols], rng / np.abs(cone.model.C[np.arange(5), cols]))
    others = np.setdiff1d(np.arange(cone.model.nx), cols)
    assert np.all(reg.x[others] > 10 * np.max(rng))            # velocities: range x rate
    assert np.allclose(reg.d, disturbance_reach(cone))
    assert np.allclose(reg.r, 0.25 * (cone.targets.Hsel @ rng))
    assert all(v.startswith("derived") for v in reg.source.values())


def test_region_options_override_and_bad_values_name_the_setting():
    d = build_design("amb_1dof", {"region_x": [1e-4, 0.02], "region_d": 3.0, "region_r": 5e-5})
    reg = default_region(d)
    assert np.allclose(reg.x, [1e-4, 0.02]) and np.allclose(reg.d, 3.0)
    assert np.allclose(reg.r, 5e-5) and set(reg.source.values()) == {"given"}
    for key, bad in (("region_x", [-1e-4, 0.02]), ("region_x", [1e-4, 0.02, 1.0]),
                     ("region_d", "abc"), ("region_r", float("nan"))):
        with pytest.raises(DesignError) as e:      # refused at design time, naming the key
            build_design("amb_1dof", {key: bad})
        assert e.value.field == key


def test_gradient_map_is_the_controllers_gradient(cone):
    Gt, Ut = gradient_map(cone)
    rng = np.random.default_rng(0)
    nx, nd = cone.model.nx, cone.model.nd
    for _ in range(20):
        theta = rng.normal(size=Gt.shape[1])
        x, d, r = theta[:nx], theta[nx:nx + nd], theta[nx + nd:]
        xt, ut = cone.targets(d, r)
        assert np.allclose(Gt @ theta, cone.qp.gradient(x - xt, ut), rtol=1e-10, atol=1e-9)
        assert np.allclose(Ut @ theta, ut, rtol=1e-10, atol=1e-12)


def test_region_draws_cover_the_box_its_vertices_and_critical_boundaries(cone):
    n = 400
    a = region_instances(cone, n, seed=3)
    b = region_instances(cone, n, seed=3)
    assert np.array_equal(a.theta, b.theta)                       # reproducible
    w = a.region.half_widths
    assert np.all(np.abs(a.theta) <= w * (1 + 1e-12))
    counts = np.bincount(a.kind, minlength=4)
    assert np.all(counts >= np.floor(np.array(MIX) * n))
    assert np.allclose(np.abs(a.theta[a.kind == 1]), w)           # vertices
    Gt, _ = gradient_map(cone)
    H, G, h = cone.qp.H, cone.qp.G, cone.qp.h
    changed = 0
    for th in a.theta[a.kind == 3][:20]:                          # on a boundary: the active
        lo = active_set(H, Gt @ (th * (1 - 1e-4)), G, h)          # set differs on either side
        hi = active_set(H, Gt @ (th * (1 + 1e-4)), G, h)
        changed += int(not np.array_equal(lo, hi))
    assert changed >= 1


def test_worst_search_climbs_to_the_worst_corner():
    w = np.array([1.0, 2.0, 0.5])
    reg = Region(x=w, d=np.zeros(0), r=np.zeros(0), source={})
    target = np.array([1.0, -2.0, 0.5])                           # a vertex

    def score(gs):
        return -np.sum((gs - target) ** 2, axis=1)

    starts = np.random.default_rng(1).uniform(-0.2, 0.2, (8, 3))
    worst = worst_search(np.eye(3), reg, score, starts, budget=2000, seed=2)
    assert worst.evaluations <= 2000
    assert worst.score > -1e-2 and np.allclose(worst.theta, target, atol=0.1)
    assert worst.score >= float(np.max(score(starts)))


def test_the_statement_is_ln_one_over_beta_over_n():
    assert failure_bound(4000) == pytest.approx(math.log(1000) / 4000)
    assert "below 0.00173" in statement(4000, 0) and "confidence 0.999" in statement(4000, 0)
    assert "not certified" in statement(4000, 1)


def test_checked_in_certificates_state_their_region_and_statement():
    for name in ("amb_1dof", "amb_cone", "amb_cone_m5"):
        folder = os.path.join(checked_in_root(), name)
        with open(os.path.join(folder, "certificate.json")) as fh:
            cert = json.load(fh)
        assert set(cert["region"]) >= {"xhat", "dhat", "r", "source"}
        for prec in ("double", "float"):
            e = cert[prec]
            assert e["validation"]["failures"] == 0 and e["validation"]["draws"] >= 4000
            assert "below" in e["validation"]["statement"]
            assert e["search"]["evaluations"] > 0
            if cert["method"] == "das":   # the search's worst is solved at the count
                _check_worst_at_count(load_record(folder), prec, e)
        with open(os.path.join(folder, f"{name}.h")) as fh:
            header = fh.read()
        assert "region" in header.lower() and "xhat" in header


def _check_worst_at_count(record, prec, entry):
    from ofmpc_gen.certify.das_run import DasRun
    from ofmpc_gen.codegen.qp import spec_from_record
    from ofmpc_gen.design.exact_qp import solve_exact
    spec = spec_from_record(record)
    g = np.asarray(entry["search"]["worst_g"], float)
    res = DasRun(spec, prec, entry["iterations"]).solve(g[None, :])
    ref = solve_exact(spec.H, g, spec.G(), spec.h())
    nu = spec.nu
    assert np.max(np.abs(res.z[0, :nu] - ref.z[:nu])) <= entry["tol_du0"]
    assert int(res.status[0]) == 0


def _synthetic_rows():
    from ofmpc_gen.codegen.qp import QpSolverSpec
    spec = QpSolverSpec(name="t", H=np.eye(1), Ku=np.eye(1), b_up=1.0, b_lo=1.0, M=1)
    zr = np.array([[0.5], [1.0], [-0.2]])
    return spec, -zr, zr          # instances g = -z*: the unconstrained minimisers


def test_held_out_counts_a_silent_error_and_a_false_alarm():
    spec, ps, zr = _synthetic_rows()
    ok = _row("double", 1e-6, zr.copy(), np.zeros(3, int), zr, spec, ps, 1)
    assert ok.ok and ok.beyond_tol == 0
    wrong = zr.copy()
    wrong[1, 0] = 0.9
    silent = _row("double", 1e-6, wrong, np.zeros(3, int), zr, spec, ps, 1)
    assert silent.wrong_ok == 1 and not silent.ok
    alarm = _row("double", 1e-6, zr.copy(), np.array([0, 1, 0]), zr, spec, ps, 1)
    assert alarm.false_alarm == 1 and not alarm.ok               # 1 of 3 > 0.1 %


def test_held_out_on_a_user_plant(tmp_path):
    """A non-bearing plant (tests/plants/maglev.py): generated, then 2,000 fresh draws over
    its region solved by the shipped solver in both precisions: none beyond tolerance."""
    from ofmpc_gen.pipeline import generate
    out = str(tmp_path / "maglev")
    generate(os.path.join(HERE, "plants", "maglev.py"), {}, out)
    rep = held_out(out, n=2000, seed=5)
    assert rep["ok"], rep["rows"]
    for row in rep["rows"]:
        assert row["beyond_tol"] == 0 and row["wrong_ok"] == 0


@pytest.mark.parametrize("precision", ["double", "float"])
def test_far_outside_the_region_a_wrong_answer_is_flagged(tmp_path, precision):
    """|g| up to 1e8 (far beyond any region): the shipped das solver's answers may be wrong
    in float, but never with status OK (the status's tolerances are capped at the
    certified accuracy)."""
    from ofmpc_gen.certify.instances import problem_from_design
    from ofmpc_gen.certify.certificate import read_certificate
    from ofmpc_gen.certify.verify import shipped_solver
    from ofmpc_gen.design.exact_qp import solve_exact
    folder = os.path.join(checked_in_root(), "amb_cone")
    rec, cert = load_record(folder), read_certificate(folder)
    spec = problem_from_design(rec).spec
    G, h, nu = spec.G(), spec.h(), spec.nu
    tol = 1e-6 if precision == "double" else 1e-3
    base = region_instances(rec, 60, seed=9).g
    solver = shipped_solver(folder, spec, precision, str(tmp_path), cert.method)
    wrong = 0
    for scale in (1e6, 1e8):
        for g0 in base:
            g = g0 / np.max(np.abs(g0)) * scale
            z, status, _ = solver.solve(g)
            bad = np.max(np.abs(z[:nu] - solve_exact(spec.H, g, G, h).z[:nu])) > tol
            assert not (bad and status == 0), (scale, g)
            assert np.all(G @ z <= h + 1e-9 * np.max(h))
            wrong += int(bad)
    if precision == "float":
        assert wrong > 0     # float cannot solve these: the test sees the flag at work
