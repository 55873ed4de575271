"""Standard driving cycles shipped with the package (``cosim/data/cycles``).

Each file is CSV ``time_s,speed_kmh`` at 1 s, as documented with its source
(UN GTR No. 15 / EU 2017/1151 for WLTC, UNECE R83 for NEDC, US EPA 40 CFR 86
for FTP-75, UDDS, US06, HWFET, INRETS for Artemis CADC) in the SOURCES.md
beside the files.  A cycle is selected by its file name without ``.csv``.
"""

from __future__ import annotations

import importlib.resources
import io

import pandas as pd

from ..errors import ConfigError
from .trace import KMH_M_S, RawTrace, make_trace

PACKAGE = "cosim.data.cycles"
HEADER = ["time_s", "speed_kmh"]


def names() -> list[str]:
    """Names of the shipped cycles."""
    files = importlib.resources.files(PACKAGE).iterdir()
    return sorted(f.name[:-4] for f in files if f.name.endswith(".csv"))


def read(name: str) -> RawTrace:
    """The cycle ``name`` as a trace (speed only, no positions)."""
    if name not in names():
        raise ConfigError(f"no standard cycle named {name!r}; cycles: {', '.join(names())}")
    text = (importlib.resources.files(PACKAGE) / f"{name}.csv").read_text()
    frame = pd.read_csv(io.StringIO(text))
    if list(frame.columns) != HEADER:
        raise ConfigError(f"cycle {name}: header {list(frame.columns)} is not {HEADER}")
    return make_trace(
        f"cycle {name}",
        "cycle",
        frame["time_s"].to_numpy(float),
        speed=frame["speed_kmh"].to_numpy(float) * KMH_M_S,
    )
