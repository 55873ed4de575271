"""The compiled engine (cosim.engine) against exact discrete results and the Python master."""

from __future__ import annotations

import math

import numpy as np
import pytest
from kernel_blocks import KExp, KGain, KIntegrator, KSampledGain, KSine

from cosim.engine import CompiledMaster, generate
from cosim.errors import SimulationError
from cosim.master import Master
from cosim.system import System


def feedback_system(a=2.0, x0=1.5, batch_shape=()):
    blocks = {
        "plant": KIntegrator("plant", {"x0": x0}, batch_shape),
        "ctrl": KSampledGain("ctrl", {"a": a, "y0": -a * x0}, batch_shape),
    }
    return System(blocks, ["plant.y -> ctrl.u", "ctrl.y -> plant.u"])


def chain_system():
    """sine -> gain -> integrator: feedthrough refresh and Gauss-Seidel order."""
    blocks = {"i": KIntegrator("i"), "g": KGain("g", {"k": 3.0}), "s": KSine("s")}
    return System(blocks, ["s.y -> g.u", "g.y -> i.u"])


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_compiled_loop_equals_the_python_master(algorithm):
    runs = []
    for cls in (Master, CompiledMaster):
        master = cls(chain_system(), 0.01, algorithm)
        series = master.run(1.0, record=["i.y", "g.y", "g.u", "s.y", "i.E_stored_x_J"])
        runs.append((series, master))
    (a, ma), (b, mb) = runs
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    assert ma.values == mb.values
    # Gauss-Seidel integrates the fresh sine: i(t_n) = 3 h sum_{k=1..n} sin(k h); Jacobi the
    # held one
    h, n = 0.01, 100
    k = np.arange(1, n + 1) if algorithm == "gauss-seidel" else np.arange(0, n)
    assert b["i.y"].iloc[-1] == pytest.approx(3 * h * np.sin(k * h).sum(), rel=1e-12)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_compiled_iterate_group_is_backward_euler_like_the_master(algorithm):
    a, h, x0, n = 2.0, 0.1, 1.5, 30
    results = []
    for cls in (Master, CompiledMaster):
        master = cls(
            feedback_system(a, x0), h, algorithm, iterate=[["plant", "ctrl"]], tolerance=1e-13
        )
        results.append(
            (master.run(n * h, record=["plant.y"])["plant.y"].to_numpy(), master.iterations)
        )
    (xp, ip), (xc, ic) = results
    np.testing.assert_allclose(xc[1:], x0 / (1 + a * h) ** np.arange(1, n + 1), rtol=1e-11)
    np.testing.assert_array_equal(xp, xc)
    assert ip == ic > 10 * n


def test_compiled_group_that_cannot_converge_is_an_error():
    master = CompiledMaster(feedback_system(a=30.0, x0=1.0), 0.1, iterate=[["plant", "ctrl"]])
    with pytest.raises(
        SimulationError, match=r"iterate group \['plant', 'ctrl'\] did not converge .* t = 0 s"
    ):
        master.run(1.0)


def test_compiled_divergence_names_the_variable_and_time_like_the_master():
    messages = []
    for cls in (Master, CompiledMaster):
        master = cls(System({"e": KExp("e", {"r": 100.0})}, []), 0.01, divergence_limit=1e6)
        with pytest.raises(SimulationError) as err:
            master.run(1.0, record=["e.y"])
        messages.append(str(err.value))
        assert master.time == pytest.approx(0.14)  # exp(100 t) > 1e6 first at t = 0.14
    assert messages[0] == messages[1]
    assert messages[1].startswith("e.y diverged beyond 1e+06 at t = 0.14 s")


def test_compiled_nan_is_an_error():
    master = CompiledMaster(System({"e": KExp("e", {"r": 1e5})}, []), 0.01)  # exp(1000) overflows
    with pytest.raises(SimulationError, match="e.y is not finite at t = 0.01 s"):
        master.run(1.0)


def test_compiled_batch_runs_each_variant_as_its_single_run():
    gains = np.array([0.5, 1.0, 2.0, 4.0])
    batch = CompiledMaster(
        feedback_system(batch_shape=(4,)), 0.1, iterate=[["plant", "ctrl"]], tolerance=1e-13
    )
    batch.system.components["ctrl"].set_parameters({"a": gains})
    batch.system.components["ctrl"].set_parameters({"y0": -gains * 1.5})
    series = batch.run(2.0, record=["plant.y"])
    for k, a in enumerate(gains):
        single = Master(feedback_system(a=a), 0.1, iterate=[["plant", "ctrl"]], tolerance=1e-13)
        np.testing.assert_array_equal(
            series[k].to_numpy(), single.run(2.0, record=["plant.y"]).to_numpy()
        )


def test_recording_interval_keeps_envelopes_and_full_rate_statistics():
    """Every 10th step is a row; the envelope and the RMS still see every step."""
    h, n = 0.001, 6283
    master = CompiledMaster(System({"s": KSine("s")}, []), h)
    series = master.run(n * h, record=["s.y"], record_every=10)
    rec = master.recordings[0]
    assert len(series) == 1 + n // 10 + 1
    assert rec.maximum["s.y"].max() == pytest.approx(1.0, abs=1e-6)
    t = np.arange(n + 1) * h
    y = np.sin(t)
    assert rec.statistics.loc["s.y", "rms"] == pytest.approx(
        np.sqrt(np.trapezoid(y * y, t) / t[-1]), rel=1e-12
    )
    interval = slice(11, 21)  # row 2 covers steps 11..20
    assert rec.minimum["s.y"].iloc[2] == pytest.approx(y[interval].min(), rel=1e-14)
    assert rec.maximum["s.y"].iloc[2] == pytest.approx(y[interval].max(), rel=1e-14)


def test_a_row_per_step_recording_frames_are_independent():
    """A row per step: the series and its envelopes are views of one recorded array (no
    copies), yet writing into one frame leaves the others as recorded."""
    h, n = 0.001, 100
    master = CompiledMaster(System({"s": KSine("s")}, []), h)
    series = master.run(n * h, record=["s.y"])
    rec = master.recordings[0]
    y = np.sin(np.arange(n + 1) * h)
    np.testing.assert_allclose(rec.minimum["s.y"], y, rtol=1e-14)
    series.iloc[5, 0] = 7.0
    rec.maximum.iloc[6, 0] = -7.0
    assert rec.series is series and series.iloc[5, 0] == 7.0
    assert rec.minimum.iloc[5, 0] == rec.maximum.iloc[5, 0] == pytest.approx(y[5], rel=1e-14)
    assert rec.minimum.iloc[6, 0] == series.iloc[6, 0] == pytest.approx(y[6], rel=1e-14)


def test_generated_loop_is_straight_line_index_copies():
    master = CompiledMaster(chain_system(), 0.01)
    master.initialize()
    source, modules = generate(master.layout, master.plan)
    assert "v = Y[2]" in source and "    U[0] = v" in source  # g.y -> i.u
    assert "v = Y[3]" in source and "    U[1] = v" in source  # s.y -> g.u
    assert "kernel_blocks" in modules


@pytest.mark.parametrize("cls", [Master, CompiledMaster])
def test_per_variable_limits(cls):
    """A scenario's [coupling] limits override the global one, per output; inf admits inf, not
    NaN."""
    tight = cls(System({"e": KExp("e", {"r": 100.0})}, []), 0.01, limits={"e.y": 1e3})
    with pytest.raises(SimulationError, match=r"e.y diverged beyond 1000 at t = 0.07 s"):
        tight.run(1.0)
    unbounded = cls(System({"e": KExp("e", {"r": 1e5})}, []), 0.01, limits={"e.y": math.inf})
    unbounded.run(0.05)  # exp(1e5 t) overflows to inf at t = 0.01: allowed for this output
    assert unbounded.values[("e", "y")] == math.inf
    with pytest.raises(SimulationError, match="e.y is not finite"):
        cls(
            System({"e": KExp("e", {"r": 1e5, "c": -0.0})}, []), 0.01, limits={"e.y": math.inf}
        ).run(0.05)


def test_a_numpy_floating_point_error_in_a_python_block_names_it():
    from cosim.block import Block, out

    class Overflowing(Block):
        variables = (out("y", "1", "exp(1000 t)"),)

        def outputs(self):
            return {"y": np.exp(np.float64(1000.0) * self.time)}

        def advance(self, t, h):
            pass

    master = Master(System({"hot": Overflowing("hot")}, []), 0.5, limits={"hot.y": math.inf})
    with pytest.raises(
        SimulationError,
        match=r"hot: FloatingPointError \(overflow encountered in exp\) "
        r"in the step from t = 0.5 s",
    ):
        master.run(2.0)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_a_run_leaves_no_garbage_for_the_cyclic_collector(engine):
    """A run's objects die by reference counting: garbage in reference cycles waits for
    the cyclic collector, whose (full) collections were ~0.2-0.5 ms of a run's fixed cost."""
    import dataclasses
    import gc

    from cosim import scenario
    from cosim.run import run

    default = scenario.load(None)
    one_step = dataclasses.replace(default, duration_s=default.macro_step_s)
    run(one_step, engine=engine)  # compiled or loaded, and the process's caches filled
    enabled = gc.isenabled()
    gc.disable()
    try:
        gc.collect()
        run(one_step, engine=engine)
        assert gc.collect() == 0
    finally:
        if enabled:
            gc.enable()


class KPaddedGain(KGain):
    """A :class:`KGain` whose p carries ``pad`` entries of 7.0 after its gain (its kernel reads
    p[0] only): the same structure with another layout of the arrays."""

    def __init__(self, name, parameters=None, pad=0):
        super().__init__(name, parameters)
        self.pad = pad

    def kernel_parameters(self):
        return [*super().kernel_parameters(), *[7.0] * self.pad]


def test_a_loop_is_kept_per_layout_and_a_new_layout_never_runs_a_kept_one():
    """s -> g -> g2 with g's p padded: g2's gain moves in P.  The loop a plan keeps
    (Plan.loops) for another padding would read 7.0 as g2's gain."""
    for pad in (0, 3, 0, 1):
        blocks = {
            "s": KSine("s"),
            "g": KPaddedGain("g", {"k": 3.0}, pad),
            "g2": KGain("g2", {"k": 5.0}),
        }
        master = CompiledMaster(System(blocks, ["s.y -> g.u", "g.y -> g2.u"]), 0.01)
        series = master.run(0.1, record=["s.y", "g2.y"])
        assert master.plan.loops  # the plan is kept, and keeps its loops
        np.testing.assert_allclose(series["g2.y"], 15.0 * series["s.y"], rtol=1e-15)
        assert series["s.y"].iloc[-1] == pytest.approx(math.sin(0.1), rel=1e-12)
