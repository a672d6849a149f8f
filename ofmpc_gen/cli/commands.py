"""The design-side commands of ``cli.py``: plants, design, generate, build, verify, check,
fuzz, demo.  Each imports what it needs when it runs."""
from __future__ import annotations

import json
import os
import sys

from ..errors import DesignError


def settings(args, plant=None):
    """The ``--config`` file's settings updated by the ``--set`` values; with ``plant``,
    resolved against it (names, choices, ranges checked before any numerical work) into a
    :class:`~ofmpc_gen.design.settings.ResolvedOptions`, which reads as the settings and
    which the design takes without resolving again."""
    from ..design.settings import load_config, parse_sets
    values = {**load_config(args.config), **parse_sets(args.sets)}
    if plant is None:
        return values
    from ..design.settings import resolve
    from ..design.plants import get_plant
    return resolve(get_plant(plant), values)


def _cmd_plants(args) -> int:
    from ..design.plants import builtin_names, get_plant
    from ..design.summary import plant_table
    print("\n\n".join(plant_table(get_plant(n)) for n in (args.plant or builtin_names())))
    return 0


def _notice(text: str) -> None:
    """A design notice (a default the user should know of) on stderr."""
    print(f"note: {text}", file=sys.stderr)


def _cmd_design(args) -> int:
    values = settings(args, args.plant)
    from ..design.build import build_design
    from ..design.summary import design_summary
    design = build_design(args.plant, values)
    for note in design.notices:
        _notice(note)
    text = design.to_json()
    if args.out:
        from ..codegen.writer import write_file
        write_file(args.out, text)
    if args.json:
        sys.stdout.write(text)
    else:
        print(design_summary(design))
        if args.out:
            print(f"wrote {args.out}")
    return 0


def _cmd_generate(args) -> int:
    if args.all and (args.controller != "mpc" or args.method != "auto"):
        raise DesignError("--controller", "--all regenerates the checked-in MPC controllers "
                                          "with the cheapest method; give PLANT and --out DIR "
                                          "for a PID or a chosen --method")
    if not args.all:
        if not args.plant or not args.out:
            raise DesignError("generate", "give PLANT and --out DIR (or --all)")
        from ..codegen.writer import check_out_dir
        check_out_dir(args.out)
        values = settings(args, args.plant)
    from ..pipeline import CHECKED_IN, check, checked_in_root, generate
    if args.all:
        root = args.root or checked_in_root()
        if args.check:
            from ..schedule.generate import check_scheduled
            problems = check(root) + check_scheduled(root)
            for p in problems:
                print(f"out of date: {p}")
            print("generated/ is up to date" if not problems else
                  f"{len(problems)} differences: run 'python cli.py generate --all'")
            return 1 if problems else 0
        from ..pipeline import CHECKED_IN_EXACT
        for name, (plant, sets) in CHECKED_IN.items():
            _, cert = generate(plant, sets, os.path.join(root, name), recertify=args.recertify,
                               exact_seconds=CHECKED_IN_EXACT.get(name, 0.0))
            _print_certificate(name, cert.data)
        from ..schedule.generate import (CHECKED_IN_SCHEDULED, checked_in_settings,
                                         generate_scheduled)
        for name in CHECKED_IN_SCHEDULED:
            _, data = generate_scheduled(checked_in_settings(name), os.path.join(root, name),
                                         recertify=args.recertify)
            print(schedule_summary(name, data))
        return 0
    if args.schedule is not None:
        return _generate_scheduled(args, values)
    if args.controller == "pid":
        from ..pipeline import generate_pid
        _, info = generate_pid(args.plant, values, args.out, default_float=args.default_float,
                               notice=_notice)
        run = info["certification_run"]
        print(f"{args.out}: PID read-off (no QP); Kp = "
              + ", ".join(f"{v:.5g}" for v in info["Kp"]) + "; Kd = "
              + ", ".join(f"{v:.4g}" for v in info["Kd"])
              + f"; certification run: peak |y| {run['max_abs_y_over_range']:.3g} of the range")
        return 0
    if args.exact is not None and not args.exact > 0:
        raise DesignError("--exact", f"a time budget in seconds per precision, > 0, got "
                                     f"{args.exact:g}")
    _, cert = generate(args.plant, values, args.out, recertify=args.recertify,
                       default_float=args.default_float, method=args.method,
                       exact_seconds=args.exact or 0.0, notice=_notice)
    _print_certificate(args.out, cert.data)
    return 0


def _generate_scheduled(args, values) -> int:
    if args.controller != "mpc" or args.method != "auto":
        raise DesignError("--schedule", "a scheduled controller is the OF-MPC with each cell's "
                                        "cheapest certified method: drop --controller and "
                                        "--method")
    from ..progress import line
    from ..design.scheduled import ScheduleSettings
    from ..schedule.generate import generate_scheduled, parse_schedule
    var, lo, hi = parse_schedule(args.plant, args.schedule)
    st = ScheduleSettings(args.plant, values, var, lo, hi, model_tol=args.schedule_tol,
                          peak_max_dB=args.schedule_peak, default_float=args.default_float)
    _, data = generate_scheduled(st, args.out, recertify=args.recertify,
                                 progress=lambda m: line("generate", m, sys.stderr))
    from ..design.build import build_design
    for note in build_design(args.plant, values).notices:   # the cells share the plant's
        _notice(note)
    print(schedule_summary(args.out, data))
    return 0


def schedule_summary(label: str, data: dict) -> str:
    """Lines for a scheduled folder: its cells, their checks and QP methods."""
    g = data["grid"]
    n = len(g["cells"])
    lines = [f"{label}: {n} cell{'' if n == 1 else 's'} of {g['variable']} [{g['unit']}], hysteresis "
             f"{g['hysteresis']:.4g}, model error <= {g['model_tol']:g}, peak < "
             f"{g['peak_max_dB']:g} dB"]
    for c, info in zip(g["cells"], data["cells"]):
        pk = max(p["peak_dB"] for p in c["probes"])
        err = max(p["model_error"] for p in c["probes"])
        k = ", ".join(f"{p} {'/'.join(str(v) for v in info['counts'][p].values())}"
                      for p in ("double", "float"))
        lines.append(f"  {info['name']}: [{c['lo']:.6g}, {c['hi']:.6g}) at {c['at']:.6g}, "
                     f"model error {err:.3f}, peak {pk:.2f} dB; {info['method']} ({k})")
    return "\n".join(lines)


def _worst_text(search: dict) -> str:
    """The search's worst score at the certified counts (and the climb's own, at the counts
    before certification raised them)."""
    text = format(search["worst"], ".3g")
    if "worst_before_raise" in search:
        text += f" (at the counts before they were raised: {search['worst_before_raise']:.3g})"
    return text


def _print_certificate(label: str, c: dict) -> None:
    from ..certify.certificate import choice_text, schedule_text
    unit = c.get("input_unit", "A")
    precs = tuple(c.get("precisions", ("double", "float")))
    both = " / ".join(precs)
    parts = [f"{label}: {c['instances']} QP instances ({100 * c['active_fraction']:.0f} % active)"]
    for prec in precs:
        p = c[prec]
        parts.append(f"{prec}: {schedule_text(p)}, max |du0| {p['max_du0']:.3g} {unit}, "
                     f"max violation {p['max_violation']:.3g} {unit}")
    print("; ".join(parts) + ("" if len(precs) == 2 else " (precision=double: float not "
                                                         "certified)"))
    if "validation" in c["double"]:
        v = {p: c[p]["validation"] for p in precs}
        s = {p: c[p]["search"] for p in precs}
        each = lambda f: " / ".join(f(p) for p in precs)  # noqa: E731
        print(f"  region: fresh draws beyond tolerance {each(lambda p: str(v[p]['failures']))} "
              f"of {v['double']['draws']} ({both}), flagged correct "
              f"{each(lambda p: str(v[p]['false_alarms']))}; adversarial worst "
              f"({s['double']['score']}) {each(lambda p: _worst_text(s[p]))}")
    if c.get("region_run_reach"):
        from ..certify.closed_loop import reach_text
        from ..design.record import load_record
        try:
            rec = load_record(label)
            names = (rec.model.state_names, rec.disturbance_state_names)
        except (OSError, ValueError, KeyError):
            names = ((), ())
        print(f"  {reach_text(c['region_run_reach'], *names)}")
    print(f"  {choice_text(c)}")
    from ..certify.exact_cert import exact_text
    for line in exact_text(c):
        print(f"  {line}")
    t = c.get("targets")
    if t:
        print(f"  target QP (target=constrained): {t['instances']} instances "
              f"({100 * t['active_fraction']:.0f} % active); " + "; ".join(
                  f"{p}: {schedule_text(t[p])}, max |du| {t[p]['max_du0']:.3g} {unit}, "
                  f"validation {t[p]['validation']['failures']} of "
                  f"{t[p]['validation']['draws']} beyond tolerance" for p in precs))


def _cmd_build(args) -> int:
    from ..codegen.manifest import folder_kind
    from ..toolchain.build import build_controller
    if folder_kind(args.dir) == "scheduled":
        if args.target != "host":
            raise DesignError("--target", "for a scheduled folder use 'bench --mcu --dir DIR' "
                                          "(the scheduler and every cell on the Cortex-M)")
        from ..toolchain.scheduled import build_scheduled
        for prec in ("double", "float"):
            print(f"{prec}: {build_scheduled(args.dir, prec, cc=args.cc).static_lib}")
        return 0
    if args.target != "host":
        from .bench import mcu_command
        return mcu_command(args.dir, args.target)
    from ..toolchain.build import folder_precisions
    for prec in folder_precisions(args.dir):
        b = build_controller(args.dir, prec, cc=args.cc)
        print(f"{prec}: {b.library.static_lib} (imports: {', '.join(b.imports) or 'none'}); "
              f"example: {b.example}")
    return 0


def _cmd_verify(args) -> int:
    from ..codegen.manifest import folder_kind
    if folder_kind(args.dir) == "scheduled":
        return _verify_scheduled(args)
    if args.held_out is not None:
        from ..certify.heldout import format_held_out, held_out
        if args.held_out < 1:
            raise DesignError("--held-out", f"must be a positive number of draws, got "
                                            f"{args.held_out}")
        rep = held_out(args.dir, args.held_out)
        print(json.dumps(rep, sort_keys=True, indent=1) if args.json else format_held_out(rep))
        return 0 if rep["ok"] else 1
    from ..certify.verify import verify
    rep = verify(args.dir, n=args.instances)
    if args.json:
        print(json.dumps(rep, sort_keys=True, indent=1))
    else:
        unit = rep.get("unit", "A")
        for prec in rep.get("precisions", ("double", "float")) if rep.get("kind") != "pid" else ():
            r = rep[prec]
            counts = f"{r['iterations']} iterations" + (
                f" + {r['polish_steps']} polish steps" if r.get("polish_steps") is not None else "")
            print(f"{prec}: {rep['method']} {counts} (the folder's own "
                  f"{rep['controller']}_qp.c) on {r['instances']} instances, max |du0| "
                  f"{r['max_du0']:.3g} {unit} (tol {r['tol_du0']:g}), max violation "
                  f"{r['max_violation']:.3g} {unit}: {'ok' if r['ok'] else 'FAILED'}")
        cl = rep["closed_loop"]
        limits = (f"coils in [{cl['coil_min_A']:.4f}, {cl['coil_max_A']:.4f}] A" if "coil_min_A" in cl
                  else f"limit margin {cl['limit_margin']:.3g} (<= 0: inside)")
        print(f"closed loop vs Python reference ({cl['steps']} steps): replayed measurements "
              f"max |du| {cl['replay_max_du']:.3g} {unit} (tol {cl['replay_tol']:g}); "
              f"independent runs max |du| {cl['max_du']:.3g}, max |dx| "
              f"{cl['max_dx']:.3g}; {limits} (tol {cl['limit_tol']:g}): "
              f"{'ok' if cl['ok'] else 'FAILED'}")
        if not cl.get("held", True):
            who = {(False, False): "both loops", (False, True): "the compiled loop",
                   (True, False): "the Python loop"}[(cl["held_c"], cl["held_python"])]
            print(f"  {who} left twice the output range (first at t = {cl['left_at_s']:.4g} s): "
                  "the design does not reliably hold this lift-up (seed 4; the certificate's "
                  "run is seed 1); lower cert_offset / cert_pulse only if the plant never "
                  "starts there, else retune (alpha, N, M, du_max)")
        if "targets" in rep:
            print(_targets_line(rep["targets"], rep["controller"], rep.get("unit", "A")))
        for prec, e in rep.get("exact", {}).items():
            print(f"exact certificate ({prec}): {e['agree']} of {e['points']} sample points of "
                  f"its pieces change the working set as the piece says, {e['status_ok']} "
                  f"status OK: {'ok' if e['ok'] else 'FAILED'}")
    return 0 if rep["ok"] else 1


def _targets_line(t: dict, name: str, unit: str) -> str:
    """verify's lines on the target QP (target=constrained)."""
    qp = ", ".join(f"{p} {t[p]['iterations']} iterations max |du| {t[p]['max_du0']:.3g} "
                   f"{unit} (tol {t[p]['tol_du0']:g})" for p in ("double", "float") if p in t)
    s = t["saturation_run"]
    return (f"target QP (the folder's own {name}_tq_qp.c) on {t['instances']} instances: {qp}: "
            f"{'ok' if all(t[p]['ok'] for p in ('double', 'float') if p in t) else 'FAILED'}\n"
            f"saturation run vs Python reference ({s['steps']} steps, {s['periods_saturated']} "
            f"with the exact targets outside the limits): replayed measurements max |du| "
            f"{s['replay_max_du']:.3g} {unit} (tol {s['replay_tol']:g}); independent runs max |du| {s['max_du']:.3g}, max |dx| "
            f"{s['max_dx']:.3g} (relative): {'ok' if s['ok'] else 'FAILED'}"
            + ("" if s["held"] else
               f"\n  note: the design itself left twice its output range after {s['steps']} "
               "periods, the Python reference too: a property of the design on the "
               "nonlinear plant under full-range references (a rate limit makes it likelier), "
               "not of the C"))


def _verify_scheduled(args) -> int:
    if args.held_out is not None:
        raise DesignError("--held-out", "run it on one cell of the scheduled folder: "
                                        "verify DIR/<cell> --held-out N")
    from ..schedule.verify import verify_scheduled
    rep = verify_scheduled(args.dir, n=args.instances)
    if args.json:
        print(json.dumps(rep, sort_keys=True, indent=1))
        return 0 if rep["ok"] else 1
    for name, c in rep["cells"].items():
        print(f"{name}: {c['method']}, max |du0| {c['double_max_du0']:.3g} / "
              f"{c['float_max_du0']:.3g} (double / float), closed loop max |du| "
              f"{c['closed_loop_max_du']:.3g}: {'ok' if c['ok'] else 'FAILED'}")
    r = rep["runup"]
    print(f"run-up over the range in {r['seconds']:g} s ({r['steps']} steps), compiled vs Python "
          f"scheduler: cells {r['cells_visited']}, {r['switches']} switches (Python "
          f"{r['switches_python']}), max |du| {r['max_du']:.3g}, max |dx| {r['max_dx']:.3g}, "
          f"max |y| {r['max_abs_y']:.3g}, NOT_CONVERGED {r['not_converged']}, periods in the "
          f"active cell's certified region {100 * r['in_region']:.1f} %: "
          f"{'ok' if r['ok'] else 'FAILED'}")
    return 0 if rep["ok"] else 1


def _check_scheduled(args) -> int:
    from ..design.scheduled import load_schedule
    from ..toolchain.scheduled import scheduler_static_check
    from ..toolchain.staticcheck import run_static_checks, summary
    _, _, data = load_schedule(args.dir)
    results = {c["name"]: run_static_checks(os.path.join(args.dir, c["name"]))
               for c in data["cells"]}
    sched = scheduler_static_check(args.dir)
    ok = sched["ok"] and all(r["ok"] for r in results.values())
    if args.json:
        print(json.dumps({"ok": ok, "scheduler": sched, "cells": results}, indent=1,
                         sort_keys=True, default=str))
    else:
        print(f"scheduler {os.path.basename(sched['source'])}: "
              f"{'clean' if sched['ok'] else 'FINDINGS'} ({', '.join(sched['tools'])})")
        print("\n".join(f"  {f}" for f in sched["findings"]))
        if sched["deviations"]:
            print("  MISRA deviations (docs/static-analysis.md): " + ", ".join(
                f"{r} x{n}" for r, n in sorted(sched["deviations"].items())))
        for r in results.values():
            print(summary(r))
    return 0 if ok else 1


def _cmd_check(args) -> int:
    from ..codegen.manifest import folder_kind
    if folder_kind(args.dir) == "scheduled":
        return _check_scheduled(args)
    from ..toolchain.staticcheck import run_static_checks, summary
    res = run_static_checks(args.dir)
    print(json.dumps(res, indent=1, sort_keys=True, default=str) if args.json else summary(res))
    return 0 if res["ok"] else 1


def _cmd_fuzz(args) -> int:
    from ..codegen.manifest import folder_kind
    if folder_kind(args.dir) == "scheduled":
        raise DesignError("DIR", "fuzz one cell of the scheduled folder: fuzz DIR/<cell> (each "
                                 "is a complete controller)")
    from ..toolchain.fuzz import run_fuzzer, summary
    res = run_fuzzer(args.dir, runs=args.runs, seconds=args.seconds, precision=args.precision)
    print(summary(res))
    return 0 if res["returncode"] == 0 and not res["crashes"] and not res["violations"] else 1


def _cmd_fmu(args) -> int:
    from ..toolchain.fmu import default_precision, write_fmu
    from ..design.record import load_record
    path = write_fmu(args.dir, args.out)
    name = load_record(args.dir).name
    print(f"wrote {path}: FMI 2.0 Co-Simulation, {default_precision(args.dir, name)} "
          "(the folder's default precision), a binary for this host and the C sources")
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo
    return 0 if run_demo(args.out) else 1


COMMANDS = {"demo": _cmd_demo, "plants": _cmd_plants, "design": _cmd_design,
            "generate": _cmd_generate, "build": _cmd_build, "verify": _cmd_verify,
            "check": _cmd_check, "fuzz": _cmd_fuzz, "fmu": _cmd_fmu}
