"""Scenario files (TOML): reading one, merging it with the files it extends and includes, and
checking that every table has a scenario's shape; :mod:`cosim.scenario` builds the scenario
from the merged tables.

Reuse: a file may start from other files, named in its ``[scenario]`` table:

* ``extends = "base.toml"``: the scenario it starts from (a path relative to this
  file, or ``"builtin:NAME"`` for a scenario shipped in the package, e.g.
  ``"builtin:thesis_transient"``, the default);
* ``include = ["parts/a.toml", ...]``: parts (any of a scenario's tables, possibly
  incomplete) merged after the base, in order;
* ``remove = ["components.load", "analysis", ...]``: dotted keys deleted from what
  was extended and included, before this file's own tables are merged (to drop a
  component the base has and this scenario does not).

Merge rule: tables merge key by key, recursively (``[components.x]``,
``parameters``, ``inputs``, ``[coupling]``, ...), and the later file wins: the base,
then each part, then the file itself.  A component table that names its ``type``
is the whole component: it takes the place of the base's table of that name
instead of merging into it (another class' parameters do not carry over; the
place is kept because the Gauss-Seidel order follows the components' order); to
change a few values of a base's component, give them without ``type``.  Every
other value -- a number, a string, and a list such as ``connections``, ``record``
or ``iterate`` -- is replaced whole, never appended, so that a file's wiring reads
in one place.  ``name`` is never inherited: it is the file's own (or its stem),
because it names the results folder.

Paths a file writes (a user block ``my_block.py:Class``, an ``x.fmu``, a wheel's
``profile`` trace file, unless it names a standard cycle; a table source's ``table_file``)
are relative to that file, wherever it is included from.  A missing file, a cycle (a includes b
includes a), a key removed that is not there, a value merged into a table (or
the reverse) and a table of the wrong shape are ConfigErrors naming the file and
the key.
"""

from __future__ import annotations

import importlib.resources
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .block import ROLES
from .errors import ConfigError

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

BUILTIN = "builtin:"  # prefix of a reference to a scenario shipped in cosim/scenarios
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
    "temperature_C",
    "error_tolerance",
}
COUPLING_KEYS = {
    "iterate",
    "tolerance",
    "max_iterations",
    "divergence_limit",
    "limits",
    "input_order",
    "shaft_law",
}
FMU_KEYS = {"logging", "validate"}  # an FMU component's options (cosim.fmi.FMUBlock)
COMPONENT_KEYS = {"type", "role", "parameter_set", "parameters", "inputs", "calibrated"} | FMU_KEYS
ANALYSIS_KEYS = {"start_s", "end_s", "settle_tolerance", "settle_periods", "until_settled_max_s"}
REUSE_KEYS = {"extends", "include", "remove"}  # [scenario] keys read while merging files
TABLE_KEYS = {
    "scenario": SCENARIO_KEYS | REUSE_KEYS,
    "coupling": COUPLING_KEYS,
    "analysis": ANALYSIS_KEYS,
}


def read_file(path: Path, ref: str) -> str:
    if path.is_dir():
        raise ConfigError(f"{ref}: is a folder; expected a scenario file (.toml)")
    if not path.is_file():
        raise ConfigError(f"{ref}: scenario file not found")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{ref}: cannot read scenario ({exc})") from None


def builtin(name: str, what: str) -> Traversable:
    """The packaged scenario file ``name`` (a Traversable); ``what`` starts the error."""
    folder = importlib.resources.files("cosim.scenarios")
    res = folder / f"{name}.toml"
    if not res.is_file():
        shipped = sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".toml"))
        raise ConfigError(f"{what} named {name!r}; built-in: {', '.join(shipped)}")
    return res


def merged(text: str, source: str, chain: tuple[str, ...]) -> dict[str, Any]:
    """The tables of the file ``source`` merged over those it extends and includes;
    ``chain``: the files that include it, outermost first (empty for the scenario)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None
    if not chain:
        required_table(data, "scenario", source)  # the scenario itself says what it extends
    _check_shape(data, source)
    own_head = data.setdefault("scenario", {})
    extends = own_head.pop("extends", None)
    layers = [("extends", extends)] if extends is not None else []
    layers += [("include", ref) for ref in own_head.pop("include", [])]
    chain = (*chain, str(Path(source).resolve()))
    _rebase_paths(data, Path(source).parent, absolute_types=len(chain) > 1)
    base: dict[str, Any] = {}
    for key, ref in layers:
        path = _layer_path(ref, source, key)
        if str(path.resolve()) in chain:
            loop = " -> ".join([*(Path(c).name for c in chain), Path(path).name])
            raise ConfigError(f"{source}: [scenario] {key} = {ref!r} makes a cycle ({loop})")
        layer = merged(path.read_text(), str(path), chain)
        base = _merge(base, layer, str(path), "")
    for dotted in own_head.pop("remove", []):
        _remove(base, dotted, source)
    if "name" not in own_head:
        base.get("scenario", {}).pop("name", None)  # a name is never inherited
    return _merge(base, data, source, "")


def _check_shape(data: dict[str, Any], source: str) -> None:
    """Every table of one file has the shape and keys a scenario's has."""
    for key, value in data.items():
        if key not in {*TABLE_KEYS, "components"}:
            raise ConfigError(
                f"{source}: unknown table [{key}]; "
                f"valid: {', '.join(sorted({*TABLE_KEYS, 'components'}))}"
            )
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: {key} must be a table [{key}], got {value!r}")
    for key, valid in TABLE_KEYS.items():
        unknown = set(data.get(key, {})) - valid
        if unknown:
            raise ConfigError(
                f"{source}: unknown key(s) in [{key}]: {', '.join(sorted(unknown))}; "
                f"valid: {', '.join(sorted(valid))}"
            )
    head = data.get("scenario", {})
    if not isinstance(head.get("extends", ""), str):
        raise ConfigError(
            f"{source}: [scenario] extends must be a file name, got {head['extends']!r}"
        )
    for key in ("include", "remove"):
        value = head.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(
                f"{source}: [scenario] {key} must be a list of strings, got {value!r}"
            )
    for name, spec in data.get("components", {}).items():
        if not isinstance(spec, dict):
            raise ConfigError(f"{source}: [components.{name}] must be a table, got {spec!r}")
        bad = set(spec) - COMPONENT_KEYS
        if bad:
            raise ConfigError(
                f"{source}: unknown key(s) in [components.{name}]: {', '.join(sorted(bad))}; "
                f"valid: {', '.join(sorted(COMPONENT_KEYS))}"
            )
        if "role" in spec and spec["role"] not in ROLES:
            raise ConfigError(
                f"{source}: [components.{name}] role = {spec['role']!r}: not one of "
                f"{', '.join(ROLES)}"
            )
        for key in ("parameters", "inputs", "calibrated"):
            if not isinstance(spec.get(key, {}), dict):
                raise ConfigError(
                    f"{source}: [components.{name}] {key} must be a table of name = value, "
                    f"got {spec[key]!r}"
                )


def _layer_path(ref: str, source: str, key: str) -> Path:
    """The file a ``[scenario] extends`` / ``include`` entry of ``source`` names."""
    if ref.startswith(BUILTIN):
        what = f"{source}: [scenario] {key}: no built-in scenario"
        return Path(str(builtin(ref.removeprefix(BUILTIN), what)))
    path = Path(ref) if Path(ref).is_absolute() else Path(source).parent / ref
    if not path.is_file():
        raise ConfigError(f"{source}: [scenario] {key}: {ref} not found (looked for {path})")
    return path


def _rebase_paths(data: dict[str, Any], folder: Path, absolute_types: bool) -> None:
    """Make the paths one file writes (relative to its ``folder``) independent of the
    file that includes it: a wheel's ``profile`` trace file and a ``table_file`` always, and in
    an included file (``absolute_types``) a user block's file or an FMU, which the scenario's own
    file resolves at build against its folder (:attr:`Scenario.base_dir`)."""
    for spec in data.get("components", {}).values():
        if absolute_types and isinstance(spec.get("type"), str):
            spec["type"] = _rebased_type(spec["type"], folder)
        table = spec.get("parameters", {}).get("table_file")  # a table source's CSV
        if isinstance(table, str) and table and not Path(table).is_absolute():
            spec["parameters"]["table_file"] = str((folder / table).resolve())
        profile = spec.get("parameters", {}).get("profile")
        if isinstance(profile, str) and profile and not Path(profile).is_absolute():
            from .profiles import cycles

            if profile not in cycles.names():  # a trace file, not a standard cycle
                spec["parameters"]["profile"] = str((folder / profile).resolve())


def _rebased_type(kind: str, folder: Path) -> str:
    """A component ``type`` whose file (``x.py:Class``, ``x.fmu``) is relative to
    ``folder``, made absolute; a ``cosim.components`` type as it is."""
    if kind.endswith(".fmu"):
        file, rest = kind, ""
    else:
        file, colon, cls = kind.rpartition(":")
        rest = colon + cls
    if file.endswith((".py", ".fmu")) and not Path(file).is_absolute():
        return f"{(folder / file).resolve()}{rest}"
    return kind


def _merge(base: dict[str, Any], over: dict[str, Any], source: str, prefix: str) -> dict[str, Any]:
    """``base`` with ``over`` (from the file ``source``) merged in: tables key by key
    (a component table with a ``type`` replaces the base's whole), anything else
    replaced; ``prefix``: the dotted key of these tables, for messages."""
    merged = dict(base)
    for key, value in over.items():
        if key in base and isinstance(base[key], dict) != isinstance(value, dict):
            here, there = (
                ("a table", "a value") if isinstance(value, dict) else ("a value", "a table")
            )
            raise ConfigError(
                f"{source}: {prefix}{key} is {here} here but {there} in what this file "
                f"extends or includes (only a table merges into a table)"
            )
        mergeable = isinstance(value, dict) and key in base
        if mergeable and not (prefix == "components." and "type" in value):
            merged[key] = _merge(base[key], value, source, f"{prefix}{key}.")
        else:
            merged[key] = value
    return merged


def _remove(data: dict[str, Any], dotted: str, source: str) -> None:
    """Delete the dotted key ``dotted`` (``components.load``) from ``data``."""
    *parents, last = dotted.split(".")
    table: dict[str, Any] | None = data
    for key in parents:
        table = table.get(key) if isinstance(table, dict) else None
    if not isinstance(table, dict) or last not in table:
        raise ConfigError(
            f"{source}: [scenario] remove: {dotted!r} is not in what this file extends or includes"
        )
    del table[last]


def required_table(data: Mapping[str, Any], key: str, source: str) -> dict[str, Any]:
    table = data.get(key)
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: missing table [{key}]")
    return table
