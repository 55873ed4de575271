"""Build FMI 3.0 and FMI 2.0 co-simulation FMUs of every block in cosim.export.fmu.COMPONENTS.

Usage (from the project root)::

    /work/venv/bin/python fmus/build_all.py                 # all blocks, FMI 3 and 2
    /work/venv/bin/python fmus/build_all.py --fmi 3 wheel   # only the FMI 3 wheel
    /work/venv/bin/python fmus/build_all.py --validate      # also run fmpy's validator

The FMUs go to fmus/build/fmi3/<Class>.fmu and fmus/build/fmi2/<Class>.fmu
(not committed; see fmus/README.md).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the project root, for `cosim`

from cosim.export.fmu import COMPONENTS, build_fmu  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help=f"blocks to build (default: all of {', '.join(COMPONENTS)})")
    parser.add_argument("--fmi", type=int, choices=(2, 3), action="append",
                        help="FMI version(s) to build (default: 3 and 2)")
    parser.add_argument("--out", type=Path, default=HERE / "build", help="output folder (default: fmus/build)")
    parser.add_argument("--validate", action="store_true", help="validate each FMU with fmpy")
    args = parser.parse_args(argv)

    unknown = [n for n in args.names if n not in COMPONENTS]
    if unknown:
        parser.error(f"unknown block(s) {', '.join(unknown)}; valid: {', '.join(COMPONENTS)}")
    problems = 0
    for version in args.fmi or (3, 2):
        for name in args.names or COMPONENTS:
            path = build_fmu(COMPONENTS[name], args.out / f"fmi{version}", fmi_version=version)
            line = f"{name:12s} FMI {version}.0  {path}"
            if args.validate:
                from fmpy.validation import validate_fmu
                found = validate_fmu(str(path))
                problems += len(found)
                line += "  valid" if not found else "  INVALID:\n    " + "\n    ".join(found)
            print(line)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
