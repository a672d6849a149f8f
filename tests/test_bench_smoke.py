"""Smoke tests of the benchmark (issue 5): it runs and reports; no timing is asserted."""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from conftest import ROOT
from ofmpc_gen.cli import bench as cli_bench
from ofmpc_gen.cli import main
from ofmpc_gen.bench import format_notes, format_table
from ofmpc_gen.bench.ours import write_controller
from ofmpc_gen.design.build import build_design
from ofmpc_gen.toolchain.emulate import missing_tools

MISSING = missing_tools(host=True)
needs_qemu = pytest.mark.skipif(bool(MISSING), reason=f"not installed: {', '.join(MISSING)} "
                                                       "(.ci/run installs them)")


def test_bench_quick_runs(tmp_path, capsys):
    mcu = [] if MISSING else ["--mcu", "--steps", "8"]
    rc = main(["bench", "--quick", "--plant", "amb_1dof", "--json",
                         "--work", str(tmp_path), *mcu])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    (case,) = report["cases"]
    if mcu:        # the MCU rows of the bench's own rendering of the controller
        assert report["mcu"]["ok"] and len(case["mcu"]["rows"]) == 6
        assert {r["calls"] for r in case["mcu"]["rows"]} == {8}
    assert "error" not in case, case.get("error")
    names = [r["solver"] for r in case["rows"]]
    for ours in ("ours QP (double)", "ours QP (float)", "ours step (double)",
                 "ours step (float)"):
        assert ours in names
    assert 0.0 <= case["active_fraction"] <= 1.0
    assert isinstance(case["skipped"], dict)
    qp = case["rows"][names.index("ours QP (double)")]
    assert qp["max_du0"] is not None and qp["iterations"]["median"] >= 1
    text = format_table(report) + "\n" + format_notes(report)
    assert "ours QP (double)" in text and "amb_1dof" in text
    for name in case["skipped"]:
        assert f"skipped {name}" in text


def test_bench_parser_wires_into_a_cli():
    import argparse
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    cli_bench.add_parsers(sub)
    args = parser.parse_args(["bench", "--quick", "--M", "2", "--M", "5"])
    assert args.M == [2, 5] and args.quick and set(cli_bench.COMMANDS) == {"bench"}


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="arm-none-eabi-gcc not installed")
@pytest.mark.parametrize("target", ["cortex-m4f", "cortex-m7"])
def test_mcu_build(tmp_path, target):
    from ofmpc_gen.toolchain.mcu import mcu_build
    out = write_controller(build_design("amb_cone", {}), str(tmp_path / "amb_cone"))
    r = mcu_build(out, target)
    assert r["precision"] == ("float" if target == "cortex-m4f" else "double")
    assert r["flash_bytes"] > 0 and r["stack_bytes"] > 0
    assert r["ram_bytes"] >= r["workspace_bytes"] + r["stack_bytes"]
    assert set(r["imports"]) <= {"memcpy", "memset", "memmove"}


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None
                    or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not installed")
def test_qemu_float_build_matches_host(tmp_path):
    from ofmpc_gen.bench.instances import closed_loop
    from ofmpc_gen.toolchain.qemu import qemu_compare
    d = build_design("amb_cone", {})
    out = write_controller(d, str(tmp_path / "amb_cone"))
    _, ys = closed_loop(d, 40)
    r = qemu_compare(out, ys, timeout=120)
    assert r["ran"] and r["steps"] == len(ys) > 0
    assert r["max_abs_du"] <= 1e-3


def _check_mcu_row(r, steps):
    """Exactness and plausibility of one MCU row (a build and a function)."""
    label = f"{r['target']} {r['precision']} {r['function']}"
    assert r["calls"] == steps and r["max_error"] == 0, label
    assert r["overhead"] == 2, label                    # blx + second SysTick read
    assert 10_000 < r["min"] <= r["median"] <= r["max"] < 2_000_000, label
    assert r["spread"] < 0.05, label                    # a fixed-iteration solver
    assert r["status_counts"] == {"0": steps}, label
    assert r["host_identical"] and r["host"]["max_abs_diff"] == 0.0, label
    assert r["flash_bytes"] > 5000 and r["ram_bytes"] >= r["workspace_bytes"] > 0, label
    assert r["data_bss_bytes"] == 0, label              # the workspace is the caller's
    assert 0 < r["stack_static_bytes"] and 0 < r["stack_measured_bytes"], label
    # the static bound counts newlib's memcpy/memset as 0 bytes; the paint sees them
    assert r["stack_measured_bytes"] <= r["stack_static_bytes"] + 32, label
    assert r["stack_bytes"] == max(r["stack_static_bytes"], r["stack_measured_bytes"])
    assert set(r["imports"]) <= {"memcpy", "memset"}, label


@needs_qemu
def test_mcu_bench_quick_is_exact_and_bit_identical_to_the_host(tmp_path, capsys):
    """``bench --mcu --quick --dir generated/amb_1dof``: exact counts of step and qp_solve on
    the M4F (float) and M7 (float, double), outputs bit-identical to the host builds."""
    from ofmpc_gen.bench.mcu import QUICK_STEPS
    folder = os.path.join(ROOT, "generated", "amb_1dof")
    rc = main(["bench", "--mcu", "--quick", "--dir", folder, "--json", "--work",
               str(tmp_path)])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0 and report["ok"]
    for target in ("cortex-m4f", "cortex-m7"):
        cal = report["calibration"][target]
        assert cal["exact"] and cal["overhead"] == 2 and cal["shift"] == 7
        assert cal["ticks_fit"] == pytest.approx(3.2, rel=1e-6)
    (case,) = report["cases"]
    assert case["controller"] == "amb_1dof" and case["steps"] == QUICK_STEPS
    builds = {(r["target"], r["precision"], r["function"]) for r in case["rows"]}
    assert builds == {(t, p, f"amb_1dof_{fn}") for t, p in
                      (("cortex-m4f", "float"), ("cortex-m7", "float"), ("cortex-m7", "double"))
                      for fn in ("step", "qp_solve")}
    for r in case["rows"]:
        _check_mcu_row(r, QUICK_STEPS)
    by = {(r["target"], r["precision"], r["function"][9:]): r for r in case["rows"]}
    # step = estimator + targets + the QP: a little more than the QP alone
    for key in (("cortex-m4f", "float"), ("cortex-m7", "double")):
        assert 0 < by[(*key, "step")]["median"] - by[(*key, "qp_solve")]["median"] < 5000
    text_rc = main(["bench", "--mcu", "--dir", folder, "--steps", "3"])
    text = capsys.readouterr().out
    assert text_rc == 0 and "| amb_1dof | M4F float | step | 3 |" in text
    assert "exact on" in text and "NOT EXACT" not in text


def test_mcu_bench_options_are_checked_before_any_work(capsys):
    assert main(["bench", "--dir", "generated/amb_1dof"]) == 2
    assert "--dir" in capsys.readouterr().err
    assert main(["bench", "--mcu", "--steps", "0", "--dir", "generated/amb_1dof"]) == 2
    assert main(["bench", "--mcu", "--dir", os.path.join(ROOT, "tests")]) == 2
    assert "design.json" in capsys.readouterr().err


@needs_qemu
def test_mcu_inputs_are_the_closed_loop_run():
    """y and g of the envelope run (lift-up from 40 % of the gap, impacts)."""
    from ofmpc_gen.bench.mcu import mcu_inputs
    from ofmpc_gen.design import load_record
    folder = os.path.join(ROOT, "generated", "amb_cone")
    ys, gs = mcu_inputs(folder, 30)
    rec = load_record(folder)
    assert ys.shape == (30, rec.model.ny) and gs.shape == (30, rec.qp.nv)
    scale = rec.plant.output_scale
    assert np.all(np.abs(ys[0]) > 0.3 * scale)          # starts off centre (lift-up)
    assert np.max(np.abs(ys[-1])) < 0.5 * np.max(np.abs(ys[0]))      # and lifts up
