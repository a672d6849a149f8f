"""Command-line interface (``python cli.py ...`` or ``ofmpc-gen ...``).

The parser (:mod:`.parser`) imports only light modules; each command imports the stages
it runs.  Exit codes: 0 success, 1 a check failed, 2 bad input (one line on stderr naming
the setting), 3 the C compiler failed.
"""
from __future__ import annotations

import sys
from typing import List, Optional

from ..errors import DesignError


def _commands() -> dict:
    from . import bench, commands, sim, sweep
    return {**commands.COMMANDS, **sim.COMMANDS, **bench.COMMANDS, **sweep.COMMANDS}


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``cli.py`` with ``argv``; returns the exit code."""
    from .parser import parser
    args = parser().parse_args(argv)
    if getattr(args, "json", False):
        from ..progress import set_quiet
        set_quiet(True)
    from ..toolchain.compile import BuildError
    try:
        return _commands()[args.command](args)
    except DesignError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BuildError as exc:
        print(f"error: build: {exc}", file=sys.stderr)
        return 3
    except BrokenPipeError:        # the reader went away (cli.py plants | head): quietly
        _quiet_stdout()
        return 0


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush of a closed pipe
    prints no second error."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
