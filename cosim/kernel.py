"""Kernel form of a block: its physics as compiled functions over flat float64 arrays.

A :class:`KernelBlock` is an ordinary :class:`~cosim.block.Block` (same
variables, parameters, life cycle, get/set state) whose equations live in two
numba functions, the *kernel*, over four flat float64 vectors:

``p``
    parameters: by default the declared numeric parameters in declaration
    order (:meth:`KernelBlock.kernel_parameters`); a block may append
    derived numbers or tables after them
``x``
    state: whatever evolves (:meth:`KernelBlock.kernel_initial_state`)
``u``
    inputs, in declaration order (``block.names("input")``)
``y``
    outputs, in declaration order (``block.names("output")``)

and the two functions (module-level ``@numba.njit(cache=True)`` in an
importable file, so numba's disk cache finds them again in a new process)::

    outputs(p, x, u, y)       fill y from p, x, u        (FMI get outputs)
    advance(p, x, u, t, h)    advance x from t to t + h  (FMI doStep), u held

``advance`` must not read ``y``: everything it needs is in ``p``, ``x``, ``u``.

A block whose two functions share an expensive part that depends on ``p`` and ``u`` only
(a rectifier's operating point: a Newton solve) may also give ``Kernel(outputs, advance,
Staged(size, stage, outputs, advance))``::

    stage(p, u, w)                w[0:size] from p and u only
    outputs(p, x, u, w, y)        = outputs(p, x, u, y) for that w, bit for bit
    advance(p, x, u, w, t, h)     = advance(p, x, u, t, h) for that w, bit for bit

The compiled engine then evaluates ``stage`` only when the block's inputs changed (an
iterated group calls a rectifier's outputs, advance and outputs again on the same inputs,
and its state moves in between); the Python block keeps calling the two functions.
The Python block calls these kernels for :meth:`Block.outputs` and
:meth:`Block.advance`, so there is one copy of each equation; the compiled
engine (:mod:`cosim.engine`) calls the same kernels from one compiled step
loop over the whole system.  A user's block opts in by subclassing
:class:`KernelBlock` and giving ``kernel = Kernel(outputs, advance)``.

A batched block (``batch_shape=(n,)``) holds ``p``, ``x`` as ``(n, len)``
arrays; the Python side runs the kernel per variant, the compiled engine runs
the variants in parallel (``numba.prange``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar, NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from .block import Block, BlockSnapshot, Capability, Value


class OutputsKernel(Protocol):
    """``outputs(p, x, u, y)``: fill ``y`` from ``p``, ``x``, ``u`` (a numba dispatcher)."""

    def __call__(self, p: np.ndarray, x: np.ndarray, u: np.ndarray, y: np.ndarray, /) -> None: ...


class AdvanceKernel(Protocol):
    """``advance(p, x, u, t, h)``: advance ``x`` in place from ``t`` to ``t + h`` [s]."""

    def __call__(
        self, p: np.ndarray, x: np.ndarray, u: np.ndarray, t: float, h: float, /
    ) -> None: ...


class StageKernel(Protocol):
    """``stage(p, u, w)``: fill ``w`` from ``p`` and ``u`` (a numba dispatcher)."""

    def __call__(self, p: np.ndarray, u: np.ndarray, w: np.ndarray, /) -> None: ...


class StagedOutputsKernel(Protocol):
    """``outputs(p, x, u, w, y)``: :class:`OutputsKernel` given the stage's ``w``."""

    def __call__(
        self, p: np.ndarray, x: np.ndarray, u: np.ndarray, w: np.ndarray, y: np.ndarray, /
    ) -> None: ...


class StagedAdvanceKernel(Protocol):
    """``advance(p, x, u, w, t, h)``: :class:`AdvanceKernel` given the stage's ``w``."""

    def __call__(
        self, p: np.ndarray, x: np.ndarray, u: np.ndarray, w: np.ndarray, t: float, h: float, /
    ) -> None: ...


class Staged(NamedTuple):
    """A kernel's input-only part, kept between calls by the compiled engine (see the
    module docstring)."""

    size: int  # floats of w
    stage: StageKernel
    outputs: StagedOutputsKernel
    advance: StagedAdvanceKernel


class Kernel(NamedTuple):
    """The two compiled functions of a block, and optionally their staged form (see the
    module docstring)."""

    outputs: OutputsKernel
    advance: AdvanceKernel
    staged: Staged | None = None


class KernelBlock(Block):
    """A block whose physics are a :class:`Kernel` (see the module docstring)."""

    capabilities = Block.capabilities | {Capability.KERNEL}
    kernel: ClassVar[Kernel]
    state_names: ClassVar[tuple[str, ...]] = ()
    """Names of the entries of ``x`` (documentation, debugging, tests)."""

    # -- to implement --------------------------------------------------------
    def kernel_initial_state(self) -> Sequence[npt.ArrayLike]:
        """Initial values of ``x`` (floats or arrays of the batch shape), in ``state_names``
        order."""
        raise NotImplementedError

    def kernel_parameters(self) -> list[npt.ArrayLike]:
        """The values of ``p`` (floats or arrays of the batch shape): the declared numeric
        parameters in order; override to append derived values (call super first)."""
        return [self.params[n] for n in self.names("parameter")]

    def kernel_for(self) -> Kernel:
        """The kernel of this instance (a pendulum's is generated per class)."""
        return self.kernel

    # -- the Block API on top of the kernel --------------------------------------
    def initialize(self, t0: float = 0.0) -> None:
        """Enter the initialised state at ``t0``: p from the parameters, then x."""
        self.time = float(t0)
        self.validate_parameters()
        self._kernel = self.kernel_for()
        self._input_names = self.names("input")
        self._output_names = self.names("output")
        self.refresh_kernel_parameters()
        self.state = {"x": self._flat(self.kernel_initial_state())}

    def refresh_kernel_parameters(self) -> None:
        """Rebuild ``p`` from the parameters (after they changed)."""
        self.p = self._flat(self.kernel_parameters())

    def set_parameters(self, values: Mapping[str, npt.ArrayLike]) -> None:
        super().set_parameters(values)
        if hasattr(self, "p"):
            self.refresh_kernel_parameters()

    def set_state(self, snapshot: BlockSnapshot) -> None:
        super().set_state(snapshot)
        if hasattr(self, "p"):
            self.refresh_kernel_parameters()

    @property
    def x(self) -> np.ndarray:
        """The state vector (``(n_variants, len)`` for a batch)."""
        return np.asarray(self.state["x"])

    def input_vector(self) -> np.ndarray:
        return self._flat([self.inputs[n] for n in self._input_names])

    def outputs(self) -> dict[str, Value]:
        p, x, u = self.p, self.x, self.input_vector()
        if not self.batch_shape:
            y = np.empty(len(self._output_names))
            self._kernel.outputs(p, x, u, y)
            return dict(zip(self._output_names, y))
        y = np.empty((len(p), len(self._output_names)))
        for k in range(len(p)):
            self._kernel.outputs(p[k], x[k], u[k], y[k])
        return {n: y[:, j].reshape(self.batch_shape) for j, n in enumerate(self._output_names)}

    def advance(self, t: float, h: float) -> None:
        p, x, u = self.p, self.x, self.input_vector()  # in place: snapshots are copies
        if not self.batch_shape:
            self._kernel.advance(p, x, u, float(t), float(h))
        else:
            for k in range(len(p)):
                self._kernel.advance(p[k], x[k], u[k], float(t), float(h))

    def state_value(self, name: str) -> Value:
        """The state entry ``name`` (a float, or an array of the batch shape)."""
        column = self.x[..., self.state_names.index(name)]
        return column.reshape(self.batch_shape) if self.batch_shape else float(column)

    # -- helpers -------------------------------------------------------------------
    def _flat(self, values: Sequence[npt.ArrayLike]) -> np.ndarray:
        """Floats and 1-D tables as one float64 vector; for a batch, values of the batch
        shape (one per variant) or tables of shape ``(n_variants, length)``, as ``(n, len)``."""
        if not self.batch_shape:
            if all(isinstance(v, float) for v in values):  # floats (NumPy's float64 is one):
                return np.array(values, dtype=float)  # one array, a tenth of the parts' cost
            parts = [np.asarray(v, dtype=float).ravel() for v in values]  # a float: (1,)
            return np.concatenate(parts) if parts else np.empty(0)
        n = int(np.prod(self.batch_shape))
        arrays = [np.asarray(v, dtype=float) for v in values]
        columns = [
            v.reshape(n, -1)
            if v.ndim == 2 and v.shape[0] == n and v.shape != self.batch_shape
            else np.broadcast_to(v, self.batch_shape).reshape(n, 1)
            for v in arrays
        ]
        return (
            np.ascontiguousarray(np.concatenate(columns, axis=1)) if columns else np.empty((n, 0))
        )
