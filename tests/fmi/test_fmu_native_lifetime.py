"""Native state of FMI 2.0 FMUs across their blocks' lifetimes, in a fresh interpreter.

FMPy's C logger proxy calls one process-wide Python logger, the last one given to it.
When that was each block's own ctypes callback, a block freed before another FMU logged left
the proxy calling freed memory: a segfault, or heap corruption seen as
``corrupted double-linked list`` and SIGABRT at interpreter exit (a full test run failed so
after all its tests passed).  A crash kills the process, so the sequence runs in a subprocess
and the test asserts its exit code.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

FEEDTHROUGH_2 = (
    Path(__file__).resolve().parents[1] / "data" / "reference-fmus" / "fmi2" / "Feedthrough.fmu"
)

# Two instances; the last one created is freed; the first then logs an error (a call out of
# order); three more are left alive, unterminated, for the interpreter's exit to free.
SEQUENCE = """
import gc, sys
from cosim.fmi import FMUBlock
first = FMUBlock(sys.argv[1], "first")
first.initialize(0.0)
last = FMUBlock(sys.argv[1], "last")
last.initialize(0.0)
del last
gc.collect()
try:
    first._fmu.enterInitializationMode()
except Exception:
    pass
print([message for _, message in first._log])
left_at_exit = [FMUBlock(sys.argv[1], f"left{i}") for i in range(3)]
for block in left_at_exit:
    block.initialize(0.0)
"""


def test_fmi2_messages_after_a_freed_block_and_blocks_left_at_exit_do_not_crash():
    done = subprocess.run(
        [sys.executable, "-X", "faulthandler", "-c", SEQUENCE, str(FEEDTHROUGH_2)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    # the error reached the instance that sent it, once
    assert done.stdout.strip() == "['fmi2EnterInitializationMode: Illegal call sequence.']"
