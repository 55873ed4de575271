"""Scenario files (TOML) in, a ready-to-run :class:`~cosim.system.System` out.

A scenario names its components and where each comes from:

* ``type = "generator:DCGenerator"``: a class of :mod:`cosim.components`
  (module path below ``cosim.components``, then the class);
* ``type = "my_load.py:MyLoad"``: a user block in a Python file (relative to
  the scenario file);
* ``type = "path/to/load.fmu"``: an FMI 2.0 / 3.0 co-simulation FMU.

``parameter_set`` picks one of the class' named sets, ``parameters``
overrides single values, and ``overrides`` (``{"load.resistance_ohm": 200}``,
from ``--set`` on the command line) win over both.

An optional ``[analysis]`` table (``start_s``, ``end_s`` [s]) sets the window
in which the settled part of the run is sought and its steady-state metrics are
computed (``settle_tolerance``, ``settle_periods``: :mod:`cosim.regime`);
``until_settled_max_s`` [s] continues an unsettled run up to that long (:mod:`cosim.steady`).

``[scenario] temperature_C`` [degC] is the parts' temperature: it sets the
``temperature_C`` parameter of every block that has one (a component's own value
wins), and a block that declares ``rated_temperature_C = (low, high, source)``
refuses a temperature outside its rated range, since its laws are not valid there.

``[scenario] error_tolerance`` (a relative error in (0, 1]): the run chooses its macro step so
that its figures' estimated error is within it, halving from ``macro_step_s``
(:mod:`cosim.error_estimate`; ``--tolerance`` on the command line wins).

A file may start from other files (``extends``, ``include``, ``remove``): reading and merging
them is :mod:`cosim.scenario_files`; this module builds the scenario from the merged tables.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.util
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

from .block import Block, Capability, Component, optional_method
from .error_estimate import check_tolerance
from .errors import ConfigError
from .provenance import calibrated_sources
from .scenario_files import BUILTIN, FMU_KEYS, builtin, merged, read_file, required_table
from .system import Connection, System, expand_connection

ComponentSpec: TypeAlias = dict[str, Any]
"""A ``[components.NAME]`` table: ``type``, ``parameter_set``, ``parameters``, ``inputs``,
``calibrated`` (the CAL sources of fitted parameters, :mod:`cosim.provenance`)."""

DEFAULT_SCENARIO = "thesis_transient"


@dataclass
class Scenario:
    name: str
    description: str
    duration_s: float
    macro_step_s: float
    algorithm: str
    components: dict[str, ComponentSpec]  # name -> its table
    connections: list[str]
    source: str  # file the scenario came from
    record: list[str] = field(default_factory=list)
    analysis: dict[str, float] = field(default_factory=dict)  # steady-state window [s]
    coupling: dict[str, Any] = field(
        default_factory=dict
    )  # Master options: iterate, tolerance, max_iterations
    record_interval_s: float | None = (
        None  # time between recorded rows [s]; None: at most ~1e5 rows
    )
    engine: str = "auto"  # "auto" | "compiled" | "python" (cosim.run.make_master)
    require_connected: bool = True  # every input connected, optional or a constant (SSP: False)
    temperature_C: float | None = None  # the parts' temperature [degC]; None: each block's own
    error_tolerance: float | None = None  # relative error of the figures; the step is chosen

    def build(
        self,
        overrides: Mapping[str, npt.ArrayLike] | None = None,
        batch_shape: tuple[int, ...] = (),
    ) -> System:
        """Instantiate the components (with overrides ``{'comp.param': value}``) and wire
        them; with a ``batch_shape`` every component steps that many variants at once
        (an override may then be an array of that shape: one value per variant)."""
        per_comp: dict[str, dict[str, npt.ArrayLike]] = {}
        for key, value in (overrides or {}).items():
            comp, dot, par = key.partition(".")
            if not dot or comp not in self.components:
                raise ConfigError(
                    f"--set {key}: unknown component {comp!r}; "
                    f"components: {', '.join(self.components)}"
                )
            per_comp.setdefault(comp, {})[par] = value
        base_dir = self.base_dir
        blocks = {
            name: make_component(
                name, spec, per_comp.get(name, {}), base_dir, batch_shape, self.temperature_C
            )
            for name, spec in self.components.items()
        }
        if self.coupling.get("shaft_law", False) is not False:
            blocks = self._with_shaft_law(blocks, per_comp, batch_shape)
        for block in blocks.values():  # a table source takes its columns' kinds from their inputs
            if connect_targets := optional_method(block, Capability.CONNECT_TARGETS):
                connect_targets(blocks, self.connections)
        constants = {
            (name, var) for name, spec in self.components.items() for var in spec.get("inputs", {})
        }
        return System(blocks, self.connections, constants, require_connected=self.require_connected)

    def _with_shaft_law(
        self,
        blocks: dict[str, Component],
        per_comp: Mapping[str, Mapping[str, npt.ArrayLike]],
        batch_shape: tuple[int, ...],
    ) -> dict[str, Component]:
        """``blocks`` with each generator's shaft bond under the load's torque law
        (``[coupling] shaft_law = true``, :mod:`cosim.components.shaft_law`): its driver, the
        generator and its electrical load each replaced by the variant its class declares
        (:attr:`cosim.block.Block.shaft_law_variant`, on the class itself: a subclass is
        another model), or kept if it takes its part already
        (:attr:`cosim.block.Block.shaft_law`); a block that declares neither is a
        ConfigError naming it."""
        head = f"{self.source}: [coupling] shaft_law"
        if not isinstance(self.coupling["shaft_law"], bool):
            raise ConfigError(f"{head} must be true or false, got {self.coupling['shaft_law']!r}")
        wired = [c for text in self.connections for c in expand_connection(text, blocks)]
        blocks = dict(blocks)
        generators = [n for n, b in blocks.items() if b.role == "generator"]
        if not generators:
            raise ConfigError(f"{head} = true: no component has the role 'generator'")
        for generator in generators:
            for name in _shaft_bond(generator, wired, head):
                spec = self.components[name]
                fmu = spec["type"].endswith(".fmu")  # another tool's: it declares nothing
                cls = None if fmu else resolve_class(spec["type"], self.base_dir)
                if cls is not None and cls.shaft_law is not None:
                    continue
                variant = vars(cls).get("shaft_law_variant") if cls is not None else None
                if variant is None:
                    raise ConfigError(
                        f"{head} = true: component {name!r} ({spec['type']}) does not declare "
                        "the load's torque law (no shaft_law_variant)"
                    )
                blocks[name] = make_component(
                    name,
                    {**spec, "type": variant},
                    per_comp.get(name, {}),
                    self.base_dir,
                    batch_shape,
                    self.temperature_C,
                )
        return blocks

    @property
    def base_dir(self) -> Path:
        return _parent(self.source)

    def role_of(self, name: str) -> str | None:
        """Component ``name``'s role: its table's ``role``, else its class's (an FMU's
        only from its table: it is not loaded here)."""
        spec = self.components[name]
        if "role" in spec or spec["type"].endswith(".fmu"):
            return spec.get("role")
        role: str | None = resolve_class(spec["type"], self.base_dir).role
        return role

    def with_profile(self, ref: str, options: str = "") -> Scenario:
        """A copy whose drive (the component of role ``drive``) replays the driving
        profile ``ref`` (a trace file or a standard cycle name) through the drive loop,
        keeping the wheel parameters a profile wheel has; duration_s becomes the profile's
        duration rounded down to the macro step.  ``options`` says how to read it (the
        profile wheel's ``profile_options``: CSV columns, speed unit, format, cleaning)."""
        from .components.wheel.profile import profile_wheel

        drives = [n for n in self.components if self.role_of(n) == "drive"]
        if not drives:
            raise ConfigError(
                f"{self.source}: --profile replaces the drive (a component of role 'drive'); "
                f"components: {', '.join(self.components)}"
            )
        name = drives[0]
        wheel, end_s = profile_wheel(ref, self.components[name], options)
        steps = math.floor(end_s / self.macro_step_s + 1e-9)
        if steps < 1:
            raise ConfigError(
                f"profile {ref}: {end_s:g} s is shorter than the macro step {self.macro_step_s:g} s"
            )
        label = Path(ref).stem if Path(ref).suffix else ref
        return dataclasses.replace(
            self,
            components={**self.components, name: wheel},
            duration_s=steps * self.macro_step_s,
            name=f"{self.name}_{label}",
            description=f"driving profile {ref} through the drive loop, in place of "
            f"{self.name}'s wheel (the rest as in: {self.description})",
        )


def load(ref: str | os.PathLike[str] | None) -> Scenario:
    """Load a scenario file (a path, always read as a file), or the built-in scenario of that
    name (``NAME`` or ``builtin:NAME``; the default if None)."""
    if isinstance(ref, os.PathLike):
        return parse(read_file(Path(ref), os.fspath(ref)), os.fspath(ref))
    if ref is not None and ref.startswith(BUILTIN):
        ref = ref.removeprefix(BUILTIN)
    elif ref is not None and (Path(ref).exists() or "/" in ref or ref.endswith(".toml")):
        path = Path(ref)
        return parse(read_file(path, ref), str(path))
    res = builtin(ref or DEFAULT_SCENARIO, "no scenario file or built-in scenario")
    return parse(res.read_text(), str(res))


def parse(text: str, source: str) -> Scenario:
    """The scenario in ``text``, read from ``source`` (the file that relative paths,
    ``extends`` and ``include`` start from), merged with the files it extends and
    includes (module docstring)."""
    data = merged(text, source, ())
    head = data["scenario"]
    components = required_table(data, "components", source)
    coupling = data.get("coupling", {})
    for name, spec in components.items():
        if "type" not in spec:
            raise ConfigError(f"{source}: [components.{name}] needs a 'type'")
        calibrated_sources(spec, f"{source}: [components.{name}]")  # checked now, used later
    return Scenario(
        name=str(head.get("name", Path(source).stem)),
        description=str(head.get("description", "")),
        duration_s=_positive(head, "duration_s", source),
        macro_step_s=_positive(head, "macro_step_s", source),
        algorithm=str(head.get("algorithm", "gauss-seidel")),
        components=components,
        connections=list(head.get("connections", [])),
        source=source,
        record=list(head.get("record", [])),
        coupling=coupling,
        analysis=_analysis(data, source),
        record_interval_s=_positive(head, "record_interval_s", source)
        if "record_interval_s" in head
        else None,
        engine=str(head.get("engine", "auto")),
        temperature_C=_number(head, "temperature_C", source) if "temperature_C" in head else None,
        error_tolerance=check_tolerance(
            head["error_tolerance"], f"{source}: [scenario] error_tolerance"
        )
        if "error_tolerance" in head
        else None,
    )


def _number(head: Mapping[str, Any], key: str, source: str) -> float:
    value = head[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{source}: [scenario] {key} must be a finite number, got {value!r}")
    return float(value)


def _analysis(data: Mapping[str, Any], source: str) -> dict[str, float]:
    table = data.get("analysis", {})  # its keys checked per file (_check_shape)
    for key in table:
        _positive(table, key, f"{source}: [analysis]")
    if table.get("start_s", 0.0) >= table.get("end_s", math.inf):
        raise ConfigError(f"{source}: [analysis] start_s must be below end_s")
    if table.get("settle_periods", 1) % 1:
        raise ConfigError(f"{source}: [analysis] settle_periods must be a whole number")
    return {k: float(v) for k, v in table.items()}


@functools.lru_cache(maxsize=64)
def _parent(source: str) -> Path:
    """The folder of ``source`` (a Path costs ~10 us to make; each run builds its system)."""
    return Path(source).parent


def _positive(head: Mapping[str, Any], key: str, source: str) -> float:
    value = head.get(key)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0 < value < math.inf:
        raise ConfigError(f"{source}: [scenario] {key} must be a finite number > 0, got {value!r}")
    return float(value)


def _shaft_bond(generator: str, wired: list[Connection], head: str) -> list[str]:
    """The components of ``generator``'s shaft bond: its driver (which feeds its shaft speed),
    itself, and its electrical load (which feeds its terminal voltage), from the
    connections ``wired``."""

    def source(var: str, what: str) -> str:
        names = [c.src[0] for c in wired if c.dst == (generator, var)]
        if not names:
            raise ConfigError(f"{head} = true: {generator}.{var} is not connected (no {what})")
        return names[0]

    driver = source("shaft_speed_rad_s", "driver")
    return [driver, generator, source("terminal_source_voltage_V", "electrical load")]


def make_component(
    name: str,
    spec: ComponentSpec,
    overrides: Mapping[str, npt.ArrayLike],
    base_dir: Path,
    batch_shape: tuple[int, ...] = (),
    temperature_C: float | None = None,
) -> Component:
    """Instantiate one component from its scenario table; the scenario's ``temperature_C``
    [degC] sets the parameter of that name of every block that has one (unless its own table
    or an override sets it), and a block's ``rated_temperature_C`` range is enforced."""
    kind = spec["type"]
    if kind.endswith(".fmu"):
        from .fmi import FMUBlock  # FMPy is only needed when an FMU is used

        path = Path(kind) if Path(kind).is_absolute() else base_dir / kind
        fmu = FMUBlock(path, name, batch_shape, **fmu_options(name, spec))
        fmu.role = spec.get("role", fmu.role)  # what another tool's FMU is
        block: Component = fmu
    else:
        if set(spec) & FMU_KEYS:
            raise ConfigError(
                f"[components.{name}] {', '.join(sorted(set(spec) & FMU_KEYS))}: "
                "options of an FMU component (type = 'x.fmu')"
            )
        native = resolve_class(kind, base_dir)(name, batch_shape=batch_shape)
        native.role = spec.get("role", native.role)  # another than its class declares
        block = native
    values: dict[str, npt.ArrayLike] = {
        **parameter_set_values(block, name, spec.get("parameter_set"))
    }
    if temperature_C is not None and "temperature_C" in block.names("parameter"):
        values["temperature_C"] = temperature_C
    values.update(spec.get("parameters", {}))
    values.update(overrides)
    block.set_parameters(values)
    check_rated_temperature(block, name)
    constants = spec.get("inputs", {})
    if not isinstance(constants, dict):
        raise ConfigError(f"[components.{name}] inputs must be a table of input = value")
    exact = block.exact  # an FMU's integer, String and Binary inputs: as given
    given: dict[str, Any] = {}  # numbers; an FMU's text inputs as text
    for var, value in constants.items():
        if block.variable(var).causality != "input":
            kind = block.variable(var).causality
            raise ConfigError(
                f"[components.{name}] inputs: {var} is {'an' if kind == 'output' else 'a'} {kind}, "
                f"not an input"
            )
        if exact.get(var) in ("str", "bytes"):
            given[var] = _text_constant(name, var, value, exact[var])
            continue
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"[components.{name}] inputs: {var} must be a number, got {value!r}")
        exact_int = var in exact and isinstance(value, int)
        given[var] = (
            value if exact_int else np.asarray(float(value)) if batch_shape else np.float64(value)
        )
    block.set_inputs(given)
    block.constant_inputs = given
    return block


def _text_constant(name: str, var: str, value: object, kind: str) -> str | bytes:
    """An FMU's String input as given, a Binary one from its hex digits."""
    if not isinstance(value, str):
        raise ConfigError(f"[components.{name}] inputs: {var} is text, got {value!r}")
    if kind == "str":
        return value
    try:
        return bytes.fromhex(value)
    except ValueError:
        raise ConfigError(
            f"[components.{name}] inputs: {var} is binary, given as hex digits; got {value!r}"
        ) from None


def fmu_options(name: str, spec: dict[str, object]) -> dict[str, bool]:
    """An FMU component's ``logging`` (its log messages to ``<name>.log`` in the results) and
    ``validate`` (false: run it although its modelDescription breaks rules), both booleans."""
    options = {}
    for key in FMU_KEYS & set(spec):
        value = spec[key]
        if not isinstance(value, bool):
            raise ConfigError(f"[components.{name}] {key} must be true or false, got {value!r}")
        options[key] = value
    return options


def check_rated_temperature(block: Component, name: str) -> None:
    """A block whose laws hold only over a rated range (``rated_temperature_C = (low, high,
    source)`` [degC]) refuses a ``temperature_C`` outside it, naming both."""
    rated = block.rated_temperature_C
    if rated is None or "temperature_C" not in block.names("parameter"):
        return
    low, high, source = rated
    value = np.asarray(block.params["temperature_C"], dtype=float)
    outside = value[(value < low) | (value > high)]
    if outside.size:
        raise ConfigError(
            f"{name}.temperature_C = {outside.flat[0]:g} degC is outside the rated range "
            f"{low:g}..{high:g} degC of {type(block).__name__} ({source}); its temperature "
            f"laws are not valid there"
        )


def parameter_set_values(
    block: Component | type[Block], name: str, set_name: str | None
) -> dict[str, float | str]:
    """The values of a block's (or block class') named parameter set, without its source."""
    if set_name is None:
        return {}
    sets = block.parameter_sets
    if set_name not in sets:
        raise ConfigError(
            f"component {name!r}: unknown parameter_set {set_name!r}; "
            f"valid: {', '.join(sets) or 'none'}"
        )
    return {k: v for k, v in sets[set_name].items() if k != "source"}


def _user_module(kind: str, path: Path) -> ModuleType:
    """The module of a user's file, imported once under its stem (for build_fmu to bundle)."""
    known = sys.modules.get(path.stem)
    if (
        known is not None
        and Path(getattr(known, "__file__", None) or "").resolve() == path.resolve()
    ):
        return known
    spec = importlib.util.spec_from_file_location(path.stem, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"component type {kind!r}: {path} is not an importable Python file")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a user's file: report it, do not crash
        raise ConfigError(
            f"component type {kind!r}: importing {path} failed: {type(exc).__name__}: {exc}"
        ) from None
    if path.stem not in sys.modules and importlib.util.find_spec(path.stem) is None:
        sys.modules[path.stem] = module  # never shadow an importable module of the same name
    return module


def resolve_class(kind: str, base_dir: Path) -> type[Block]:
    """``'generator:DCGenerator'`` (in cosim.components) or ``'file.py:Class'``."""
    module_name, colon, class_name = kind.rpartition(":")
    if not colon:
        raise ConfigError(
            f"component type {kind!r} must look like 'module:Class', 'file.py:Class' or 'x.fmu'"
        )
    if module_name.endswith(".py"):
        path = Path(module_name) if Path(module_name).is_absolute() else base_dir / module_name
        if not path.is_file():
            raise ConfigError(f"component type {kind!r}: file {path} not found")
        module = _user_module(kind, path)
    else:
        try:
            module = importlib.import_module(f"cosim.components.{module_name}")
        except ModuleNotFoundError:
            raise ConfigError(
                f"component type {kind!r}: no module cosim.components.{module_name}"
            ) from None
    cls: type[Block] | None = getattr(module, class_name, None)
    if cls is None:
        raise ConfigError(f"component type {kind!r}: {module_name} has no class {class_name!r}")
    return cls
