#!/usr/bin/env python3
"""ofmpc_gen command line: see ``python cli.py --help``."""
import sys

from ofmpc_gen.cli import main

if __name__ == "__main__":
    sys.exit(main())
