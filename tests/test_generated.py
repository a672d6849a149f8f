"""generated/ is what the generator writes today (CI proves it is up to date)."""
import json
import os
import subprocess
import sys

from conftest import ROOT
from ofmpc_gen.pipeline import CHECKED_IN, check, checked_in_root


def test_checked_in_controllers_are_current():
    problems = check(checked_in_root())
    assert problems == [], "run 'python cli.py generate --all':\n" + "\n".join(problems)


def test_check_command_exit_codes(tmp_path):
    ok = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "generate", "--all",
                         "--check"], capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "generate", "--all",
                          "--check", "--root", str(tmp_path)], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode == 1 and "out of date" in bad.stdout


def test_certificates_meet_their_tolerances():
    for name in CHECKED_IN:
        with open(os.path.join(checked_in_root(), name, "certificate.json")) as fh:
            c = json.load(fh)
        assert c["instances"] >= 10000
        assert c["double"]["max_du0"] <= 1e-6 and c["double"]["max_violation"] <= 1e-9
        assert c["float"]["max_du0"] <= c["float"]["tol_du0"]


def test_every_checked_in_qp_is_validated_without_silent_errors_or_many_false_alarms():
    """Each certificate's fresh region draws (every cell of the scheduled folder too): no
    answer wrong with status OK, and false alarms within the held-out check's 0.1 %."""
    root = checked_in_root()
    paths = [os.path.join(d, "certificate.json") for d, _, files in os.walk(root)
             if "certificate.json" in files]
    assert len(paths) >= 9
    for path in paths:
        with open(path) as fh:
            c = json.load(fh)
        for p in ("double", "float"):
            v = c[p]["validation"]
            assert v["failures"] == 0 and v["wrong_with_ok"] == 0, (path, p, v)
            assert v["false_alarms"] <= 0.001 * v["draws"], (path, p, v)


def test_a_folder_rerenders_from_its_design_json_alone():
    """design.json is the boundary: the folder's own design.json and certificate.json give
    back every file, byte for byte, without the plant or the design code's settings."""
    from ofmpc_gen.certify.certificate import Certification
    from ofmpc_gen.codegen.render import render_folder
    from ofmpc_gen.codegen.writer import differences
    for name in CHECKED_IN:
        folder = os.path.join(checked_in_root(), name)
        with open(os.path.join(folder, "design.json"), encoding="utf-8") as fh:
            text = fh.read()
        with open(os.path.join(folder, "certificate.json"), encoding="utf-8") as fh:
            cert = Certification(json.load(fh))
        files = render_folder(text, cert.method, cert.schedule(), cert.to_json(),
                              digest=cert.digest)
        assert differences(folder, files) == [], name


def test_design_record_round_trips_through_json():
    from ofmpc_gen.design import DesignRecord, build_design
    for plant, sets in CHECKED_IN.values():
        d = build_design(plant, sets)
        back = DesignRecord.from_json(d.to_json())
        assert back.to_json() == d.to_json()
        assert back.est.L.tobytes() == d.est.L.tobytes() and back.qp.H.tobytes() == d.qp.H.tobytes()


def test_certificate_metrics_name_no_unit_and_old_keys_are_refused(tmp_path):
    """The error keys carry no unit (an N or W plant is not in amperes; ``input_unit``
    names it): every checked-in certificate uses them, and a folder whose certificate has
    the older "_A" keys is refused with the remedy, and is out of date for generate."""
    from ofmpc_gen.certify.certificate import LEGACY_KEYS, certificate_current, read_certificate
    from ofmpc_gen.design.record import load_record
    import pytest
    from ofmpc_gen.errors import DesignError
    folder = os.path.join(checked_in_root(), "amb_1dof")
    with open(os.path.join(folder, "certificate.json")) as fh:
        text = fh.read()
    assert not any(k in text for k in LEGACY_KEYS)
    assert json.loads(text)["input_unit"] == "A"
    old = json.loads(text)
    old["double"]["tol_du0_A"] = old["double"].pop("tol_du0")
    (tmp_path / "certificate.json").write_text(json.dumps(old))
    with pytest.raises(DesignError) as e:
        read_certificate(str(tmp_path))
    assert "tol_du0_A" in str(e.value) and "regenerate" in str(e.value)
    with open(os.path.join(folder, "design.json")) as fh:
        design_json = fh.read()
    record = load_record(folder)
    assert certificate_current(record, design_json, json.loads(text))
    assert not certificate_current(record, design_json, old)


def test_design_json_holds_each_fact_once_and_an_older_layout_is_refused(tmp_path):
    """Format 4: the name, Ts, N and M at the top level only (DESIGN.md section 4), the
    estimator form, rho, the observer and the target mode in ``options`` only; a folder of
    an older layout is refused with the remedy."""
    import pytest
    from ofmpc_gen.design.record import FORMAT, load_record
    from ofmpc_gen.errors import DesignError
    with open(os.path.join(checked_in_root(), "amb_cone", "design.json")) as fh:
        data = json.load(fh)
    assert data["format"] == FORMAT == 4
    assert not {"name", "Ts", "N", "M"} & set(data["options"])
    assert not {"estimator", "rho", "observer", "target_mode"} & set(data)
    assert data["options"]["target"] == "exact" and len(data["target"]) == 15
    data["format"] = 3
    (tmp_path / "design.json").write_text(json.dumps(data))
    with pytest.raises(DesignError) as e:
        load_record(str(tmp_path))
    assert "layout 3 is not 4" in str(e.value) and "regenerate" in str(e.value)
