"""NMEA 0183 logs (pynmea2): RMC, GGA and VTG sentences.

Rules:

* one epoch per UTC time of fix; ``$--RMC`` gives date, time, position and
  speed over ground (knots, 1 kn = 1852/3600 m/s) and is used only with status
  ``A`` (valid); ``$--GGA`` gives time and position when its fix quality is
  1-5; ``$--VTG`` (no time) gives the speed of the latest epoch that has none
  (km/h field, else knots);
* GGA-only epochs take the date of the latest RMC (of the first one when none
  came before; 1970-01-01 when the file has no RMC), a time of day that falls
  by more than 12 h rolls over to the next day;
* proprietary and other sentences, lines that are not sentences, sentences
  that do not parse and those with a wrong checksum are skipped and counted;
  NUL bytes (receiver restarts) and mixed line endings are tolerated.
"""

from __future__ import annotations

import datetime as dt

import numpy as np

from ..errors import ConfigError
from .trace import KMH_M_S, KNOT_M_S, RawTrace, make_trace, seconds_since_start

EPOCH_DATE = dt.date(1970, 1, 1)


def read(path, text: str) -> RawTrace:
    counts = dict.fromkeys(("bad_checksum", "unparsed", "no_fix", "other_sentences", "not_nmea"), 0)
    epochs: dict[dt.time, dict] = {}
    for line in text.splitlines():
        message = _parse(line.strip(), counts)
        try:
            if message is not None:
                _collect(message, epochs, counts)
        except (ValueError, TypeError, AttributeError):  # a field that does not convert
            counts["unparsed"] += 1
    if not epochs:
        raise ConfigError(f"{path}: no usable time: no valid RMC or GGA fix in the NMEA log")
    time_s, start = seconds_since_start(_datetimes(epochs))
    rows = list(epochs.values())
    return make_trace(
        path,
        "nmea",
        time_s,
        [r.get("lat", np.nan) for r in rows],
        [r.get("lon", np.nan) for r in rows],
        [r.get("speed", np.nan) for r in rows],
        start,
        counts,
    )


def _parse(line: str, counts: dict):
    if not line:
        return None
    if not line.startswith(("$", "!")):
        counts["not_nmea"] += 1
        return None
    import pynmea2  # here: every run imports the readers, few read an NMEA log (~6-13 ms)

    try:
        return pynmea2.parse(line)
    except pynmea2.ChecksumError:
        counts["bad_checksum"] += 1
    except (pynmea2.ParseError, ValueError, AttributeError):
        counts["unparsed"] += 1
    return None


def _collect(message, epochs: dict, counts: dict):
    kind = getattr(message, "sentence_type", "")
    if kind == "RMC":
        if message.status != "A" or message.timestamp is None or message.datestamp is None:
            counts["no_fix"] += 1
            return
        speed = message.spd_over_grnd
        epochs.setdefault(message.timestamp, {}).update(
            date=message.datestamp,
            speed=np.nan if speed is None else speed * KNOT_M_S,
            **_position(message),
        )
    elif kind == "GGA":
        if not message.is_valid or message.timestamp is None:
            counts["no_fix"] += 1
            return
        epoch = epochs.setdefault(message.timestamp, {})
        for key, value in _position(message).items():
            epoch.setdefault(key, value)
    elif kind == "VTG" and epochs:
        epoch = epochs[next(reversed(epochs))]
        if np.isnan(epoch.get("speed", np.nan)):
            epoch["speed"] = _vtg_speed(message)
    else:
        counts["other_sentences"] += 1


def _vtg_speed(message) -> float:
    if message.spd_over_grnd_kmph is not None:
        return float(message.spd_over_grnd_kmph) * KMH_M_S
    if message.spd_over_grnd_kts is not None:
        return float(message.spd_over_grnd_kts) * KNOT_M_S
    return np.nan


def _position(message) -> dict:
    if not (message.lat and message.lon):
        return {}
    return {"lat": message.latitude, "lon": message.longitude}


def _seconds(time_of_day: dt.time) -> float:
    return (
        time_of_day.hour * 3600
        + time_of_day.minute * 60
        + time_of_day.second
        + time_of_day.microsecond / 1e6
    )


def _datetimes(epochs: dict) -> list[dt.datetime]:
    """Absolute UTC times of the epochs (keys: times of day, in file order)."""
    dates = [e.get("date") for e in epochs.values()]
    date = next((d for d in dates if d is not None), EPOCH_DATE)
    out, last = [], None
    for time_of_day, own in zip(epochs, dates):
        if own is not None:
            date = own
        elif last is not None and _seconds(time_of_day) < _seconds(last) - 43200:
            date += dt.timedelta(days=1)
        out.append(dt.datetime.combine(date, time_of_day.replace(tzinfo=None), tzinfo=dt.UTC))
        last = time_of_day
    return out
