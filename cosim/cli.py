"""Command line ``tpms-cosim``: one module per subcommand in :mod:`cosim.commands`.

User errors (bad file, unknown name, bad value) print one line and exit 2; a
simulation that cannot continue (NaN, divergence, failed FMU step) exits 3, as does one
whose energy residual exceeds 5 %; a ``run`` or ``budget`` asked for a tolerance whose own
checked error estimate exceeds it or is not reliable writes its results and exits 4
(:data:`cosim.commands.common.TOLERANCE_NOT_MET`).
Every output goes through :mod:`cosim.output` (never replacing what cosim did not
write, locked against a second writer, replaced atomically when complete).  SIGINT,
SIGTERM and SIGHUP stop a command the same way: its temporaries are removed, one line
says so, and the exit code is 128 + the signal's number.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import os
import signal
import sys

from . import output
from .commands import SUBCOMMANDS
from .errors import CosimError, Interrupted, SimulationError, interruption, interruption_exit_code

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
"""Handled like SIGINT (what ``timeout``, batch schedulers and a closed terminal send)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tpms-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for module in SUBCOMMANDS:
        module.register(sub)
    return parser


def main(argv=None) -> int:
    """The command ``argv`` (default: this process's command line, which then exits)."""
    args = build_parser().parse_args(argv)
    with _stop_signals_raise():
        try:
            code = _run(args)
        finally:
            with _signals_ignored():  # a second signal does not cut the clean-up short
                output.release_all()
    if argv is None:  # the process ends here: its exit need not collect the heap (0.6 s)
        gc.freeze()
    if code == 0 and _stdout_broken():  # ``> /dev/full``: the results went nowhere
        print("tpms-cosim: error: standard output: cannot write it", file=sys.stderr)
        return 2
    return code


def _run(args) -> int:
    try:
        return args.func(args)
    except SimulationError as exc:
        print(f"tpms-cosim: simulation failed: {exc}", file=sys.stderr)
        return 3
    except CosimError as exc:
        print(f"tpms-cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        written = output.written()
        what = f"{', '.join(map(str, written))} written" if written else "no output written"
        print(f"tpms-cosim: {interruption(exc)}; {what}", file=sys.stderr)
        return interruption_exit_code(exc)
    except BrokenPipeError:  # the reader of stdout went away (``... | head``): not an error
        _stdout_broken()
        return 0
    except OSError as exc:  # a full disk, a read-only place: the system's word, one line
        _stdout_broken()
        where = exc.filename or "output"  # no name: the standard output, mostly
        print(f"tpms-cosim: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from .cache import damaged_cache_message

        message = damaged_cache_message(exc)
        if message is None:
            raise  # a bug: its traceback is what a report needs
        print(f"tpms-cosim: error: {message}", file=sys.stderr)
        return 2


def _stdout_broken() -> bool:
    """Whether stdout cannot take what was printed; if so it is pointed at /dev/null, so
    that Python's own flush at exit does not print a traceback."""
    try:
        sys.stdout.flush()
        return False
    except OSError:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return True


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


def _stop_signals_raise():
    """SIGTERM and SIGHUP raise :class:`Interrupted` (a KeyboardInterrupt) while the
    command runs, so that every ``finally`` cleans up as for Ctrl-C."""
    return _signals_handled(STOP_SIGNALS, _raise_interrupted)


def _signals_ignored():
    return _signals_handled((signal.SIGINT, *STOP_SIGNALS), signal.SIG_IGN)


@contextlib.contextmanager
def _signals_handled(signals, handler):
    """``handler`` for ``signals`` while the block runs, the previous handlers after."""
    try:
        previous = {s: signal.signal(s, handler) for s in signals}
    except ValueError:  # not the main thread: signals stay as they are
        previous = {}
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


if __name__ == "__main__":
    sys.exit(main())
