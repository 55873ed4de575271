"""An FMU file read and extracted once per process and content (:mod:`cosim.fmi.archive`):
a reused extraction gives the same run as a fresh one, is never shared by two live
instances, is dropped when its files or its library outlived the instance, and never
outlives the process; an FMU rewritten in place is read again even with the same size and
time stamp; the FMI functions' prototypes are FMPy's own."""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, needs_reference_binaries, reference_fmu

fmpy = pytest.importorskip("fmpy")

from cosim.fmi import FMUBlock, archive  # noqa: E402

pytestmark = needs_reference_binaries


def trajectory(block: FMUBlock, steps: int = 20, h: float = 0.05) -> list[float]:
    """The block's outputs over ``steps`` steps from a fresh initialization; it is freed."""
    block.initialize(0.0)
    rows = []
    for k in range(steps):
        block.do_step(k * h, h)
        rows.append([float(v) for v in block.get_outputs().values()])
    block.terminate()
    return rows


@pytest.mark.parametrize("version", [2, 3])
def test_a_reused_extraction_runs_as_a_fresh_one(version):
    path = reference_fmu("VanDerPol", version)
    first = FMUBlock(path)
    first.initialize(0.0)
    folder = first._extracted.folder
    first.terminate()
    assert Path(folder).is_dir()  # pooled, not removed
    second = FMUBlock(path)
    again = trajectory(second)
    archive._free.clear()  # the next instance extracts afresh
    fresh = FMUBlock(path)
    fresh.initialize(0.0)
    assert fresh._extracted.folder != folder
    fresh.terminate()
    assert again == trajectory(FMUBlock(path))  # bit for bit; the library's state is new
    assert np.isfinite(again).all() and len({tuple(r) for r in again}) > 1


def test_two_live_instances_never_share_a_folder():
    path = reference_fmu("Dahlquist", 2)
    a, b = FMUBlock(path, name="a"), FMUBlock(path, name="b")
    a.initialize(0.0)
    b.initialize(0.0)
    assert a._extracted.folder != b._extracted.folder  # two copies of the binary, as before
    a.terminate()
    b.terminate()
    c, d = FMUBlock(path, name="c"), FMUBlock(path, name="d")
    c.initialize(0.0)
    d.initialize(0.0)
    assert c._extracted.folder != d._extracted.folder
    c.terminate()
    d.terminate()


def test_a_folder_changed_while_held_is_removed_not_reused():
    block = FMUBlock(reference_fmu("Dahlquist", 3))
    block.initialize(0.0)
    folder = Path(block._extracted.folder)
    (folder / "resources").mkdir(exist_ok=True)
    (folder / "resources" / "written.txt").write_text("an FMU writing into its folder")
    block.terminate()
    assert not folder.exists()


def test_a_library_still_loaded_at_release_is_not_reused():
    block = FMUBlock(reference_fmu("Dahlquist", 2))
    block.initialize(0.0)
    folder = Path(block._extracted.folder)
    (library,) = folder.glob("binaries/*/Dahlquist.so")
    held = ctypes.CDLL(str(library))  # as a library whose unload the system refuses
    try:
        block.terminate()
        assert not folder.exists()
    finally:
        fmpy.freeLibrary(held._handle)


def test_the_functions_prototypes_are_fmpys_own():
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    for version, fmpy_class in ((2, FMU2Slave), (3, FMU3Slave)):
        path = reference_fmu("BouncingBall", version)
        md = fmpy.read_model_description(str(path))
        folder = fmpy.extract(str(path))
        try:
            loaded = []
            for cls in (fmpy_class, archive.slave_class(version), archive.slave_class(version)):
                fmu = cls(guid=md.guid, unzipDirectory=folder, modelIdentifier="BouncingBall")
                loaded.append(
                    {
                        n: (f.argnames, tuple(f.argtypes), f.restype)
                        for n, f in fmu._functions.items()
                    }
                )
                fmu.freeLibrary()
        finally:
            shutil.rmtree(folder)
        assert loaded[0] == loaded[1] == loaded[2]  # derived once, then set: the same
        assert len(loaded[0]) > 30


def rewritten(source: Path, target: Path, description: str) -> None:
    """``source`` rewritten to ``target`` uncompressed, with its modelDescription's
    ``description`` attribute replaced by ``description`` (same length: same file size)."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for info in old.infolist():
            data = old.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                start = text.index('description="') + len('description="')
                end = text.index('"', start)
                assert len(description) == end - start
                data = (text[:start] + description + text[end:]).encode()
            info.compress_type = zipfile.ZIP_STORED
            info.date_time = (2020, 1, 1, 0, 0, 0)
            new.writestr(info, data)


def test_an_fmu_rewritten_in_place_with_its_size_and_time_is_read_again(tmp_path):
    source = reference_fmu("Dahlquist", 2)
    path = tmp_path / "Dahlquist.fmu"
    text = fmpy.read_model_description(str(source)).description
    rewritten(source, path, "A" * len(text))
    stat = path.stat()
    assert FMUBlock(path).model_description.description == "A" * len(text)
    rewritten(source, path, "B" * len(text))
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert (path.stat().st_size, path.stat().st_mtime_ns) == (stat.st_size, stat.st_mtime_ns)
    block = FMUBlock(path)
    assert block.model_description.description == "B" * len(text)
    block.initialize(0.0)  # and its extraction holds the new bytes, not a pooled old one
    xml = (Path(block._extracted.folder) / "modelDescription.xml").read_text()
    assert 'description="' + "B" * len(text) in xml
    block.terminate()


CHILD = """
import os, signal, sys
from cosim.fmi import FMUBlock
block = FMUBlock(sys.argv[1])
block.initialize(0.0)
print(os.path.dirname(block._extracted.folder), flush=True)
if sys.argv[2] == "kill":
    os.kill(os.getpid(), signal.SIGKILL)
block.terminate()  # pooled: the exit removes it
"""


def child(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-c", CHILD, *args], capture_output=True, text=True, env=env
    )


def test_no_extraction_outlives_its_process():
    path = str(reference_fmu("Dahlquist", 3))
    done = child(path, "exit")
    assert done.returncode == 0, done.stderr
    assert not Path(done.stdout.strip()).exists()
    killed = child(path, "kill")
    assert killed.returncode == -signal.SIGKILL
    left = Path(killed.stdout.strip())
    assert left.is_dir()  # a killed process cannot remove it: the next one does
    assert child(path, "exit").returncode == 0
    assert not left.exists()
