"""Helpers shared by the subcommands."""

from __future__ import annotations

import contextlib
import math
import sys

from ..errors import ConfigError
from ..output import claim, claimed


def parse_set(items, scenario=None) -> dict[str, float | str]:
    """``['load.resistance_ohm=200']`` -> ``{'load.resistance_ohm': 200.0}``.  With the
    ``scenario``, a word its component takes is kept as text: a text parameter's value, or a
    named value such as a resistor's ``short`` / ``open``."""
    out: dict[str, float | str] = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or "." not in key:
            raise ConfigError(f"--set {item!r}: expected COMPONENT.PARAM=VALUE")
        if scenario is not None and takes_text(scenario, key.strip(), value):
            out[key.strip()] = value
            continue
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(f"--set {item!r}: value {value!r} is not a number") from None
        if math.isnan(number):
            raise ConfigError(
                f"--set {item!r}: value {value!r} is not a number (inf is allowed where it means "
                f"something, e.g. an open circuit)"
            )
        out[key.strip()] = number
    return out


def words_into_scenario(scenario, overrides: dict):
    """(the scenario with the text values of ``overrides`` written into it, the numeric
    rest): a batch of runs carries numbers only (``--set road.road_class=C``)."""
    from ..optimize import with_parameters

    words = {k: v for k, v in overrides.items() if isinstance(v, str)}
    numbers = {k: v for k, v in overrides.items() if k not in words}
    return (with_parameters(scenario, words) if words else scenario), numbers


def takes_text(scenario, key: str, value: str) -> bool:
    """Whether component parameter ``key`` of ``scenario`` takes the word ``value``."""
    from ..scenario import resolve_class

    name, _, parameter = key.partition(".")
    spec = scenario.components.get(name)
    if spec is None or spec["type"].endswith(".fmu"):
        return False
    block_class = resolve_class(spec["type"], scenario.base_dir)
    return parameter in block_class.text_parameters or (
        value in block_class.NAMED_VALUES
        and parameter in {v.name for v in block_class.variables if v.causality == "parameter"}
    )


MAX_GRID_POINTS = 100_000
"""Points of a sweep (or steady-state) grid beyond which a typo is more likely than intent."""
MAX_RUN_STEPS = 10**8
"""Macro steps of one run (28 h at 1 ms; its recording grows with them)."""
MAX_PARK_S = 10 * 365.25 * 86400.0
"""A parking phase: ten years, longer than a TPMS sensor lives."""
MAX_UNCERTAINTY_POINTS = 2000
"""--uncertainty keeps every point's results in memory, about 1 MB each."""


def add_force_option(parser):
    """``--force``: run beyond the size limits above."""
    parser.add_argument(
        "--force",
        action="store_true",
        help="run sizes beyond the limits that catch typos (grid points, steps, parking time)",
    )


def check_limit(what: str, value: float, limit: float, args, unit: str = ""):
    """Refuse ``value`` above ``limit`` (a typo, most likely) unless ``--force``."""
    if value > limit and not getattr(args, "force", False):
        raise ConfigError(
            f"{what} is {value:.4g}{unit}, more than the limit of {limit:.4g}{unit}; "
            "add --force to run it anyway"
        )


def add_engine_options(parser):
    """``--engine`` and ``--record-interval``, shared by the commands that simulate."""
    parser.add_argument(
        "--engine",
        choices=("auto", "compiled", "python"),
        help="compiled loop or Python master (default auto: compiled when every "
        "component has a kernel)",
    )
    parser.add_argument(
        "--record-interval",
        type=float,
        metavar="SECONDS",
        help="time between recorded rows [s] (default: at most ~100 000 rows per run)",
    )


READER_OPTIONS = ("time_column", "lat_column", "lon_column", "speed_column", "speed_unit")


def add_profile_reader_options(parser):
    """How ``--profile`` is read: the CSV reader's columns and unit, the format, cleaning
    thresholds."""
    parser.add_argument(
        "--format", choices=("gpx", "nmea", "csv", "json"), help="trace format (default: sniffed)"
    )
    for option in READER_OPTIONS:
        parser.add_argument(
            "--" + option.replace("_", "-"), help=f"CSV trace: {option.replace('_', ' ')}"
        )
    parser.add_argument(
        "--clean",
        action="append",
        metavar="PARAM=VALUE",
        help="cleaning threshold of the trace (cosim.profiles.clean.CleanParams field; "
        "smooth_hz=none: no smoothing)",
    )


def profile_options(args) -> str:
    """The reader options given on the command line as the profile wheel's ``profile_options`` text
    (checked now: a bad one is named before anything runs)."""
    from ..profiles import parse_options

    items = [
        f"{k}={getattr(args, k)}" for k in READER_OPTIONS if getattr(args, k, None) is not None
    ]
    items += [f"format={args.format}"] if getattr(args, "format", None) else []
    for item in getattr(args, "clean", None) or []:
        if ";" in item:
            raise ConfigError(f"--clean {item!r}: one PARAM=VALUE per --clean")
        items.append(item)
    text = "; ".join(items)
    try:
        parse_options(text)
    except ConfigError as exc:
        raise ConfigError(f"--clean / reader option: {exc}") from None
    return text


def add_accuracy_option(parser):
    parser.add_argument(
        "--accept-inaccurate",
        action="store_true",
        help="write results even when the run's energy residual exceeds 5 %% (exit 0)",
    )


def add_tolerance_option(parser):
    parser.add_argument(
        "--tolerance",
        metavar="REL",
        help="relative error of the reported figures (harvest, ledger terms, frames sent): "
        "--step or the scenario's step when its checked estimate is within it, else the step "
        "its observed convergence predicts, estimated in turn; exit 4 (results written) when "
        "the estimate still exceeds it or is not reliable (default: the scenario's "
        "error_tolerance; without one the step is kept and the run warns above 1 %%)",
    )


def parse_tolerance(args, scenario) -> float | None:
    """``--tolerance``, else the scenario's ``error_tolerance``, checked (one line)."""
    from ..error_estimate import check_tolerance

    if args.tolerance is None:
        return scenario.error_tolerance
    try:
        value = float(args.tolerance)
    except ValueError:
        value = args.tolerance  # not a number: refused below, named as given
    return check_tolerance(value)


TOLERANCE_NOT_MET = 4
"""The exit code of a ``run`` or ``budget`` given a tolerance (``--tolerance`` or the
scenario's ``error_tolerance``) whose own checked error estimate exceeds it or is not
reliable: its outputs are written and the warning says by how much; exit 0 means the
figures met it.  Without a tolerance such an estimate is a warning only (exit 0)."""


def tolerance_exit(tolerance: float | None, unmet: list[str], what: str = "run") -> int:
    """0, or :data:`TOLERANCE_NOT_MET` with one line on stderr when a ``tolerance`` was asked
    for and ``unmet`` (what exceeds it, in words) is not empty."""
    if tolerance is None or not unmet:
        return 0
    print(
        f"tpms-cosim: {what} does NOT meet the tolerance {tolerance:g} asked for: "
        f"{'; '.join(unmet)} (results written; exit {TOLERANCE_NOT_MET})",
        file=sys.stderr,
    )
    return TOLERANCE_NOT_MET


def estimate_unmet(found) -> list[str]:
    """A run's error estimate (:class:`cosim.error_estimate.ErrorEstimate` or None) in words
    when it exceeds its tolerance or is not reliable, else nothing."""
    if found is None or not found.exceeds:
        return []
    name, relative = found.worst
    if math.isnan(relative):
        return [f"the error estimate of {name} is not reliable at the {found.step_s:g} s step"]
    return [f"the estimated error of {name} is {relative:+.2e} at the {found.step_s:g} s step"]


def check_accuracy(results, args, what: str = "run"):
    """Say loudly on stderr when a run's own checks find it inaccurate; raise (exit 3)
    above the failure threshold unless ``--accept-inaccurate``."""
    from ..errors import InaccurateError

    accepted = getattr(args, "accept_inaccurate", False)
    for result in results:
        accuracy = result.accuracy
        if accuracy.status == "fail" and not accepted:
            raise InaccurateError(
                f"{what} is INACCURATE, results not written: {accuracy.messages[0]} "
                f"(or --accept-inaccurate to write them anyway)"
            )
        for message in accuracy.messages:
            state = " is INACCURATE (accepted)" if accuracy.status == "fail" else ""
            print(f"tpms-cosim: WARNING: {what}{state}: {message}", file=sys.stderr)


def add_uncertainty_options(parser):
    """``--uncertainty N``, ``--seed``, ``--range`` (:mod:`cosim.uncertainty`)."""
    parser.add_argument(
        "--uncertainty",
        type=int,
        metavar="N",
        help="also sample the EST parameters (or the --range ones) at N Latin-hypercube points "
        "and report the outcomes' 5-95 %% bands and the parameters that matter most",
    )
    parser.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    parser.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="COMPONENT.PARAM=LOW:HIGH",
        help="sample this parameter over [LOW, HIGH] instead of the EST ranges",
    )


def check_uncertainty_options(args, scenario):
    """``--uncertainty`` / ``--range`` errors before the run, not after it: the options, and
    that the scenario has something to sample."""
    from ..uncertainty import parse_ranges, study_parameters

    if args.uncertainty is None and args.range:
        raise ConfigError("--range is used by --uncertainty N; give --uncertainty too")
    if args.uncertainty is not None and args.uncertainty < 2:
        raise ConfigError(f"--uncertainty needs at least 2 points, got {args.uncertainty}")
    if args.uncertainty is not None:
        check_limit("--uncertainty", args.uncertainty, MAX_UNCERTAINTY_POINTS, args, " points")
    parse_ranges(args.range)
    if args.uncertainty is not None and not study_parameters(
        scenario, args.range, parse_set(args.set, scenario)
    ):
        raise ConfigError(
            f"--uncertainty: {scenario.name} has no estimated (EST) parameter at its default "
            "value to sample; name parameters with --range COMPONENT.PARAM=LOW:HIGH"
        )


def with_engine_options(scenario, args):
    """The scenario with the command line's ``--engine`` and ``--record-interval``."""
    import dataclasses

    changes = {}
    if getattr(args, "engine", None):
        changes["engine"] = args.engine
    if getattr(args, "record_interval", None) is not None:
        if not args.record_interval > 0:
            raise ConfigError(f"--record-interval must be > 0 s, got {args.record_interval}")
        changes["record_interval_s"] = args.record_interval
    return dataclasses.replace(scenario, **changes) if changes else scenario


def check_output_folder(out, option: str = "--out"):
    """Claim the output folder ``out`` before any work (:func:`cosim.output.claim`): refuse
    (exit 2) one cosim did not write, cannot write, or another run is writing; returns the
    claim, whose ``write_folder(fill)`` writes it.  The CLI releases it on every exit."""
    return claim(out, "folder", option)


def write_atomically(out, write, option: str = "--out"):
    """Call ``write(folder)`` on a temporary folder beside ``out`` that replaces ``out``
    atomically once complete, with cosim's marker; claims ``out`` first unless this process
    already holds it (:func:`check_output_folder`)."""
    _write_claimed(out, "folder", option, lambda target: target.write_folder(write))


def check_output_file(path, option: str = "--out"):
    """:func:`check_output_folder` for a single-file output (a report, a plot)."""
    return claim(path, "file", option)


def write_file_atomically(path, write, option: str = "--out"):
    """Call ``write(temporary_path)`` and move the result onto ``path`` (new, or a file
    cosim wrote and nobody changed), with its marker; a failure leaves nothing behind."""
    _write_claimed(path, "file", option, lambda target: target.write_file(write))


def _write_claimed(path, kind: str, option: str, write_target):
    """``write_target(claim)`` under this process' claim of ``path``, claimed now (and
    released after) if it does not hold one yet."""
    target = claimed(path)
    if target is not None:
        write_target(target)
        return
    with claim(path, kind, option) as target:
        write_target(target)


@contextlib.contextmanager
def progress_bar(label: str, unit: str):
    """A ``progress(done, total)`` callback drawing a tqdm bar on stderr, when stderr is a
    terminal (long runs take minutes to hours); None otherwise (logs stay clean)."""
    if not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm

    with tqdm(desc=label, unit=unit, unit_scale=True, mininterval=1.0, leave=False) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        yield progress
