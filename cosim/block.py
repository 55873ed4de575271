"""The FMI-like block protocol every component implements.

A block mirrors an FMI 3.0 co-simulation instance:

* it declares its variables (name, causality, variability, unit, start,
  description) in the class attribute ``variables``;
* parameters are set before :meth:`Block.initialize`; inputs are set with
  :meth:`Block.set_inputs` and held constant over a step (zero-order hold);
* :meth:`Block.get_outputs` returns outputs as a function of the current
  state, parameters and inputs, so an output that *depends directly* on an
  input (declared in ``Variable.depends_on``, like FMI's ModelStructure) sees
  a new input value at once;
* :meth:`Block.do_step` advances the internal state from ``t`` to ``t + h``;
* :meth:`Block.get_state` / :meth:`Block.set_state` copy the full internal
  state (FMI's get/set FMU state) so a master can roll a step back.

Values are float64 NumPy scalars or arrays, never bare Python floats: a block built with
``batch_shape=(n,)`` steps ``n`` design variants at once, and every component
computes with array operations that broadcast over that shape.

Energy ledger
-------------
Each block reports cumulative energy terms as ordinary output variables named
``E_<kind>_<mechanism>_J`` (joules), so FMUs carry them too:

``in``
    work entering the modelled system from outside (e.g. wheel work)
``loss``
    energy dissipated by a mechanism (copper, friction, ...)
``stored``
    energy currently stored (kinetic, magnetic, ...); the ledger uses its change since the start
``delivered``
    energy consumed by the end load
``port``
    energy that entered the block through one of its power ports
    (``E_port_<port>_J``, positive into the block); the two sides of
    a connection sum to the coupling's interface energy error.

A power port ``P`` is the set of the block's variables named ``P_*``.

Optional capabilities
---------------------
What only some components can do or need is declared, never probed: a component lists its
:class:`Capability` members in ``capabilities``, and :func:`check_capabilities` (run when a
:class:`~cosim.system.System` is built) fails on a claim without its method and on a method
without its claim.  :class:`Block` declares :attr:`Capability.STATE` and
:attr:`Capability.BATCH`; an FMU declares what its model description says.
"""

from __future__ import annotations

import copy
import enum
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeAlias

import numpy as np
import numpy.typing as npt

from .errors import ConfigError
from .provenance import Source

if TYPE_CHECKING:
    import pandas as pd

CAUSALITIES = ("parameter", "input", "output")
LEDGER_KINDS = ("in", "loss", "stored", "delivered", "port")
ROLES = {  # what a component is in the harvester: its metrics and report sections find it
    "pendulum": "the transducer on the rim (its joint speed, shaft angle)",
    "generator": "the machine whose terminals the harvested energy leaves",
    "storage": "the energy store the node draws on",
    "node": "the sensor node, the end load",
    "drive": "what turns the wheel (a bench, a drive cycle)",
    "road": "the road under the tyre",
}


class Capability(enum.StrEnum):
    """An optional part of the component protocol, declared in ``capabilities``.

    The members named after a method (``check_horizon``...) promise that method
    (:data:`METHOD_CAPABILITIES`); the others a behaviour of the methods every component has
    (state, batch), a kernel or a declaration (unit definitions).
    """

    STATE = "state"
    """:meth:`Block.get_state` / :meth:`Block.set_state` restore a snapshot: a master can roll
    an iterated group back, a budget can carry a state from one phase to the next (an FMU:
    ``canGetAndSetFMUstate``)."""
    BATCH = "batch"
    """Built with ``batch_shape=(n,)``, the component steps ``n`` variants at once."""
    KERNEL = "kernel"
    """A compiled kernel (:class:`cosim.kernel.KernelBlock`, ``kernel_for()``): the compiled
    engine can step it."""
    UNIT_DEFINITIONS = "unit_definitions"
    """Its units are defined in ``unit_definitions`` (FMI ``UnitDefinitions``), so a
    connection to or from it may convert between units; cosim's own blocks connect in the
    same SI unit."""
    CHECK_HORIZON = "check_horizon"
    """``check_horizon(t_end_s)``: before a run, ConfigError if the block cannot reach
    ``t_end_s`` [s] (a replayed profile that is too short)."""
    CHECK_STEP = "check_step"
    """``check_step(h_s)``: before a run, ConfigError if the macro step ``h_s`` [s] does not
    suit the block (a sampled controller needs whole periods per step)."""
    STEP_CHECK = "step_check"
    """``step_check(statistics, macro_step_s) -> dict | None``: after a run, from its own
    rows of the run's statistics, the step-adequacy figures (:mod:`cosim.accuracy`)."""
    RATING_CHECK = "rating_check"
    """``rating_check(statistics, variant) -> str | None``: after a run, the rating it
    exceeded (a supercapacitor above its rated voltage), None if none."""
    WRITE_LOG = "write_log"
    """``write_log(folder) -> Path | None``: the component's own log, into a run's folder."""
    CONNECT_TARGETS = "connect_targets"
    """``connect_targets(components, connections)``: told, once the scenario has built every
    component, what its outputs connect to (a table source takes its columns' kinds)."""


METHOD_CAPABILITIES = frozenset(Capability) - {
    Capability.STATE,
    Capability.BATCH,
    Capability.KERNEL,
    Capability.UNIT_DEFINITIONS,
}
"""The capabilities that promise a method of their own name."""


def check_capabilities(name: str, component: Any) -> None:
    """ConfigError, naming the component and the capability, if it claims a capability it
    does not implement, or implements a capability's method without claiming it (the
    method would never be called)."""
    declared = component.capabilities
    unknown = [c for c in declared if not isinstance(c, Capability)]
    if unknown:
        raise ConfigError(
            f"component {name!r} ({type(component).__name__}): unknown capabilities {unknown}; "
            f"valid: {', '.join(Capability)}"
        )
    if component.batch_shape and Capability.BATCH not in declared:
        raise ConfigError(
            f"component {name!r} ({type(component).__name__}) steps a batch "
            f"{tuple(component.batch_shape)} but does not declare Capability.BATCH"
        )
    if component.unit_definitions and Capability.UNIT_DEFINITIONS not in declared:
        raise ConfigError(
            f"component {name!r} ({type(component).__name__}) has unit_definitions but does "
            "not declare Capability.UNIT_DEFINITIONS (its connections would not convert)"
        )
    needed = {c: c.value for c in METHOD_CAPABILITIES} | {Capability.KERNEL: "kernel_for"}
    for capability, method in needed.items():
        has = callable(getattr(component, method, None))  # the one place a method is looked for
        if capability in declared and not has:
            raise ConfigError(
                f"component {name!r} ({type(component).__name__}) declares capability "
                f"{capability.name} but has no {method}() method"
            )
        if has and capability not in declared and capability in METHOD_CAPABILITIES:
            raise ConfigError(
                f"component {name!r} ({type(component).__name__}) has a {method}() method "
                f"but does not declare Capability.{capability.name} in its capabilities"
            )


def optional_method(component: Any, capability: Capability) -> Callable[..., Any] | None:
    """The method a component promises with ``capability`` (one of
    :data:`METHOD_CAPABILITIES`), None if it does not declare the capability."""
    return getattr(component, capability.value) if capability in component.capabilities else None


Value: TypeAlias = np.ndarray | float
"""A variable's value: a float64 NumPy scalar (``np.float64`` is a ``float``) unbatched, an
array of the batch shape otherwise."""
BlockSnapshot: TypeAlias = tuple[float, dict[str, Any], dict[str, Any], dict[str, Any]]
"""What :meth:`Block.get_state` returns: time [s], then copies of state, inputs, parameters."""


@dataclass(frozen=True)
class Variable:
    """One declared variable of a block (an FMI ``ModelVariable``).

    ``depends_on`` lists, for an output, the inputs it depends on *directly*
    (within the same instant); outputs computed only from state leave it empty.
    ``limit``, for an output, is the magnitude beyond which its value means the run
    diverged (None: the master's global ``divergence_limit``; ``math.inf``: the value
    may be infinite, e.g. an open circuit's resistance, but never NaN).
    """

    name: str
    causality: str
    unit: str = "1"
    start: float | None = None
    description: str = ""
    variability: str = "continuous"
    depends_on: tuple[str, ...] = field(default=())
    limit: float | None = None
    optional: bool = False
    """For an input: it may stay unconnected in a scenario (it then keeps its start value)."""
    source: Source | None = None
    """For a parameter: where its default value comes from (:mod:`cosim.provenance`)."""

    def __post_init__(self) -> None:
        if self.causality not in CAUSALITIES:
            raise ValueError(
                f"variable {self.name!r}: causality {self.causality!r} not in {CAUSALITIES}"
            )


def param(
    name: str,
    start: float,
    unit: str,
    description: str,
    variability: str = "fixed",
    source: Source | None = None,
) -> Variable:
    """Declare a parameter (FMI variability ``fixed`` or ``tunable``) and where its value
    comes from (:func:`cosim.provenance.ds`, :func:`~cosim.provenance.sec` or
    :func:`~cosim.provenance.est`)."""
    return Variable(name, "parameter", unit, start, description, variability, source=source)


def inp(
    name: str, unit: str, description: str, start: float | None = 0.0, optional: bool = False
) -> Variable:
    """Declare a continuous input with a start value; an ``optional`` one may stay unconnected
    in a scenario (any other must be connected or set as a constant there)."""
    return Variable(name, "input", unit, start, description, optional=optional)


def out(
    name: str,
    unit: str,
    description: str,
    depends_on: Iterable[str] = (),
    limit: float | None = None,
) -> Variable:
    """Declare a continuous output, the inputs it depends on directly and its divergence limit."""
    return Variable(
        name, "output", unit, None, description, depends_on=tuple(depends_on), limit=limit
    )


def energy(kind: str, mechanism: str, description: str) -> Variable:
    """Declare a ledger output ``E_<kind>_<mechanism>_J`` (joules)."""
    if kind not in LEDGER_KINDS:
        raise ValueError(f"ledger kind {kind!r} not in {LEDGER_KINDS}")
    return out(f"E_{kind}_{mechanism}_J", "J", description)


@lru_cache(maxsize=4096)  # variable names: a run asks ~100 times
def parse_ledger_name(name: str) -> tuple[str, str] | None:
    """``'E_loss_copper_J'`` -> ``('loss', 'copper')``; None if not a ledger name."""
    if not (name.startswith("E_") and name.endswith("_J")):
        return None
    kind, _, mechanism = name[2:-2].partition("_")
    return (kind, mechanism) if kind in LEDGER_KINDS and mechanism else None


def _copied(values: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of a dict of values; arrays by ``ndarray.copy`` (4x faster than
    ``copy.deepcopy``, and coupling groups snapshot their members every step)."""
    return {
        k: v.copy() if isinstance(v, np.ndarray) else copy.deepcopy(v) for k, v in values.items()
    }


class Block:
    """Base class of in-process components (see the module docstring).

    Subclasses declare ``variables`` and implement :meth:`initial_state`,
    :meth:`outputs` and :meth:`advance`; the base class does the bookkeeping.
    """

    variables: ClassVar[tuple[Variable, ...]] = ()
    capabilities: ClassVar[frozenset[Capability]] = frozenset({Capability.STATE, Capability.BATCH})
    """What the block can do beyond the protocol's required part (:class:`Capability`); a
    subclass adds to it: ``capabilities = Block.capabilities | {Capability.STEP_CHECK}``."""
    metric_variables: ClassVar[tuple[str, ...]] = ()
    """Variables (inputs or outputs) a run records for :meth:`metrics`."""
    role: str | None = None
    """What the block is (:data:`ROLES`), None for a part without figures of its own: a
    run finds the generator, the storage... by role (:meth:`cosim.system.System.by_role`),
    whatever the instances are called; a scenario's ``role`` key sets it per instance."""
    shaft_law: ClassVar[str | None] = None
    """The block's part in the load's torque law on the shaft bond (``[coupling] shaft_law``,
    :mod:`cosim.components.shaft_law`): ``"accepts"`` (a driver whose stages evaluate it),
    ``"provides"`` (a generator that composes it), ``"lines"`` (a load that declares its
    lines); None: no part."""
    shaft_law_variant: ClassVar[str | None] = None
    """The type (``'module:Class'``, as a scenario spells it) of this block's variant that
    takes its part in the law (:attr:`shaft_law`), which a scenario asking for the law runs
    instead of it (:meth:`cosim.scenario.Scenario.build`); None: it has none."""
    input_derivatives: ClassVar[Mapping[str, tuple[str, ...]]] = {}
    """Inputs the block takes as polynomials over its step (``[coupling] input_order``,
    :mod:`cosim.plan`): per input, the inputs that carry its first, second... time
    derivative (an empty tuple: it extrapolates the input itself, from other inputs).
    Under a polynomial coupling each is given at the step's start with its derivatives,
    which the block integrates; otherwise the derivative inputs keep their start values."""
    parameter_sets: ClassVar[Mapping[str, Mapping[str, float | str]]] = {}
    """Named parameter sets; each maps parameter names to values and holds a
    ``"source"`` entry naming where the numbers come from."""
    text_parameters: ClassVar[Mapping[str, str]] = {}
    """Parameters that are text, not numbers (name -> description), e.g. a file
    name; :meth:`set_parameters` keeps them in ``self.text`` (FMU: String)."""
    exact: Mapping[str, str] = {}
    """Variables not held as float64, by kind (``"int"``, ``"uint64"``, an FMU's
    ``"string"``...): recorded and set as they are, never in the finiteness check."""
    observables: Sequence[str] = ()
    """Variables that are neither inputs nor outputs but can be recorded (an FMU's locals)."""
    unit_definitions: Mapping[str, Any] = {}
    """Its units' definitions (:class:`cosim.units.UnitDefinition` by unit name), with
    :attr:`Capability.UNIT_DEFINITIONS`."""
    rated_temperature_C: ClassVar[tuple[float, float, str] | None] = None
    """(low, high [degC], source) of the range its laws hold over: a scenario's
    ``temperature_C`` outside it is refused (:func:`cosim.scenario.check_rated_temperature`)."""
    NAMED_VALUES: ClassVar[Mapping[str, float]] = {}
    """Words a parameter may be given for a number (a resistor's ``"open"`` = inf), which
    the block's :meth:`set_parameters` translates; ``--set`` passes them on as words."""
    exportable_as_fmu: ClassVar[bool] = True
    """False for a block whose variables are not fixed by its class (a table source's are
    its file's columns): it cannot be exported as an FMU."""

    def __init__(
        self,
        name: str,
        parameters: Mapping[str, float] | None = None,
        batch_shape: tuple[int, ...] = (),
    ) -> None:
        self.name = name
        self.batch_shape = tuple(batch_shape)
        self._vars = {v.name: v for v in self.variables}
        self.params = {
            v.name: self._array(v.start) for v in self.variables if v.causality == "parameter"
        }
        self.inputs = {
            v.name: self._array(v.start) for v in self.variables if v.causality == "input"
        }
        self.text = {name: "" for name in self.text_parameters}
        self.state: dict[str, Value] = {}
        self.time = 0.0
        self.constant_inputs: dict[str, Value] = {}  # a scenario's constants (cosim.scenario)
        self.set_parameters(parameters or {})

    # -- declarations ----------------------------------------------------
    def variable(self, name: str) -> Variable:
        try:
            return self._vars[name]
        except KeyError:
            raise ConfigError(
                f"component {self.name!r} has no variable {name!r}; "
                f"valid: {', '.join(sorted(self._vars))}"
            ) from None

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self._vars.values() if v.causality == causality]

    def output_dependencies(self) -> dict[str, tuple[str, ...]]:
        """For each output, the inputs it depends on directly."""
        return {v.name: v.depends_on for v in self._vars.values() if v.causality == "output"}

    def ledger_names(self) -> list[str]:
        return [n for n in self.names("output") if parse_ledger_name(n)]

    # -- parameters, inputs, outputs --------------------------------------
    def set_parameters(self, values: Mapping[str, npt.ArrayLike]) -> None:
        for key, value in values.items():
            if key in self.text:
                if not isinstance(value, str):
                    raise ConfigError(
                        f"{self.name}.{key} is text ({self.text_parameters[key]}), got {value!r}"
                    )
                self.text[key] = value
            elif key in self.params:
                try:
                    self.params[key] = self._array(value)
                except (TypeError, ValueError):
                    raise ConfigError(
                        f"{self.name}.{key} must be a number, got {value!r}"
                    ) from None
            else:
                raise ConfigError(
                    f"component {self.name!r} has no parameter {key!r}; "
                    f"valid: {', '.join(sorted([*self.params, *self.text]))}"
                )

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        inputs = self.inputs
        for key, value in values.items():
            if key not in inputs:
                self.variable(key)
                raise ConfigError(f"{self.name}.{key} is not an input")
            inputs[key] = value

    def get_outputs(self, names: Iterable[str] | None = None) -> Mapping[str, Value]:
        values = self.outputs()
        return values if names is None else {n: values[n] for n in names}

    # -- life cycle --------------------------------------------------------
    def initialize(self, t0: float = 0.0) -> None:
        """Enter the initialised state at time ``t0`` (FMI initialization mode)."""
        self.time = float(t0)
        self.validate_parameters()
        self.state = {k: self._state_array(v) for k, v in self.initial_state().items()}

    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h`` with the inputs held."""
        self.advance(t, h)
        self.time = t + h

    def get_state(self) -> BlockSnapshot:
        """A copy of everything that evolves: time, state, inputs, parameters."""
        return self.time, _copied(self.state), _copied(self.inputs), _copied(self.params)

    def set_state(self, snapshot: BlockSnapshot) -> None:
        time, state, inputs, params = snapshot
        self.time, self.state, self.inputs, self.params = (
            time,
            _copied(state),
            _copied(inputs),
            _copied(params),
        )

    # -- to implement ------------------------------------------------------
    @staticmethod
    def metrics(series: pd.DataFrame) -> dict[str, Any]:
        """Figures of merit of a finished run for ``summary.json``; ``series`` is a
        DataFrame of the recorded ``metric_variables`` (column = variable name).
        A pure function of ``series``, so an FMU exported from the block reports
        the same figures (:class:`cosim.fmi.FMUBlock` borrows it)."""
        return {}

    def validate_parameters(self) -> None:
        """Raise ConfigError for physically meaningless parameters."""

    def initial_state(self) -> Mapping[str, npt.ArrayLike]:
        return {}

    def outputs(self) -> Mapping[str, Value]:
        raise NotImplementedError

    def advance(self, t: float, h: float) -> None:
        raise NotImplementedError

    # -- helpers -------------------------------------------------------------
    def _array(self, value: npt.ArrayLike | None) -> Value:
        """A value as float64: a NumPy scalar unbatched (0-d arrays cost ~10x more per
        operation), an array of the batch shape otherwise."""
        if value is None:  # an input without start value, None until connected
            return None  # type: ignore[return-value]
        array = np.asarray(value, dtype=float)
        if self.batch_shape:
            return np.broadcast_to(array, self.batch_shape).copy()
        return array[()] if array.ndim == 0 else array

    def _state_array(self, value: npt.ArrayLike) -> Value:
        """A state value as a float array; one that already ends in the batch shape (a
        vector state per variant, shape (k, *batch_shape)) is kept, others are broadcast."""
        array = np.asarray(value, dtype=float)
        batch = self.batch_shape
        if batch and array.shape[array.ndim - len(batch) :] == batch:
            return array.copy()
        return self._array(array)

    def single_value(self, name: str) -> float:
        """The parameter's value, which must be the same for every variant of a batch
        (a parameter the block's set-up, not its stepping, depends on)."""
        values = np.unique(self.params[name])
        if len(values) != 1:
            raise ConfigError(
                f"{self.name}.{name}: takes one value for the whole batch, got {values}"
            )
        return float(values[0])

    def require_positive(self, *names: str) -> None:
        for n in names:
            if not _holds(self.params[n] > 0):
                raise ConfigError(f"{self.name}.{n} must be > 0, got {self.params[n]}")

    def require_non_negative(self, *names: str) -> None:
        for n in names:
            if not _holds(self.params[n] >= 0):
                raise ConfigError(f"{self.name}.{n} must be >= 0, got {self.params[n]}")


def _holds(test: Any) -> bool:
    """``np.all(test)`` of a comparison's result, without NumPy's dispatch for a scalar's
    (~3 us a parameter, each run initialises its blocks anew)."""
    return bool(test.all()) if isinstance(test, np.ndarray) else bool(test)


class Component(Protocol):
    """What a :class:`~cosim.system.System` and its master use of a component.

    :class:`Block` (so every :class:`~cosim.kernel.KernelBlock`) and
    :class:`cosim.fmi.FMUBlock` satisfy it; mypy checks that (``tests/block/test_types.py``).
    A snapshot from :meth:`get_state` is opaque: only the same instance's :meth:`set_state`
    takes it back.
    """

    name: str
    time: float
    """The component's time [s]."""
    constant_inputs: dict[str, Any]
    """Inputs a scenario sets to constants (name -> value in the input's unit; an FMU's
    String or Binary input: its text)."""

    @property
    def batch_shape(self) -> tuple[int, ...]: ...
    @property
    def params(self) -> Mapping[str, Value | None]: ...
    @property
    def inputs(self) -> Mapping[str, Value | None]: ...
    @property
    def text(self) -> Mapping[str, str]: ...
    @property
    def text_parameters(self) -> Mapping[str, str]: ...
    @property
    def parameter_sets(self) -> Mapping[str, Mapping[str, float | str]]: ...
    @property
    def metric_variables(self) -> Sequence[str]: ...
    @property
    def role(self) -> str | None:
        """What the component is (:data:`ROLES`), or None; a scenario's ``role`` sets it."""

    @property
    def capabilities(self) -> frozenset[Capability]:
        """The optional parts it implements (:class:`Capability`)."""

    @property
    def input_derivatives(self) -> Mapping[str, tuple[str, ...]]: ...
    @property
    def exact(self) -> Mapping[str, str]: ...
    @property
    def observables(self) -> Sequence[str]: ...
    @property
    def unit_definitions(self) -> Mapping[str, Any]: ...
    @property
    def rated_temperature_C(self) -> tuple[float, float, str] | None: ...

    def variable(self, name: str) -> Variable: ...
    def names(self, causality: str) -> list[str]: ...
    def output_dependencies(self) -> dict[str, tuple[str, ...]]: ...
    def ledger_names(self) -> list[str]: ...
    def set_parameters(self, values: Mapping[str, npt.ArrayLike]) -> None: ...
    def set_inputs(self, values: Mapping[str, Value]) -> None: ...
    def get_outputs(self, names: Iterable[str] | None = None) -> Mapping[str, Value]: ...
    def initialize(self, t0: float = 0.0) -> None: ...
    def do_step(self, t: float, h: float) -> None: ...
    def get_state(self) -> Any: ...
    def set_state(self, snapshot: Any) -> None: ...
    def metrics(self, series: pd.DataFrame) -> dict[str, Any]: ...
