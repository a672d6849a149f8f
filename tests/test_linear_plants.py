"""Plants that were not written by us: linear plants from files (.json / .npz / .mat, state
space and second-order rotor form), plant parameters in their own namespace, defaults taken
from the plant (horizon, moves, weights, noise, region), the PD read-off only where the
states are [y; dy/dt], and the exact reference on a badly scaled QP."""
import json
import re
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import CARTPOLE, ROOT
from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.options import default_horizon, default_moves
from ofmpc_gen.design.plants import get_plant
from ofmpc_gen.errors import DesignError

PLANTS = os.path.join(ROOT, "tests", "plants")
ROTOR = os.path.join(PLANTS, "flex_rotor.json")
AFTI = os.path.join(PLANTS, "afti16.json")
TANK = os.path.join(PLANTS, "quadtank.py")
CSTR = os.path.join(PLANTS, "cstr.py")
CLI = [sys.executable, os.path.join(ROOT, "cli.py")]


def run(*args):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


def _rotor_doc():
    with open(ROTOR) as fh:
        return json.load(fh)


def test_second_order_file_builds_the_state_space_of_m_d_k():
    doc = _rotor_doc()
    spec = get_plant(ROTOR)
    pm = spec.instantiate()
    assert pm.nx == 6 and pm.nu == 2 and pm.nd == 2 and pm.ny == 2
    assert pm.state_names == ("y_c", "tilt", "bend", "dy_c", "dtilt", "dbend")
    d = build_design(ROTOR)
    M, K, Dm = (np.array(doc[k]) for k in ("M", "K", "D"))
    Minv = np.linalg.inv(M)
    # the linearised continuous model is [[0 I], [-M^-1 K, -M^-1 D]]: its ZOH is the design's
    from scipy.linalg import expm
    Ac = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ Dm]])
    assert np.allclose(d.model.A, expm(Ac * d.Ts), rtol=1e-9, atol=1e-12)
    assert np.allclose(d.model.C, np.hstack([np.array(doc["Cq"]), np.zeros((2, 3))]))


def test_the_same_plant_as_npz_mat_and_json_gives_the_same_design(tmp_path):
    from scipy.io import savemat
    doc = _rotor_doc()
    arrays = {k: (np.array(v) if not isinstance(v, str) else v) for k, v in doc.items()}
    npz, mat = tmp_path / "flex_rotor.npz", tmp_path / "flex_rotor.mat"
    np.savez(npz, **{k: np.array(v) for k, v in arrays.items()})
    savemat(mat, {k: (np.array(v, dtype=object) if isinstance(v, list) and isinstance(v[0], str)
                      else v) for k, v in arrays.items()})
    ref = build_design(ROTOR)
    for path in (npz, mat):
        d = build_design(str(path))
        assert d.info.output_names == ref.info.output_names
        assert d.Ts == ref.Ts and d.N == ref.N and d.M == ref.M
        assert np.array_equal(d.model.A, ref.model.A) and np.array_equal(d.K, ref.K)


@pytest.mark.parametrize("change, key, words", [
    ({"M": None}, "K", "second-order form"),                     # K without M
    ({"K": [[1, 0], [0, 1]]}, "K", "3x3"),
    ({"M": [[1, 0, 0], [0, 0, 0], [0, 0, 1]]}, "M", "singular"),
    ({"Cq": [[1, "x", 0], [1, 0, 0]]}, "Cq", "numeric"),
    ({"Bf": [[float("nan"), 0], [0, 1], [0, 1]]}, "Bf", "finite"),
    ({"u_min": [-3, -3, -3]}, "u_min", "2 entries"),
    ({"u_max": None}, "u_max", "together"),
    ({"colour": "red"}, "colour", "unknown key"),
])
def test_a_malformed_file_is_refused_in_one_line_naming_the_key(tmp_path, change, key, words):
    doc = _rotor_doc()
    for k, v in change.items():
        if v is None:
            doc.pop(k)
        else:
            doc[k] = v
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc).replace("NaN", "NaN"))
    with pytest.raises(DesignError) as exc:
        build_design(str(path))
    assert exc.value.field == key and words in str(exc.value) and "bad.json" in str(exc.value)
    out = run("design", str(path))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    assert "Traceback" not in out.stderr and key in out.stderr


def test_state_space_file_refuses_feedthrough_and_unreadable_files(tmp_path):
    doc = json.load(open(AFTI))
    doc["D"] = [[0, 1], [0, 0]]
    p = tmp_path / "d.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(DesignError, match="strictly proper"):
        build_design(str(p))
    q = tmp_path / "broken.npz"
    q.write_bytes(b"not a zip file")
    out = run("design", str(q))
    assert out.returncode == 2 and "cannot read broken.npz" in out.stderr
    assert "Traceback" not in out.stderr


def test_defaults_come_from_the_plant():
    assert default_moves(30, 1) == 10 and default_moves(30, 2) == 5 and default_moves(30, 5) == 2
    assert default_moves(3, 1) == 3
    assert default_horizon(0.9, 5) == 30                  # stable: 30
    assert default_horizon(1.313443, 5) == 13             # 1.313^8 <= 10 < 1.313^9
    assert default_horizon(1.0001, 5) == 30               # slow growth: capped
    d = build_design(AFTI)                                # no N, M, alpha, P, var_wn, Ts given
    assert (d.N, d.M, d.options.weights.P) == (13, 5, "dare")
    assert d.Ts == 0.05
    rotor = build_design(ROTOR)                           # no Ts in the file: from w_max
    w = np.max(np.abs(np.log(np.linalg.eigvals(rotor.model.A)))) / rotor.Ts
    assert rotor.Ts == 5e-5 and rotor.Ts <= 0.2 / w * (1 + 1e-9)
    # the estimator assumes the certification run's noise: 1 % of the range, squared
    assert np.allclose(np.diag(rotor.est.V), (0.01 * 0.4e-3) ** 2)


def test_region_of_a_modal_rotor_is_at_the_air_gap_scale():
    from ofmpc_gen.design.region import default_region
    r = default_region(build_design(ROTOR))
    assert np.all(r.x[:3] < 5 * 0.4e-3)       # not the 0.4 mm x 3142 1/s of every coordinate
    assert "least-squares" in r.source["xhat"]


def test_units_of_the_disturbance_do_not_decide_the_verdict(tmp_path):
    doc = _rotor_doc()
    doc["Bdf"] = (1000.0 * np.array(doc["Bdf"])).tolist()      # forces in kN
    p = tmp_path / "kn.json"
    p.write_text(json.dumps(doc))
    a, b = build_design(ROTOR), build_design(str(p))
    assert np.allclose(a.K, b.K, rtol=1e-9)


def test_plant_parameters_have_their_own_namespace(tmp_path):
    # a cart-pole whose cart mass is called M, as the literature names it
    src = open(CARTPOLE).read()
    assert 'positive_param("mc"' in src
    clash = tmp_path / "cartpole_m.py"
    clash.write_text(src.replace('positive_param("mc"', 'positive_param("M"')
                     .replace('p["mc"]', 'p["M"]'))
    base = build_design(str(clash))
    heavy = build_design(str(clash), {"plant.M": 2.0 * base.info.params["M"]})
    assert heavy.info.params["M"] == 2.0 * base.info.params["M"]
    assert heavy.M == base.M                                  # the design option untouched
    moves = build_design(str(clash), {"M": 2})
    assert moves.M == 2 and moves.info.params["M"] == base.info.params["M"]
    with pytest.raises(DesignError, match="not a parameter"):
        build_design(str(clash), {"plant.nope": 1.0})


def test_pd_read_off_only_where_the_states_are_rates():
    tank = build_design(TANK)             # C = [I 0] on four levels: no rates
    assert tank.pd is None
    out = run("generate", TANK, "--controller", "pid", "--out", os.devnull + "_x")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert build_design("amb_1dof").pd is not None


def test_a_plant_whose_build_raises_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "bad_build.py"
    bad.write_text(open(CSTR).read().replace("brentq(f, 325.0, 355.0)", "brentq(f, 400.0, 401.0)"))
    out = run("design", str(bad))
    assert out.returncode == 2 and "build() failed" in out.stderr and "Traceback" not in out.stderr


def test_exact_reference_polishes_a_badly_scaled_qp():
    """The aircraft's QP (|g| ~ 3e4, cond(H) ~ 3e5): unscaled, Clarabel stopped AlmostSolved
    6e-3 deg off; equilibrated it is polished and KKT-exact."""
    from ofmpc_gen.certify.instances import problem_from_design
    from ofmpc_gen.certify.region import region_instances
    from ofmpc_gen.design.exact_qp import solve_exact
    from ofmpc_gen.certify.instances import exact_data
    d = build_design(AFTI)
    prob = problem_from_design(d)
    draws = region_instances(d, 200, 5)
    bad = 0
    for p in draws.g:
        H, g, G, h = exact_data(prob.spec, p)
        sol = solve_exact(H, g, G, h)
        bad += not sol.polished
        assert sol.residuals.stationarity <= 1e-9 * max(1.0, float(np.max(np.abs(g))))
        assert sol.residuals.primal_infeasibility <= 1e-9
    assert bad == 0


def test_flexible_rotor_from_a_file_generates_certifies_both_precisions_and_verifies(tmp_path):
    out_dir = tmp_path / "flex"
    gen = run("generate", ROTOR, "--out", str(out_dir))
    assert gen.returncode == 0, gen.stderr
    cert = json.load(open(out_dir / "certificate.json"))
    assert cert["double"]["iterations"] and cert["float"]["iterations"]
    # how much of the declared region the certification run uses, in the file and printed
    reach = cert["region_run_reach"]
    assert len(reach["xhat"]) == len(cert["region"]["xhat"]) and 0 < max(reach["xhat"]) <= 1
    assert re.search(r"\n  the certification run (uses at most|leaves the declared region)",
                     gen.stdout)
    assert "note: y_range: the plant declares no sensor range" in gen.stderr
    ver = run("verify", str(out_dir), "--held-out", "1000")
    assert ver.returncode == 0, ver.stdout + ver.stderr
    ver = run("verify", str(out_dir))
    assert ver.returncode == 0, ver.stdout + ver.stderr
    tol = cert["double"]["tol_du0"]         # the certificate's own, relative to the inputs
    assert f"(tol {tol:g})" in ver.stdout      # the replay's tolerance is printed
