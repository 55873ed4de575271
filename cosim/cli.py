"""Command line ``tpms-cosim``: one module per subcommand in :mod:`cosim.commands`.

User errors (bad file, unknown name, bad value) print one line and exit 2; a
simulation that cannot continue (NaN, divergence, failed FMU step) exits 3.
Results are written to a temporary folder that replaces the output folder only
when complete, so a failed run never leaves partial output.
"""

from __future__ import annotations

import argparse
import os
import sys

from .commands import SUBCOMMANDS
from .errors import CosimError, SimulationError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tpms-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS:
        module.register(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SimulationError as exc:
        print(f"tpms-cosim: simulation failed: {exc}", file=sys.stderr)
        return 3
    except CosimError as exc:
        print(f"tpms-cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tpms-cosim: interrupted; no output written", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (``... | head``): not an error
        # Python would report the failed flush of stdout at exit: point it at /dev/null first
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
