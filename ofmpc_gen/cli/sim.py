"""``simulate`` and ``report`` subcommands (the seed's experiments and the generic scenario).

Wiring (ofmpc_gen/cli.py)::

    from . import sim as cli_sim
    cli_sim.add_parsers(sub)            # after the other sub.add_parser(...) calls
    COMMANDS.update(cli_sim.COMMANDS)

Bad input raises :class:`ofmpc_gen.errors.DesignError` (exit code 2 in the CLI).
"""
from __future__ import annotations

import sys


def add_parsers(sub) -> None:
    """Add ``simulate`` and ``report`` to an argparse subparsers object."""
    from ..sim.scenarios.registry import SCENARIOS
    names = "; ".join(f"{k}: {v[1]}" for k, v in SCENARIOS.items())
    s = sub.add_parser("simulate", help="run one of the seed's experiments, or a generic "
                                        "reference/load/pulse run on any plant",
                       description=f"Scenarios: {names}; or PLANT_OR_PATH: the generic "
                                   "scenario (reference step, load step, disturbance pulse, "
                                   "noise) on any plant")
    s.add_argument("scenario", metavar="SCENARIO_OR_PLANT",
                   help=f"one of: {', '.join(SCENARIOS)}; or a plant name, a .py path defining "
                        "SPEC, or module:ATTR")
    s.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="a scenario parameter (see docs/scenarios.md) or a design option / plant "
                        "parameter (as for design); repeatable")
    s.add_argument("--c", dest="c_dir", metavar="DIR", default=None,
                   help="use the compiled controller in DIR (generated + built) for the OF-MPC")
    s.add_argument("--json", action="store_true", help="print one flat JSON object of metrics")
    s.add_argument("--plot", metavar="DIR", default=None, help="write PNG figures into DIR")
    s.add_argument("--quick", action="store_true", help="shortened runs (as the tests use)")
    r = sub.add_parser("report", help="run every scenario and write report.md with figures and "
                                      "the claims table")
    r.add_argument("--out", metavar="DIR", required=True, help="output folder")
    r.add_argument("--quick", action="store_true", help="shortened runs")
    r.add_argument("--html", action="store_true",
                   help="also write report.html: one self-contained page (figures embedded)")
    r.add_argument("--sweep", metavar="DIR", default=None,
                   help="add the Pareto plots and front of the sweep in DIR to report.html "
                        "(implies --html)")
    r.add_argument("--only", metavar="NAME,...", default=None,
                   help="run only these scenarios (default: all)")


def _summary(res) -> str:
    lines = [f"{res.name}:"]
    for k, v in res.metrics.items():
        if isinstance(v, float):
            lines.append(f"  {k} = {v:.6g}")
        elif isinstance(v, list):
            lines.append(f"  {k} = [" + ", ".join(f"{x:.4g}" if isinstance(x, float) else str(x)
                                                  for x in v) + "]")
        else:
            lines.append(f"  {k} = {v}")
    for c in res.claims:
        lines.append(f"  [{'holds' if c.holds else 'does not hold'}] {c.ref}: {c.statement} -> {c.ours}")
    return "\n".join(lines)


def cmd_simulate(args) -> int:
    """``cli.py simulate``: run one scenario, print its metrics and claims (or JSON), write
    figures."""
    from ..design.settings import parse_sets
    from ..sim.scenarios import run
    res = run(args.scenario, parse_sets(args.sets), args.c_dir, quick=args.quick)
    paths = res.plot(args.plot) if args.plot else []
    if args.json:
        sys.stdout.write(res.to_json() + "\n")
        for p in paths:
            print(f"wrote {p}", file=sys.stderr)
    else:
        print(_summary(res))
        for p in paths:
            print(f"wrote {p}")
    return 0


def cmd_report(args) -> int:
    """``cli.py report``: run every scenario (or ``--only``) and write report.md, with
    ``--html`` / ``--sweep`` also report.html."""
    from ..errors import DesignError
    from ..sim.scenarios.registry import SCENARIOS
    names = None
    if args.only is not None:
        names = [n.strip() for n in args.only.split(",") if n.strip()]
        bad = [n for n in names if n not in SCENARIOS]
        if bad or not names:
            raise DesignError("--only", f"unknown scenario {bad[0] if bad else args.only!r}; "
                                        f"scenarios: {', '.join(SCENARIOS)}")
    sections = []
    if args.sweep is not None:
        from ..sweep.html import sweep_section
        sections.append(sweep_section(args.sweep))
    from ..sim.report import write_report
    html = bool(args.html or args.sweep)
    path = write_report(args.out, quick=args.quick, names=names, html=html, sections=sections)
    print(f"wrote {path}")
    if html:
        import os
        print(f"wrote {os.path.join(args.out, 'report.html')}")
    return 0


COMMANDS = {"simulate": cmd_simulate, "report": cmd_report}
