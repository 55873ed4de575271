"""Export blocks as standard FMUs (see :mod:`cosim.export.fmu`).

``COMPONENTS`` (name -> Block subclass, the blocks ``tpms-cosim export-fmu --all``
exports) is resolved lazily so that importing this package, as every FMU's
slave does, imports no component.
"""

from .fmu import DEFAULT_EXPERIMENT, BlockSlave, build_fmu, si_unit

__all__ = ["COMPONENTS", "DEFAULT_EXPERIMENT", "BlockSlave", "build_fmu", "si_unit"]


def __getattr__(name):
    if name == "COMPONENTS":
        from . import fmu

        return fmu.COMPONENTS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
