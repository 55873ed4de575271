"""Any FMI 2.0 / 3.0 co-simulation FMU seen by the master as a :class:`cosim.block.Block`.

:class:`FMUBlock` is a thin wrapper over FMPy (``read_model_description``,
``extract``, ``FMU2Slave`` / ``FMU3Slave``) with the block interface the master
uses: ``names``, ``variable``, ``output_dependencies``, ``ledger_names``,
``set_parameters``, ``set_inputs``, ``get_outputs``, ``initialize``,
``do_step``, ``get_state`` / ``set_state`` and ``terminate``.

* Variables are built from the modelDescription: causality (``parameter``,
  ``input`` and ``output`` are the block's; locals, calculated and structural
  parameters are :attr:`FMUBlock.observables`, recordable by name), variability,
  unit (``"1"`` when the FMU declares none; its unit definitions in
  ``unit_definitions`` for :mod:`cosim.units`), start and description; an output's
  ``depends_on`` comes from the ModelStructure, and an output without
  dependency information depends on *all* inputs, as the FMI standard says.
* Parameters and inputs set before :meth:`FMUBlock.initialize` are written
  between instantiation and initialization mode; the FMU keeps its own start
  values for everything else.  After initialization, inputs and tunable
  parameters go to the FMU at once, so direct-feedthrough outputs see them.
* Values keep their FMI type (:attr:`FMUBlock.exact`): float64 NumPy 0-d arrays
  for floats and Booleans (0.0 / 1.0), exact int64 / uint64 for integers, ``str``
  and ``bytes`` for String and Binary; an FMU instance is scalar
  (``batch_shape == ()``).  FMI 3.0 arrays and clocks are refused at load.
* Load-time checks: the binary for this platform, the modelDescription's
  validity (``validate=False`` runs an invalid one with an :class:`FMUWarning`).
* Logging is off unless ``logging=True`` (messages to :meth:`FMUBlock.write_log`).
* A legal request to terminate raises :class:`~cosim.errors.StopRequested`, which
  the master turns into a clean early end of the run.
* An FMU exported by :func:`cosim.export.fmu.build_fmu` names its block class
  in a tool annotation; when that class (in ``cosim``) is importable, the FMU
  records the class' ``metric_variables``, reports its ``metrics`` (pure
  functions of the recorded series) and knows its named ``parameter_sets``, so a
  run's summary and report are the same with the block in-process or as an FMU.
* A failed FMI call raises :class:`~cosim.errors.SimulationError` naming the
  FMU and the time, with the FMU's last log messages.
* Per step, FMPy only loads and instantiates: :class:`SteppingPlan` holds the instance's
  own ctypes calls (doStep, get / set with value-reference and value arrays made once),
  which ``do_step``, ``get_outputs`` and the master's loop for a system of FMUs alone
  (:mod:`cosim.master`) use.

One module per FMI concept, as FMPy names its own (``model_description``, ``logging``), each
citing the sections of the FMI 2.0 and 3.0 standards it follows:

* :mod:`~cosim.fmi.model_description`: the modelDescription, the FMU's binaries, cosim's
  tool annotation (:func:`platforms`, :func:`borrows_from`);
* :mod:`~cosim.fmi.datatypes`: FMI data types as cosim holds them;
* :mod:`~cosim.fmi.variables`: declarations and getting / setting variable values;
* :mod:`~cosim.fmi.stepping`: the communication step (:class:`SteppingPlan`);
* :mod:`~cosim.fmi.state`: the complete FMU state (snapshots, roll-back);
* :mod:`~cosim.fmi.logging`: log messages and their callbacks;
* :mod:`~cosim.fmi.status`: FMI return statuses;
* :mod:`~cosim.fmi.slave`: :class:`FMUBlock` itself, its life cycle, and :func:`load_fmu`;
* :mod:`~cosim.fmi.archive`: the FMU file read, extracted and its FMI functions prototyped
  once per process and content (instances of one FMU reuse them, run after run).

The FMU *writers* are :mod:`cosim.export`.
"""

from .model_description import ANNOTATION_TOOL, FMUWarning, borrows_from, platforms
from .slave import FMUBlock, load_fmu
from .stepping import SteppingPlan

__all__ = [
    "ANNOTATION_TOOL",
    "FMUBlock",
    "FMUWarning",
    "SteppingPlan",
    "borrows_from",
    "load_fmu",
    "platforms",
]
