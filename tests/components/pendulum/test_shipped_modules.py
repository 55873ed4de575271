"""The pendulum modules shipped with the package (codegen.SHIPPED): one per design, generated
from the files they follow from now, used on a cold cache without sympy; anything else is
derived as before."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.components.pendulum import codegen
from cosim.components.pendulum.base import RimPendulum
from cosim.components.pendulum.double import DoublePendulum
from cosim.components.pendulum.simple import SimplePendulum
from cosim.export.fmu import shipped_blocks

ROOT = Path(__file__).resolve().parents[3]
REGENERATE = "python -m cosim.components.pendulum.codegen"


def test_every_design_of_the_package_and_only_those_is_shipped():
    designs = codegen.package_designs()
    blocks = {c for c in shipped_blocks().values() if issubclass(c, RimPendulum)}
    assert set(designs) == blocks and len(designs) == len(blocks) >= 10
    assert {p.name for p in codegen.SHIPPED.iterdir()} == {
        codegen.shipped_path(c).name for c in designs
    }


@pytest.mark.parametrize("cls", codegen.package_designs(), ids=lambda c: c.__name__)
def test_a_shipped_module_was_generated_from_todays_files(cls):
    assert codegen.shipped_source(cls) is not None, f"{cls.__name__} is stale: run {REGENERATE}"


def test_an_edited_dependency_or_a_user_design_is_derived(monkeypatch, tmp_path):
    class MySimplePendulum(SimplePendulum):  # same equations, but not the package's
        pass

    assert codegen.shipped_source(MySimplePendulum) is None
    assert codegen.shipped_source(SimplePendulum) is not None
    edited = tmp_path / "codegen.py"
    edited.write_text(Path(codegen.__file__).read_text() + "\n# edited\n")
    files = codegen.dependency_files(SimplePendulum)
    monkeypatch.setattr(codegen, "dependency_files", lambda cls: [*files, edited])
    assert codegen.shipped_source(SimplePendulum) is None


def test_a_cold_cache_takes_the_shipped_module_without_sympy(tmp_path):
    code = (
        "import sys\n"
        "from cosim.components.pendulum.double import DoublePendulum\n"
        "print(DoublePendulum.compiled().__file__)\n"
        "assert not any(m == 'sympy' or m.startswith('sympy.') for m in sys.modules)\n"
    )
    env = {**os.environ, "COSIM_CACHE_DIR": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path)}
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    written = Path(done.stdout.strip())
    assert written.parent == tmp_path
    shipped = codegen.shipped_path(DoublePendulum).read_text().split("\n", 1)[1]
    assert written.read_text() == shipped == codegen.shipped_source(DoublePendulum)


@pytest.mark.slow
@pytest.mark.parametrize("cls", codegen.package_designs(), ids=lambda c: c.__name__)
def test_a_shipped_module_is_what_the_generator_writes(cls):
    """Derived again with this sympy: byte for byte the shipped text."""
    assert codegen.shipped_path(cls).read_text() == codegen.shipped_text(cls), (
        f"{cls.__name__}: run {REGENERATE}"
    )
