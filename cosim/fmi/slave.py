"""An FMU instance as a :class:`cosim.block.Block`: loading it, its life cycle (instantiate,
initialize, terminate, free) and the parts it is made of (variables, stepping, state,
logging: :mod:`cosim.fmi`).

Follows FMI 2.0 §2.1.5 "Creation, Destruction and Logging of FMU Instances", §2.1.6
"Initialization, Termination, and Resetting an FMU" (``fmi2SetupExperiment``,
``fmi2EnterInitializationMode`` ...) and §4.2.4 "State Machine of Calling Sequence from Master
to Slave"; FMI 3.0 §2.3 "State Machine and Semantics" (``fmi3InstantiateCoSimulation``,
``fmi3EnterInitializationMode`` with tolerance and start time, ``fmi3FreeInstance``).  The
name is FMPy's (``FMU2Slave``, ``FMU3Slave``), whose instances this class drives.
"""

from __future__ import annotations

import math
import os
import weakref
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

from .. import units
from ..block import CAUSALITIES, Capability, Variable
from ..errors import ConfigError
from . import archive
from .datatypes import _ACCESSORS, _FLOAT_TYPES, _OBSERVABLE, _TEXT_TYPES, _kind, _start
from .logging import _fmi3_logger
from .model_description import (
    _annotated_block_class,
    _check_platform,
    _read,
    _refuse_unsupported,
)
from .state import FMUStateAccess, _Snapshot
from .stepping import SteppingPlan
from .variables import VariableAccess


class FMUBlock(VariableAccess, FMUStateAccess):
    """A co-simulation FMU with the interface of a :class:`cosim.block.Block`."""

    input_derivatives: Mapping[str, tuple[str, ...]] = {}  # FMI input derivatives: not taken
    rated_temperature_C = None

    def __init__(
        self,
        path: str | os.PathLike[str],
        name: str | None = None,
        batch_shape: tuple[int, ...] = (),
        logging: bool = False,
        validate: bool = True,
    ) -> None:
        self.path = Path(path)
        self.logging = logging  # the FMU's debug logging, into a file (write_log)
        if not self.path.exists():
            raise ConfigError(f"FMU file {str(self.path)!r} does not exist")
        if tuple(batch_shape):
            raise ConfigError(
                f"FMU {self.path.name}: an FMU instance is scalar, batch_shape must be ()"
            )
        reading = _read(self.path, validate)
        md = reading.model_description
        if md.coSimulation is None:
            others = [
                what
                for what, interface in (
                    ("model exchange", md.modelExchange),
                    ("scheduled execution", getattr(md, "scheduledExecution", None)),
                )
                if interface is not None
            ]
            raise ConfigError(
                f"FMU {self.path.name} does not support co-simulation, which cosim runs; it "
                f"supports only {' and '.join(others) or 'no interface'}"
            )
        _check_platform(self.path, reading)
        _refuse_unsupported(self.path, md)
        self.model_description = md
        self.capabilities = frozenset(  # from the model description's capability flags
            {Capability.UNIT_DEFINITIONS, Capability.WRITE_LOG}
            | ({Capability.STATE} if md.coSimulation.canGetAndSetFMUstate else set())
        )
        self._foreign = reading.annotation is None  # another tool's FMU
        self._block_class = _annotated_block_class(reading.annotation)
        self.metric_variables: tuple[str, ...] = getattr(self._block_class, "metric_variables", ())
        self.role: str | None = getattr(self._block_class, "role", None)  # or the scenario's
        self.parameter_sets: Mapping[str, Mapping[str, float | str]] = getattr(
            self._block_class, "parameter_sets", {}
        )
        self.fmi_version = md.fmiMajorVersion
        if self.fmi_version not in (2, 3):
            raise ConfigError(
                f"FMU {self.path.name}: FMI {md.fmiVersion} is not supported (2.0 or 3.0)"
            )
        self.name: str = name or md.modelName
        self.batch_shape: tuple[int, ...] = ()
        self.constant_inputs: dict[str, Any] = {}  # a scenario's constants (cosim.scenario)
        self.time: float = (
            float(md.defaultExperiment.startTime)
            if md.defaultExperiment and md.defaultExperiment.startTime is not None
            else 0.0
        )

        accessors = _ACCESSORS[self.fmi_version]
        self._mv = {
            v.name: v
            for v in md.modelVariables
            if v.causality in CAUSALITIES
            and v.type in accessors
            and not (v.causality == "parameter" and v.type in _TEXT_TYPES)
        }
        inputs = [n for n, v in self._mv.items() if v.causality == "input"]
        deps = {u.variable.name: u.dependencies for u in md.outputs}
        self._vars: dict[str, Variable] = {}
        foreign = self._foreign
        self._starts: dict[str, Any] = {}  # start values of their own type (exact integers)
        for n, v in self._mv.items():
            depends_on: tuple[str, ...] = ()
            if v.causality == "output":
                listed = deps.get(n)
                # no dependency information: the output depends on all inputs (FMI 2.0 / 3.0
                # ModelStructure)
                depends_on = (
                    tuple(inputs)
                    if listed is None
                    else tuple(
                        d.name
                        for d in listed
                        if d.name in self._mv and self._mv[d.name].causality == "input"
                    )
                )
            variability = v.variability or ("continuous" if v.type in _FLOAT_TYPES else "discrete")
            self._starts[n] = _start(v)
            start = self._starts[n]
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or "1"
            declared = self._declared(n)
            exact = _kind(v.type) != "float"  # integers and text never diverge: no limit
            exact_text = v.type in _TEXT_TYPES
            self._vars[n] = Variable(
                n,
                v.causality,
                unit,
                # text has no float start: NaN says "has one" (the FMU's own, in .inputs)
                None if start is None else math.nan if exact_text else float(start),
                v.description or "",
                variability,
                depends_on,
                math.inf if exact else getattr(declared, "limit", None),
                # another tool's input with a start value need not be connected: FMI's default
                getattr(declared, "optional", start is not None and foreign),
                getattr(declared, "source", None),  # a parameter's provenance, from its class
            )

        self._strings = {
            v.name: v
            for v in md.modelVariables
            if v.causality == "parameter" and v.type == "String" and not v.dimensions
        }
        self.text_parameters: dict[str, str] = {
            n: v.description or "" for n, v in self._strings.items()
        }
        self.text: dict[str, str] = {n: v.start or "" for n, v in self._strings.items()}

        # every other scalar the FMU can be asked for: recordable by name, never connected
        self._observed = {
            v.name: v
            for v in md.modelVariables
            if v.causality in _OBSERVABLE and v.type in accessors and not v.dimensions
        }
        self._readable = {**self._mv, **self._observed}
        self._output_names = self.names("output")
        self.unit_definitions = units.fmi_definitions(md, self.path.name)  # connections' units
        self.exact: dict[str, str] = {  # the variables not held as float64: their kind
            n: _kind(v.type) for n, v in self._readable.items() if _kind(v.type) != "float"
        }
        if foreign:  # another tool's FMU: what a run shows by default
            locals_ = [n for n, v in self._observed.items() if v.causality == "local"]
            self.metric_variables = tuple(self.names("output") or locals_)

        self._params: dict[str, Any] = {}  # set before initialize(), of their own type
        self._inputs: dict[str, Any] = {}
        self._fmu: Any = None  # FMPy's FMU2Slave / FMU3Slave once initialized
        self._plan: SteppingPlan | None = None  # its direct FMI calls, while it lives
        self._extracted: archive.Lease | None = None  # its folder, while it is loaded
        self._generation = 0
        self._snapshots: weakref.WeakSet[_Snapshot] = weakref.WeakSet()
        self._log: deque[tuple[int, str]] = deque(maxlen=20)  # (FMI status, message)
        self._errors_logged = 0  # messages of status error or fatal, since loading
        self._log_file: IO[str] | None = None  # every message, with ``logging``
        self._log_path = ""  # the file's
        self._callbacks: object = None

    # -- life cycle --------------------------------------------------------
    def initialize(self, t0: float = 0.0) -> None:
        """Instantiate, write the parameters and inputs set so far, enter and exit
        initialization mode."""
        if self._fmu is not None:
            self.terminate()
        self.time = float(t0)
        md = self.model_description
        self._extracted = archive.lease(self.path)
        try:
            fmu = archive.slave_class(self.fmi_version)(
                guid=md.guid,
                unzipDirectory=self._extracted.folder,
                instanceName=self.name,
                modelIdentifier=md.coSimulation.modelIdentifier,
            )
        except Exception as exc:
            self._cleanup()
            raise ConfigError(
                f"FMU {self.name!r} ({self.path.name}): cannot load its binary: {exc}"
            ) from exc
        self._log.clear()
        self._open_log_file()
        try:
            # cosim's own FMUs log only errors, which pythonfmu's FMI 2.0 runtime forwards
            # only with loggingOn; another tool's FMU may log every step (off unless asked)
            logging_on = self.logging or not self._foreign
            if self.fmi_version == 3:
                fmu.instantiate(loggingOn=logging_on, logMessage=_fmi3_logger(self))
            else:
                fmu.instantiate(callbacks=self._callbacks_2(), loggingOn=logging_on)
        except Exception as exc:
            try:
                fmu.freeLibrary()
            except Exception:
                pass
            self._cleanup()
            raise ConfigError(
                f"FMU {self.name!r} ({self.path.name}) cannot be instantiated: "
                f"{exc}{self._log_text()}"
            ) from exc
        self._fmu = fmu
        self._plan = SteppingPlan(self, fmu)
        self._generation += 1
        try:
            if self.fmi_version == 2:
                fmu.setupExperiment(tolerance=self._tolerance(), startTime=self.time)
            self._write({**self._params, **self._inputs}, "set start values")
            if self.text:
                self._write_text(list(self.text), "set start values")
            if self.fmi_version == 3:
                fmu.enterInitializationMode(tolerance=self._tolerance(), startTime=self.time)
            else:
                fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        except Exception as exc:
            self._release(terminate=False)  # after an error FMI allows only fmiFreeInstance
            raise ConfigError(
                f"FMU {self.name!r} ({self.path.name}) failed to initialize at t={self.time}: "
                f"{exc}{self._log_text()}"
            ) from exc

    def _tolerance(self) -> float | None:
        """The relative tolerance of the FMU's DefaultExperiment, for its own solver (as
        FMPy and other importers pass it); None if it gives none."""
        default = self.model_description.defaultExperiment
        return None if default is None or default.tolerance is None else float(default.tolerance)

    def terminate(self) -> None:
        """Terminate and free the instance (idempotent); the block can be initialized again."""
        self._release(terminate=True)

    def _release(self, terminate: bool) -> None:
        if self._fmu is not None:
            for snapshot in list(self._snapshots):
                snapshot.free()  # while the instance is alive
            fmu, self._fmu, self._plan = self._fmu, None, None
            for call in (fmu.terminate, fmu.freeInstance) if terminate else (fmu.freeInstance,):
                try:
                    call()
                except Exception:  # e.g. fmiTerminate refused after a failed step; free it anyway
                    pass
        self._cleanup()

    def __del__(self) -> None:
        try:
            self.terminate()
            self._close_log_file()
        except Exception:
            pass

    def __repr__(self) -> str:
        version = self.model_description.fmiVersion
        return f"FMUBlock({str(self.path)!r}, name={self.name!r}, FMI {version})"

    def _cleanup(self) -> None:
        if self._extracted is not None:
            extracted, self._extracted = self._extracted, None
            archive.give_back(extracted)  # the library is unloaded: the next instance's


def load_fmu(path: str | os.PathLike[str], name: str | None = None) -> FMUBlock:
    """Load a co-simulation FMU as a block named ``name`` (default: its modelName)."""
    return FMUBlock(path, name)
