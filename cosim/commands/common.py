"""Helpers shared by the subcommands."""
from __future__ import annotations

import contextlib
import math
import shutil
import sys
import tempfile
from pathlib import Path

from ..errors import ConfigError


def parse_set(items) -> dict[str, float]:
    """``['load.resistance_ohm=200']`` -> ``{'load.resistance_ohm': 200.0}``."""
    out = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or "." not in key:
            raise ConfigError(f"--set {item!r}: expected COMPONENT.PARAM=VALUE")
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(f"--set {item!r}: value {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ConfigError(f"--set {item!r}: value {value!r} is not a finite number")
        out[key.strip()] = number
    return out


def add_engine_options(parser):
    """``--engine`` and ``--record-interval``, shared by the commands that simulate."""
    parser.add_argument("--engine", choices=("auto", "compiled", "python"),
                        help="compiled loop or Python master (default auto: compiled when every "
                             "component has a kernel)")
    parser.add_argument("--record-interval", type=float, metavar="SECONDS",
                        help="time between recorded rows [s] (default: at most ~100 000 rows per run)")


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


def write_atomically(out: Path, write):
    """Call ``write(folder)`` on a temporary folder that replaces ``out`` only
    when complete, so a failure never leaves partial output behind."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; a results folder is not
        write(tmp)
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
