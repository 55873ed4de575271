"""``tpms-cosim export-fmu NAME|TYPE|--all [--fmi 3|2] [--out DIR]`` and
``tpms-cosim export-ssp SCENARIO [--fmi 3|2] --out system.ssp``."""

from __future__ import annotations

import os
from pathlib import Path

from .. import scenario as scenarios
from ..errors import ConfigError
from ..output import claim


def register(sub):
    fmu = sub.add_parser(
        "export-fmu", help="build co-simulation FMUs of components (FMI 3.0 or 2.0)"
    )
    fmu.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help="component(s) of cosim.export.fmu.COMPONENTS, or block types as a scenario "
        "spells them ('electrical.pmic:HarvestingPMIC', 'my_load.py:MyLoad')",
    )
    fmu.add_argument(
        "--all", action="store_true", help="every component of cosim.export.fmu.COMPONENTS"
    )
    fmu.add_argument("--fmi", type=int, choices=(2, 3), default=3, help="FMI version (default 3)")
    fmu.add_argument(
        "--out",
        type=Path,
        default=Path("fmus/build"),
        help="output folder; the FMUs go to OUT/fmi<version>/<Class>.fmu, standalone ones to "
        "OUT/standalone<version>/ (default fmus/build)",
    )
    fmu.add_argument(
        "--standalone",
        action="store_true",
        help="FMUs of the blocks' compiled kernels, with no Python inside "
        "(parameters baked at export; docs/fmus.md)",
    )
    fmu.add_argument(
        "--scenario",
        help="with --standalone: export this scenario's components with its parameters "
        "(names select among them; default all)",
    )
    fmu.set_defaults(func=export_fmu)
    ssp = sub.add_parser(
        "export-ssp", help="write a scenario as an SSP 1.0 archive with its components as FMUs"
    )
    ssp.add_argument("scenario", help="scenario TOML file or built-in name")
    ssp.add_argument(
        "--fmi",
        type=int,
        choices=(2, 3),
        default=3,
        help="FMI version of the FMUs inside (default 3; libcosim needs 2)",
    )
    ssp.add_argument("--out", type=Path, required=True, help="the .ssp file to write")
    ssp.add_argument(
        "--standalone",
        action="store_true",
        help="its components as FMUs of their compiled kernels, with no Python inside",
    )
    ssp.set_defaults(func=export_ssp)


def export_fmu(args) -> int:
    if args.standalone:
        return export_standalone(args)
    if args.scenario:
        raise ConfigError("--scenario needs --standalone (the Python route exports classes)")
    from ..export.fmu import COMPONENTS, build_fmu

    selected = selected_components(args.names, args.all, COMPONENTS)
    targets = {}  # every FMU's place claimed before the first is built
    for block_class in selected.values():
        path = args.out / f"fmi{args.fmi}" / f"{block_class.__name__}.fmu"
        targets.setdefault(path, claim(path, "file"))
    problems = 0
    for name, block_class in selected.items():
        path = args.out / f"fmi{args.fmi}" / f"{block_class.__name__}.fmu"
        target = targets[path]
        built = build_fmu(block_class, target.temporary_folder(), fmi_version=args.fmi)
        problems += _write_validated(target, path, built, f"{name:12s} FMI {args.fmi}.0")
    return 1 if problems else 0


def export_standalone(args) -> int:
    """``--standalone``: the blocks' kernels as FMUs without Python (cosim.export.standalone)."""
    from ..export.fmu import COMPONENTS
    from ..export.standalone import build_standalone_fmu, standalone_block

    if args.scenario:
        scenario = scenarios.load(args.scenario)
        system = scenario.build()
        unknown = [n for n in args.names if n not in system.components]
        if unknown:
            raise ConfigError(
                f"--scenario {args.scenario}: no component {', '.join(unknown)}; "
                f"components: {', '.join(system.components)}"
            )
        blocks = {n: system.components[n] for n in (args.names or system.components)}
        file_names = {n: f"{n}_standalone" for n in blocks}
        skipped = {}
    else:
        classes = selected_components(args.names, args.all, COMPONENTS)
        blocks, skipped = {}, {}
        for n, block_class in classes.items():
            try:
                blocks[n] = standalone_block(n, block_class)
            except ConfigError as refused:
                if not args.all:
                    raise
                skipped[n] = str(refused)
        file_names = {n: type(b).__name__ for n, b in blocks.items()}
    folder = args.out / f"standalone{args.fmi}"
    targets = {n: claim(folder / f"{f}.fmu", "file") for n, f in file_names.items()}
    problems = 0
    for name, reason in skipped.items():
        print(f"{name:12s} skipped: {reason}")
    for name, block in blocks.items():
        target = targets[name]
        built = build_standalone_fmu(
            block, target.temporary_folder(), file_names[name], fmi_version=args.fmi
        )
        label = f"{name:12s} FMI {args.fmi}.0 standalone"
        problems += _write_validated(target, folder / built.name, built, label)
    return 1 if problems else 0


def _write_validated(target, path: Path, built: Path, label: str) -> int:
    """Move the built FMU into its claimed place, validate it with FMPy, print one line;
    the number of problems found."""
    from fmpy.validation import validate_fmu

    target.write_file(lambda tmp: os.replace(built, tmp))
    found = validate_fmu(str(path))
    print(f"{label}  {path}  " + ("valid" if not found else "INVALID: " + "; ".join(found)))
    return len(found)


def selected_components(names, everything: bool, components) -> dict:
    """The blocks asked for (name -> class): ``--all``, or known component names and
    block types (``module:Class`` as in a scenario, resolved from the current folder)."""
    if everything == bool(names):
        raise ConfigError(
            "export-fmu needs component names or --all (not both); "
            f"components: {', '.join(components)}"
        )
    unknown = [n for n in names if n not in components and ":" not in n]
    if unknown:
        raise ConfigError(
            f"unknown component(s) {', '.join(unknown)}; valid: {', '.join(components)} "
            "or a block type such as 'electrical.pmic:HarvestingPMIC'"
        )
    if everything:
        return dict(components)
    return {
        n: components[n] if n in components else scenarios.resolve_class(n, Path.cwd())
        for n in dict.fromkeys(names)
    }


def export_ssp(args) -> int:
    from ..export.ssp import write_ssp

    if args.out.suffix != ".ssp":
        raise ConfigError(f"--out {args.out}: an SSP archive must end in .ssp")
    scenario = scenarios.load(args.scenario)
    write_ssp(scenario, args.out, fmi_version=args.fmi, standalone=args.standalone)
    print(
        f"{args.out}: scenario {scenario.name!r}, {len(scenario.components)} components "
        f"as FMI {args.fmi}.0 {'standalone ' if args.standalone else ''}FMUs "
        f"({', '.join(scenario.components)})"
    )
    return 0
