"""Two runs' results compared within a tolerance: the comparisons tests of several rooms share
(the engines against each other, batched runs against single ones), and a staged kernel
against its plain form."""

import numpy as np
import pytest

TOLERANCE = 1e-9  # relative to each column's largest magnitude


def every_output(sc):
    system = sc.build()
    return [f"{n}.{v}" for n, c in system.components.items() for v in c.names("output")]


def assert_same(python, compiled, tolerance=TOLERANCE):
    a, b = python.series, compiled.series
    assert list(a.columns) == list(b.columns) and np.array_equal(a.index, b.index)
    scale = np.maximum(np.abs(a.to_numpy()).max(axis=0), 1e-300)
    worst = (np.abs(a.to_numpy() - b.to_numpy()).max(axis=0) / scale).max()
    assert worst <= tolerance, worst
    ta, tb = python.balance.terms.energy_J.to_numpy(), compiled.balance.terms.energy_J.to_numpy()
    np.testing.assert_allclose(tb, ta, rtol=tolerance, atol=tolerance * np.abs(ta).max())
    assert compiled.metrics.keys() == python.metrics.keys()
    for key, value in python.metrics.items():
        if isinstance(value, float):
            assert compiled.metrics[key] == pytest.approx(
                value, rel=tolerance, abs=1e-300, nan_ok=True
            ), key
        else:
            assert compiled.metrics[key] == value, key


def assert_same_result(batched, single, rtol):
    assert batched.metrics.keys() == single.metrics.keys()
    for key, value in single.metrics.items():
        if isinstance(value, float):
            assert batched.metrics[key] == pytest.approx(value, rel=rtol, abs=1e-300), key
        else:
            assert batched.metrics[key] == value, key
    assert list(batched.series.columns) == list(single.series.columns)
    scale = single.series.abs().max().replace(0.0, 1.0)
    assert ((batched.series - single.series).abs().max() <= rtol * scale).all()
    energy = single.ledger["energy_J"]
    np.testing.assert_allclose(
        batched.ledger["energy_J"], energy, rtol=0, atol=rtol * energy.abs().max()
    )
    assert batched.balance.relative_residual == pytest.approx(
        single.balance.relative_residual, abs=1e-9
    )


def assert_staged_is_plain(block, x0, inputs, step_s=1e-3):
    """outputs and advance through the stage's w (cosim.kernel.Staged, what the compiled loop
    calls) give the plain kernel's floats bit for bit from state ``x0`` at every input vector
    of ``inputs``; every array starts as NaN, so a value the staged form leaves unwritten
    fails."""
    kernel = block.kernel_for()
    staged = kernel.staged
    assert len(x0) == len(block.state_names)  # the kernels do not check their arrays' bounds
    for u in map(np.array, inputs):
        w = np.full(staged.size, np.nan)
        staged.stage(block.p, u, w)
        y, y_staged = (np.full(len(block.names("output")), np.nan) for _ in range(2))
        kernel.outputs(block.p, x0, u, y)
        staged.outputs(block.p, x0, u, w, y_staged)
        x, x_staged = x0.copy(), x0.copy()
        kernel.advance(block.p, x, u, 0.0, step_s)
        staged.advance(block.p, x_staged, u, w, 0.0, step_s)
        assert y.tobytes() == y_staged.tobytes() and x.tobytes() == x_staged.tobytes(), u
