"""Command line: outputs, JSON contract and bad input (exit 2, one line, no traceback)."""
import json
import os
import subprocess
import sys

import pytest

from conftest import CARTPOLE, DC_MOTOR, MAGLEV, ROOT, SERVO, THERMAL

CLI = [sys.executable, os.path.join(ROOT, "cli.py")]


def run(*args, cwd=None):
    return subprocess.run(CLI + list(args), capture_output=True, text=True, cwd=cwd or ROOT,
                          timeout=120)


def test_plants_lists_builtins_with_units():
    out = run("plants")
    assert out.returncode == 0
    assert "amb_1dof" in out.stdout and "amb_cone" in out.stdout
    assert "beta" in out.stdout and "rad" in out.stdout


def test_design_json_has_the_contract_keys_and_round_trips():
    out = run("design", "amb_cone", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    for key in ("name", "Ts", "A", "B", "Bd", "C", "Q", "R", "P", "N", "M", "H", "F", "G", "h",
                "K", "L", "target", "i0", "i_max", "Ku"):
        assert key in d, key
    assert d["N"] == 30 and d["M"] == 2 and d["Ts"] == 0.25e-3
    assert len(d["L"]) == 15 and len(d["K"]) == 5 and len(d["G"]) == 32
    assert len(d["target"]) == 15 and len(d["target"][0]) == 10
    # printed round-trip exact and sorted
    assert out.stdout == json.dumps(d, sort_keys=True, indent=1) + "\n"


def test_design_summary_and_out_file(tmp_path):
    target = tmp_path / "design.json"
    out = run("design", "amb_1dof", "--set", "Ts=1e-3", "--out", str(target))
    assert out.returncode == 0, out.stderr
    assert "controller 'amb_1dof'" in out.stdout
    d = json.loads(target.read_text())
    assert d["P"][0][0] == pytest.approx(98255756, rel=1e-3)


def test_user_plant_from_path():
    out = run("design", DC_MOTOR, "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["plant"] == "dc_motor"


BAD = [
    (["design", "amb_cone", "--set", "M=31"], "M"),
    (["design", "amb_cone", "--set", "M=0"], "M"),
    (["design", "amb_cone", "--set", "N=2.5"], "N"),
    (["design", "amb_cone", "--set", "alpha=1.2"], "alpha"),
    (["design", "amb_cone", "--set", "alpha=-0.1"], "alpha"),
    (["design", "amb_cone", "--set", "alpha=[0.2,0.3]"], "alpha"),
    (["design", "amb_cone", "--set", "alpha=nan"], "alpha"),
    (["design", "amb_1dof", "--set", "Q=[[0,0],[0,0]]", "--set", "R=[[0]]"], "R"),
    (["design", "amb_cone", "--set", "rho=-1"], "rho"),
    (["design", "amb_cone", "--set", "rho=inf"], "rho"),
    (["design", "amb_cone", "--set", "Ts=0"], "Ts"),
    (["design", "amb_cone", "--set", "Ts=-1e-3"], "Ts"),
    (["design", "amb_cone", "--set", "Ts=nan"], "Ts"),
    (["design", "amb_cone", "--set", "m=0"], "m"),
    (["design", "amb_cone", "--set", "g0=-1e-3"], "g0"),
    (["design", "amb_cone", "--set", "i0=5"], "i0"),
    (["design", "amb_cone", "--set", "i0=7"], "i0"),
    (["design", "amb_cone", "--set", "P=foo"], "P"),
    (["design", "amb_cone", "--set", "P=[[1,0],[0,1]]"], "P"),
    (["design", "amb_cone", "--set", "estimator=ukf"], "estimator"),
    (["design", "amb_cone", "--set", "var_wn=0"], "V0"),
    (["design", "amb_cone", "--set", "var_wd=-1"], "var_wd"),
    (["design", "amb_cone", "--set", "bogus=1"], "bogus"),
    (["design", "amb_cone", "--set", "noequals"], "--set"),
    (["design", "amb_cone", "--set", "name=1abc"], "name"),
    (["design", "amb_1dof", "--set", "Q=[[1,0],[0,nan]]"], "Q"),
    (["design", "amb_1dof", "--set", "Q=[[1,0,0]]"], "Q"),
    (["design", "amb_1dof", "--set", "R=[[-1]]"], "R"),
    (["design", "amb_1dof", "--set", "q0=nan"], "q0"),
    (["design", "amb_cone", "--set", "beta=2"], "beta"),
    (["design", "amb_cone", "--set", "N=0"], "N"),
    (["design", "amb_cone", "--set", "N=501"], "N"),
    (["design", "amb_cone", "--set", "u_frac=0"], "u_frac"),
    (["design", "amb_cone", "--set", "y_max=nan"], "y_max"),
    (["design", "amb_cone", "--set", "du_max=-1"], "du_max"),
    (["design", "amb_cone", "--set", "pid_tau_inv=0"], "pid_tau_inv"),
    (["design", "amb_cone", "--set", "Bd=[[1]]"], "Bd"),
    (["design", "amb_cone", "--set", "target=maybe"], "target"),
    (["design", "amb_cone", "--set", "observer=kalman"], "observer"),
    (["design", "amb_cone", "--set", "Ts=100"], "Ts"),
    (["design", "amb_cone", "--set", "omega=inf"], "omega"),
    (["design", "nonexistent_plant"], "plant"),
    (["design", "missing/plant.py"], "plant"),
    # issue 13: plants the docs allow, options that cannot work, misleading messages
    (["design", CARTPOLE, "--set", 'controlled=["p","theta"]'], "controlled"),
    (["design", CARTPOLE, "--set", 'controlled=["x"]'], "controlled"),
    (["design", CARTPOLE, "--set", "controlled=[0,0]"], "controlled"),
    (["design", CARTPOLE, "--set", "observer=reduced"], "observer"),
    (["design", SERVO, "--set", "alpha=[0.2,0.3]"], "alpha"),
    (["design", SERVO, "--set", "u_min=-1"], "u_max"),
    (["design", MAGLEV, "--set", "u_max=0.5", "--set", "u_min=0"], "u_max"),
    (["design", MAGLEV, "--set", "Ts=0.05"], "N"),
    (["design", MAGLEV, "--set", "P=Q", "--set", "N=2", "--set", "M=2"], "P"),
    (["design", "amb_cone", "--set", "alpha=0"], "P"),
    (["design", "amb_cone", "--set", "alpha=0.05", "--set", "M=1"], "P"),
    (["design", "amb_cone", "--set", "rho=1e200"], "rho"),
    (["design", "amb_cone", "--set", "rho=1.34e154"], "rho"),
    (["design", "amb_cone", "--set", "y_range=oops"], "y_range"),
    (["design", "amb_cone", "--set", "cert_offset=-1"], "cert_offset"),
    (["design", "amb_1dof", "--set", "i0=3"], "i0"),
    (["design", SERVO, "--set", "target=constrained"], "target"),
    (["design", "amb_cone", "--set", "target=constrained", "--set", "target_share=0"],
     "target_share"),
    (["design", "amb_cone", "--set", "target_share=1.5"], "target_share"),
    (["design", "amb_1dof", "--set", "formulation=delta_u", "--set", "Bd=[[1],[0]]"],
     "formulation"),
    (["design", THERMAL, "--set", "formulation=delta_u"], "formulation"),
    (["design", "amb_cone", "--set", "formulation=delta_u", "--set", "P=Q", "--set", "N=10",
      "--set", "M=3", "--set", "alpha=0.3"],
     "P"),
    (["design", "amb_1dof", "--set", "y_max=1e-4", "--set", "y_min=-1e-4", "--set",
      "y_soft=0"], "y_soft"),
    (["design", "amb_cone", "--set", "y_max=1e-4", "--set", "y_min=-1e-4", "--set",
      "y_horizon=31"], "y_horizon"),
    (["generate", "amb_1dof", "--set", "y_max=1e-4", "--out", "/tmp/ofmpc_refused_y"],
     "y_min"),
    (["generate", "amb_cone", "--set", "y_max=1e-4", "--set", "y_min=-1e-4", "--out",
      "/tmp/ofmpc_refused_y"], "y_horizon"),
    (["bench", "--compact"], "--compact"),
    (["simulate", "no_such_plant_or_scenario"], "SCENARIO"),
    (["plants", "missing/plant.py"], "plant"),
]


@pytest.mark.parametrize("argv, field", BAD, ids=[" ".join(a[1:]) for a, _ in BAD])
def test_bad_input_exit_2_one_line_naming_the_field(argv, field, tmp_path):
    out = run(*argv)
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith(f"error: {field}:"), lines[0]
    assert "Traceback" not in out.stderr


CONFIGS = [
    ("{not json", "--config"),
    ("[1, 2, 3]", "--config"),
    ('{"alpha": 3}', "alpha"),
    ('{"N": "twelve"}', "N"),
    (b"\xff\xfe\x00binary", "--config"),
]


@pytest.mark.parametrize("content, field", CONFIGS)
def test_malformed_config_files(tmp_path, content, field):
    path = tmp_path / "cfg.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    out = run("design", "amb_cone", "--config", str(path))
    assert out.returncode == 2
    assert out.stderr.startswith(f"error: {field}:") and "Traceback" not in out.stderr


def test_realistic_small_noise_variances_are_accepted():
    """A relative definiteness test: (1 um)^2 = 1e-12 m^2 of sensor noise is fine."""
    out = run("design", "amb_cone", "--set", "var_wn=1e-12")
    assert out.returncode == 0, out.stderr


def test_plants_lists_a_user_plant():
    out = run("plants", CARTPOLE)
    assert out.returncode == 0 and "cartpole" in out.stdout and "F_max" in out.stdout


def test_unreadable_config_and_set_overrides_config(tmp_path):
    out = run("design", "amb_cone", "--config", str(tmp_path / "missing.json"))
    assert out.returncode == 2 and out.stderr.startswith("error: --config:")
    path = tmp_path / "cfg.json"
    path.write_text('{"M": 3, "alpha": 0.2}')
    out = run("design", "amb_cone", "--config", str(path), "--set", "M=4", "--json")
    d = json.loads(out.stdout)
    assert d["M"] == 4 and d["overrides"]["alpha"] == 0.2


def test_generate_refuses_a_folder_with_foreign_files(tmp_path):
    (tmp_path / "mine.c").write_text("int x;")
    out = run("generate", "amb_1dof", "--out", str(tmp_path))
    assert out.returncode == 2 and out.stderr.startswith("error: --out:")
    assert (tmp_path / "mine.c").read_text() == "int x;"


def test_out_file_is_not_half_written_on_error(tmp_path):
    target = tmp_path / "design.json"
    target.write_text("user data")
    out = run("design", "amb_cone", "--set", "alpha=2", "--out", str(target))
    assert out.returncode == 2
    assert target.read_text() == "user data"


def test_generate_method_ipm_certifies_that_method_alone_and_reuses_it(tmp_path):
    """--method ipm: the interior point certified uncapped and kept (a part short of flash);
    the certificate says it was asked for and is reused by the next generate."""
    import time
    out = str(tmp_path / "ipm")
    r = run("generate", "amb_1dof", "--method", "ipm", "--out", out)
    assert r.returncode == 0, r.stderr
    with open(os.path.join(out, "certificate.json")) as fh:
        cert = json.load(fh)
    assert cert["method"] == "ipm" and cert["method_request"] == ["ipm"]
    assert cert["alternatives"] == {}
    t = time.time()
    r = run("generate", "amb_1dof", "--method", "ipm", "--out", out)
    assert r.returncode == 0 and time.time() - t < 20      # reused, not re-certified
    r = run("generate", "amb_1dof", "--method", "das", "--out", str(tmp_path / "das"),
             "--set", "N=50", "--set", "M=45")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "--method" in r.stderr and "das" in r.stderr
