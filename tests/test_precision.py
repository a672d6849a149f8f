"""precision=double: a design whose float build cannot be certified is generated in double
alone, for a part with a double-precision FPU (issue 13: a cart-pole with a rate limit).

The float das loses its working set on such QPs (cond(S_W) ~ 3e4 on the chain of rate
rows of tests/plants/dc_motor.py: float gets the multipliers to 1e-2), so the certificate
refuses float, and says how to get double; with ``precision=double`` only double is
certified, verified and built, and the float build stops with #error.
"""
import json
import os
import subprocess
import sys

import pytest

from conftest import CARTPOLE
from ofmpc_gen.design.scheduled import ScheduleSettings
from ofmpc_gen.errors import DesignError
from ofmpc_gen.pipeline import generate, generate_pid
from ofmpc_gen.toolchain.build import build_controller, folder_precisions
from ofmpc_gen.toolchain.compile import BuildError

RATE = {"du_max": 2.0}


@pytest.fixture(scope="module")
def double_only(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("prec") / "cartpole")
    _, cert = generate(CARTPOLE, {**RATE, "precision": "double"}, out)
    return out, cert


def test_float_failure_names_precision_double(tmp_path):
    with pytest.raises(DesignError) as exc:
        generate(CARTPOLE, RATE, str(tmp_path / "cp"))
    msg = str(exc.value)
    assert exc.value.field == "certificate" and "(float)" in msg
    assert "precision=double" in msg


def test_double_only_certificate_and_header(double_only):
    out, cert = double_only
    assert cert.precisions == ("double",) and "float" not in cert.data
    assert cert.data["precisions"] == ["double"]
    assert cert.data["double"]["validation"]["failures"] == 0
    assert folder_precisions(out) == ("double",)
    header = open(os.path.join(out, "cartpole.h"), encoding="utf-8").read()
    assert "Certified in double only" in header
    build_controller(out, "double")
    with pytest.raises(BuildError) as exc:
        build_controller(out, "float")
    assert "certified in double only" in str(exc.value)


def test_double_only_folder_verifies_in_double(double_only):
    from ofmpc_gen.certify.heldout import held_out
    from ofmpc_gen.certify.verify import verify
    out, _ = double_only
    rep = verify(out, n=1000)
    assert rep["ok"] and rep["precisions"] == ["double"] and "float" not in rep
    h = held_out(out, 300)
    assert [r["precision"] for r in h["rows"]] == ["double"] and h["ok"]


def test_cli_prints_and_checks_a_double_only_folder(double_only):
    out, _ = double_only
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    run = lambda *a: subprocess.run([sys.executable, os.path.join(root, "cli.py"), *a],  # noqa: E731
                                    capture_output=True, text=True, cwd=root)
    r = run("build", out)
    assert r.returncode == 0 and r.stdout.startswith("double:") and "float:" not in r.stdout
    r = run("fuzz", out, "--float", "--runs", "10")
    assert r.returncode == 2 and "precision=double" in r.stderr


def test_the_static_checks_cover_the_certified_precision_only(double_only):
    from ofmpc_gen.toolchain.staticcheck import run_static_checks
    out, _ = double_only
    rep = run_static_checks(out, tools=("gcc",))
    assert rep["ok"], rep
    assert set(rep["stack"]) == {"double"}


def test_precision_double_is_refused_where_it_cannot_apply(tmp_path):
    with pytest.raises(DesignError) as exc:
        generate(CARTPOLE, {**RATE, "precision": "double"}, str(tmp_path / "f"),
                 default_float=True)
    assert exc.value.field == "--float"
    with pytest.raises(DesignError) as exc:
        ScheduleSettings("amb_cone", {"precision": "double"}, "omega", 0.0, 1000.0)
    assert exc.value.field == "precision"
    with pytest.raises(DesignError) as exc:
        generate_pid("amb_1dof", {"precision": "double"}, str(tmp_path / "p"))
    assert exc.value.field == "precision"
    with pytest.raises(DesignError) as exc:
        generate(CARTPOLE, {"precision": "single"}, str(tmp_path / "s"))
    assert exc.value.field == "precision" and "both, double" in str(exc.value)


def test_a_both_precision_certificate_is_not_reused_for_double(double_only, tmp_path):
    """Switching precision re-certifies (the certificate records what it covers)."""
    from ofmpc_gen.certify.certificate import certificate_current
    from ofmpc_gen.design import build_design
    out, cert = double_only
    rec = build_design(CARTPOLE, {**RATE, "precision": "double"})
    assert certificate_current(rec, rec.to_json(), cert.data)
    other = json.loads(json.dumps(cert.data))
    other.pop("precisions")
    assert not certificate_current(rec, rec.to_json(), other)


def test_verify_fails_a_design_that_drops_the_plant_in_its_own_run(tmp_path):
    """cart-pole, du_max = 2 N, M = 1: the certificate's lift-up (seed 1) holds, but the
    design sits on the edge: in verify's runs of other seeds one loop or the other drops
    the pole (which one, and in which seeds, rounding decides: the last bits of the design
    differ per BLAS kernel) while the replayed controllers agree to 1e-11.  Every run that
    loses the plant is FAILED (it raised a cert_offset error before); of 12 seeds about
    half are lost, so at least one is on any machine."""
    from ofmpc_gen.certify.verify import _closed_loop_ok, closed_loop_agreement
    from ofmpc_gen.design.record import load_record
    out = str(tmp_path / "cp1")
    try:
        generate(CARTPOLE, {**RATE, "precision": "double", "M": 1}, out)
    except DesignError as exc:   # the certification run's own end already shows the loss
        assert exc.field == "cert_offset" and "not settled" in str(exc)
        return
    build_controller(out, "double", example=False)
    record = load_record(out)
    runs = [closed_loop_agreement(record, out, seed=s) for s in range(4, 16)]
    lost = [cl for cl in runs if not cl["held"]]
    assert lost, "no run of 12 dropped the pole: the design is no longer on the edge"
    for cl in lost:
        assert cl["replay_max_du"] <= 1e-9 and cl["left_at_s"] > 0
        assert not _closed_loop_ok(cl)
