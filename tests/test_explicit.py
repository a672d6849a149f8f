"""Explicit MPC over the declared region (bench/explicit.py, bench/explicit_mcu.py): the law
is the exact QP's solution, its search tree leads every point to its region, and the C of
the law returns the same z with the statuses the header names."""
from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest

from conftest import ROOT
from ofmpc_gen.bench.explicit import enumerate_law, law_error, order_by_share
from ofmpc_gen.bench.explicit_tree import build_tree
from ofmpc_gen.bench.explicit_mcu import DIRECT, explicit_folder
from ofmpc_gen.certify.exact_cert import _region

FOLDER = os.path.join(ROOT, "generated", "amb_1dof")


@pytest.fixture(scope="module")
def law():
    with open(os.path.join(FOLDER, "design.json"), encoding="utf-8") as fh:
        record, model, Gt, half = _region(fh.read())
    Gn = Gt * half[None, :]
    law = enumerate_law(record.name, model, Gn, seconds=300.0)
    order_by_share(law, Gn, samples=2000)
    return law, model, Gn, build_tree(law, Gn, direct=DIRECT)


def test_the_law_is_the_exact_qp_on_every_point_of_the_region(law):
    law, model, Gn, _ = law
    assert law.finished and len(law.regions) > 1
    rng = np.random.default_rng(11)
    chk = law_error(law, model, rng.uniform(-1.0, 1.0, (300, Gn.shape[1])) @ Gn.T)
    assert chk["outside"] == 0
    assert chk["max_abs_error"] < 1e-9 and chk["max_row_violation"] < 1e-9
    # the corners of the region box are the hardest points: every input saturated
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * Gn.shape[1])).reshape(Gn.shape[1], -1).T
    chk = law_error(law, model, corners @ Gn.T)
    assert chk["outside"] == 0 and chk["max_abs_error"] < 1e-9


def test_the_search_tree_leads_every_point_to_its_region(law):
    law, _, Gn, tree = law
    rng = np.random.default_rng(12)
    for g in rng.uniform(-1.0, 1.0, (2000, Gn.shape[1])) @ Gn.T:
        phi = law.U.T @ g
        first = law.regions[:DIRECT]
        if any(np.max(c.R @ phi - c.r) <= 0.0 for c in first):
            continue                                  # the regions tested before the tree
        cr = law.regions[tree.locate(phi)]
        assert np.max(cr.R @ phi - cr.r) <= 1e-9 * (1.0 + np.abs(cr.r).max())


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_the_c_of_the_law_returns_its_z_and_says_outside_and_bad_input(law, tmp_path):
    from ofmpc_gen.toolchain.qemu import host_outputs
    law, model, Gn, tree = law
    folder = explicit_folder(FOLDER, law, tree, law.name, Gn, str(tmp_path))
    src = os.path.join(folder, f"{law.name}_qp.c")
    for flag in ([], [f"-D{law.name.upper()}_USE_FLOAT"]):
        subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic",
                        "-Wconversion", "-Wshadow", "-Werror", *flag, "-c", src, "-o",
                        str(tmp_path / "law.o")], check=True, cwd=folder)
    rng = np.random.default_rng(13)
    gs = rng.uniform(-1.0, 1.0, (50, Gn.shape[1])) @ Gn.T
    far = gs[1] + 1e-3 * np.abs(gs[1]).max() * rng.standard_normal(gs.shape[1])  # off range
    bad = gs[0].copy()
    bad[0] = np.nan
    out = host_outputs(folder, np.vstack([gs, far, bad]), function="qp_solve",
                       precision="double", work=str(tmp_path / "host"))
    z = out["outputs"].reshape(len(gs) + 2, -1)
    want = np.array([law.locate(g)[1] for g in gs])
    assert np.max(np.abs(z[:len(gs)] - want)) < 1e-12
    assert np.all(out["status"][:len(gs)] == 0)
    assert out["status"][len(gs)] == 1                  # outside: NOT_CONVERGED
    assert out["status"][-1] == 2 and np.all(z[-1] == 0.0)          # NaN: BAD_INPUT, z = 0


def test_explicit_without_a_folder_is_refused(capsys):
    import cli
    assert cli.main(["bench", "--explicit"]) == 2
    assert "--explicit" in capsys.readouterr().err


def test_explicit_of_a_scheduled_folder_says_it_does_not_apply():
    from ofmpc_gen.bench.explicit_mcu import explicit_case
    out = explicit_case(os.path.join(ROOT, "generated", "amb_flywheel"), 5, "unused")
    assert "scheduled" in out["skipped"]
