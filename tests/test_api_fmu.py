"""The Python API (docs/python-api.md, executed here), the FMU of ``cli.py fmu`` (validated
and simulated by FMPy, every period's u equal to the ctypes-bound C step), and the CLI's
conventions (--version, a closed pipe)."""
import filecmp
import os
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

from conftest import ROOT
import ofmpc_gen as og
from ofmpc_gen.cli import main

DOCS = os.path.join(ROOT, "docs", "python-api.md")


def test_the_api_docs_examples_run(tmp_path, monkeypatch):
    """Every ```python block of docs/python-api.md, in order, in a fresh folder."""
    monkeypatch.chdir(tmp_path)
    with open(DOCS, encoding="utf-8") as fh:
        blocks = re.findall(r"```python\n(.*?)```", fh.read(), re.S)
    assert len(blocks) >= 5
    ns: dict = {}
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/python-api.md block {i + 1}", "exec"), ns)  # noqa: S102
    res, ctl = ns["res"], ns["ctl"]
    assert abs(res.y[-1, 0] - 5e-5) < 1e-6 and set(res.status.tolist()) == {0}
    assert ctl.precision == "double" and (tmp_path / "lift_up.png").is_file()
    assert (tmp_path / "out" / "amb_1dof" / "amb_1dof.fmu").is_file()


def test_the_top_level_names_and_their_errors():
    for name in ("design", "generate", "load", "Controller", "DesignRecord", "DesignError",
                 "PlantSpec", "CoilMap", "PlantModel", "positive_param"):
        assert name in dir(og) and getattr(og, name) is not None
    with pytest.raises(AttributeError):
        og.no_such_name  # noqa: B018
    with pytest.raises(og.DesignError) as exc:
        og.design("amb_1dof", bogus=1)
    assert exc.value.field == "bogus"
    with pytest.raises(og.DesignError) as exc:
        og.design(3.0)
    assert exc.value.field == "plant"


def test_import_is_fast_and_lazy():
    code = ("import sys, ofmpc_gen; "
            "print(int(any(m in sys.modules for m in ('casadi', 'scipy', 'ofmpc_gen.api'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "0"


def test_the_old_plants_path_works_and_names_the_new_one():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sys.modules.pop("ofmpc_gen.plants", None)
        from ofmpc_gen.plants.base import PlantSpec
        from ofmpc_gen.plants import get_plant
    assert PlantSpec is og.PlantSpec and get_plant("amb_1dof").name == "amb_1dof"
    assert any("ofmpc_gen.design.plants" in str(w.message) for w in caught)


def test_generate_from_python_and_from_the_cli_write_the_same_folder(tmp_path):
    """The same design through og.generate (from a DesignRecord) and cli.py generate (both
    reuse the checked-in certificate of the design: no certification run here)."""
    a, b = tmp_path / "api", tmp_path / "cli"
    ctl = og.generate(og.design("amb_1dof"), str(a))
    assert main(["generate", "amb_1dof", "--out", str(b)]) == 0
    files = sorted(f for f in os.listdir(b) if f != "build")
    assert sorted(f for f in os.listdir(a) if f != "build") == files
    match, mismatch, errors = filecmp.cmpfiles(a, b, files, shallow=False)
    assert mismatch == [] and errors == []
    u, status = ctl.step([1e-5])
    assert status == 0 and np.all(np.isfinite(u))


@pytest.mark.parametrize("plant,default_float", [("amb_1dof", False), ("amb_cone", True)])
def test_the_fmu_validates_and_matches_the_c_step(plant, default_float, tmp_path):
    """FMPy validates the FMU; stepped period by period it returns the ctypes-bound build's
    u (the folder's default precision: double, and float for the --float cone) bit for
    bit; simulate_fmu runs it."""
    fmpy = pytest.importorskip("fmpy")
    from fmpy.fmi2 import FMU2Slave
    from fmpy.validation import validate_fmu
    from ofmpc_gen.pipeline import generate
    out = str(tmp_path / plant)
    generate(plant, {}, out, default_float=default_float)
    path = str(tmp_path / f"{plant}.fmu")
    assert main(["fmu", out, "--out", path]) == 0
    assert validate_fmu(path) == []
    md = fmpy.read_model_description(path)
    assert md.coSimulation is not None
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(path, unzipdir=str(tmp_path / "unzipped"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    ctl = og.load(out)
    assert float(md.defaultExperiment.stepSize) == ctl.Ts
    assert ctl.precision == ("float" if default_float else "double")
    ny, nr, nu = ctl.record.model.ny, ctl.record.targets.Hsel.shape[0], ctl.record.model.nu
    y0 = np.asarray(ctl.record.info.y0, float)
    rng = np.random.default_rng(5)
    ts = ctl.Ts
    same, statuses = 0, set()
    for k in range(500):
        y = y0 + 1e-4 * np.sin(0.03 * k + np.arange(ny)) + 1e-6 * rng.standard_normal(ny)
        r = y0[ctl.record.targets.Hsel.argmax(axis=1)] + (3e-5 if k > 250 else 0.0)
        fmu.setReal([vr[f"y[{i + 1}]"] for i in range(ny)], list(y))
        fmu.setReal([vr[f"r[{i + 1}]"] for i in range(nr)], list(r))
        fmu.doStep(currentCommunicationPoint=k * ts, communicationStepSize=ts)
        uf = np.array(fmu.getReal([vr[f"u[{i + 1}]"] for i in range(nu)]))
        sf = fmu.getInteger([vr["status"]])[0]
        uc, sc = ctl.step(y, r)
        same += int(np.array_equal(uf, uc) and sf == sc)
        statuses.add(sc)
    fmu.terminate()
    fmu.freeInstance()
    assert same == 500, f"{500 - same} of 500 periods differ"
    res = fmpy.simulate_fmu(path, stop_time=50 * ts, output=["u[1]", "status"])
    assert len(res) >= 50 and np.all(np.isfinite(res["u[1]"]))


def test_a_scheduled_folder_is_refused_for_an_fmu(capsys):
    assert main(["fmu", os.path.join(ROOT, "generated", "amb_flywheel")]) == 2
    assert "one cell" in capsys.readouterr().err


def test_version_and_a_closed_pipe():
    out = subprocess.run([sys.executable, "cli.py", "--version"], capture_output=True,
                         text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == f"ofmpc_gen {og.__version__}"
    proc = subprocess.Popen([sys.executable, "cli.py", "plants"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT)
    proc.stdout.readline()
    proc.stdout.close()                           # the reader goes away (| head -1)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and "Traceback" not in err and "Broken" not in err
