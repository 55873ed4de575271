"""Calibration of a scenario's parameters against bench measurements.

* :mod:`.data`: the shipped measurements (thesis Tables 3.5 and 3.8) and how each row is
  reproduced by the model (which parameters it sets, which metric it compares);
* :mod:`.fit`: the regime-aware least-squares fit over a batch of compiled runs (one table,
  or several jointly), its confidence intervals and residuals.

The conventions (angles, drive direction, what ΔV and the RMS voltage are) are in
``docs/calibration.md``.
"""

from .data import BENCH_TABLES, BenchTable, bench_table
from .fit import Calibration, Dataset, FreeParameter, calibrate, calibrate_tables

__all__ = [
    "BENCH_TABLES",
    "BenchTable",
    "Calibration",
    "Dataset",
    "FreeParameter",
    "bench_table",
    "calibrate",
    "calibrate_tables",
]
