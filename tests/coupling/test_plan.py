"""The macro step as data (cosim.plan): the Python master, the compiled engine and the FMU
loop follow one plan, unit conversions on connections included."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import loops_taken
from kernel_blocks import (
    UNITS,
    VOLT,
    KGainVoltToCelsius,
    KIntegratorKelvin,
    KIntegratorMillivolt,
    KSampledGainVolt,
    KSineMillivolt,
)

from cosim import plan as plan_module
from cosim.engine import CompiledMaster
from cosim.master import Master
from cosim.plan import Iterate, Read, Step, Write, make_plan
from cosim.system import System
from cosim.units import UnitDefinition


def converting_chain():
    """sine [mV] -> gain [V -> degC] -> integrator [K]: a factor, then an offset."""
    blocks = {
        "i": KIntegratorKelvin("i"),
        "g": KGainVoltToCelsius("g", {"k": 3.0}),
        "s": KSineMillivolt("s"),
    }
    return System(blocks, ["s.y -> g.u", "g.y -> i.u"])


def converting_feedback(a, x0):
    """plant [mV] <-> ctrl [V]: x' = -a x whichever the unit, through two conversions."""
    blocks = {
        "plant": KIntegratorMillivolt("plant", {"x0": x0}),
        "ctrl": KSampledGainVolt("ctrl", {"a": a, "y0": -a * x0 * 1e-3}),
    }
    return System(blocks, ["plant.y -> ctrl.u", "ctrl.y -> plant.u"])


def test_the_plan_carries_the_conversions_and_the_order():
    plan = make_plan(converting_chain(), "gauss-seidel")
    g_u, i_u = plan.link_into[("g", "u")], plan.link_into[("i", "u")]
    assert (g_u.source, g_u.factor, g_u.offset) == (("s", "y"), 1e-3, 0.0)
    assert (i_u.source, i_u.factor, i_u.offset) == (("g", "y"), 1.0, 273.15)
    assert plan.step == tuple(op(n) for n in "sgi" for op in (Write, Step, Read))
    assert plan.refresh == (Write("g"), Read("g"))  # the only feed-through block
    jacobi = make_plan(converting_chain(), "jacobi")
    assert jacobi.step == tuple(op(n) for op in (Write, Step, Read) for n in "sgi")


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_compiled_chain_converts_units_as_the_python_master(algorithm):
    h, n = 0.01, 100
    runs = []
    for cls in (Master, CompiledMaster):
        master = cls(converting_chain(), h, algorithm)
        runs.append((master.run(n * h, record=["i.y", "i.u", "g.u", "g.y", "s.y"]), master))
    (a, ma), (b, mb) = runs
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert ma.values == mb.values
    # i.u = 3 (1e-3 sin t) + 273.15 K, integrated by forward Euler: Gauss-Seidel on the fresh
    # sine (k = 1..n), Jacobi on the held one (k = 0..n-1)
    k = np.arange(1, n + 1) if algorithm == "gauss-seidel" else np.arange(n)
    assert b["i.y"].iloc[-1] == pytest.approx(h * (3e-3 * np.sin(k * h) + 273.15).sum(), rel=1e-12)
    np.testing.assert_allclose(b["g.u"], 1e-3 * b["s.y"], rtol=1e-15)
    np.testing.assert_allclose(b["i.u"], b["g.y"] + 273.15, rtol=1e-15)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_compiled_iterate_group_converges_on_converted_inputs(algorithm):
    """The coupling test compares each input with its source converted: without the
    conversion the group would never agree (the values differ by 1000)."""
    a, h, x0, n = 2.0, 0.1, 1.5, 30
    results = []
    for cls in (Master, CompiledMaster):
        master = cls(
            converting_feedback(a, x0), h, algorithm, iterate=[["plant", "ctrl"]], tolerance=1e-13
        )
        assert isinstance(master.plan.step[0], Iterate)
        series = master.run(n * h, record=["plant.y", "ctrl.u"])
        results.append((series.to_numpy(), master.iterations))
    (xp, ip), (xc, ic) = results
    np.testing.assert_array_equal(xp, xc)
    assert ip == ic > 10 * n
    # backward Euler of x' = -a x
    np.testing.assert_allclose(xc[1:, 0], x0 / (1 + a * h) ** np.arange(1, n + 1), rtol=1e-11)


@pytest.fixture(scope="module")
def converting_fmus(tmp_path_factory):
    """The converting test blocks exported as FMUs (FMI 2.0 and 3.0): {(name, version): path}."""
    pytest.importorskip("fmpy")
    from cosim.export.fmu import build_fmu

    classes = {
        "i": KIntegratorKelvin,
        "g": KGainVoltToCelsius,
        "s": KSineMillivolt,
        "plant": KIntegratorMillivolt,
        "ctrl": KSampledGainVolt,
    }
    root = tmp_path_factory.mktemp("converting_fmus")
    return {
        (name, v): build_fmu(cls, root / f"fmi{v}", fmi_version=v, name=f"{name}_v{v}")
        for name, cls in classes.items()
        for v in (2, 3)
    }


def as_fmus(system, paths, version):
    """``system`` with every block replaced by its FMU, parameters and connections kept
    (the units and so the conversions come from the FMUs' own unit definitions)."""
    from cosim.fmi import FMUBlock

    blocks = {}
    for name, block in system.components.items():
        blocks[name] = FMUBlock(paths[name, version], name)
        blocks[name].set_parameters(dict(block.params))
    fmus = System(blocks, [str(c) for c in system.connections])
    assert fmus.conversions == system.conversions
    return fmus


@pytest.mark.slow  # builds ten FMUs
@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_fmu_loop_converts_units_as_the_other_engines(
    algorithm, version, converting_fmus, monkeypatch
):
    """The converting chain as FMUs, stepped by the FMU loop: the Python master's rows bit
    for bit (and so the compiled engine's, above)."""
    h, n, record = 0.01, 100, ["i.y", "i.u", "g.u", "g.y", "s.y"]
    python = Master(converting_chain(), h, algorithm).run(n * h, record=record)
    compiled = CompiledMaster(converting_chain(), h, algorithm).run(n * h, record=record)
    taken = loops_taken(monkeypatch)
    fmus = as_fmus(converting_chain(), converting_fmus, version)
    through_fmus = Master(fmus, h, algorithm).run(n * h, record=record)
    assert taken == [True]
    np.testing.assert_array_equal(through_fmus.to_numpy(), python.to_numpy())
    np.testing.assert_array_equal(through_fmus.to_numpy(), compiled.to_numpy())
    np.testing.assert_allclose(through_fmus["i.u"], through_fmus["g.y"] + 273.15, rtol=1e-15)


@pytest.mark.slow  # builds ten FMUs
@pytest.mark.parametrize("version", (2, 3))
def test_an_iterated_pair_of_fmus_converges_as_the_other_engines(
    version, converting_fmus, monkeypatch
):
    """The converting feedback pair as FMUs: an iterated group, which the FMU loop leaves to
    the block protocol; the same iterations and values as the Python master."""
    a, h, x0, n = 2.0, 0.1, 1.5, 30
    options = dict(iterate=[["plant", "ctrl"]], tolerance=1e-13)
    python = Master(converting_feedback(a, x0), h, "gauss-seidel", **options)
    expected = python.run(n * h, record=["plant.y", "ctrl.u"]).to_numpy()
    taken = loops_taken(monkeypatch)
    fmus = Master(
        as_fmus(converting_feedback(a, x0), converting_fmus, version), h, "gauss-seidel", **options
    )
    series = fmus.run(n * h, record=["plant.y", "ctrl.u"])
    np.testing.assert_array_equal(series.to_numpy(), expected)
    assert taken == [False] and fmus.iterations == python.iterations > 10 * n


@pytest.mark.parametrize(
    "change",
    [
        {"algorithm": "jacobi"},
        {"iterate": [["g", "i"]]},
        {"tolerance": 1e-6},
        {"max_iterations": 3},
        {"divergence_limit": 5.0},
        {"limits": {"g.y": 2.0}},
        {"input_order": 1},
        {"unit": "mV"},  # s.y's unit defined anew on the instance: another conversion
    ],
)
def test_a_plan_is_kept_per_structure_and_options_and_a_change_is_never_a_kept_one(
    change, monkeypatch
):
    """make_plan keeps its plans (cosim.plan._PLANS): a system built anew with the same
    structure and options gets the same plan; any other, the plan derived afresh."""

    def system():
        built = converting_chain()
        if "unit" in change:  # 1 mV = 1e-6 V on this instance
            mv = UnitDefinition("mV", VOLT, 1e-6, origin="test")
            built.components["s"].unit_definitions = {**UNITS, "mV": mv}
            built = System(built.components, ["s.y -> g.u", "g.y -> i.u"])
        return built

    options = {k: v for k, v in change.items() if k != "unit"}
    base = make_plan(converting_chain())
    assert make_plan(converting_chain()) is base
    kept = make_plan(system(), **options)
    assert make_plan(system(), **options) is kept
    monkeypatch.setattr(plan_module, "_PLANS", {})  # nothing kept: derived afresh
    fresh = make_plan(system(), **options)
    assert fresh is not kept and fresh == kept
    if "unit" in change:
        assert kept.link_into[("g", "u")].factor == 1e-6 != base.link_into[("g", "u")].factor
    elif "input_order" not in change:  # no block here takes polynomial inputs
        assert kept != base
