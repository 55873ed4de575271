"""The user guides run as written, and the docs the code cites exist.

Every ```sh block of every ``docs/guides/*.md`` runs, in order, in bash in a fresh folder
holding what a clone ships that a guide may read (``scenarios/``, ``examples/``,
``tests/data/``), with the virtual environment's scripts (``tpms-cosim``, ``python``,
``fmpy``) first on the PATH, as with ``source .venv/bin/activate``. Each block must exit 0,
and every file that a guide lists with ``ls`` must exist and be non-empty afterwards: the
guides name what they write that way.

The static checks: each ``docs/physics.md §<section>`` cited in ``cosim/`` names a heading of
``docs/physics.md``, and nothing cites the design notes that are not in the repository.
Relative links in the docs resolve to a file and heading. The backticked names in
``docs/physics.md`` are variables or parameter sets of shipped components.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # runs the guides' commands

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
PHYSICS = DOCS / "physics.md"
GUIDES = sorted((DOCS / "guides").glob("*.md"))
VENV_BIN = Path(sys.executable).parent
SHIPPED_INPUTS = ("scenarios", "examples", "tests/data")  # what a guide may read from a clone
SH_BLOCK = re.compile(r"^```sh\n(.*?)^```", re.MULTILINE | re.DOTALL)
BLOCK_TIMEOUT_S = 300


def sh_blocks(markdown: str) -> list[str]:
    """The bodies of the markdown's ```sh fenced blocks, in order."""
    return SH_BLOCK.findall(markdown)


def listed_files(block: str) -> list[str]:
    """The paths the block's ``ls`` command lines name: the files the guide says it wrote."""
    files = []
    for line in block.splitlines():
        if line.startswith("ls "):
            files += [word for word in shlex.split(line)[1:] if not word.startswith("-")]
    return files


def clone_inputs(folder: Path):
    """Copy what a guide may read from a fresh clone into ``folder``."""
    for relative in SHIPPED_INPUTS:
        shutil.copytree(ROOT / relative, folder / relative)


def guide_environment() -> dict:
    """The environment of an activated virtual environment, plotting without a display."""
    env = dict(os.environ)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    return env


def run_block(block: str, folder: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", "-e", "-u", "-o", "pipefail", "-c", block],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=BLOCK_TIMEOUT_S,
    )


def test_the_guides_are_there():
    stems = {guide.stem for guide in GUIDES}
    assert {"swap-a-load", "replay-a-gps-trace", "budget-a-week", "export-an-fmu"} <= stems


def test_sh_blocks_and_listed_files_are_read_as_written():
    text = (
        "intro\n```sh\nls -l a/b.json 'c d.png'\necho x\n```\n"
        "```text\nls no\n```\n```sh\nls e\n```\n"
    )
    blocks = sh_blocks(text)
    assert blocks == ["ls -l a/b.json 'c d.png'\necho x\n", "ls e\n"]
    assert listed_files(blocks[0]) == ["a/b.json", "c d.png"]


@pytest.mark.parametrize("guide", GUIDES, ids=lambda path: path.stem)
def test_guide_runs_as_written(guide, tmp_path):
    if shutil.which("bash") is None:
        pytest.skip("bash is not installed")
    assert (VENV_BIN / "tpms-cosim").is_file(), f"no tpms-cosim script beside {sys.executable}"
    blocks = sh_blocks(guide.read_text())
    assert blocks, f"{guide.name} has no ```sh block"
    assert any(listed_files(b) for b in blocks), f"{guide.name} lists (ls) no file it writes"
    clone_inputs(tmp_path)
    env = guide_environment()
    for number, block in enumerate(blocks, 1):
        done = run_block(block, tmp_path, env)
        assert done.returncode == 0, (
            f"{guide.name}, sh block {number} exited {done.returncode}:\n{block}\n"
            f"--- stdout (end)\n{done.stdout[-3000:]}\n--- stderr (end)\n{done.stderr[-3000:]}"
        )
        for name in listed_files(block):
            path = tmp_path / name
            assert path.is_file() and path.stat().st_size > 0, (
                f"{guide.name}, sh block {number}: {name} was not written"
            )


def headings(markdown: str) -> list[str]:
    """The text of every heading (outside fenced blocks)."""
    outside = re.sub(r"^```.*?^```", "", markdown, flags=re.MULTILINE | re.DOTALL)
    return [m[1].strip() for m in re.finditer(r"^#+ (.+)$", outside, re.MULTILINE)]


def slug(heading: str) -> str:
    """The anchor of a heading, as MyST (myst_heading_anchors) and GitHub make it."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_physics_citation_in_the_code_names_a_section():
    sections = headings(PHYSICS.read_text())
    cited = 0
    for source in sorted((ROOT / "cosim").rglob("*.py")):
        text = source.read_text()
        assert "DESIGN.md" not in text, f"{source.relative_to(ROOT)} cites DESIGN.md"
        for rest in re.findall(r"docs/physics\.md §(.*)", text):
            cited += 1
            assert any(
                rest.startswith(s) and not rest[len(s) : len(s) + 1].isalnum() for s in sections
            ), f"{source.relative_to(ROOT)}: no section of docs/physics.md for §{rest}"
    assert cited >= 8


@pytest.mark.parametrize("page", [PHYSICS, *GUIDES], ids=lambda path: path.stem)
def test_relative_links_resolve(page):
    text = re.sub(r"^```.*?^```", "", page.read_text(), flags=re.MULTILINE | re.DOTALL)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue
        file_part, _, anchor = target.partition("#")
        linked = (page.parent / file_part).resolve() if file_part else page
        assert linked.is_file(), f"{page.name}: link to missing {target}"
        if anchor:
            anchors = {slug(h) for h in headings(linked.read_text())}
            assert anchor in anchors, f"{page.name}: no heading #{anchor} in {linked.name}"


def shipped_block_classes() -> list[type]:
    """Every block class defined in the modules of :mod:`cosim.components`."""
    import cosim.components

    classes = []
    for info in pkgutil.walk_packages(cosim.components.__path__, "cosim.components."):
        module = importlib.import_module(info.name)
        classes += [
            c
            for c in vars(module).values()
            if isinstance(c, type) and c.__module__ == info.name and hasattr(c, "variables")
        ]
    return classes


def test_names_in_the_physics_notes_are_the_codes():
    from cosim.components.pendulum import rigid_rott

    known = {"radial_equilibrium"} if hasattr(rigid_rott, "radial_equilibrium") else set()
    for block_class in shipped_block_classes():
        known |= {v.name for v in block_class.variables}
        known |= set(getattr(block_class, "parameter_sets", {}))
    names = set(re.findall(r"`([A-Za-z][A-Za-z0-9]*_[A-Za-z0-9_]*)`", PHYSICS.read_text()))
    assert names, "no parameter names found in docs/physics.md"
    assert sorted(names - known) == []
