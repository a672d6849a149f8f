"""The Cortex-M benchmark: exact instructions per step and per QP solve under QEMU.

For one generated folder: the measurements y of the certificate's closed-loop run
(:func:`ofmpc_gen.certify.closed_loop.envelope_run` with the reference controller:
lift-up from 40 % of the clearance, noise, one impact per disturbance channel) and
the QP linear terms g met in it (:func:`~ofmpc_gen.certify.closed_loop.run_gradients`)
are replayed into ``<name>_step`` and ``<name>_qp_solve`` on the Cortex-M4F (float) and
the Cortex-M7 (float and double) with :mod:`ofmpc_gen.toolchain.qemu`.  Per build and
function: min / median / max / spread of the exact counts, the output bits against the
host build of the same precision, flash, RAM (workspace + .data/.bss) and stack (the
static bound below the function and the painted measurement).  Each target's
calibration (:func:`ofmpc_gen.toolchain.calibrate.calibrate`) runs once per report.

The y are the Python closed loop's, fed to the C open loop: the C's own path differs
from it by its rounding only, and the range of the data (lift-up, impacts) is the point.

A speed-scheduled folder (:mod:`.mcu_scheduled`) replays a run-up over its whole range,
``[y; omega]`` per period into its ``<name>_step`` (every cell and every switch), and
sets the Cortex-M4F float count against one cell measured alone (``scheduled`` entry).
"""
from __future__ import annotations

import os
import subprocess
from typing import Dict, List, Optional, Sequence, Tuple

from ..certify.closed_loop import envelope_run, run_gradients
from ..codegen.manifest import folder_kind
from ..design.record import load_record
from ..design.reference import ReferenceController
from ..toolchain.calibrate import calibrate
from ..toolchain.emulate import missing_tools, work_dir
from ..toolchain.mcu import TARGETS, compile_objects
from ..toolchain.qemu import compare_outputs, host_outputs, measure
from .mcu_scheduled import COMPARED_BUILD, compare_with_cells, format_comparison, scheduled_inputs

#: (target, precision) of every measured build.
BUILDS: Tuple[Tuple[str, str], ...] = (("cortex-m4f", "float"), ("cortex-m7", "float"),
                                       ("cortex-m7", "double"))
FUNCTIONS = ("step", "qp_solve")
DEFAULT_STEPS = 300            #: closed-loop periods of a full run
QUICK_STEPS = 20               #: ... of ``--quick`` (the impacts are still inside)


def mcu_inputs(ctrl_dir: str, steps: int, seed: int = 1):
    """The measurements y and the QP linear terms g of the folder's closed-loop run.

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder (its design.json).
    steps : int
        Periods.
    seed : int
        Noise and impact-sign seed (1: the certificate's run).

    Returns
    -------
    ys : ndarray, shape (steps, NY)
    gs : ndarray, shape (steps, NV)
    """
    record = load_record(ctrl_dir)
    res = envelope_run(record, ReferenceController(record), steps, seed)
    # qp_solve takes g in the design's units; with a rate limit it centres the rate rows on
    # the workspace's own last command (the work is the same for any u_prev)
    return res.y, run_gradients(record, res)[0]


def calibrations(targets: Sequence[str], work: Optional[str] = None) -> Dict[str, dict]:
    """One calibration per target (without its per-case rows).

    Parameters
    ----------
    targets : sequence of str
        Keys of :data:`ofmpc_gen.toolchain.mcu.TARGETS`.
    work : str, optional
        Build folder.

    Returns
    -------
    dict
        target -> :func:`ofmpc_gen.toolchain.calibrate.calibrate` summary.
    """
    out = {}
    for t in dict.fromkeys(targets):
        r = calibrate(t, work=None if work is None else os.path.join(work, f"calibrate_{t}"))
        r.pop("rows")
        out[t] = r
    return out


def _row(c, cmp: dict, Ts: float) -> dict:
    """One table row (JSON-able) from a :class:`CallCounts` and its host comparison."""
    s, fp = c.summary(), c.footprint
    sec = fp["sections"]
    return {"target": c.target, "machine": c.machine, "precision": c.precision,
            "function": c.function, "symbol": c.symbol, "calls": s["calls"], "min": s["min"],
            "median": s["median"], "max": s["max"], "spread": s["spread"],
            "argmax": s["argmax"], "max_error": c.max_error, "overhead": c.overhead,
            "status_counts": s["status_counts"], "host": cmp,
            "host_identical": cmp["identical_calls"] == cmp["calls"],
            "mhz_for_Ts": s["max"] / Ts / 1e6,
            "flash_bytes": fp["flash_bytes"], "flash_linked_bytes": fp["flash_linked_bytes"],
            "ram_bytes": fp["ram_bytes"], "workspace_bytes": fp["workspace_bytes"],
            "data_bss_bytes": sec["data"] + sec["bss"],
            "stack_static_bytes": fp["stack_bytes"],
            "stack_measured_bytes": c.stack_measured_bytes,
            "stack_bytes": max(fp["stack_bytes"], c.stack_measured_bytes),
            "stack_unknown_callees": fp["stack_unknown_callees"], "imports": fp["imports"],
            "flags": c.flags}


def _folder_inputs(ctrl_dir: str, steps: int, functions: Sequence[str]):
    """(name, Ts, functions, inputs per function, description, scheduled inputs or None)."""
    kind = folder_kind(ctrl_dir)
    if kind == "scheduled":                   # step only, [y; omega] of a run-up
        sched = scheduled_inputs(ctrl_dir, steps)
        return (sched["name"], sched["Ts"], ["step"], {"step": sched["rows"]},
                sched["description"], sched)
    record = load_record(ctrl_dir)
    if kind == "pid":                         # no QP: step only, fed the PID's own run
        from ..design.pid import PidController
        return (record.name, record.Ts, [f for f in functions if f == "step"],
                {"step": envelope_run(record, PidController(record), steps, 1).y},
                f"envelope_run(record, PidController(record), {steps}, seed=1): y into step",
                None)
    return (record.name, record.Ts, functions, dict(zip(FUNCTIONS, mcu_inputs(ctrl_dir, steps))),
            f"envelope_run(record, ReferenceController(record), {steps}, seed=1): "
            "y into step, its run_gradients g into qp_solve", None)


def _measure_rows(ctrl_dir, name, Ts, inputs, functions, builds, wd, cc, log, compact=False):
    """Every build and function of one folder: (table rows, counts per (target, prec, fn));
    ``compact``: the QP's rolled build, its bits compared with the host's default build."""
    rows, hosts, counts = [], {}, {}
    for target, prec in builds:
        bdir = os.path.join(wd, f"{target}_{prec}")
        objs = compile_objects(ctrl_dir, target, prec, os.path.join(bdir, "obj"),
                               compact=compact)
        for fn in functions:
            c = measure(ctrl_dir, objs, inputs[fn], target=target, precision=prec,
                        function=fn, work=os.path.join(bdir, fn))
            if (fn, prec) not in hosts:
                hosts[fn, prec] = host_outputs(ctrl_dir, inputs[fn], function=fn,
                                               precision=prec, cc=cc,
                                               work=os.path.join(wd, f"host_{fn}_{prec}"))
            rows.append(_row(c, compare_outputs(c, hosts[fn, prec]), Ts))
            counts[target, prec, fn] = c.counts
            if log:
                log(f"{name} {target} {prec} {fn}: median {rows[-1]['median']:.0f}")
    return rows, counts


def bench_folder(ctrl_dir: str, steps: int = DEFAULT_STEPS, *,
                 builds: Sequence[Tuple[str, str]] = BUILDS,
                 functions: Sequence[str] = FUNCTIONS, work: Optional[str] = None,
                 cc: Optional[str] = None, log=None, compact: bool = False) -> dict:
    """Measure one generated folder on every build of ``builds`` (``compact``: with
    ``-D<NAME>_QP_COMPACT``, the rolled das loops).

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder, or a speed-scheduled one (step only, a run-up).
    steps : int
        Closed-loop periods replayed (calls per function).
    builds : sequence of (str, str)
        (target, precision) pairs.
    functions : sequence of str
        ``"step"`` and / or ``"qp_solve"``.
    work : str, optional
        Build folder, kept (default: a temporary one).
    cc : str, optional
        Host C compiler of the bit comparison.
    log : callable, optional
        Progress messages.

    Returns
    -------
    dict
        ``controller``, ``dir``, ``Ts``, ``steps``, ``inputs`` (what was replayed) and
        ``rows`` (one per build and function); a scheduled folder also ``scheduled``
        (:func:`~ofmpc_gen.bench.mcu_scheduled.compare_with_cells` against its cells
        measured alone, the same periods, Cortex-M4F float); ``{"skipped": why}``
        without the tools.
    """
    missing = missing_tools(host=cc is None)
    if missing:
        return {"dir": ctrl_dir, "skipped": f"{', '.join(missing)} not found (apt-get install "
                                            "gcc-arm-none-eabi libnewlib-arm-none-eabi "
                                            "qemu-system-arm)"}
    name, Ts, functions, inputs, desc, sched = _folder_inputs(ctrl_dir, steps, functions)
    from ..toolchain.build import folder_precisions
    certified = folder_precisions(ctrl_dir)      # precision=double: no float build
    builds = [b for b in builds if b[1] in certified]
    with work_dir(work, "ofmpc_mcu_") as wd:
        rows, counts = _measure_rows(ctrl_dir, name, Ts, inputs, functions, builds, wd, cc, log,
                                     compact)
        case = {"controller": name, "dir": ctrl_dir, "Ts": Ts, "steps": steps,
                "compact": compact,
                "inputs": desc, "rows": rows}
        if sched is not None:
            case["scheduled"] = _against_cells(sched, counts, steps, wd, cc, log)
    return case


def _against_cells(sched: dict, counts: dict, steps: int, wd: str, cc, log) -> dict:
    """The scheduled M4F float step against every cell measured alone (same periods)."""
    if (*COMPARED_BUILD, "step") not in counts:
        return {"skipped": f"no {' '.join(COMPARED_BUILD)} build measured"}
    cells = [bench_folder(d, steps, builds=[COMPARED_BUILD], functions=["step"], cc=cc,
                          log=log, work=os.path.join(wd, os.path.basename(d)))
             for d in sched["cell_dirs"]]
    skipped = [c["skipped"] for c in cells if "skipped" in c]
    if skipped:
        return {"skipped": skipped[0]}
    return compare_with_cells(counts[(*COMPARED_BUILD, "step")], sched, cells)


def mcu_environment() -> dict:
    """Versions of the emulator and the cross compiler, and the method in one line."""
    def first_line(cmd: List[str]) -> str:
        """The first line a tool prints, or why not."""
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=30).stdout
        except OSError as exc:
            return f"not available ({exc.strerror})"
        return (out.splitlines() or ["?"])[0].strip()
    return {"qemu": first_line(["qemu-system-arm", "--version"]),
            "cross_compiler": first_line(["arm-none-eabi-gcc", "--version"]),
            "boards": {t: TARGETS[t]["machine"] for t in TARGETS},
            "method": "qemu-system-arm -icount shift=7,sleep=off; SysTick (25 MHz) read "
                      "before and after each call: 3.2 ticks per instruction, exact; the "
                      "2 instructions of the measurement subtracted"}


def mcu_ok(report: dict) -> bool:
    """Whether every calibration was exact and every emulated output equals the host's.

    Parameters
    ----------
    report : dict
        From :func:`run_mcu_bench` (or the ``mcu`` part of the full bench).

    Returns
    -------
    bool
    """
    cal = all(c["exact"] for c in report.get("calibration", {}).values())
    rows = [r for case in report.get("cases", []) for r in case.get("rows", [])]
    rows += [case["scheduled"]["cell_row"] for case in report.get("cases", [])
             if "cell_row" in case.get("scheduled", {})]
    return cal and all(r["host_identical"] for r in rows)


def run_mcu_bench(dirs: Sequence[str], steps: int = DEFAULT_STEPS, *,
                  work: Optional[str] = None, log=None, compact: bool = False) -> dict:
    """Calibrate both boards, then :func:`bench_folder` of every folder.

    Parameters
    ----------
    dirs : sequence of str
        Generated controller folders.
    steps : int
        Closed-loop periods per folder.
    work : str, optional
        Build folders, kept.
    log : callable, optional
        Progress messages.

    Returns
    -------
    dict
        ``environment``, ``calibration`` (per target), ``cases`` (per folder), ``ok``.
    """
    missing = missing_tools(host=True)
    if missing:
        return {"environment": {}, "calibration": {}, "ok": True,
                "cases": [{"dir": d, "skipped": f"{', '.join(missing)} not found"}
                          for d in dirs]}
    report = {"environment": mcu_environment(),
              "calibration": calibrations([t for t, _ in BUILDS], work),
              "cases": [bench_folder(d, steps, log=log, compact=compact,
                                     work=None if work is None else
                                     os.path.join(work, os.path.basename(os.path.normpath(d))))
                        for d in dirs]}
    report["ok"] = mcu_ok(report)
    return report


_SHORT = {"cortex-m4f": "M4F", "cortex-m7": "M7"}


def _table_line(controller: str, r: dict, label: Optional[str] = None) -> str:
    """One line of :func:`format_mcu_table` from a row of :func:`bench_folder`."""
    h = r["host"]
    return (f"| {label or controller} | {_SHORT[r['target']]} {r['precision']} | "
            f"{r['function'][len(controller) + 1:]} | "
            f"{r['calls']} | {r['min']:,} | {r['median']:,.0f} | {r['max']:,} | "
            f"{100 * r['spread']:.2f} % | {h['identical_calls']}/{h['calls']} | "
            f"{r['mhz_for_Ts']:.0f} | {r['flash_bytes']:,} | {r['ram_bytes']:,} | "
            f"{r['stack_static_bytes']} / {r['stack_measured_bytes']} |")


def format_mcu_table(report: dict) -> str:
    """The text table of a report of :func:`run_mcu_bench`: one row per build and function.

    Parameters
    ----------
    report : dict
        ``calibration`` and ``cases`` as :func:`run_mcu_bench` returns them.

    Returns
    -------
    str
        Calibration lines, the table (a scheduled folder's compared cell after it),
        skipped folders, the scheduled-against-cell lines and the column legend.
    """
    lines = [f"calibration {c['machine']} ({t}): {'exact' if c['exact'] else 'NOT EXACT'} "
             f"on {c['cases']} asm loops up to {c['max_instructions']:,} instructions, "
             f"overhead {c['overhead']}, {c['ticks_fit']:.4f} ticks/instruction"
             for t, c in report.get("calibration", {}).items()]
    lines += ["| controller | build | function | calls | min | median | max | spread | "
              "bits = host | MHz for Ts | flash [B] | RAM [B] | stack [B] |",
              "|" + "---|" * 13]
    for case in report.get("cases", []):
        if "skipped" in case or "error" in case:
            lines.append(f"| {case.get('controller', case['dir'])} | skipped: "
                         f"{case.get('skipped', case.get('error'))} |")
            continue
        label = case["controller"] + (" (compact)" if case.get("compact") else "")
        lines += [_table_line(case["controller"], r, label) for r in case["rows"]]
        if "cell_row" in case.get("scheduled", {}):
            lines.append(_table_line(case["scheduled"]["cell_controller"],
                                     case["scheduled"]["cell_row"]))
    lines += [format_comparison(case["controller"], case["scheduled"])
              for case in report.get("cases", []) if "scheduled" in case]
    lines.append("instructions: exact executed Thumb-2 instructions per call (entry to return, "
                 "memcpy/memset included); spread = (max - min) / median; bits = host: calls "
                 "whose output bits equal the x86-64 build of the same precision; MHz for Ts: "
                 "clock that runs the worst call within Ts at one instruction per cycle; RAM: "
                 "workspace + .data/.bss; stack: static bound / painted measurement")
    return "\n".join(lines)


__all__ = ["BUILDS", "DEFAULT_STEPS", "FUNCTIONS", "QUICK_STEPS", "bench_folder",
           "calibrations", "format_mcu_table", "mcu_environment", "mcu_inputs", "mcu_ok", "run_mcu_bench"]
