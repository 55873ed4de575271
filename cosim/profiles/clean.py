"""Cleaning a raw trace into a uniform speed profile: a pandas pipeline with a report.

The rules, in the order they run (thresholds are :class:`CleanParams` fields):

1. ``invalid_positions``: latitudes outside [-90, 90], longitudes outside
   [-180, 180] and (0, 0) fixes become missing;
   ``nan_removed``: samples without a finite time, or without the value the
   speed comes from (rule 4), are dropped.
2. ``out_of_order``: samples whose time is earlier than the one before are
   counted and the trace is sorted by time (stable).
3. ``duplicates_merged``: samples with equal times are merged into one
   (mean of each column).
4. Speed source: the recorded speed when at least ``min_recorded_fraction``
   of the samples have one (time is then counted from the first sample
   that has the value the speed comes from) and, if the trace has positions, its integral
   differs from the positions' length by at most ``max_recorded_mismatch``
   (relative); otherwise speed is derived from positions: the WGS84 geodesic
   length of each segment over its duration, placed at the segment's midpoint
   (for rules 5 and 6; the segments themselves carry the distance).
   ``stale_positions_merged``: a run of repeated positions entered with a
   deceleration above ``max_accel_m_s2`` is a receiver that froze (tunnel,
   lost fix): the run and the segment that ends it (the catch-up jump) are
   merged into one segment, so the distance is spread over the frozen time.
5. A trace whose median moving speed (above ``stop_speed_kmh``) is above
   ``max_speed_kmh`` is refused: not a car's, or read in a wrong unit.
   ``jumps_rejected``: a speed sample above ``max_speed_kmh``, or differing
   from the last accepted sample by more than ``max_accel_m_s2`` times the time
   between them, is rejected: a recorded sample is dropped (its neighbours are
   interpolated across it), a segment takes the speed interpolated between the
   accepted segments around it.
6. Gaps are steps between samples (for positions: segments, after rule 4)
   longer than ``gap_s``.
   ``gaps_interpolated``: gaps up to ``max_interp_gap_s`` are bridged by linear
   interpolation (for a derived speed: the segment's mean speed);
   ``gaps_at_rest``: longer gaps are the vehicle at rest: a recorded speed
   falls to zero ``stop_ramp_s`` after the gap starts (at most a third of the
   gap) and rises from zero as long before it ends; a segment's speed is zero.
7. Resampling on t = 0, 1/f, ... (f = ``resample_hz``; the last point at or
   before the trace's end): a recorded speed by linear interpolation; a
   derived speed as the mean over each cell [t - 1/2f, t + 1/2f] (cut at the
   ends) of the piecewise-constant segment speeds, i.e. the distance
   travelled in the cell over its length, so that the trapezoidal distance of
   the resampled speed equals the segments' total length.
8. Smoothing: a Butterworth low-pass of order ``smooth_order`` at
   ``smooth_hz`` applied forward and backward (scipy.signal.sosfiltfilt): zero
   phase, so zero delay, and |H|^2 of the Butterworth (-6 dB at the cutoff);
   ``smooth_hz = None`` leaves the speed as it is (standard cycles).
9. ``negative_clipped``: negative speeds (recorded, or filter undershoot
   near stops) are set to zero; those below -1e-6 m/s are counted (float
   round-off of a filtered zero is not a defect).

Statistics of the cleaned profile: duration t_end - t_0, distance by the
trapezoidal rule, max speed, and stops: runs of samples below
``stop_speed_kmh``, each sample counting 1/f s, lasting at least
``min_stop_s`` (their number and total time).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from ..errors import ConfigError
from .trace import KMH_M_S, RawTrace, geodesic_m

NEGLIGIBLE_M_S = 1e-6  # |speed| below this is round-off, not a negative speed


@dataclass(frozen=True)
class CleanParams:
    """Thresholds of the cleaning rules (SI except where the name says km/h)."""

    resample_hz: float = 1.0
    max_speed_kmh: float = 250.0  # above any road car's speed on a public road
    max_accel_m_s2: float = 10.0  # ~1 g: tyre grip limit (friction coefficient ~1)
    gap_s: float = 3.0
    max_interp_gap_s: float = 60.0
    stop_ramp_s: float = 5.0
    smooth_hz: float | None = 0.2
    smooth_order: int = 2
    stop_speed_kmh: float = 1.0
    min_stop_s: float = 2.0
    min_recorded_fraction: float = 0.9
    max_recorded_mismatch: float = 0.2

    def __post_init__(self):
        positive = (
            "resample_hz",
            "max_speed_kmh",
            "max_accel_m_s2",
            "gap_s",
            "max_interp_gap_s",
            "stop_speed_kmh",
            "min_stop_s",
            "max_recorded_mismatch",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(
                    f"cleaning parameter {name} must be > 0, got {getattr(self, name)}"
                )
        if self.smooth_hz is not None and not 0 < self.smooth_hz < self.resample_hz / 2:
            raise ConfigError(
                f"cleaning parameter smooth_hz must be in (0, resample_hz/2), got {self.smooth_hz}"
            )


@dataclass
class Profile:
    """A cleaned, uniformly sampled speed profile and the report of its cleaning."""

    source: str
    time_s: np.ndarray
    speed_m_s: np.ndarray
    raw_time_s: np.ndarray  # speed samples before any rule but 1-3, for plots
    raw_speed_m_s: np.ndarray
    report: dict = field(default_factory=dict)


def clean(trace: RawTrace, params: CleanParams = CleanParams()) -> Profile:
    """Run the cleaning rules (module docstring) on ``trace``."""
    counts = dict.fromkeys(
        (
            "invalid_positions",
            "nan_removed",
            "out_of_order",
            "duplicates_merged",
            "stale_positions_merged",
            "jumps_rejected",
            "gaps_interpolated",
            "gaps_at_rest",
            "negative_clipped",
        ),
        0,
    )
    frame = (
        trace.frame.pipe(drop_invalid_positions, counts)
        .pipe(sort_by_time, counts)
        .pipe(merge_duplicates, counts)
    )
    source = speed_source(frame, params)
    frame = drop_missing(frame, source, counts)
    _require_samples(trace, frame)
    offset_s = float(frame["time_s"].iloc[0])
    frame = frame.assign(time_s=frame["time_s"] - offset_s)
    if source == "positions":
        raw = segment_speeds(frame)
        _require_car_speeds(trace, raw, params)
        uniform = segments_speed(frame, params, counts)
    else:
        raw = frame[["time_s", "speed_m_s"]].reset_index(drop=True)
        _require_car_speeds(trace, raw, params)
        uniform = recorded_speed(raw, params, counts, trace.source)
    uniform = uniform.pipe(smooth, params).pipe(clip_negative, counts)
    report = {
        "source": trace.source,
        "kind": trace.kind,
        "speed_source": source,
        "start_utc": _shifted_start(trace, offset_s),
        "raw_samples": len(trace.frame),
        **statistics(uniform, params),
        "cleaning": counts,
        "reader": trace.counts,
        "notes": trace.notes,
        "smoothing": _smoothing_note(params),
        "parameters": asdict(params),
    }
    return Profile(
        trace.source,
        uniform["time_s"].to_numpy(),
        uniform["speed_m_s"].to_numpy(),
        raw["time_s"].to_numpy(),
        raw["speed_m_s"].to_numpy(),
        report,
    )


def recorded_speed(
    samples: pd.DataFrame, params: CleanParams, counts: dict, source: str
) -> pd.DataFrame:
    """Rules 5-7 on recorded speed samples."""
    end_s = float(samples["time_s"].iloc[-1])
    accepted = samples[~jumps(samples, params)]
    counts["jumps_rejected"] += len(samples) - len(accepted)
    if len(accepted) < 2:
        raise ConfigError(
            f"{source}: no usable speed: every speed sample is above "
            f"{params.max_speed_kmh} km/h or implies an impossible acceleration"
        )
    accepted = rest_in_long_gaps(accepted, samples["time_s"], params, counts)
    grid = uniform_grid(end_s, params.resample_hz)
    return pd.DataFrame(
        {"time_s": grid, "speed_m_s": np.interp(grid, accepted["time_s"], accepted["speed_m_s"])}
    )


def segments_speed(frame: pd.DataFrame, params: CleanParams, counts: dict) -> pd.DataFrame:
    """Rules 4-7 on positions: segments, frozen runs merged, jumps and long gaps, cell means."""
    t = frame["time_s"].to_numpy()
    starts, ends, lengths, merged = _merge_stale(t, _segment_lengths(frame), params.max_accel_m_s2)
    counts["stale_positions_merged"] += merged
    durations, mid = ends - starts, (starts + ends) / 2
    speed = lengths / durations
    rejected = jumps(pd.DataFrame({"time_s": mid, "speed_m_s": speed}), params)
    counts["jumps_rejected"] += int(rejected.sum())
    if rejected.all():
        raise ConfigError(
            f"no usable speed: every segment is faster than {params.max_speed_kmh} km/h "
            f"or implies an impossible acceleration"
        )
    speed[rejected] = np.interp(mid[rejected], mid[~rejected], speed[~rejected])
    gaps, long = durations > params.gap_s, durations > params.max_interp_gap_s
    counts["gaps_interpolated"] += int((gaps & ~long).sum())
    counts["gaps_at_rest"] += int(long.sum())
    speed[long] = 0.0
    distance = np.concatenate([[0.0], np.cumsum(speed * durations)])
    grid, bounds = uniform_grid(t[-1], params.resample_hz), np.append(starts, ends[-1])
    half = 0.5 / params.resample_hz
    lo, hi = np.clip(grid - half, 0, t[-1]), np.clip(grid + half, 0, t[-1])
    cell_m = np.interp(hi, bounds, distance) - np.interp(lo, bounds, distance)
    return pd.DataFrame({"time_s": grid, "speed_m_s": cell_m / (hi - lo)})


# -- rules 1-3 ------------------------------------------------------------------------


def drop_invalid_positions(frame: pd.DataFrame, counts: dict) -> pd.DataFrame:
    lat, lon = frame["lat_deg"], frame["lon_deg"]
    bad = (
        lat.notna()
        & lon.notna()
        & ((lat.abs() > 90) | (lon.abs() > 180) | ((lat == 0) & (lon == 0)))
    )
    counts["invalid_positions"] += int(bad.sum())
    speed = frame["speed_m_s"].where(np.isfinite(frame["speed_m_s"]))
    frame = frame.assign(lat_deg=lat.mask(bad), lon_deg=lon.mask(bad), speed_m_s=speed)
    keep = np.isfinite(frame["time_s"])
    counts["nan_removed"] += int((~keep).sum())
    return frame[keep]


def sort_by_time(frame: pd.DataFrame, counts: dict) -> pd.DataFrame:
    counts["out_of_order"] += int((frame["time_s"].diff() < 0).sum())
    return frame.sort_values("time_s", kind="stable")


def merge_duplicates(frame: pd.DataFrame, counts: dict) -> pd.DataFrame:
    merged = frame.groupby("time_s", as_index=False, sort=True).mean()
    counts["duplicates_merged"] += len(frame) - len(merged)
    return merged


# -- rule 4: where the speed comes from --------------------------------------------------


def speed_source(frame: pd.DataFrame, params: CleanParams) -> str:
    """``'recorded'`` or ``'positions'`` (rule 4)."""
    has_positions = frame[["lat_deg", "lon_deg"]].notna().all(axis=1).sum() >= 2
    recorded = frame["speed_m_s"].notna()
    if recorded.sum() < 2 or recorded.mean() < params.min_recorded_fraction:
        return "positions" if has_positions else "recorded"
    if not has_positions:
        return "recorded"
    with_speed = frame[recorded]
    recorded_m = np.trapezoid(with_speed["speed_m_s"], with_speed["time_s"])
    length_m = float(np.nansum(_segment_lengths(frame)))
    mismatch = abs(recorded_m - length_m) / max(length_m, 1.0)
    return "recorded" if mismatch <= params.max_recorded_mismatch else "positions"


def drop_missing(frame: pd.DataFrame, source: str, counts: dict) -> pd.DataFrame:
    needed = ["lat_deg", "lon_deg"] if source == "positions" else ["speed_m_s"]
    keep = frame[needed].notna().all(axis=1)
    counts["nan_removed"] += int((~keep).sum())
    return frame[keep].reset_index(drop=True)


def _require_samples(trace: RawTrace, frame: pd.DataFrame):
    if len(frame) < 2 or frame["time_s"].iloc[-1] <= frame["time_s"].iloc[0]:
        raise ConfigError(
            f"{trace.source}: fewer than 2 distinct timed samples with a speed or position"
        )


def _require_car_speeds(trace: RawTrace, raw: pd.DataFrame, params: CleanParams):
    """Refuse a trace whose typical moving speed is beyond ``max_speed_kmh``: rule 5 drops
    a few such samples as jumps, but when most are, the file is not a car's or its speed
    unit or time unit is wrong, and cleaning would make up a drive."""
    speed = raw["speed_m_s"].to_numpy(dtype=float)
    moving = speed[np.isfinite(speed) & (speed > params.stop_speed_kmh * KMH_M_S)]
    typical_kmh = float(np.median(moving)) / KMH_M_S if moving.size else 0.0
    if typical_kmh > params.max_speed_kmh:
        raise ConfigError(
            f"{trace.source}: median moving speed {typical_kmh:.4g} km/h is beyond what a car "
            f"does (max_speed_kmh = {params.max_speed_kmh:g}); check the speed unit "
            "(speed_unit) or the time unit, or raise max_speed_kmh with --clean"
        )


def _segment_lengths(frame: pd.DataFrame) -> np.ndarray:
    lat, lon = frame["lat_deg"].to_numpy(), frame["lon_deg"].to_numpy()
    return geodesic_m(lat[:-1], lon[:-1], lat[1:], lon[1:])


def segment_speeds(frame: pd.DataFrame) -> pd.DataFrame:
    """Each segment's length over duration, at its midpoint: speed from positions, unfiltered."""
    t = frame["time_s"].to_numpy()
    return pd.DataFrame(
        {"time_s": (t[:-1] + t[1:]) / 2, "speed_m_s": _segment_lengths(frame) / np.diff(t)}
    )


def _merge_stale(t, length, max_accel):
    """Segments (starts, ends, lengths, number of segments merged away)."""
    starts, ends, lengths, merged, i, n = [], [], [], 0, 0, len(length)
    while i < n:
        j = i
        if (
            length[i] == 0
            and lengths
            and _impossible_stop(starts[-1], ends[-1], lengths[-1], t[i + 1], max_accel)
        ):
            while j < n - 1 and length[j] == 0:
                j += 1
            merged += j - i
        starts.append(t[i])
        ends.append(t[j + 1])
        lengths.append(float(length[i : j + 1].sum()))
        i = j + 1
    return np.array(starts), np.array(ends), np.array(lengths), merged


def _impossible_stop(start, end, length, next_end, max_accel) -> bool:
    """Would stopping dead after the segment [start, end] need more than max_accel?"""
    return length / (end - start) > max_accel * (next_end - start) / 2


# -- rules 5-9 ------------------------------------------------------------------------


def jumps(samples: pd.DataFrame, params: CleanParams) -> np.ndarray:
    """Mask of the samples rule 5 rejects (sequential: each is compared with the last accepted)."""
    t, v = samples["time_s"].to_numpy(), samples["speed_m_s"].to_numpy()
    a_max = params.max_accel_m_s2
    rejected = ~(v <= params.max_speed_kmh * KMH_M_S)
    accepted = np.flatnonzero(~rejected)
    last = accepted[0] if len(accepted) else 0
    for i in accepted[1:]:
        if abs(v[i] - v[last]) > a_max * (t[i] - t[last]):
            rejected[i] = True
        else:
            last = i
    return rejected


def rest_in_long_gaps(
    samples: pd.DataFrame, sample_times: pd.Series, params: CleanParams, counts: dict
) -> pd.DataFrame:
    t = sample_times.to_numpy()
    steps = np.diff(t)
    gaps = steps > params.gap_s
    long = steps > params.max_interp_gap_s
    counts["gaps_interpolated"] += int((gaps & ~long).sum())
    counts["gaps_at_rest"] += int(long.sum())
    for a, b in zip(t[:-1][long], t[1:][long]):
        ramp = min(params.stop_ramp_s, (b - a) / 3)
        inside = (samples["time_s"] > a) & (samples["time_s"] < b)
        rest = pd.DataFrame({"time_s": [a + ramp, b - ramp], "speed_m_s": [0.0, 0.0]})
        samples = pd.concat([samples[~inside], rest]).sort_values("time_s", kind="stable")
    return samples.reset_index(drop=True)


def uniform_grid(end_s: float, rate_hz: float) -> np.ndarray:
    """t = 0, 1/f, ... up to the last point at or before ``end_s``."""
    return np.arange(int(np.floor(end_s * rate_hz + 1e-9)) + 1) / rate_hz


def smooth(uniform: pd.DataFrame, params: CleanParams) -> pd.DataFrame:
    if params.smooth_hz is None or len(uniform) < 3:
        return uniform
    import scipy.signal  # here, not at the top: half a second of import that a run rarely needs

    sos = scipy.signal.butter(
        params.smooth_order, params.smooth_hz, fs=params.resample_hz, output="sos"
    )
    padlen = min(len(uniform) - 1, 3 * (2 * len(sos) + 1))
    return uniform.assign(
        speed_m_s=scipy.signal.sosfiltfilt(sos, uniform["speed_m_s"].to_numpy(), padlen=padlen)
    )


def clip_negative(uniform: pd.DataFrame, counts: dict) -> pd.DataFrame:
    counts["negative_clipped"] += int((uniform["speed_m_s"] < -NEGLIGIBLE_M_S).sum())
    return uniform.assign(speed_m_s=uniform["speed_m_s"].clip(lower=0.0))


# -- report ------------------------------------------------------------------------------


def statistics(uniform: pd.DataFrame, params: CleanParams) -> dict:
    t, v = uniform["time_s"].to_numpy(), uniform["speed_m_s"].to_numpy()
    runs = stop_runs(v < params.stop_speed_kmh * KMH_M_S) / params.resample_hz
    stops = runs[runs >= params.min_stop_s]
    return {
        "duration_s": float(t[-1] - t[0]),
        "distance_km": float(np.trapezoid(v, t)) / 1000.0,
        "max_speed_kmh": float(v.max()) / KMH_M_S,
        "stops": int(len(stops)),
        "time_stopped_s": float(stops.sum()),
    }


def stop_runs(stopped: np.ndarray) -> np.ndarray:
    """Lengths (in samples) of the runs of True in a boolean array."""
    edges = np.diff(np.concatenate([[0], stopped.astype(np.int8), [0]]))
    return (np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).astype(float)


def _smoothing_note(params: CleanParams) -> dict:
    if params.smooth_hz is None:
        return {"filter": "none", "delay_s": 0.0}
    return {
        "filter": f"Butterworth order {params.smooth_order}, forward-backward (zero phase)",
        "cutoff_hz": params.smooth_hz,
        "delay_s": 0.0,
    }


def _shifted_start(trace: RawTrace, offset_s: float) -> str | None:
    """ISO UTC time of the profile's t = 0."""
    if trace.start_utc is None:
        return None
    return (pd.Timestamp(trace.start_utc) + pd.Timedelta(seconds=offset_s)).isoformat()
