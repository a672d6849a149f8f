"""``bench`` command: instruction counts of the generated QP and step against DAQP, OSQP and
others (x86, callgrind), and on the Cortex-M4F / M7 under QEMU (``--mcu``); ``build DIR
--target`` uses :func:`mcu_command`."""
from __future__ import annotations

import json
import sys

from ..errors import DesignError


def add_parsers(subparsers) -> None:
    """Add ``bench`` to an argparse subparsers object."""
    p = subparsers.add_parser("bench", help="benchmark ours against DAQP, OSQP, Clarabel, ...; "
                                            "--mcu: exact Cortex-M instruction counts (QEMU)")
    p.add_argument("--json", action="store_true", help="print the whole report as JSON")
    p.add_argument("--plant", action="append", choices=["amb_cone", "amb_1dof"],
                   help="plant (repeatable; default both)")
    p.add_argument("--M", action="append", type=int, help="moves of amb_cone (repeatable; "
                                                          "default 2..5)")
    p.add_argument("--quick", action="store_true", help="tiny instance set, 20 MCU periods "
                                                        "(smoke test)")
    p.add_argument("--instances", type=int, default=2000, help="random instances per case")
    p.add_argument("--reps", type=int, default=50, help="repetitions per instance (C)")
    p.add_argument("--iterations", type=int, default=None,
                   help="fixed QP iteration count (default: generated/<name>/certificate.json, "
                        "else certified on the bench instances)")
    p.add_argument("--no-certify", dest="certify", action="store_false",
                   help="without a matching certificate use a stale one of the same name, "
                        "else 14 (default: certify on the bench instances)")
    p.add_argument("--work", default=None, help="keep the build folders here")
    p.add_argument("--mcu", action="store_true",
                   help="also measure each controller on the Cortex-M4F (float) and Cortex-M7 "
                        "(float, double) under qemu-system-arm: exact instructions per step "
                        "and per QP solve, output bits vs the host, flash, RAM, stack; exit 1 "
                        "if a calibration is inexact or an output differs from the host's")
    p.add_argument("--dir", dest="dirs", action="append", metavar="DIR",
                   help="with --mcu: measure only this generated folder on the MCU, no x86 "
                        "peers (repeatable; e.g. generated/amb_cone; a scheduled folder: its "
                        "step over a run-up, against its cells alone)")
    p.add_argument("--compact", action="store_true",
                   help="with --mcu --dir: build the QP with -D<NAME>_QP_COMPACT (das: rolled "
                        "loops on one phase, the same results; less flash, more "
                        "instructions)")
    p.add_argument("--explicit", action="store_true",
                   help="with --mcu --dir: also enumerate explicit MPC over the folder's "
                        "declared region (where exact certification applies; a 120 s "
                        "budget), check it against the exact QP and measure it on the same "
                        "calls (Cortex-M4F float)")
    p.add_argument("--steps", type=int, default=None,
                   help="closed-loop periods replayed on the MCU (default 300, --quick 20)")


def _check(args) -> None:
    """Refuse inconsistent bench options before any work (DesignError: exit 2)."""
    if args.dirs and not args.mcu:
        raise DesignError("--dir", "measures a folder on the MCU: give --mcu as well")
    if args.steps is not None and args.steps < 1:
        raise DesignError("--steps", f"must be a positive number of periods, got {args.steps}")
    if args.compact and not args.dirs:
        raise DesignError("--compact", "measures the compact build of a folder: give --mcu "
                                       "--dir DIR as well")
    if args.explicit and not args.dirs:
        raise DesignError("--explicit", "measures explicit MPC of a folder: give --mcu --dir "
                                        "DIR as well")
    if args.steps is not None and not args.mcu:
        raise DesignError("--steps", "sets the MCU periods: give --mcu as well")
    for d in args.dirs or ():
        from ..codegen.manifest import folder_kind
        if folder_kind(d) == "scheduled":
            from ..design.scheduled import load_schedule
            load_schedule(d)
        else:
            from ..design.record import load_record
            load_record(d)


def _cmd_mcu_dirs(args) -> int:
    """``bench --mcu --dir DIR ...``: the MCU table of the given folders."""
    from ..bench.mcu import DEFAULT_STEPS, QUICK_STEPS, format_mcu_table, run_mcu_bench
    steps = args.steps or (QUICK_STEPS if args.quick else DEFAULT_STEPS)
    log = None if args.json else lambda s: print(s, file=sys.stderr)
    report = run_mcu_bench(args.dirs, steps, work=args.work, compact=args.compact, log=log)
    lines = []
    if args.explicit:
        from ..bench.explicit_mcu import add_explicit, format_explicit_lines
        report = add_explicit(report, args.dirs, steps, args.work, log)
        lines = format_explicit_lines(report)
    print(json.dumps(report, indent=1, sort_keys=True) if args.json
          else "\n".join([format_mcu_table(report), *lines]))
    return 0 if report["ok"] else 1


def cmd_bench(args) -> int:
    """``cli.py bench``: the benchmark table (and the MCU measurements with ``--mcu``)."""
    _check(args)
    if args.dirs:
        return _cmd_mcu_dirs(args)
    from ..bench import BenchOptions, format_mcu, format_notes, format_table, run_bench
    import tempfile
    opts = BenchOptions(reps_c=args.reps, iterations=args.iterations, certify=args.certify)
    tmp = tempfile.TemporaryDirectory() if args.work is None else None
    work = tmp.name if tmp is not None else args.work
    try:
        report = run_bench(args.plant, args.M, quick=args.quick, work=work,
                           n_random=args.instances, opts=opts,
                           log=None if args.json else lambda s: print(s, file=sys.stderr),
                           mcu=args.mcu, mcu_steps=args.steps)
    finally:
        if tmp is not None:
            tmp.cleanup()
    if args.json:
        print(json.dumps(report, indent=1, sort_keys=True))
    else:
        print(format_table(report))
        print()
        print(format_notes(report))
        if args.mcu:
            print()
            print(format_mcu(report))
    return 0 if not args.mcu or report["mcu"]["ok"] else 1


def mcu_command(out_dir: str, target: str) -> int:
    """For ``cli.py build DIR --target T``: print the flash/RAM report, return 0."""
    from ..toolchain.mcu import mcu_build
    r = mcu_build(out_dir, target)
    r.pop("objects", None)
    print(json.dumps(r, indent=1, sort_keys=True))
    return 0


COMMANDS = {"bench": cmd_bench}
