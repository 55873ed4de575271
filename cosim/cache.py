"""The disk cache of generated source (pendulum equations, compiled system loops) and of
precomputed arrays (a profile wheel's drive-loop response).

numba caches compiled functions on disk (``cache=True``) only for functions
defined in a file it can find again, so generated source is written to a
module file here and imported, never ``exec``'d.  Each file's name carries a
key (a hash of everything its text depends on: the generating code, the
library versions), so a stale file is never reused: a changed input gives a
new name.  The folder is ``$COSIM_CACHE_DIR`` or ``~/.cache/cosim``;
deleting it only costs the next run its compile time.
"""

from __future__ import annotations

import errno
import functools
import hashlib
import importlib.util
import os
import sys
import traceback
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

from .errors import ConfigError


def cache_path() -> Path:
    """Where the cache folder is (``$COSIM_CACHE_DIR`` or ``~/.cache/cosim``)."""
    return Path(os.environ.get("COSIM_CACHE_DIR") or Path.home() / ".cache" / "cosim")


def cache_dir() -> Path:
    """The cache folder (created on first use); a ConfigError if it cannot be used."""
    folder = cache_path()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if not os.access(folder, os.W_OK | os.X_OK):
            raise PermissionError(errno.EACCES, "permission denied")
    except OSError as exc:
        raise ConfigError(
            f"cannot use the cache folder {folder} ({exc.strerror or exc}); set "
            "COSIM_CACHE_DIR to a folder you can write"
        ) from None
    return folder


def damaged_cache_message(exc: BaseException) -> str | None:
    """What to tell the user when ``exc`` came from loading numba's compiled code out of
    the cache folder (a file there is damaged: every run would fail the same way)."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not any(f.filename.endswith(os.path.join("numba", "core", "caching.py")) for f in frames):
        return None
    return (
        f"the compile cache in {cache_path()} is damaged ({type(exc).__name__}: {exc}); "
        "delete that folder, which costs the next run only its compile time"
    )


def key(*parts) -> str:
    """A short hash of ``parts`` (texts) with the numba and NumPy versions."""
    digest = hashlib.sha256()
    for part in (numba.__version__, np.__version__, sys.version, *parts):
        digest.update(str(part).encode())
        digest.update(b"\0")
    return digest.hexdigest()[:16]


@functools.cache
def _file_text(path: str) -> str:
    return Path(path).read_text()


def source_of(*modules) -> str:
    """The text of the modules' files: part of a key, so that an edited kernel recompiles."""
    return "\n".join(_file_text(m.__file__) for m in modules)


def package_source() -> str:
    """The text of every module of cosim's components and kernels (a key for what calls into
    them)."""
    root = Path(__file__).parent
    files = sorted((root / "components").rglob("*.py")) + [root / "kernel.py"]
    return "\n".join(_file_text(str(p)) for p in files)


def generated_module(name: str, source: str):
    """Import the module ``name`` whose text is ``source``, writing its file in the
    cache folder first if it is not there (atomically: a concurrent process
    never sees a half-written file)."""
    if name in sys.modules:
        return sys.modules[name]
    path = cache_dir() / f"{name}.py"
    if not path.is_file() or path.read_text() != source:
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        partial.write_text(source)
        os.replace(partial, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def stored_arrays(name: str, compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The arrays ``compute()`` gives, kept in the cache folder as ``name``.npz (``name``
    carries a :func:`key` of everything they depend on): later calls, in any process, read
    them back bit for bit instead.  A damaged file is computed again and replaced."""
    path = cache_dir() / f"{name}.npz"
    try:
        with np.load(path) as stored:
            return {k: stored[k] for k in stored.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        pass  # not there yet, or damaged (written atomically, not by a concurrent run)
    arrays = compute()
    partial = path.with_suffix(f".{os.getpid()}.tmp")
    with open(partial, "wb") as file:  # a file object: savez would append .npz to a name
        np.savez(file, **arrays)
    os.replace(partial, path)
    return arrays


def owned_njit(owner: str) -> Callable[[Callable[..., Any]], Any]:
    """``@njit`` for a closure that a factory makes once per ``owner`` (a design's generated
    module, a kernel's module): the compiled function's qualified name starts with ``owner``.

    Numba names compiled code after the function's module and qualified name and a counter
    of the process that compiled it.  Two closures of one factory (say two pendulum designs'
    Radau steps), each compiled into a cached caller by its own process, can therefore carry
    the same name; loaded together into a later process, a call to the second resolves to
    the first's code and the run computes with the other design's equations.  The owner
    makes the names differ."""

    def jit(function: Callable[..., Any]) -> Any:
        function.__qualname__ = f"{owner}.{function.__qualname__}"
        return numba.njit(function)

    return jit
