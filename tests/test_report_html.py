"""``report --html``: one self-contained page, loaded in headless Chromium (through the
DevTools protocol, tests/cdp.py): it renders, every figure decodes, no console error."""
import os
import re
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT
from cdp import CHROMIUM, Browser

CLI = [sys.executable, os.path.join(ROOT, "cli.py")]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A quick report of one scenario with the section of a small sweep."""
    from ofmpc_gen.sweep import SweepSpec, run_sweep
    from ofmpc_gen.sweep.space import parse_axes
    base = tmp_path_factory.mktemp("html")
    sweep = str(base / "sweep")
    run_sweep(SweepSpec(plant="amb_1dof", axes=tuple(parse_axes(["alpha=0.3,0.8",
                                                                  "rho=0.5,2"], None)),
                        groups=("radius", "sens", "load")), sweep, scheduler="serial")
    out = str(base / "report")
    r = subprocess.run(CLI + ["report", "--out", out, "--quick", "--only", "amb1dof-step",
                              "--sweep", sweep], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return os.path.join(out, "report.html")


def test_the_page_is_self_contained(report):
    with open(report, encoding="utf-8") as fh:
        text = fh.read()
    srcs = re.findall(r'(?:src|href)="([^"#][^"]*)"', text)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs), \
        [s[:40] for s in srcs if not s.startswith("data:")]
    assert "Design sweep" in text and "Pareto front" in text and "Claims" in text
    assert os.path.isfile(os.path.join(os.path.dirname(report), "report.md"))


@pytest.mark.skipif(not shutil.which(CHROMIUM), reason="chromium is not installed "
                                                       "(.ci/run installs it)")
def test_the_page_renders_in_headless_chromium(report, tmp_path):
    with Browser() as b:
        page = b.load("file://" + os.path.abspath(report))
        shot = b.screenshot(str(tmp_path / "report.png"))
    assert page["errors"] == []
    n = len(page["images"])
    assert n >= 4                         # the scenario's figures and three Pareto plots
    assert page["figures"] == page["figures_loaded"] == str(n)
    assert all(w > 100 for w in page["images"])
    assert page["title"] == "ofmpc_gen report"
    for words in ("Claims", "Design sweep", "Pareto front", "Every candidate", "amb1dof-step"):
        assert words in page["text"], words
    assert os.path.getsize(shot) > 10000


def test_report_bad_input(tmp_path):
    for extra, field in ((["--only", "nope"], "--only"),
                         (["--sweep", str(tmp_path)], "--sweep")):
        r = subprocess.run(CLI + ["report", "--out", str(tmp_path / "r"), *extra],
                           capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert r.returncode == 2 and r.stderr.startswith(f"error: {field}:"), r.stderr
