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
over which steady-state metrics are computed (:mod:`cosim.regime`).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.resources
import importlib.util
import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError
from .system import System

DEFAULT_SCENARIO = "thesis_transient"
SCENARIO_KEYS = {
    "name",
    "description",
    "duration_s",
    "macro_step_s",
    "algorithm",
    "connections",
    "record",
    "record_interval_s",
    "engine",
}
COUPLING_KEYS = {"iterate", "tolerance", "max_iterations", "divergence_limit", "limits"}
COMPONENT_KEYS = {"type", "parameter_set", "parameters", "inputs"}
ANALYSIS_KEYS = {"start_s", "end_s"}


@dataclass
class Scenario:
    name: str
    description: str
    duration_s: float
    macro_step_s: float
    algorithm: str
    components: dict  # name -> {"type", "parameter_set", "parameters"}
    connections: list
    source: str  # file the scenario came from
    record: list = field(default_factory=list)
    analysis: dict = field(default_factory=dict)  # steady-state window {"start_s", "end_s"} [s]
    coupling: dict = field(
        default_factory=dict
    )  # Master options: iterate, tolerance, max_iterations
    record_interval_s: float | None = (
        None  # time between recorded rows [s]; None: at most ~1e5 rows
    )
    engine: str = "auto"  # "auto" | "compiled" | "python" (cosim.run.make_master)
    require_connected: bool = True  # every input connected, optional or a constant (SSP: False)

    def build(
        self, overrides: dict[str, float] | None = None, batch_shape: tuple[int, ...] = ()
    ) -> System:
        """Instantiate the components (with overrides ``{'comp.param': value}``) and wire
        them; with a ``batch_shape`` every component steps that many variants at once
        (an override may then be an array of that shape: one value per variant)."""
        per_comp: dict[str, dict] = {}
        for key, value in (overrides or {}).items():
            comp, dot, par = key.partition(".")
            if not dot or comp not in self.components:
                raise ConfigError(
                    f"--set {key}: unknown component {comp!r}; "
                    f"components: {', '.join(self.components)}"
                )
            per_comp.setdefault(comp, {})[par] = value
        blocks = {
            name: make_component(name, spec, per_comp.get(name, {}), self.base_dir, batch_shape)
            for name, spec in self.components.items()
        }
        constants = {
            (name, var) for name, spec in self.components.items() for var in spec.get("inputs", {})
        }
        return System(blocks, self.connections, constants, require_connected=self.require_connected)

    @property
    def base_dir(self) -> Path:
        return Path(self.source).parent

    def with_fmus(self, names, folder: Path, fmi_version: int = 3) -> Scenario:
        """A copy in which the named in-process components (or ``'all'``) are
        replaced by FMUs built from the same classes into ``folder``, with the same
        parameters (an FMU of a ``cosim`` block knows its class' parameter sets;
        other blocks' sets are expanded into plain parameters).  ``'all'`` leaves
        components that already are FMUs as they are."""
        from .export.fmu import build_fmu
        from .fmu import borrows_from

        names = [
            n
            for n, spec in self.components.items()
            if (not spec["type"].endswith(".fmu") if names == "all" else n in names)
        ]
        components = copy.deepcopy(self.components)
        for name in names:
            spec = components[name]
            block_class = resolve_class(spec["type"], self.base_dir)
            path = build_fmu(
                block_class, folder, fmi_version=fmi_version, name=f"{name}_fmi{fmi_version}"
            )
            if not borrows_from(block_class.__module__):  # its FMU will not know the sets
                values = parameter_set_values(block_class, name, spec.pop("parameter_set", None))
                spec["parameters"] = {**values, **spec.get("parameters", {})}
            components[name] = {**spec, "type": str(path)}
        return dataclasses.replace(self, components=components)

    def with_profile(self, ref: str, options: str = "") -> Scenario:
        """A copy whose component ``wheel`` replays the driving profile ``ref`` (a trace
        file or a standard cycle name) through the drive loop, keeping the wheel
        parameters a profile wheel has; duration_s becomes the profile's duration
        rounded down to the macro step.  ``options`` says how to read it (the profile
        wheel's ``profile_options``: CSV columns, speed unit, format, cleaning)."""
        from .components.wheel.profile import profile_wheel

        if "wheel" not in self.components:
            raise ConfigError(
                f"{self.source}: --profile replaces the component named 'wheel'; "
                f"components: {', '.join(self.components)}"
            )
        wheel, end_s = profile_wheel(ref, self.components["wheel"], options)
        steps = math.floor(end_s / self.macro_step_s + 1e-9)
        if steps < 1:
            raise ConfigError(
                f"profile {ref}: {end_s:g} s is shorter than the macro step {self.macro_step_s:g} s"
            )
        label = Path(ref).stem if Path(ref).suffix else ref
        return dataclasses.replace(
            self,
            components={**self.components, "wheel": wheel},
            duration_s=steps * self.macro_step_s,
            name=f"{self.name}_{label}",
            description=f"driving profile {ref} through the drive loop, in place of "
            f"{self.name}'s wheel (the rest as in: {self.description})",
        )


def load(ref: str | None) -> Scenario:
    """Load a scenario file, or the built-in scenario of that name (default if None)."""
    if ref is None or (not Path(ref).exists() and "/" not in ref and not ref.endswith(".toml")):
        name = ref or DEFAULT_SCENARIO
        res = importlib.resources.files("cosim.scenarios") / f"{name}.toml"
        if not res.is_file():
            raise ConfigError(f"no scenario file or built-in scenario named {name!r}")
        return parse(res.read_text(), str(res))
    path = Path(ref)
    if path.is_dir():
        raise ConfigError(f"{ref}: is a folder; expected a scenario file (.toml)")
    if not path.is_file():
        raise ConfigError(f"{ref}: scenario file not found")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{ref}: cannot read scenario ({exc})") from None
    return parse(text, str(path))


def parse(text: str, source: str) -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None
    head = _table(data, "scenario", source)
    unknown = set(head) - SCENARIO_KEYS
    if unknown:
        raise ConfigError(
            f"{source}: unknown key(s) in [scenario]: {', '.join(sorted(unknown))}; "
            f"valid: {', '.join(sorted(SCENARIO_KEYS))}"
        )
    components = _table(data, "components", source)
    coupling = data.get("coupling", {})
    if not isinstance(coupling, dict) or set(coupling) - COUPLING_KEYS:
        raise ConfigError(f"{source}: [coupling] accepts only {', '.join(sorted(COUPLING_KEYS))}")
    for name, spec in components.items():
        if not isinstance(spec, dict) or "type" not in spec:
            raise ConfigError(f"{source}: [components.{name}] needs a 'type'")
        bad = set(spec) - COMPONENT_KEYS
        if bad:
            raise ConfigError(
                f"{source}: unknown key(s) in [components.{name}]: {', '.join(sorted(bad))}; "
                f"valid: {', '.join(sorted(COMPONENT_KEYS))}"
            )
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
    )


def _analysis(data, source):
    table = data.get("analysis", {})
    bad = set(table) - ANALYSIS_KEYS if isinstance(table, dict) else {"(not a table)"}
    if bad:
        raise ConfigError(
            f"{source}: unknown key(s) in [analysis]: {', '.join(sorted(bad))}; "
            f"valid: {', '.join(sorted(ANALYSIS_KEYS))}"
        )
    for key in table:
        _positive(table, key, f"{source}: [analysis]")
    if table.get("start_s", 0.0) >= table.get("end_s", math.inf):
        raise ConfigError(f"{source}: [analysis] start_s must be below end_s")
    return {k: float(v) for k, v in table.items()}


def _table(data, key, source):
    if not isinstance(data.get(key), dict):
        raise ConfigError(f"{source}: missing table [{key}]")
    return data[key]


def _positive(head, key, source):
    value = head.get(key)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0 < value < math.inf:
        raise ConfigError(f"{source}: [scenario] {key} must be a finite number > 0, got {value!r}")
    return float(value)


def make_component(
    name: str, spec: dict, overrides: dict, base_dir: Path, batch_shape: tuple[int, ...] = ()
):
    """Instantiate one component from its scenario table."""
    kind = spec["type"]
    if kind.endswith(".fmu"):
        from .fmu import FMUBlock  # FMPy is only needed when an FMU is used

        path = Path(kind) if Path(kind).is_absolute() else base_dir / kind
        block = FMUBlock(path, name, batch_shape)
    else:
        block = resolve_class(kind, base_dir)(name, batch_shape=batch_shape)
    values = parameter_set_values(block, name, spec.get("parameter_set"))
    values.update(spec.get("parameters", {}))
    values.update(overrides)
    block.set_parameters(values)
    constants = spec.get("inputs", {})
    if not isinstance(constants, dict):
        raise ConfigError(f"[components.{name}] inputs must be a table of input = value")
    for var, value in constants.items():
        if block.variable(var).causality != "input":
            kind = block.variable(var).causality
            raise ConfigError(
                f"[components.{name}] inputs: {var} is {'an' if kind == 'output' else 'a'} {kind}, "
                f"not an input"
            )
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"[components.{name}] inputs: {var} must be a number, got {value!r}")
    block.set_inputs(
        {
            var: np.asarray(float(v)) if batch_shape else np.float64(v)
            for var, v in constants.items()
        }
    )
    block.constant_inputs = {var: float(v) for var, v in constants.items()}
    return block


def parameter_set_values(block, name: str, set_name: str | None) -> dict:
    """The values of a block's (or block class') named parameter set, without its source."""
    if set_name is None:
        return {}
    sets = getattr(block, "parameter_sets", {})
    if set_name not in sets:
        raise ConfigError(
            f"component {name!r}: unknown parameter_set {set_name!r}; "
            f"valid: {', '.join(sets) or 'none'}"
        )
    return {k: v for k, v in sets[set_name].items() if k != "source"}


def _user_module(kind: str, path: Path):
    """The module of a user's file, imported once under its stem (so that build_fmu can bundle it)."""
    known = sys.modules.get(path.stem)
    if (
        known is not None
        and Path(getattr(known, "__file__", None) or "").resolve() == path.resolve()
    ):
        return known
    spec = importlib.util.spec_from_file_location(path.stem, path)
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


def resolve_class(kind: str, base_dir: Path):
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
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ConfigError(f"component type {kind!r}: {module_name} has no class {class_name!r}")
    return cls
