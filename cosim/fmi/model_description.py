"""Reading an FMU before it runs: its modelDescription (read and validated by FMPy), the
binaries it ships, what cosim refuses in it, and the tool annotation that names the cosim
block class of an FMU cosim exported.

Follows FMI 2.0 §2.2 "FMI Description Schema" (§2.2.1 ``fmiModelDescription``, §2.2.6
"Definition of Vendor Annotations", §2.2.7 "Definition of Model Variables") and §2.3 "FMU
Distribution" (``binaries/<platform>/``, ``sources/``); FMI 3.0 §2.4 "FMI Description Schema"
(``Annotations``, arrays and clocks among its model variables) and §2.5 "FMU Distribution"
(platform tuples).
"""

from __future__ import annotations

import importlib
import io
import warnings
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..block import Block
from ..errors import ConfigError
from . import archive
from .archive import Reading
from .datatypes import _ACCESSORS

ANNOTATION_TOOL = "cosim"
"""Tool name of the modelDescription annotation naming the exported block class."""


class FMUWarning(UserWarning):
    """An FMU that runs although something about it is wrong (its modelDescription)."""


def _refuse_unsupported(path: Path, md: Any) -> None:
    """FMI 3.0 arrays, clocks (and clocked variables) and variables of a type cosim cannot
    hold are refused when the FMU loads, naming them, rather than silently left out."""
    accessors = _ACCESSORS[md.fmiMajorVersion]
    problems = []
    for v in md.modelVariables:
        if v.causality == "independent":
            continue
        if v.dimensions:
            problems.append(f"{v.name} is an array ({v.type}[...])")
        elif v.type == "Clock" or getattr(v, "clocks", None):
            problems.append(f"{v.name} is a clock or clocked ({v.type})")
        elif v.type not in accessors:
            problems.append(f"{v.name} is of type {v.type}")
    if problems:
        raise ConfigError(
            f"FMU {path.name} uses what cosim does not support: {'; '.join(problems)}"
        )


def _read(path: Path, validate: bool) -> Reading:
    """The FMU's modelDescription (read and validated by FMPy), file names and annotation,
    read once per content (:mod:`cosim.fmi.archive`); ``validate=False`` reads one that
    breaks the standard's rules (older exporters), with a warning naming the failures on
    every load."""
    from fmpy.model_description import ValidationError

    try:
        reading = archive.read(path, validate, lambda data: _parse(path, data, validate))
    except ValidationError as exc:
        raise ConfigError(
            f"FMU {path}: its modelDescription fails validation: {'; '.join(exc.problems)} "
            "(validate = false in its [components.NAME] table runs it anyway)"
        ) from None
    except Exception as exc:
        raise ConfigError(f"cannot read the modelDescription of {path}: {exc}") from exc
    if reading.problems:
        warnings.warn(
            f"FMU {path.name}: run with validate = false although its modelDescription "
            f"fails validation: {'; '.join(reading.problems)}",
            FMUWarning,
            stacklevel=3,
        )
    return reading


def _parse(path: Path, data: bytes | None, validate: bool) -> Reading:
    """What :func:`_read` keeps, from the archive's bytes ``data`` (None: the FMU folder
    ``path``)."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    if data is None:
        md = read_model_description(str(path), validate=validate)
        names = tuple(p.relative_to(path).as_posix() for p in path.rglob("*"))
        xml = (path / "modelDescription.xml").read_bytes()
    else:
        md = read_model_description(io.BytesIO(data), validate=validate)
        with zipfile.ZipFile(io.BytesIO(data)) as zipped:
            names = tuple(zipped.namelist())
            xml = zipped.read("modelDescription.xml")
    problems = () if validate else tuple(validate_fmu(str(path)))
    return Reading(md, names, _annotation(xml, md.fmiMajorVersion), problems)


def platforms(path: Path, model_identifier: str) -> list[str]:
    """The platforms an FMU has a binary of its model for (``binaries/<platform>/``),
    and ``sources`` if it ships its C sources."""
    if path.is_dir():
        names = [p.relative_to(path).as_posix() for p in path.rglob("*")]
    else:
        with zipfile.ZipFile(path) as zipped:
            names = zipped.namelist()
    return _platforms(names, model_identifier)


def _platforms(names: Iterable[str], model_identifier: str) -> list[str]:
    names = list(names)
    found = {
        parts[1]
        for parts in (name.split("/") for name in names)
        if len(parts) == 3
        and parts[0] == "binaries"
        and parts[2].startswith(model_identifier + ".")
    }
    has_sources = any(name.startswith("sources/") and name.endswith(".c") for name in names)
    return sorted(found) + (["sources"] if has_sources else [])


def _check_platform(path: Path, reading: Reading) -> None:
    """An FMU without a binary for this machine is refused when it loads, not when it runs."""
    import fmpy

    md = reading.model_description
    needed = fmpy.platform_tuple if md.fmiMajorVersion == 3 else fmpy.platform
    available = _platforms(reading.names, md.coSimulation.modelIdentifier)
    if needed not in available:
        raise ConfigError(
            f"FMU {path.name} has no binary for this platform ({needed}); it has: "
            f"{', '.join(available) or 'no binaries'}"
        )


def borrows_from(module_name: str) -> bool:
    """Whether an FMU of a block from this module borrows its class' metrics and
    parameter sets: only this package's code, never an arbitrary module."""
    return module_name.startswith("cosim.")


def _annotated_block_class(annotation: str | None) -> type[Block] | None:
    """The ``cosim`` block class an FMU's tool annotation (``module:Class``) names, or None
    (another tool's FMU, or a class this installation does not have)."""
    module_name, _, class_name = (annotation or "").partition(":")
    if not borrows_from(module_name):
        return None
    try:
        block_class: type[Block] = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError):
        return None
    return block_class


def _annotation(xml: bytes, fmi_version: int) -> str | None:
    """The block class (``module:Class``) an FMU exported by cosim names in its
    modelDescription ``xml``, None for an FMU of another tool."""
    from xml.etree import ElementTree

    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError:
        return None
    where = (
        f"Annotations/Annotation[@type='{ANNOTATION_TOOL}']/Block"
        if fmi_version == 3
        else f"VendorAnnotations/Tool[@name='{ANNOTATION_TOOL}']/Block"
    )
    element = root.find(where)
    return None if element is None else element.get("class", "")
