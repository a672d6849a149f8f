"""Command-line interface (``python cli.py ...`` or ``ofmpc-gen ...``).

Exit codes: 0 success, 2 bad input (one line on stderr naming the field).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import List, Optional

from .errors import DesignError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cli.py", description="Offset-free MPC design and C generation for magnetic bearings.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("plants", help="list the built-in plants and their default parameters")
    d = sub.add_parser("design", help="design a controller and print a summary (or --json)")
    d.add_argument("plant", help="plant name, path to a .py file defining SPEC, or module:ATTR")
    d.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a design option or plant parameter (repeatable); values are "
                        "JSON (numbers, lists of rows) or words (P=dare)")
    d.add_argument("--json", action="store_true", help="print the design as JSON")
    d.add_argument("--out", metavar="FILE", help="also write the design JSON to FILE")
    return p


def _cmd_plants(args) -> int:
    from .plants import builtin_names, get_plant
    from .summary import plant_table
    print("\n\n".join(plant_table(get_plant(n)) for n in builtin_names()))
    return 0


def _write_atomic(path: str, text: str) -> None:
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise DesignError("--out", f"cannot write {path!r}: {exc.strerror}") from None


def _cmd_design(args) -> int:
    from .design import build_design
    from .options import parse_sets
    from .summary import design_summary
    design = build_design(args.plant, parse_sets(args.sets))
    text = design.to_json()
    if args.out:
        _write_atomic(args.out, text)
    if args.json:
        sys.stdout.write(text)
    else:
        print(design_summary(design))
        if args.out:
            print(f"wrote {args.out}")
    return 0


COMMANDS = {"plants": _cmd_plants, "design": _cmd_design}


def main(argv: Optional[List[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except DesignError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
