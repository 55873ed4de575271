"""Driving profiles: readers, cleaning rules, standard cycles, the profile command, bad input.

Expected values are computed here from the raw files with the standard library
and numpy (own parsing, haversine distances on a sphere), never through the
pipeline; each cleaning rule is checked on a small synthetic trace with a known
defect.
"""

from __future__ import annotations

import csv
import datetime as dt
import functools
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import ConfigError
from cosim.profiles import CleanParams, clean, cycle_names, load_profile, read_trace
from cosim.profiles.trace import make_trace

DATA = Path(__file__).resolve().parents[1] / "data"
SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
CYCLES = Path(__file__).resolve().parents[2] / "cosim" / "data" / "cycles"
EARTH_M = 6371008.8  # mean Earth radius (IUGG) for the haversine check
EQUATOR_M = 6378137.0  # WGS84 semi-major axis: geodesic length along the equator = a * dlon
KMH = 3.6


# -- independent computations ------------------------------------------------------------


def haversine_m(lat1, lon1, lat2, lon2):
    p1, p2, dl = np.radians(lat1), np.radians(lat2), np.radians(np.asarray(lon2) - lon1)
    a = np.sin((p2 - p1) / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * EARTH_M * np.arcsin(np.sqrt(a))


def window_max_kmh(t, lat, lon, window_s=5.0):
    """Max mean speed over windows >= window_s of the raw path, leaving out windows
    with receiver artefacts: a repeated position, the catch-up step after it, a
    step above 250 km/h."""
    d = haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
    repeated = d == 0
    artefact = repeated | np.concatenate([[False], repeated[:-1]]) | (d / np.diff(t) > 250 / KMH)
    bad = np.concatenate([[0], np.cumsum(artefact)])
    path = np.concatenate([[0], np.cumsum(d)])
    best = 0.0
    for i in range(len(t)):
        j = int(np.searchsorted(t, t[i] + window_s))
        if j < len(t) and bad[j] == bad[i]:
            best = max(best, (path[j] - path[i]) / (t[j] - t[i]))
    return best * KMH


def nmea_rmc(path):
    """(t [s], lat, lon, speed [m/s]) of the valid RMC fixes, parsed by hand."""
    rows = []
    for line in path.read_bytes().replace(b"\0", b"").decode("ascii").splitlines():
        f = line.split(",")
        if f[0] == "$GPRMC" and f[2] == "A":
            stamp = dt.datetime.strptime(f[9] + f[1], "%d%m%y%H%M%S.%f")
            rows.append(
                (
                    stamp.timestamp(),
                    int(f[3][:2]) + float(f[3][2:]) / 60,
                    int(f[5][:3]) + float(f[5][3:]) / 60,
                    float(f[7]) * 1852 / 3600,
                )
            )
    t, lat, lon, v = np.array(rows).T
    return t - t[0], lat, lon, v


def json_points(path):
    items = json.loads(path.read_text())
    lon, lat = np.array([[float(x) for x in re.findall(r"[-\d.]+", p["point"])] for p in items]).T
    t = np.array(
        [dt.datetime.strptime(p["time"], "%Y-%m-%d %H:%M:%S%z").timestamp() for p in items]
    )
    return t - t[0], lat, lon


def gpx_points(path):
    pts = re.findall(
        r'<trkpt lat="([^"]+)" lon="([^"]+)">.*?<time>([^<]+)</time>', path.read_text()
    )
    t = np.array([dt.datetime.strptime(p[2], "%Y-%m-%dT%H:%M:%S%z").timestamp() for p in pts])
    return t - t[0], np.array([float(p[0]) for p in pts]), np.array([float(p[1]) for p in pts])


def expected_positions(t, lat, lon):
    return {
        "duration_s": t[-1],
        "distance_km": haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:]).sum() / 1000,
        "max_speed_kmh": window_max_kmh(t, lat, lon),
    }


def expected_nmea(path, long_gap_s=60.0):
    t, _, _, v = nmea_rmc(path)
    steps = np.diff(t)
    moving = steps <= long_gap_s  # longer gaps count as the vehicle at rest
    return {
        "duration_s": t[-1],
        "distance_km": float(np.sum(((v[1:] + v[:-1]) / 2 * steps)[moving])) / 1000,
        "max_speed_kmh": v.max() * KMH,
    }


TRACES = {
    "genivi_switzerland_excerpt.nmea": expected_nmea,
    "barefoot_munich_excerpt.json": lambda p: expected_positions(*json_points(p)),
    "gpxpy_around-visnjan-with-car.gpx": lambda p: expected_positions(*gpx_points(p)),
}
FULL = {
    "genivi_20100403_Z205_Switzerland_first2MB.nmea": expected_nmea,
    "barefoot_x0001-001_munich.json": lambda p: expected_positions(*json_points(p)),
    "gpxpy_around-visnjan-with-car.gpx": lambda p: expected_positions(*gpx_points(p)),
}
# tolerances: the cleaned speed is smoothed (0.2 Hz), positions are WGS84 geodesics
# here vs. a sphere there, and a window maximum is not the filtered maximum
TOLERANCE = {"duration_s": 1.0, "distance_km": 0.02, "max_speed_kmh": 0.06}


@functools.lru_cache
def profile_of(path):
    return load_profile(path)


def check_statistics(report, expected):
    assert abs(report["duration_s"] - expected["duration_s"]) <= TOLERANCE["duration_s"]
    for key in ("distance_km", "max_speed_kmh"):
        assert report[key] == pytest.approx(expected[key], rel=TOLERANCE[key]), key


@pytest.mark.parametrize("name", TRACES)
def test_trace_excerpts_match_independent_statistics(name):
    path = DATA / name
    check_statistics(profile_of(str(path)).report, TRACES[name](path))


@pytest.mark.parametrize("name", FULL)
def test_full_shared_traces_match_independent_statistics(name):
    path = SHARED / "gps" / name
    if not path.is_file():
        pytest.skip(f"{path} not present")
    check_statistics(profile_of(str(path)).report, FULL[name](path))


def test_nmea_uses_recorded_speed_and_finds_the_gaps():
    report = profile_of(str(DATA / "genivi_switzerland_excerpt.nmea")).report
    t, *_ = nmea_rmc(DATA / "genivi_switzerland_excerpt.nmea")
    steps = np.diff(t)
    assert report["speed_source"] == "recorded"
    assert report["cleaning"]["gaps_at_rest"] == int(np.sum(steps > 60))
    assert report["cleaning"]["gaps_interpolated"] == int(np.sum((steps > 3) & (steps <= 60)))
    assert report["start_utc"].startswith("2010-04-03T13:09")


def test_munich_freeze_is_merged_and_keeps_the_distance():
    """The excerpt's receiver freezes for 33 s, then jumps 470 m: the distance is kept."""
    t, lat, lon = json_points(DATA / "barefoot_munich_excerpt.json")
    d = haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
    profile = profile_of(str(DATA / "barefoot_munich_excerpt.json"))
    assert profile.report["speed_source"] == "positions"
    assert profile.report["cleaning"]["stale_positions_merged"] >= 33
    assert profile.report["max_speed_kmh"] < 100  # not the 1693 km/h jump
    assert profile.report["distance_km"] == pytest.approx(d.sum() / 1000, rel=0.01)


# -- standard cycles ---------------------------------------------------------------------------


def cycle_rows(name):
    with open(CYCLES / f"{name}.csv") as f:
        rows = [(float(r["time_s"]), float(r["speed_kmh"])) for r in csv.DictReader(f)]
    return np.array(rows).T


@pytest.mark.parametrize("name", sorted(p.stem for p in CYCLES.glob("*.csv")))
def test_every_cycle_loads_with_its_duration_distance_and_max(name):
    t, v_kmh = cycle_rows(name)
    report = load_profile(name).report
    assert report["duration_s"] == t[-1] - t[0]
    # SOURCES.md: distance = sum of speed * 1 s; trapezoid equals it when the cycle starts and
    # ends at rest
    assert report["distance_km"] == pytest.approx(
        np.sum(v_kmh) / KMH / 1000 - (v_kmh[0] + v_kmh[-1]) / 2 / KMH / 1000, rel=1e-9
    )
    assert report["max_speed_kmh"] == pytest.approx(v_kmh.max(), rel=1e-12)
    assert report["smoothing"]["filter"] == "none"


def test_shipped_cycles_are_the_shared_files():
    if not (SHARED / "cycles").is_dir():
        pytest.skip("shared/data/cycles not present")
    shared = sorted(p.name for p in (SHARED / "cycles").glob("*.csv"))
    assert sorted(f"{n}.csv" for n in cycle_names()) == shared
    for name in shared:
        assert (CYCLES / name).read_bytes() == (SHARED / "cycles" / name).read_bytes()


def test_wltc_sources_figures():
    """SOURCES.md: WLTC class 3b, 1800 s, 131.3 km/h, 23.266 km."""
    report = load_profile("wltc_class3b").report
    assert (
        report["duration_s"],
        round(report["max_speed_kmh"], 1),
        round(report["distance_km"], 3),
    ) == (1800.0, 131.3, 23.266)


# -- readers on synthetic files -----------------------------------------------------------------


def nmea_sentence(body):
    checksum = functools.reduce(lambda a, c: a ^ ord(c), body, 0)
    return f"${body}*{checksum:02X}"


def test_nmea_reader_tolerates_noise_and_uses_gga_vtg_without_rmc(tmp_path):
    lines = [
        "$PSRFTXT,Version:08.02*00",  # proprietary, bad checksum
        nmea_sentence("GPGGA,235958.00,4600.0000,N,00700.0000,E,1,07,1.6,500,M,48,M,,"),
        nmea_sentence("GPVTG,90.0,T,,M,10.0,N,18.52,K"),
        nmea_sentence("GPGGA,235959.00,4600.0000,N,00700.0100,E,1,07,1.6,500,M,48,M,,"),
        "$GPGGA,000000.00,4600.0000,N,00700.0200,E,1,07,1.6,500,M,48,M,,*00",  # bad checksum
        nmea_sentence("GPGGA,000001.00,4600.0000,N,00700.0300,E,1,07,1.6,500,M,48,M,,"),
        nmea_sentence("GPVTG,90.0,T,,M,,N,36.0,K"),
        nmea_sentence("GPGGA,000002.00,,,,,0,00,,,M,,M,,"),  # no fix
        "garbage line",
    ]
    path = tmp_path / "log.txt"
    path.write_bytes(("\r\n".join(lines[:4]) + "\n\0" + "\r".join(lines[4:])).encode())
    trace = read_trace(path)
    f = trace.frame
    assert trace.kind == "nmea"
    assert (
        trace.counts["bad_checksum"] == 2
        and trace.counts["no_fix"] == 1
        and trace.counts["not_nmea"] == 1
    )
    np.testing.assert_allclose(f["time_s"], [0, 1, 3])  # midnight rollover: 23:59:58 -> 00:00:01
    np.testing.assert_allclose(f["speed_m_s"].to_numpy()[[0, 2]], [18.52 / KMH, 36.0 / KMH])
    assert np.isnan(f["speed_m_s"].iloc[1])
    np.testing.assert_allclose(f["lon_deg"], [7.0, 7.0 + 0.01 / 60, 7.0 + 0.03 / 60])


def test_gpx_speed_from_extension_and_gpx10(tmp_path):
    v11 = (
        '<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1" '
        'xmlns:tpx="http://www.garmin.com/xmlschemas/TrackPointExtension/v2"><trk><trkseg>'
        + "".join(
            f'<trkpt lat="45" lon="{13 + i * 1e-4}">'
            f"<time>2020-01-01T10:00:0{i}+01:00</time><extensions>"
            f"<tpx:TrackPointExtension><tpx:speed>{3.5 + i}</tpx:speed></tpx:TrackPointExtension>"
            f"</extensions></trkpt>"
            for i in range(3)
        )
        + "</trkseg></trk></gpx>"
    )
    v10 = (
        '<?xml version="1.0"?><gpx version="1.0" xmlns="http://www.topografix.com/GPX/1/0">'
        "<trk><trkseg>"
        + "".join(
            f'<trkpt lat="45" lon="13"><time>2020-01-01T09:00:0{i}Z</time>'
            f"<speed>{2.0 * i}</speed></trkpt>"
            for i in range(3)
        )
        + "</trkseg></trk></gpx>"
    )
    for text, speeds in ((v11, [3.5, 4.5, 5.5]), (v10, [0.0, 2.0, 4.0])):
        path = tmp_path / "t.gpx"
        path.write_text(text)
        trace = read_trace(path)
        np.testing.assert_allclose(trace.frame["speed_m_s"], speeds)
        assert trace.start_utc == "2020-01-01T09:00:00+00:00"


def test_csv_columns_units_and_time_zones(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text(
        "Zeit;Speed (km/h);x\n2021-05-01T12:00:00+02:00;36;1\n2021-05-01T12:00:02+02:00;72;2\n"
    )
    with pytest.raises(ConfigError, match="no time column"):
        read_trace(path)
    trace = read_trace(path, time_column="Zeit")
    np.testing.assert_allclose(trace.frame["time_s"], [0, 2])
    np.testing.assert_allclose(trace.frame["speed_m_s"], [10, 20])
    assert trace.start_utc == "2021-05-01T10:00:00+00:00"
    np.testing.assert_allclose(
        read_trace(path, time_column="Zeit", speed_column="x", speed_unit="mph").frame["speed_m_s"],
        [0.44704, 0.89408],
    )


def test_csv_speed_unit_inferred_from_positions(tmp_path):
    """A bare 'speed' column in mph along the equator: the unit follows from the positions."""
    speed_m_s, step_s = 20.0, 1.0
    dlon = np.degrees(speed_m_s * step_s / EQUATOR_M)
    rows = [f"{i},0.0,{i * dlon},{speed_m_s / 0.44704}" for i in range(20)]
    path = tmp_path / "t.csv"
    path.write_text("time,lat,lon,speed\n" + "\n".join(rows) + "\n")
    np.testing.assert_allclose(read_trace(path).frame["speed_m_s"], speed_m_s)


def test_json_wkt_points_geojson_and_epoch_ms(tmp_path):
    wkt = [
        {"point": f"POINT({11 + i * 1e-4} 48)", "time": f"2014-09-10 06:54:0{i}+0200"}
        for i in range(3)
    ]
    geo = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [11.0, 48 + i * 1e-4]},
                "properties": {"time": 1410324847000 + 1000 * i, "speed_kmh": 36},
            }
            for i in range(3)
        ],
    }
    for data, start in ((wkt, "2014-09-10T04:54:00+00:00"), (geo, "2014-09-10T04:54:07+00:00")):
        path = tmp_path / "t.json"
        path.write_text(json.dumps(data))
        trace = read_trace(path)
        assert trace.start_utc == start
        np.testing.assert_allclose(trace.frame["time_s"], [0, 1, 2])
    np.testing.assert_allclose(trace.frame["lat_deg"], [48, 48.0001, 48.0002])
    np.testing.assert_allclose(trace.frame["speed_m_s"], 10.0)


# -- cleaning rules on synthetic traces -----------------------------------------------------------


def speed_trace(t, v):
    return make_trace("synthetic", "csv", np.asarray(t, float), speed=np.asarray(v, float))


def equator_trace(t, x_m, lon0_deg=10.0):
    """Positions along the equator at distances x_m [m] east of lon0 (geodesic = a * dlon)."""
    return make_trace(
        "synthetic",
        "json",
        np.asarray(t, float),
        np.zeros(len(t)),
        lon0_deg + np.degrees(np.asarray(x_m, float) / EQUATOR_M),
    )


NO_SMOOTHING = CleanParams(smooth_hz=None)


def test_duplicates_are_merged_and_disorder_sorted():
    t = [0, 1, 1, 3, 2, 4]
    v = [0, 2, 4, 6, 5, 8]
    p = clean(speed_trace(t, v), NO_SMOOTHING)
    assert p.report["cleaning"]["duplicates_merged"] == 1
    assert p.report["cleaning"]["out_of_order"] == 1
    np.testing.assert_allclose(p.speed_m_s, [0, 3, 5, 6, 8])  # mean of the duplicate pair


def test_nan_rows_are_removed():
    p = clean(speed_trace([0, 1, np.nan, 3, 4], [1, 1, 1, np.nan, 1]), NO_SMOOTHING)
    assert p.report["cleaning"]["nan_removed"] == 2
    np.testing.assert_allclose(p.speed_m_s, 1.0)


def test_invalid_positions_are_dropped():
    t = np.arange(11.0)
    trace = equator_trace(t, 10.0 * t)
    trace.frame.loc[3, "lat_deg"] = 95.0  # beyond the pole
    trace.frame.loc[6, ["lat_deg", "lon_deg"]] = 0.0  # the (0, 0) of a receiver without fix
    p = clean(trace, NO_SMOOTHING)
    assert (
        p.report["cleaning"]["invalid_positions"] == 2 and p.report["cleaning"]["nan_removed"] == 2
    )
    assert p.report["distance_km"] * 1000 == pytest.approx(
        100.0, rel=1e-9
    )  # straight line: nothing lost


def test_speed_jump_is_rejected_and_interpolated():
    v = np.full(11, 10.0)
    v[5] = 40.0  # 30 m/s in 1 s: 3 g
    p = clean(speed_trace(np.arange(11), v), NO_SMOOTHING)
    assert p.report["cleaning"]["jumps_rejected"] == 1
    np.testing.assert_allclose(p.speed_m_s, 10.0)


def test_position_outlier_is_rejected_and_the_true_distance_kept():
    t = np.arange(21.0)
    x = 15.0 * t
    x[10] += 500.0  # one fix 500 m off, back at the next
    p = clean(equator_trace(t, x), NO_SMOOTHING)
    assert p.report["cleaning"]["jumps_rejected"] == 2  # out and back
    np.testing.assert_allclose(p.speed_m_s, 15.0, rtol=1e-9)
    assert p.report["distance_km"] == pytest.approx(15.0 * 20 / 1000, rel=1e-9)


def test_frozen_receiver_is_spread_over_the_freeze():
    t = np.arange(31.0)
    x = 12.0 * t
    x[10:20] = x[10]  # receiver frozen from t = 10 s to 19 s, then catches up
    p = clean(equator_trace(t, x), NO_SMOOTHING)
    assert p.report["cleaning"]["stale_positions_merged"] == 9
    assert p.report["cleaning"]["jumps_rejected"] == 0
    np.testing.assert_allclose(p.speed_m_s, 12.0, rtol=1e-9)
    assert p.report["distance_km"] == pytest.approx(0.36, rel=1e-9)


def test_real_stop_with_repeated_positions_is_kept():
    t = np.arange(31.0)
    v = np.maximum(10 - t, 0) + np.maximum(
        t - 20, 0
    )  # 1 m/s2 down to rest at 10 s, off again at 20 s
    x = np.concatenate([[0], np.cumsum((v[1:] + v[:-1]) / 2)])
    p = clean(equator_trace(t, x), NO_SMOOTHING)
    assert p.report["cleaning"]["stale_positions_merged"] == 0
    assert p.report["stops"] == 1 and p.report["time_stopped_s"] == pytest.approx(11.0)
    assert p.report["distance_km"] * 1000 == pytest.approx(x[-1], rel=1e-9)


def test_short_gap_interpolated_long_gap_at_rest():
    t = np.concatenate(
        [np.arange(0, 11), np.arange(30, 41), np.arange(141, 151)]
    )  # gaps of 19 s and 101 s
    p = clean(speed_trace(t, np.full(len(t), 10.0)), NO_SMOOTHING)
    assert (
        p.report["cleaning"]["gaps_interpolated"] == 1 and p.report["cleaning"]["gaps_at_rest"] == 1
    )
    np.testing.assert_allclose(p.speed_m_s[(p.time_s >= 10) & (p.time_s <= 30)], 10.0)
    ramp = CleanParams().stop_ramp_s
    assert np.all(p.speed_m_s[(p.time_s >= 40 + ramp) & (p.time_s <= 141 - ramp)] == 0)
    # distance: 150 s at 10 m/s minus the rest between the two ramps (triangles of 10 m/s x ramp)
    expected_m = 10.0 * 150 - 10.0 * (141 - 40) + 2 * 10.0 * ramp / 2
    assert p.report["distance_km"] * 1000 == pytest.approx(expected_m, rel=1e-9)


def test_negative_speeds_are_clipped():
    p = clean(speed_trace(np.arange(6), [1, -2, 1, -0.5, 1, 1]), NO_SMOOTHING)
    assert p.report["cleaning"]["negative_clipped"] == 2
    assert p.speed_m_s.min() == 0


def test_resampling_is_uniform_and_linear():
    p = clean(
        speed_trace([0, 0.3, 2.9, 7.5], [0, 1.5, 14.5, 37.5]),
        CleanParams(smooth_hz=None, resample_hz=2.0),
    )
    np.testing.assert_allclose(p.time_s, np.arange(16) / 2)
    np.testing.assert_allclose(p.speed_m_s, 5 * p.time_s)  # v = 5 t sampled irregularly


def test_smoothing_has_zero_delay_and_unit_dc_gain():
    t = np.arange(0, 600.0)
    bump = 20 * np.exp(-0.5 * ((t - 300) / 8) ** 2)  # 8 s wide acceleration-cruise-braking bump
    p = clean(speed_trace(t, bump + 5.0))
    centroid = lambda v: np.sum(t * (v - 5)) / np.sum(v - 5)
    assert centroid(p.speed_m_s) == pytest.approx(300.0, abs=1e-6)  # no delay
    assert np.trapezoid(p.speed_m_s, t) == pytest.approx(np.trapezoid(bump + 5, t), rel=1e-6)
    assert p.speed_m_s.max() < bump.max() + 5  # a low-pass filter
    assert p.report["smoothing"]["delay_s"] == 0.0


def test_stops_counted_with_their_durations():
    v = np.full(100, 10.0)
    v[10:20] = 0.0  # 10 samples: 10 s
    v[50:80] = 0.0  # 30 s
    v[90] = 0.0  # 1 s: shorter than min_stop_s
    p = clean(speed_trace(np.arange(100.0), v), NO_SMOOTHING)
    assert p.report["stops"] == 2
    assert p.report["time_stopped_s"] == 40.0


# -- bad input -------------------------------------------------------------------------------------

GPX_HEAD = '<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>'
BAD_FILES = {
    "empty.csv": (b"", "empty file"),
    "spaces.gpx": (b"  \r\n\n", "empty file"),
    "no_time.csv": (b"time,speed_kmh\nabc,10\ndef,20\n", "no usable time"),
    "no_speed.csv": (b"time_s,speed_kmh\n0,\n1,\n2,\n", "no usable speed"),
    "backwards.csv": (b"time_s,speed_kmh\n5,1\n4,2\n3,3\n2,4\n1,5\n", "time goes backwards"),
    "unknown.csv": (b"foo,bar\n1,2\n3,4\n", "no time column"),
    "no_speed_or_position.csv": (
        b"time_s,bar\n1,2\n3,4\n",
        "no speed column and no latitude/longitude",
    ),
    "truncated.gpx": (
        (GPX_HEAD + '<trkpt lat="45" lon="13"><time>2020-01-01T00:00:00Z</ti').encode(),
        "truncated",
    ),
    "binary.gpx": (bytes(range(256)) * 40, "binary file"),
    "broken.json": (b'[{"point": "POINT(1 2)", "time": ', "not valid JSON"),
    "no_fix.nmea": (
        nmea_sentence("GPRMC,112227.037,V,,,,,,,030410,,,N").encode() + b"\r\n",
        "no valid RMC or GGA",
    ),
}


@pytest.mark.parametrize("name", BAD_FILES)
def test_bad_input_is_a_config_error_naming_the_file(tmp_path, name):
    content, what = BAD_FILES[name]
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=what) as err:
        load_profile(str(path))
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_unknown_profile_name_lists_the_cycles():
    with pytest.raises(ConfigError, match="wltc_class3b"):
        load_profile("no_such_thing")


# -- the profile command --------------------------------------------------------------------------


def test_profile_command_json(capsys):
    path = DATA / "gpxpy_around-visnjan-with-car.gpx"
    assert main(["profile", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    t, lat, lon = gpx_points(path)
    assert summary["duration_s"] == t[-1]
    for key in ("distance_km", "max_speed_kmh", "stops", "time_stopped_s", "cleaning"):
        assert key in summary
    assert summary["cleaning"]["gaps_interpolated"] == int(np.sum(np.diff(t) > 3))
    assert 0 < summary["drive_loop"]["speed_tracking_rms_kmh"] < 1.0


def test_profile_command_text_and_plot(tmp_path, capsys):
    plot = tmp_path / "sub" / "speed.png"
    assert main(["profile", "us06", "--plot", str(plot), "--clean", "smooth_hz=0.1"]) == 0
    out = capsys.readouterr().out
    assert "cleaning:" in out and "tracking RMS" in out
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    names = sorted(p.name for p in plot.parent.iterdir())
    assert names == [".speed.png.cosim.json", "speed.png"]  # its marker, no temporary left


@pytest.mark.parametrize(
    "args, message",
    [
        (["profile", "empty.csv"], "empty file"),
        (["profile", "us06", "--clean", "gap_s=abc"], "not a number"),
        (["profile", "us06", "--clean", "nonsense=1"], "expected PARAM=VALUE"),
        (["profile", "us06", "--speed-unit", "kmh"], "CSV files only"),
    ],
)
def test_profile_command_errors_exit_2_with_one_line(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty.csv").write_bytes(b"")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_run_with_bad_profile_leaves_no_output(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.csv").write_bytes(b"foo,bar\n1,2\n")
    assert main(["run", "--profile", "bad.csv", "--out", str(tmp_path / "out")]) == 2
    assert "bad.csv" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.csv"]


def test_cleaning_parameters_are_validated():
    with pytest.raises(ConfigError, match="smooth_hz"):
        CleanParams(smooth_hz=0.6)
    with pytest.raises(ConfigError, match="gap_s"):
        CleanParams(gap_s=0)


def test_a_run_imports_the_nmea_and_gpx_parsers_only_to_read_a_log():
    """Every run imports the readers; their parsers are imported when a log is read (pynmea2
    ~6-13 ms, gpxpy ~20 ms of a warm start's ~1 s). The NMEA and GPX cases above read through
    them."""
    code = (
        "import sys, cosim.run, cosim.profiles; "
        "print(sorted({'pynmea2', 'gpxpy'} & set(sys.modules)))"
    )
    assert subprocess.check_output([sys.executable, "-c", code], text=True).strip() == "[]"
