"""The block protocol under mypy (cosim.block.Component), and bugs the type check found."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mypy import api

from cosim.fmi import FMUBlock
from cosim.master import Master
from cosim.system import System

ROOT = Path(__file__).resolve().parents[2]


def mypy_errors(tmp_path: Path, source: str) -> list[str]:
    """mypy's error lines for ``source``, with the project's configuration (fmpy has no stubs)."""
    snippet = tmp_path / "snippet.py"
    snippet.write_text(source)
    stdout, stderr, status = api.run(
        [
            "--config-file",
            str(ROOT / "pyproject.toml"),
            "--cache-dir",
            str(ROOT / ".mypy_cache"),
            "--strict",
            str(snippet),
        ]
    )
    assert status in (0, 1), stderr  # 2: mypy itself failed
    return [line for line in stdout.splitlines() if ": error:" in line]


def test_python_kernel_and_fmu_blocks_satisfy_the_component_protocol(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # mypy finds the checkout's cosim, not an editable-install hook
    source = """
from cosim.block import Block, Component
from cosim.components.electrical.resistor import Resistor
from cosim.components.generator import DCGenerator
from cosim.fmi import FMUBlock
from cosim.kernel import KernelBlock


def components(block: Block, kernel: KernelBlock, fmu: FMUBlock) -> list[Component]:
    return [block, kernel, fmu, DCGenerator("generator"), Resistor("load")]
"""
    assert mypy_errors(tmp_path, source) == []


def test_a_class_without_the_stepping_methods_is_not_a_component(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    source = """
from cosim.block import Component, Variable


class Half:
    name = "half"
    time = 0.0

    def variable(self, name: str) -> Variable:
        raise KeyError(name)


half: Component = Half()
"""
    errors = mypy_errors(tmp_path, source)
    assert len(errors) == 1 and '"Half", variable has type "Component"' in errors[0], errors


def test_an_unconnected_fmu_input_is_recorded_at_its_set_value(fmus):
    """Recording an unconnected input reads ``component.inputs``, which FMUBlock lacked
    (AttributeError) until mypy checked it against the protocol."""
    fmu = FMUBlock(fmus[("exploding", 3)], "fmu")  # y = u, direct feedthrough
    fmu.set_inputs({"u": np.float64(0.5)})
    series = Master(System({"fmu": fmu}, []), 0.1).run(0.3, record=["fmu.u", "fmu.y"])
    assert len(series) == 4  # t = 0, 0.1, 0.2, 0.3 s
    np.testing.assert_array_equal(series["fmu.u"], 0.5)
    np.testing.assert_array_equal(series["fmu.y"], 0.5)
    fmu.terminate()


def test_fmu_inputs_fall_back_to_the_declared_start_value(fmus):
    fmu = FMUBlock(fmus[("exploding", 3)], "fmu")
    assert fmu.inputs == {"u": fmu.variable("u").start}
    fmu.set_inputs({"u": 2.0})
    assert fmu.inputs == {"u": pytest.approx(2.0)}
