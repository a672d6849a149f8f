"""The package works installed from a wheel, templates included."""
import os
import subprocess
import sys
import zipfile

from conftest import ROOT


def test_wheel_contains_package_and_templates_and_runs(tmp_path):
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                          str(tmp_path / "dist"), ROOT], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    wheels = list((tmp_path / "dist").glob("ofmpc_gen-*.whl"))
    assert len(wheels) == 1
    names = set(zipfile.ZipFile(wheels[0]).namelist())
    for mod in ("ofmpc_gen/design/build.py", "ofmpc_gen/design/plants/amb_cone.py", "ofmpc_gen/cli/__init__.py",
                "ofmpc_gen/sweep/run.py"):
        assert mod in names
    tdir = os.path.join(ROOT, "templates")
    for dp, _, fs in os.walk(tdir):
        for f in fs:
            rel = os.path.relpath(os.path.join(dp, f), tdir).replace(os.sep, "/")
            assert f"ofmpc_gen/templates/{rel}" in names, rel
    assert "ofmpc_gen/templates/firmware/start.c" in names
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                    str(site), str(wheels[0])], check=True, timeout=300)
    code = ("import os, ofmpc_gen, ofmpc_gen.codegen.env as p; "
            "assert 'site' in ofmpc_gen.__file__, ofmpc_gen.__file__; "
            "assert p.templates_dir().is_dir(); "
            "from ofmpc_gen.toolchain.firmware import firmware_dir; "
            "assert os.path.isfile(os.path.join(firmware_dir(), 'meas.S')); "
            "from ofmpc_gen.design.build import build_design; print(build_design('amb_cone').K.shape)")
    env = dict(os.environ, PYTHONPATH=str(site))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "(5, 10)"
