"""Benchmark of the generated controller against the QP solvers users would pick (docs/benchmark.md).

- :mod:`.instances`  the instance set (closed loop + operating envelope + degenerate)
- :mod:`.harness`    the C driver, wall-clock and callgrind runs
- :mod:`.ours`       the generated QP alone and the whole step, double and float
- :mod:`.peers_c`    DAQP (C sources of its PyPI sdist), OSQP's generated C
- :mod:`.peers_py`   Python interfaces: DAQP, OSQP, Clarabel, PIQP, ProxQP, quadprog
- :mod:`.mcu`        Cortex-M4F / M7 under QEMU: exact instructions per step and per QP
                     solve, output bits against the host, flash, RAM, stack
- :mod:`.explicit`   explicit MPC over the declared region (critical regions, search
                     tree); :mod:`.explicit_mcu` its C, measured on the same calls
- :mod:`.run`        one controller's rows;  :func:`run_bench` all of them
"""
from __future__ import annotations

import json
import os
import tempfile
from typing import List, Optional

from .instances import default_cases, make_instances
from .mcu import (DEFAULT_STEPS, QUICK_STEPS, bench_folder, calibrations, format_mcu_table,
                  mcu_environment, mcu_ok)
from ..toolchain.emulate import missing_tools
from .run import BenchOptions, bench_case, environment


def run_bench(plants: Optional[List[str]] = None, Ms: Optional[List[int]] = None, *,
              quick: bool = False, work: Optional[str] = None, n_random: int = 2000,
              closed_loop_steps: int = 500, opts: Optional[BenchOptions] = None,
              log=None, mcu: bool = False, mcu_steps: Optional[int] = None) -> dict:
    """Benchmark every (plant, M) case; returns the JSON-able report.

    ``quick``: a tiny instance set (20 + 20), few repetitions, no certification
    (the smoke test and a first look; no figure of it is meant to be quoted).
    ``mcu``: also measure every controller on the Cortex-M4F and M7 under QEMU
    (:func:`ofmpc_gen.bench.mcu.bench_folder`, ``mcu_steps`` closed-loop periods,
    default 300, ``quick`` 20); the calibration of both boards is in ``report["mcu"]``.
    """
    if opts is None:
        opts = BenchOptions()
    if quick:
        n_random, closed_loop_steps = 20, 20
        opts.reps_c, opts.reps_py, opts.cg_instances, opts.certify = 3, 1, 40, False
    if mcu and mcu_steps is None:
        mcu_steps = QUICK_STEPS if quick else DEFAULT_STEPS
    tmp = tempfile.TemporaryDirectory() if work is None else None
    root = tmp.name if tmp is not None else work
    cases = []
    try:
        for plant, over in default_cases(plants, Ms):
            cases.append(_one_case(plant, over, root, opts, n_random, closed_loop_steps,
                                   log, mcu_steps if mcu else None))
    finally:
        if tmp is not None:
            tmp.cleanup()
    report = {"environment": environment(), "quick": quick, "cases": cases}
    if mcu:
        report["mcu"] = _mcu_part(cases)
    return report


def _mcu_part(cases) -> dict:
    """Environment and calibration of the MCU measurements, and whether all were exact."""
    if missing_tools(host=True):
        return {"environment": {}, "calibration": {}, "ok": True}
    part = {"environment": mcu_environment(),
            "calibration": calibrations(["cortex-m4f", "cortex-m7"])}
    part["ok"] = mcu_ok({**part, "cases": [c["mcu"] for c in cases if "mcu" in c]})
    return part


def _one_case(plant, over, root, opts, n_random, closed_loop_steps, log, mcu_steps) -> dict:
    """One controller's case; a failure is recorded (``error``), not raised, and every
    finished case is also written to ``<root>/<name>/case.json``."""
    try:
        inst = make_instances(plant, over, n_random=n_random,
                              closed_loop_steps=closed_loop_steps)
        if log:
            log(f"{inst.label}: {len(inst.gs)} instances, "
                f"{100 * inst.active_fraction:.0f} % active")
        case = bench_case(inst, os.path.join(root, inst.design.name), opts)
        if mcu_steps:
            case["mcu"] = bench_folder(os.path.join(root, inst.design.name, "controller"),
                                       mcu_steps, work=os.path.join(root, inst.design.name,
                                                                    "mcu"), log=log)
    except Exception as exc:  # noqa: BLE001 - keep the other cases
        label = plant + (f" M={over.get('M', 2)}" if plant == "amb_cone" else "")
        if log:
            log(f"{label}: failed: {exc}")
        return {"label": label, "error": f"{type(exc).__name__}: {str(exc)[:400]}",
                "rows": [], "skipped": {}}
    with open(os.path.join(root, inst.design.name, "case.json"), "w", encoding="utf-8") as fh:
        json.dump(case, fh, indent=1, sort_keys=True)
    return case


def format_mcu(report: dict) -> str:
    """The MCU table of a report of :func:`run_bench` with ``mcu`` (one row per controller,
    build and function; :func:`ofmpc_gen.bench.mcu.format_mcu_table`)."""
    part = report.get("mcu", {})
    return format_mcu_table({"calibration": part.get("calibration", {}),
                             "cases": [c["mcu"] for c in report["cases"] if "mcu" in c]})


def _fmt(v, scale=1.0, digits=3) -> str:
    if v is None:
        return "-"
    v = v * scale
    return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v / 1e3:.0f}k"


def _kilo(v) -> str:
    return "-" if v is None else f"{v / 1e3:.1f}k"


def format_table(report: dict) -> str:
    """The Markdown table: instructions first (median / p99 / max), then times."""
    head = ("| controller | solver | instr. median | instr. p99 | instr. max | "
            "time median [us] | p99 [us] | max [us] | iter. med/max | max abs du0 [A] |")
    lines = [head, "|" + "---|" * 10]
    for c in report["cases"]:
        for r in c["rows"]:
            ins, t, it = r["instructions"], r["time_us"], r["iterations"]
            fail = f" ({r['failed']} failed)" if r["failed"] else ""
            lines.append(f"| {c['label']} | {r['solver']} | {_kilo(ins['median'])} | "
                         f"{_kilo(ins['p99'])} | {_kilo(ins['max'])} | "
                         f"{_fmt(t['median'])} | {_fmt(t['p99'])} | "
                         f"{_fmt(t['max'])} | {it['median']:.0f}/{it['max']:.0f}{fail} | "
                         f"{_fmt(r['max_du0'], digits=2)} |")
    return "\n".join(lines)


def format_notes(report: dict) -> str:
    """Per case: instance counts, active fraction, iteration source, skipped peers."""
    out = []
    env = report["environment"]
    out.append(f"CPU: {env['cpu']}; C flags {env['flags']}; {env['timing']}; "
               f"{env['instructions']}.")
    for c in report["cases"]:
        if "error" in c:
            out.append(f"{c['label']}: FAILED: {c['error']}")
            continue
        it = c["iterations"]
        out.append(f"{c['label']}: {c['instances']} QP instances ({c['closed_loop_instances']} "
                   f"closed-loop), {100 * c['active_fraction']:.0f} % with an active "
                   f"constraint; step on {c['step_instances']} closed-loop periods; "
                   f"QP {it.get('method', 'ipm')}, iterations double {it['double']}, float "
                   f"{it['float']} ({it['source']}).")
        for name, why in c["skipped"].items():
            out.append(f"  skipped {name}: {why}")
    return "\n".join(out)
