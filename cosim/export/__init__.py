"""Export blocks as standard FMUs (see :mod:`cosim.export.fmu`)."""
from .fmu import COMPONENTS, BlockSlave, build_fmu, si_unit

__all__ = ["COMPONENTS", "BlockSlave", "build_fmu", "si_unit"]
