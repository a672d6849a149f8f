"""The argument parser of ``cli.py``: built from light modules only, so that ``--help``
and a bad argument are answered before CasADi, SciPy or the scenarios are imported."""
from __future__ import annotations

import argparse

from ..design.settings import options_help
from . import bench as cli_bench
from . import sim as cli_sim
from . import sweep as cli_sweep

SETTINGS_EPILOG = ("KEY=VALUE for --set (plant parameters: see 'cli.py plants'); values are "
                   "JSON (numbers, lists of rows) or words (P=dare):\n")


def _settings_args(p, help_set: str = "override a design option or plant parameter "
                                      "(repeatable)") -> None:
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help=help_set)
    p.add_argument("--config", metavar="FILE", help="JSON object of settings (--set wins)")


def _design_parsers(sub) -> None:
    epilog = SETTINGS_EPILOG + options_help()
    fmt = argparse.RawDescriptionHelpFormatter
    pl = sub.add_parser("plants", help="list plants and their parameters (default: the built-in "
                                       "ones)")
    pl.add_argument("plant", nargs="*", help="plant names, .py paths defining SPEC, or "
                                             "module:ATTR to list instead")
    d = sub.add_parser("design", help="design a controller and print a summary (or --json)",
                       epilog=epilog, formatter_class=fmt)
    d.add_argument("plant", help="plant name, path to a .py file defining SPEC, or module:ATTR")
    _settings_args(d)
    d.add_argument("--json", action="store_true", help="print the design as JSON")
    d.add_argument("--out", metavar="FILE", help="also write the design JSON to FILE")
    g = sub.add_parser("generate", help="design, certify the QP and write standalone C",
                       epilog=epilog, formatter_class=fmt)
    g.add_argument("plant", nargs="?", help="plant (as for design); omit with --all")
    g.add_argument("--out", metavar="DIR", help="output folder (created or regenerated)")
    _settings_args(g, "as for design")
    g.add_argument("--all", action="store_true",
                   help="the checked-in controllers (amb_1dof, amb_cone, amb_cone_m5, and the "
                        "scheduled amb_flywheel)")
    g.add_argument("--check", action="store_true",
                   help="with --all: exit 1 when generated/ differs from a fresh generation")
    g.add_argument("--root", default=None, metavar="DIR",
                   help="with --all: where the checked-in controllers live (default generated/)")
    g.add_argument("--exact", type=float, default=None, metavar="SECONDS",
                   help="also certify the das solver's worst case exactly over the region "
                        "(a partition of the region by its decisions), with this time budget "
                        "per precision; certificate.json \"exact\" says whether it finished")
    g.add_argument("--float", dest="default_float", action="store_true",
                   help="make float the default real type of the generated headers "
                        "(-D<NAME>_USE_DOUBLE still selects double)")
    g.add_argument("--recertify", action="store_true",
                   help="re-run the certification even when the folder's certificate matches")
    g.add_argument("--method", choices=("auto", "das", "ipm"), default="auto",
                   help="QP method: auto keeps the certified one of fewest estimated M4F "
                        "instructions (default); das or ipm certifies that one alone (ipm: "
                        "less flash, more instructions)")
    g.add_argument("--controller", choices=("mpc", "pid"), default="mpc",
                   help="mpc: the OF-MPC with its certified QP solver (default); pid: the "
                        "decentralised PD read off it (seed 4.6.3), same API, no QP "
                        "(needs states [y; dy/dt])")
    g.add_argument("--schedule", metavar="VAR[=LO:HI]", default=None,
                   help="a speed-scheduled controller over the plant parameter VAR (a run-time "
                        "input w, e.g. omega) from LO to HI (default: the plant's declared "
                        "range): cells chosen from the model error and the closed loop, one "
                        "certified controller per cell, a scheduler <name>_step(ws, y, r, VAR, "
                        "u) (docs/scheduling.md)")
    g.add_argument("--schedule-tol", dest="schedule_tol", type=float, default=0.1,
                   metavar="E", help="with --schedule: largest relative model error in a cell "
                                     "(default 0.1)")
    g.add_argument("--schedule-peak", dest="schedule_peak", type=float, default=9.5,
                   metavar="DB", help="with --schedule: largest sensitivity peak in a cell "
                                      "[dB] (default 9.5, ISO 14839-3 zone A)")


def _folder_parsers(sub) -> None:
    b = sub.add_parser("build", help="compile a generated folder (double and float, strict flags)")
    b.add_argument("dir")
    b.add_argument("--cc", default=None, help="C compiler (default $CC, cc, gcc or clang)")
    b.add_argument("--target", choices=["host", "cortex-m4f", "cortex-m7"], default="host",
                   help="host (default); cortex-m4f (float) or cortex-m7 (double) cross-builds "
                        "with arm-none-eabi-gcc and reports flash and RAM")
    v = sub.add_parser("verify", help="rebuild a generated folder, re-run its certificate "
                                      "and the closed-loop check against the Python reference")
    v.add_argument("dir")
    v.add_argument("--json", action="store_true", help="print the report as JSON")
    v.add_argument("--instances", type=int, default=None,
                   help="QP instances to re-check (default: as many as the certificate)")
    v.add_argument("--held-out", dest="held_out", type=int, default=None, metavar="N",
                   help="instead: N fresh draws over the certificate's declared region against "
                        "two exact references (project's and DAQP's); exit 1 if any first move "
                        "is beyond tolerance, wrong with status OK, or false alarms > 0.1 %%")
    c = sub.add_parser("check", help="static analysis of a generated folder (gcc -fanalyzer, "
                                     "clang -Weverything, cppcheck + MISRA, stack use)")
    c.add_argument("dir")
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    f = sub.add_parser("fuzz", help="libFuzzer + ASan/UBSan campaign over step and qp_solve")
    f.add_argument("dir")
    f.add_argument("--runs", type=int, default=20000, help="executions (default 20000)")
    f.add_argument("--seconds", type=int, default=60, help="time limit (default 60 s)")
    f.add_argument("--float", dest="precision", action="store_const", const="float",
                   default="double", help="fuzz the float build")
    u = sub.add_parser("fmu", help="an FMI 2.0 Co-Simulation FMU of a generated folder (the same "
                                   "C, a binary for this host; docs/fmu.md)")
    u.add_argument("dir")
    u.add_argument("--out", metavar="FILE.fmu", help="where to write it (default DIR/<name>.fmu)")


def parser() -> argparse.ArgumentParser:
    """The whole parser of ``cli.py``."""
    p = argparse.ArgumentParser(
        prog="cli.py", description="Offset-free MPC design and C generation for magnetic bearings.")
    from ..version import __version__
    p.add_argument("--version", action="version", version=f"ofmpc_gen {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _design_parsers(sub)
    _folder_parsers(sub)
    cli_sim.add_parsers(sub)
    cli_bench.add_parsers(sub)
    cli_sweep.add_parsers(sub)
    m = sub.add_parser("demo", help="the main job on the default plant: design, generate, build, "
                                    "verify, simulate (what make demo runs)")
    m.add_argument("--out", default="demo", metavar="DIR", help="where to generate (default demo/)")
    return p


__all__ = ["parser"]
