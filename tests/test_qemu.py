"""Exact instruction counts on the emulated Cortex-M (ofmpc_gen.toolchain.qemu and friends):
calibration against asm loops, the shift-0 resolution and the vernier, the start-up's .data
copy, a trace recount, exact literals.  Skipped without qemu-system-arm / arm-none-eabi-gcc."""
from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from conftest import ROOT
from ofmpc_gen.toolchain import emulate
from ofmpc_gen.toolchain.firmware import firmware_dir, hex_literal

GEN = os.path.join(ROOT, "generated")
MISSING = emulate.missing_tools(host=True)
needs_tools = pytest.mark.skipif(bool(MISSING), reason=f"not installed: {', '.join(MISSING)} "
                                                        "(.ci/run installs them)")


def _inputs(name, steps):
    from ofmpc_gen.bench.mcu import mcu_inputs
    return mcu_inputs(os.path.join(GEN, name), steps)


def test_hex_literals_are_exact():
    for v in (0.1, -1.5e-7, 3.0e38, 1e-45, 2.0 ** -1074):
        assert float.fromhex(hex_literal(v, "double")) == v
        assert float.fromhex(hex_literal(v, "float")[:-1]) == float(np.float32(v))
    assert hex_literal(float("inf"), "float") == "__builtin_inff()"


def test_tick_arithmetic():
    assert emulate.ticks_per_insn(7) == pytest.approx(3.2)
    insns, err = emulate.ticks_to_insns(np.array([32, 33, 35]), 7)
    assert insns.tolist() == [10, 10, 11] and err == 0
    assert emulate.ticks_to_insns(np.array([1]), 6)[1] == 1
    assert emulate.ticks_to_insns(np.array([1]), 0)[1] == 40
    # SysTick (24 bits, counting down) wrapped once: the APB timer supplies the 2**24
    head = np.array([[0, 10, 5, 1 << 30, (1 << 30) - (1 << 24) - 5, 0, 0, 0]])
    assert emulate.elapsed_ticks(head)[0] == (1 << 24) + 5


@needs_tools
@pytest.mark.parametrize("target", ["cortex-m4f", "cortex-m7"])
def test_calibration_is_exact_at_shift_7_and_with_the_vernier_at_shift_0(target):
    from ofmpc_gen.toolchain.calibrate import calibrate
    for shift, vernier in ((7, False), (0, True)):
        r = calibrate(target, shift=shift, vernier=vernier)
        assert r["exact"], [c for c in r["rows"] if c["measured"] != c["expected"]]
        assert r["overhead"] == emulate.OVERHEAD and r["cases"] > 60
        assert r["max_instructions"] > 5_300_000           # SysTick wrapped and was unwrapped
    assert r["ticks_fit"] == pytest.approx(0.025, rel=1e-6)


@needs_tools
def test_shift_0_alone_resolves_only_40_instructions():
    from ofmpc_gen.toolchain.calibrate import calibrate
    r = calibrate("cortex-m4f", shift=0)
    assert r["max_error_bound"] == 40 and 0 < r["max_abs_error"] <= 40


@needs_tools
def test_vernier_counts_equal_shift_7_counts():
    from ofmpc_gen.toolchain.qemu import count_calls
    ys, _ = _inputs("amb_1dof", 3)
    a = count_calls(os.path.join(GEN, "amb_1dof"), ys)
    b = count_calls(os.path.join(GEN, "amb_1dof"), ys, shift=0, vernier=True)
    assert a.max_error == b.max_error == 0
    assert np.array_equal(a.counts, b.counts)
    assert np.array_equal(a.output_words, b.output_words)


@needs_tools
def test_reset_handler_copies_data(tmp_path, monkeypatch):
    """The start-up copies .data from flash (the old one did not): a copy of the firmware
    without the copy loop stops with the canary's FAULT."""
    from ofmpc_gen.toolchain import calibrate as cal
    from ofmpc_gen.toolchain import firmware as fw
    r = cal.calibrate("cortex-m4f", iters=(1,))
    assert r["exact"]
    broken = tmp_path / "firmware"
    shutil.copytree(firmware_dir(), broken)
    start = (broken / "start.c").read_text()
    loop = "for (s = &__data_load__, d = &__data_start__; d < &__data_end__; ) *d++ = *s++;"
    assert loop in start
    (broken / "start.c").write_text(start.replace(loop, "(void)s;"))
    monkeypatch.setattr(fw, "firmware_dir", lambda: str(broken))
    monkeypatch.setattr(cal, "firmware_dir", lambda: str(broken))
    with pytest.raises(emulate.QemuError, match=r"\.data was not copied"):
        cal.calibrate("cortex-m4f", iters=(1,))


@needs_tools
def test_trace_recount_agrees_with_systick_and_the_estimate_is_a_range():
    from ofmpc_gen.toolchain.qemu_trace import instruction_mix
    ys, _ = _inputs("amb_1dof", 3)
    r = instruction_mix(os.path.join(GEN, "amb_1dof"), ys, ncalls=3)
    assert r["agree"], (r["counts_trace"], r["counts_systick"])
    assert sum(r["classes"].values()) == int(r["counts_trace"].sum())
    assert r["classes"]["fp_alu"] > 0 and r["classes"]["branch"] > 0
    assert np.all(r["counts_trace"] <= r["cycles_estimate_low"])
    assert np.all(r["cycles_estimate_low"] <= r["cycles_estimate_high"])


@needs_tools
def test_qp_solve_counts_and_bits_match_the_host_in_double_on_the_m7():
    from ofmpc_gen.toolchain.qemu import compare_outputs, count_calls, host_outputs
    d = os.path.join(GEN, "amb_cone")
    _, gs = _inputs("amb_cone", 6)
    r = count_calls(d, gs, target="cortex-m7", precision="double", function="qp_solve")
    assert r.function == "amb_cone_qp_solve" and r.calls == 6 and r.max_error == 0
    assert r.outputs.shape == (6, 10) and np.all(r.status == 0)
    host = host_outputs(d, gs, function="qp_solve", precision="double")
    assert compare_outputs(r, host)["identical_calls"] == 6
    assert set(r.footprint["imports"]) <= {"memcpy", "memset"}


def test_bad_target_or_precision_is_refused():
    from ofmpc_gen.errors import DesignError
    from ofmpc_gen.toolchain.mcu import check_target
    with pytest.raises(DesignError, match="precision"):
        check_target("cortex-m4f", "double")
    with pytest.raises(DesignError, match="target"):
        check_target("cortex-m0", "float")


@needs_tools
def test_scheduled_step_over_a_runup_matches_the_host_and_is_set_against_its_cells(tmp_path):
    """bench --mcu --dir on the scheduled folder, a short run-up on the M4F only: every cell
    and every switch, [y; omega] into <name>_step (omega by value in s0), bits = host, and
    the ratio against the cells measured alone."""
    from ofmpc_gen.bench.mcu import bench_folder, format_mcu_table, mcu_ok
    case = bench_folder(os.path.join(GEN, "amb_flywheel"), 12,
                        builds=[("cortex-m4f", "float")], work=str(tmp_path))
    (row,) = case["rows"]
    assert (row["target"], row["precision"], row["function"]) == \
        ("cortex-m4f", "float", "amb_flywheel_step")
    assert row["symbol"] == "amb_flywheel_step_f32" and row["calls"] == 12
    assert row["host_identical"] and row["max_error"] == 0
    assert row["status_counts"] == {"0": 12}
    s = case["scheduled"]
    assert s["cell_controller"] == "amb_flywheel_s5" and s["cell_row"]["host_identical"]
    assert s["cells_visited"] == list(range(6)) and len(s["switches"]) == 5
    assert np.isfinite(s["ratio_median"]) and np.isfinite(s["spread"])
    assert 1.0 < s["ratio_active"]["median"] < 1.15     # the scheduler costs something
    assert mcu_ok({"calibration": {}, "cases": [case]})
    text = format_mcu_table({"cases": [case]})
    assert "| amb_flywheel | M4F float | step | 12 |" in text
    assert "against amb_flywheel_s5 alone" in text


@needs_tools
def test_the_compact_build_has_the_default_build_bits_and_less_flash(tmp_path):
    """bench --mcu --compact: the rolled das loops on the M4F give the x86 default build's
    bits on every call (the certificate covers them) with less flash and more instructions."""
    from ofmpc_gen.bench.mcu import bench_folder, format_mcu_table
    kw = dict(builds=[("cortex-m4f", "float")], functions=["qp_solve"])
    full = bench_folder(os.path.join(GEN, "amb_1dof"), 6, work=str(tmp_path / "a"), **kw)
    comp = bench_folder(os.path.join(GEN, "amb_1dof"), 6, work=str(tmp_path / "b"),
                        compact=True, **kw)
    (f,), (c,) = full["rows"], comp["rows"]
    assert c["host_identical"] and c["max_error"] == 0 and c["calls"] == 6
    assert c["flash_bytes"] < 0.8 * f["flash_bytes"] and c["median"] > f["median"]
    assert "| amb_1dof (compact) | M4F float | qp_solve |" in format_mcu_table({"cases": [comp]})
