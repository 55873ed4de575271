"""Fixtures and helpers shared by the tests.

* :func:`short_toml` / :func:`shortened`: a scenario shortened through its data
  (never by replacing a line of text that may change), checked to have taken effect;
* ``in_tmp``: run a test in its own temporary folder (a default ./results lands there);
* ``fmus``: the FMUs the FMU tests use, built once per test session;
* :func:`tree_hashes`: every file under a folder with its hash, to show that nothing
  was left behind or altered.
"""

import dataclasses
import hashlib
import importlib.resources
import platform
import re
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TOML = (importlib.resources.files("cosim.scenarios") / "thesis_transient.toml").read_text()
"""The built-in default scenario (thesis_transient), as text."""
FMI_VERSIONS = (3, 2)
REFERENCE_FMUS = ROOT / "tests" / "data" / "reference-fmus"
"""The FMI project's Reference FMUs copied here with their license (SOURCES.md)."""
needs_reference_binaries = pytest.mark.skipif(
    (sys.platform, platform.machine()) != ("linux", "x86_64"),
    reason="the Reference FMUs here hold x86_64-linux binaries only",
)


def reference_fmu(model: str, version: int) -> Path:
    """The Reference FMU ``model`` of FMI ``version`` (2 or 3)."""
    return REFERENCE_FMUS / f"fmi{version}" / f"{model}.fmu"


def with_duration(text: str, duration_s) -> str:
    """The scenario text with ``[scenario] duration_s`` set to ``duration_s`` (a number, or
    the text of a TOML value such as ``"inf"``), checked by parsing the result."""
    literal = duration_s if isinstance(duration_s, str) else repr(float(duration_s))
    head = re.search(r"(?ms)^\[scenario\][ \t]*\n(.*?)(?=^\[|\Z)", text)
    assert head, "no [scenario] table"
    body = head[1]
    line = re.compile(r"(?m)^duration_s[ \t]*=.*$")
    body = (
        line.sub(f"duration_s = {literal}", body, count=1)
        if line.search(body)
        else f"duration_s = {literal}\n{body}"
    )
    result = text[: head.start(1)] + body + text[head.end(1) :]
    got = tomllib.loads(result)["scenario"]["duration_s"]
    expected = tomllib.loads(f"x = {literal}")["x"]
    assert got == expected or (got != got and expected != expected), (got, expected)
    return result


def short_toml(path, duration_s=0.2, source=None, **replace) -> Path:
    """Write the scenario ``source`` (the default scenario if None; a path or a text) to
    ``path`` (a file, or a folder: ``short.toml`` in it) with ``duration_s`` set; each
    ``old=new`` of ``replace`` must occur in the text and is replaced."""
    text = (
        DEFAULT_TOML
        if source is None
        else Path(source).read_text()
        if isinstance(source, Path)
        else source
    )
    text = with_duration(text, duration_s)
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = Path(path)
    if path.is_dir():
        path = path / "short.toml"
    path.write_text(text)
    return path


def shortened(ref, duration_s: float):
    """The scenario ``ref`` (file or built-in name) loaded and shortened to ``duration_s``."""
    from cosim import scenario

    sc = dataclasses.replace(scenario.load(str(ref)), duration_s=duration_s)
    assert sc.duration_s == duration_s
    return sc


def tree_hashes(folder: Path) -> dict:
    """``{relative path: sha256 (or 'dir')}`` of everything under ``folder``."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        if p.is_file()
        else "dir"
        for p in sorted(Path(folder).rglob("*"))
    }


@pytest.fixture()
def in_tmp(tmp_path, monkeypatch):
    """Run the test in its temporary folder."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """Every FMU the FMU tests use, built once per session: {(key, fmi_version): path}."""
    pytest.importorskip("fmpy")
    from fmu_blocks import ExplodingBlock

    from cosim.components.electrical.capacitor import Capacitor
    from cosim.export.fmu import COMPONENTS, build_fmu

    root = tmp_path_factory.mktemp("fmus")
    blocks = {
        "generator": COMPONENTS["generator"],
        "load": COMPONENTS["load"],
        "wheel": COMPONENTS["wheel"],
        "exploding": ExplodingBlock,
        "capacitor": Capacitor,
    }
    return {
        (key, v): build_fmu(cls, root / f"fmi{v}", fmi_version=v)
        for key, cls in blocks.items()
        for v in FMI_VERSIONS
    }


def loops_taken(monkeypatch):
    """The list of whether each run took the FMU loop (a spy on ``_FMULoop.build``)."""
    from cosim import master as master_module

    build, taken = master_module._FMULoop.build, []

    def spy(master, keys):
        loop = build(master, keys)
        taken.append(loop is not None)
        return loop

    monkeypatch.setattr(master_module._FMULoop, "build", spy)
    return taken
