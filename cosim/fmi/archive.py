"""An FMU file read once per process and content: its modelDescription, binaries and cosim
annotation, its extracted folder and its FMI functions' ctypes prototypes.

A run of a system of FMUs builds an :class:`~cosim.fmi.FMUBlock` per instance and extracts
and loads its binary on every run.  FMPy's ``simulate_fmu`` does the same on every call; a
sweep or batch repeats it per run.  What is reused here, and why it is safe:

* **The reading** (FMPy's parsed and validated modelDescription, the archive's file names,
  the annotation) is keyed on the file's BLAKE2b digest, so an FMU rewritten in place, even
  with the same size and time stamp, is read again.  The reading is shared by the blocks of
  one file and never written to.
* **The extracted folder** of an instance goes back to a pool when the instance is freed
  (:func:`give_back`) and the next instance of the same content (:func:`lease`) takes it
  instead of extracting again.  Each folder is held by one instance at a time, so two live
  instances of one FMU load two copies of its binary, as two extractions did.  A folder
  whose files changed while it was held (an FMU writing into its resources) is removed, not
  pooled.  The binary is unloaded when an instance is freed (FMPy's ``freeInstance``), so a
  reused folder's library starts from its initial state, as after a fresh extraction.
* **The prototypes** (argument and result types FMPy derives from its Python signatures with
  ``inspect`` for every FMI function, on every load) depend only on FMPy's class: derived
  once per class, then set on each new library's functions.

The folders live in one scratch folder of the process (:mod:`cosim.output`'s convention:
locked while the process lives, removed at its exit, and by a later process if it was
killed), in the system's temporary folder, as FMPy's own extractions.
"""

from __future__ import annotations

import atexit
import ctypes
import fcntl
import functools
import hashlib
import io
import os
import shutil
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

MAX_FILES = 16
"""FMU contents whose reading and free folders are kept (least recently used go first)."""
MAX_FREE = 4
"""Free extracted folders kept per content (a system may hold several instances of one)."""


class Reading(NamedTuple):
    """What loading an FMU reads from its file, before any binary is loaded."""

    model_description: Any  # FMPy's ModelDescription
    names: tuple[str, ...]  # the archive's file names
    annotation: str | None  # the cosim block class it names (module:Class), None: none
    problems: tuple[str, ...]  # FMPy's validation failures (read with validate=False)


_lock = threading.Lock()
_readings: OrderedDict[tuple[bytes, bool], Reading] = OrderedDict()
_free: OrderedDict[bytes, list[Lease]] = OrderedDict()
_scratch: dict[str, Any] = {}  # the process' scratch folder: "path", "fd", "pid"


def digest(data: bytes) -> bytes:
    """The content key of an FMU file's bytes."""
    return hashlib.blake2b(data, digest_size=20).digest()


def read(path: Path, validate: bool, parse: Callable[[bytes | None], Reading]) -> Reading:
    """The reading of the FMU file ``path``: ``parse(data)`` (a :class:`Reading` from its
    bytes) once per content and ``validate``; an FMU folder (``parse(None)``) every time."""
    if path.is_dir():
        return parse(None)
    data = path.read_bytes()
    key = (digest(data), validate)
    with _lock:
        if key in _readings:
            _readings.move_to_end(key)
            return _readings[key]
    reading = parse(data)  # raises for an FMU that cannot be read: nothing is kept
    with _lock:
        _readings[key] = reading
        while len(_readings) > MAX_FILES:
            _readings.popitem(last=False)
    return reading


class Lease(NamedTuple):
    """An extracted folder held by one instance."""

    folder: str
    key: bytes  # the content it holds
    listing: tuple[Any, ...]  # its files when extracted (:func:`listing`)


def lease(path: Path) -> Lease:
    """A folder holding the FMU archive ``path`` extracted, for one instance."""
    from fmpy import extract

    data = path.read_bytes()
    key = digest(data)
    with _lock:
        folders = _free.get(key)
        if folders:
            _free.move_to_end(key)
            return folders.pop()
    folder = tempfile.mkdtemp(prefix="fmu-", dir=_scratch_folder())
    try:
        extract(io.BytesIO(data), unzipdir=folder)  # the bytes hashed, not a later file
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    return Lease(folder, key, listing(folder))


def give_back(held: Lease) -> None:
    """Return a leased folder (its instance freed) to the pool; remove it instead if its
    files changed since extraction or the pool is full.  A folder of another process (a
    forked child's inherited instance) or already removed (at exit) is left alone."""
    with _lock:
        if _scratch.get("pid") != os.getpid() or not held.folder.startswith(
            str(_scratch["path"]) + os.sep
        ):
            return
        folders = _free.setdefault(held.key, [])
        removed = []
        if (
            len(folders) < MAX_FREE
            and listing(held.folder) == held.listing
            and not _still_loaded(held.listing)
        ):
            folders.append(held)
            _free.move_to_end(held.key)
        else:
            removed.append(held.folder)
        while len(_free) > MAX_FILES:
            removed += [lease.folder for lease in _free.popitem(last=False)[1]]
    for folder in removed:
        shutil.rmtree(folder, ignore_errors=True)


def _still_loaded(files: tuple[Any, ...]) -> bool:
    """Whether a shared library of the folder is still loaded in the process (its unload
    failed, or the system keeps it: C++ unique symbols): the next instance would load it
    again by name and get its state, so the folder must not be reused.  True where the
    system cannot tell (no ``RTLD_NOLOAD``)."""
    no_load = getattr(os, "RTLD_NOLOAD", None)
    for root, name, _, _ in files:
        if not name.endswith((".so", ".dylib", ".dll")):
            continue
        if no_load is None:
            return True
        try:
            library = ctypes.CDLL(os.path.join(root, name), mode=no_load)
        except OSError:
            continue  # not loaded
        _dlclose(library._handle)  # the reference this test took
        return True
    return False


def _dlclose(handle: int) -> None:
    from fmpy import freeLibrary

    freeLibrary(handle)


def listing(folder: str) -> tuple[Any, ...]:
    """Every file under an extracted folder with its size and modification time [ns]
    (empty if one vanished)."""
    entries = []
    for root, _, files in os.walk(folder):
        for name in files:
            try:
                stat = os.stat(os.path.join(root, name))
            except OSError:
                return ()
            entries.append((root, name, stat.st_size, stat.st_mtime_ns))
    return tuple(sorted(entries))


def _scratch_folder() -> str:
    """The process' scratch folder for extractions, made on first use and locked while the
    process lives (a later process removes it if this one was killed)."""
    from ..output import SCRATCH_LOCK, SCRATCH_PREFIX, remove_dead_scratch

    with _lock:
        if _scratch.get("pid") == os.getpid():
            return str(_scratch["path"])
        remove_dead_scratch()
        folder = tempfile.mkdtemp(prefix=f"{SCRATCH_PREFIX}fmu-extract-")
        fd = os.open(Path(folder) / SCRATCH_LOCK, os.O_RDWR | os.O_CREAT, 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, str(os.getpid()).encode())
        _scratch.update(path=folder, fd=fd, pid=os.getpid())
        return folder


def _remove_scratch() -> None:
    """At exit: the process' extractions, pooled or still held, go with its scratch folder."""
    with _lock:
        if _scratch.get("pid") != os.getpid():
            return
        _free.clear()
        shutil.rmtree(_scratch["path"], ignore_errors=True)
        os.close(_scratch["fd"])
        _scratch.clear()


def _forget_in_child() -> None:
    """A forked child neither uses nor removes its parent's folders: it makes its own."""
    global _lock
    _lock = threading.Lock()  # the parent's may have been held by another thread
    _free.clear()
    if _scratch:
        os.close(_scratch["fd"])  # the parent keeps its lock (its own descriptor)
        _scratch.clear()


atexit.register(_remove_scratch)
os.register_at_fork(after_in_child=_forget_in_child)


class _Prototyped:
    """FMPy's slave with the ctypes prototypes of its FMI functions derived once per class
    (FMPy's ``_loadFunctions`` inspects every method's signature on every load)."""

    _prototypes: dict[type, tuple[tuple[str, Any, Any, Any], ...]] = {}
    dll: Any
    _functions: dict[str, Any]

    def _loadFunctions(self) -> None:
        prototypes = _Prototyped._prototypes.get(type(self))
        if prototypes is None:
            super()._loadFunctions()  # type: ignore[misc]
            _Prototyped._prototypes[type(self)] = tuple(
                (name, f.argnames, f.argtypes, f.restype) for name, f in self._functions.items()
            )
            return
        for name, argnames, argtypes, restype in prototypes:
            function = getattr(self.dll, name)  # FMI 2.0 and 3.0: C name = method name
            function.argnames, function.argtypes, function.restype = argnames, argtypes, restype
            self._functions[name] = function


@functools.cache
def slave_class(fmi_version: int) -> type:
    """FMPy's co-simulation slave of FMI ``fmi_version`` (2 or 3), prototyped once (its
    name keeps FMPy's ``FMU2`` / ``FMU3`` prefix, which ``_loadFunctions`` reads)."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    base = FMU3Slave if fmi_version == 3 else FMU2Slave
    return type(f"FMU{fmi_version}SlavePrototyped", (_Prototyped, base), {})
