"""GPX 1.0 / 1.1 tracks (gpxpy), with or without speed.

Rules: every track point of every track segment, in file order (the points
of routes when the file has no track); time from ``<time>`` (UTC unless the
timestamp carries a zone); speed [m/s, as the GPX schema defines it] from
GPX 1.0 ``<speed>`` or, in GPX 1.1, from any extension element named
``speed`` (Garmin TrackPointExtension v2 and similar).  A file that is not
well-formed GPX (for example truncated) is a ConfigError.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .trace import RawTrace, make_trace, seconds_since_start, to_float


def read(path, text: str) -> RawTrace:
    import gpxpy  # here: every run imports the readers, few read a GPX file (~20 ms)
    import gpxpy.gpx

    try:
        gpx = gpxpy.parse(text)
    except gpxpy.gpx.GPXException as exc:
        raise ConfigError(f"{path}: not a well-formed GPX file (truncated?): {exc}") from None
    points = [p for trk in gpx.tracks for seg in trk.segments for p in seg.points] or [
        p for route in gpx.routes for p in route.points
    ]
    if not points:
        raise ConfigError(f"{path}: GPX file without track or route points")
    time_s, start = seconds_since_start([p.time for p in points])
    return make_trace(
        path,
        "gpx",
        time_s,
        [p.latitude for p in points],
        [p.longitude for p in points],
        [point_speed(p) for p in points],
        start,
    )


def point_speed(point) -> float:
    """Recorded speed of a point [m/s], NaN if it has none."""
    if point.speed is not None:
        return float(point.speed)
    for ext in point.extensions:
        for element in ext.iter():
            if element.tag.rpartition("}")[2].lower() == "speed":
                return to_float(element.text)
    return np.nan
