"""``sweep`` subcommand: many candidate designs measured on a Dask cluster (or serially),
their table, Pareto front and the best candidate's design.json.

Every argument is checked before a cluster starts (bad input: one line naming the
setting, exit 2); Dask is imported only when the sweep runs.  Exit 1 when no candidate
could be designed or a worker was lost (a restart finishes what is missing).
"""
from __future__ import annotations

import json
import os
import shutil
import sys

from ..errors import DesignError


def add_parsers(sub) -> None:
    """Add ``sweep`` to an argparse subparsers object."""
    s = sub.add_parser(
        "sweep", help="design, measure (and optionally generate) many candidates on Dask; "
                      "table, Pareto front, best design.json",
        description="Metric groups: radius, sens, load, impact, mc (amb_cone), and with "
                    "--generate: cert, x86, m4f (docs/sweeps.md).")
    s.add_argument("plant", help="plant name, .py path defining SPEC, or module:ATTR")
    s.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="values of one design option or plant parameter (repeatable; every "
                        "combination is a candidate); KEY=LO:HI[:log] ranges with --random")
    s.add_argument("--random", type=int, default=None, metavar="K",
                   help="K seeded random candidates from the grid instead of all of them")
    s.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting every candidate shares (as for design)")
    s.add_argument("--config", metavar="FILE", help="JSON object of shared settings")
    s.add_argument("--metrics", default=None, metavar="GROUP,...",
                   help="metric groups (default radius,sens,load,impact)")
    s.add_argument("--pareto", default=None, metavar="METRIC,...",
                   help="metrics of the Pareto front (default: sens_peak_dB, load_peak_rel, "
                        "load_settle_s, ... of those measured)")
    s.add_argument("--best", default=None, metavar="METRIC",
                   help="recommend the admissible candidate best in METRIC (default: the "
                        "front's knee)")
    s.add_argument("--generate", action="store_true",
                   help="also generate and certify every candidate's C (slow: 15-40 s each)")
    s.add_argument("--mc-draws", type=int, default=200, help="Monte Carlo draws per candidate")
    s.add_argument("--quick", action="store_true", help="shortened Monte Carlo draws")
    s.add_argument("--seed", type=int, default=6, help="seed of --random and the Monte Carlo")
    s.add_argument("--out", required=True, metavar="DIR",
                   help="sweep folder (a restarted sweep skips the candidates done there)")
    s.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="'local' (LocalCluster, default), 'serial', or tcp://HOST:8786 "
                        "(default $DASK_SCHEDULER_ADDRESS when set)")
    s.add_argument("--workers", type=int, default=None,
                   help="LocalCluster workers (default: the usable cores)")
    s.add_argument("--json", action="store_true", help="print the summary as JSON, no bars")


def _groups(args, plant: str):
    from ..sweep.metrics import DEFAULT_GROUPS, GENERATED_GROUPS, GROUPS
    groups = tuple(g.strip() for g in args.metrics.split(",")) if args.metrics else DEFAULT_GROUPS
    for g in groups:
        if g not in GROUPS:
            raise DesignError("--metrics", f"unknown group {g!r}; groups: {', '.join(GROUPS)}")
        if g in GENERATED_GROUPS and not args.generate:
            raise DesignError("--metrics", f"{g} measures the generated C: add --generate")
    if "mc" in groups and plant != "amb_cone":
        raise DesignError("--metrics", "mc: the mismatch Monte Carlo is written for amb_cone")
    needs = {"x86": ["valgrind", "gcc"], "m4f": ["qemu-system-arm", "arm-none-eabi-gcc"]}
    for g in groups:
        missing = [t for t in needs.get(g, []) if shutil.which(t) is None]
        if missing:
            raise DesignError("--metrics", f"{g} needs {', '.join(missing)} on PATH")
    return groups


def _metric_list(field: str, text, measured, allow_many: bool = True):
    from ..sweep.metrics import BY_NAME
    names = tuple(m.strip() for m in text.split(",")) if allow_many else (text.strip(),)
    for m in names:
        if m not in measured or not BY_NAME[m].sense:
            ok = [c for c in measured if BY_NAME[c].sense]
            raise DesignError(field, f"{m!r} is not a measured numeric metric; these are: "
                                     f"{', '.join(ok)}")
    return names


def build_spec(args):
    """The checked :class:`~ofmpc_gen.sweep.SweepSpec` of the command line (DesignError)."""
    from ..design.options import option_names
    from ..design.settings import PLANT_PREFIX
    from ..design.plants import get_plant
    from ..sweep.run import SweepSpec
    from ..sweep.space import parse_axes
    from .commands import settings
    plant = os.path.abspath(args.plant) if args.plant.endswith(".py") else args.plant
    spec = get_plant(plant)
    fixed = dict(settings(args, plant))      # checked against the plant; the values as given
    if args.random is not None and args.random < 1:
        raise DesignError("--random", f"must be a positive number of candidates, got {args.random}")
    axes = parse_axes(args.grid, args.random)
    known = set(option_names()) | {p.name for p in spec.params} \
        | {PLANT_PREFIX + p.name for p in spec.params}
    for a in axes:
        if a.key not in known:
            raise DesignError(a.key, f"unknown option; design options: "
                                     f"{', '.join(sorted(option_names()))}; plant parameters of "
                                     f"{spec.name}: {', '.join(sorted(p.name for p in spec.params))}")
    for field, v in (("--mc-draws", args.mc_draws), ("--workers", args.workers)):
        if v is not None and v < 1:
            raise DesignError(field, f"must be a positive integer, got {v}")
    groups = _groups(args, args.plant)
    out = SweepSpec(plant=plant, axes=tuple(axes), fixed=fixed, groups=groups,
                    random_k=args.random, seed=args.seed, generate=args.generate,
                    quick=args.quick, mc_draws=args.mc_draws)
    measured = out.metric_columns()
    pareto = _metric_list("--pareto", args.pareto, measured) if args.pareto else ()
    best = _metric_list("--best", args.best, measured, False)[0] if args.best else None
    import dataclasses
    return dataclasses.replace(out, pareto=pareto, best_by=best)


def _text(summary: dict) -> str:
    lines = [f"sweep of {summary['plant']}: {summary['candidates']} candidates "
             f"({summary['resumed']} done before, {summary['ran']} run on {summary['engine']}) "
             f"in {summary['wall_s']:.1f} s; {summary['ok']} ok, {len(summary['failed'])} failed"]
    for f in summary["failed"][:10]:
        lines.append(f"  failed #{f['id']}: {f['error']}")
    lines.append(f"Pareto front ({', '.join(summary['pareto_metrics'])}): "
                 + (", ".join(f"#{i}" for i in summary["pareto"]) or "empty"))
    b = summary["best"]
    if b:
        lines.append(f"best #{b['id']}: {json.dumps(b['settings'], sort_keys=True)}")
        lines.append("  " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                                      for k, v in b["metrics"].items()))
        lines.append(f"  {b['design']}; {b['generate']}")
    else:
        lines.append("no admissible candidate (see docs/sweeps.md)")
    lines += [f"wrote {p}" for p in summary["tables"]]
    for msg in summary["lost"]:
        lines.append(f"lost (run the sweep again to finish it): {msg}")
    return "\n".join(lines)


def cmd_sweep(args) -> int:
    """``cli.py sweep``: check everything, run the sweep, print its summary."""
    from ..sweep.engine import resolve_scheduler
    from ..sweep.store import check_folder
    spec = build_spec(args)
    scheduler = resolve_scheduler(args.scheduler)
    if args.workers is not None and scheduler != "local":
        raise DesignError("--workers", "sizes a LocalCluster: not with --scheduler "
                                       f"{scheduler}")
    check_folder(args.out)
    from ..sweep.run import run_sweep
    summary = run_sweep(spec, args.out, scheduler, args.workers)
    if args.json:
        sys.stdout.write(json.dumps(summary, sort_keys=True, indent=1) + "\n")
    else:
        print(_text(summary))
    return 0 if summary["ok"] and not summary["lost"] else 1


COMMANDS = {"sweep": cmd_sweep}
