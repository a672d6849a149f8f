"""The decentralised PID read off the OF-MPC (seed 4.6.3) as a generated controller of its
own: ``generate --controller pid``.  Same API as the MPC, no QP; the compiled step equals its
Python statement (:class:`ofmpc_gen.design.pid.PidController`) in the certification run on
the nonlinear plant, its command stays inside the input limits, and a plant without the PD
structure is refused with one line."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ofmpc_gen.certify.verify import verify
from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.pid import PidController
from ofmpc_gen.errors import DesignError
from ofmpc_gen.pipeline import generate_pid

HERE = os.path.dirname(__file__)
ROOT = os.path.dirname(HERE)


@pytest.mark.parametrize("plant,sets", [("amb_cone", {"name": "amb_cone_pid"}),
                                        (os.path.join(HERE, "plants", "maglev.py"), {})])
def test_pid_folder_builds_and_matches_its_python_statement(tmp_path, plant, sets):
    out = str(tmp_path / "pid")
    files, info = generate_pid(plant, sets, out)
    name = info["controller"]
    assert not any("_qp" in os.path.basename(f) for f in files)   # no QP files
    with open(os.path.join(out, f"{name}.h")) as fh:
        header = fh.read()
    assert f"{name}_qp_solve" not in header and f"{name}_step" in header
    with open(os.path.join(out, "certificate.json")) as fh:
        assert json.load(fh)["kind"] == "pid"
    rep = verify(out)                      # strict builds in both precisions + closed loop
    assert rep["ok"], rep
    cl = rep["closed_loop"]
    assert cl["max_du"] <= 1e-9 and cl["limit_margin"] <= 1e-9
    assert rep["builds"]["double"]["imports"] == []     # not even sqrt


def test_pid_shrinks_its_command_into_the_limits():
    d = build_design("amb_cone", {})
    ctrl = PidController(d)
    Gu, hu = d.limits.rows
    rng = np.random.default_rng(2)
    hit = 0
    for _ in range(200):       # measurements far off centre: the PD asks beyond the limits
        u, _ = ctrl.step(rng.uniform(-1, 1, d.model.ny) * 4.5e-4)
        du = u - d.info.u0
        assert np.all(Gu @ du <= hu + 1e-12)
        hit += int(np.max(Gu @ du - hu) > -1e-9)
    assert hit > 0


def test_a_plant_without_pd_structure_is_refused_with_one_line(tmp_path):
    with pytest.raises(DesignError) as e:
        generate_pid(os.path.join(HERE, "plants", "servo2.py"), {}, str(tmp_path / "s"))
    assert e.value.field == "controller"
    r = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "generate",
                        os.path.join(HERE, "plants", "servo2.py"), "--controller", "pid",
                        "--out", str(tmp_path / "s2")], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "controller" in r.stderr and "--controller mpc" in r.stderr
