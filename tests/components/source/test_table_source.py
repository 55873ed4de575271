"""The table source (cosim/components/source/table.py): a CSV of signals as a block's outputs,
interpolated as the FMI cross-check does, driving the Reference FMU Feedthrough (FMI 2.0 and
3.0) from a scenario file; compared with hand values, with FMPy's ``simulate_fmu(input=...)``
and with what the FMI project publishes for Feedthrough."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import REFERENCE_FMUS, needs_reference_binaries

from cosim.cli import main
from cosim.components.source.table import TableSource
from cosim.errors import ConfigError
from cosim.run import run
from cosim.scenario import load as load_scenario

DATA = REFERENCE_FMUS
needs_fmus = needs_reference_binaries


def table(tmp_path: Path, text: str, name: str = "in.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def sampled(block: TableSource, h: float, n: int) -> pd.DataFrame:
    """The block's outputs at 0, h, ..., n h [s], stepped as a master does."""
    block.initialize(0.0)
    rows = [dict(block.get_outputs())]
    for k in range(n):
        block.do_step(k * h, h)
        rows.append(dict(block.get_outputs()))
    return pd.DataFrame(rows, index=np.arange(n + 1) * h)


# -- interpolation against hand values ---------------------------------------------------
def test_linear_hold_and_event_by_hand(tmp_path):
    """Rows at t = 1, 2, 2, 3 s: ``a`` linear (an event at 2 s: 4 -> 10), ``b`` declared
    discrete (held), ``c`` true / false (held as 1 / 0); before 1 s and after 3 s the end
    values hold."""
    path = table(tmp_path, "time,a,b,c\n1,0,5,false\n2,4,6,true\n2,10,7,false\n3,8,8,true\n")
    block = TableSource("src", {"table_file": str(path), "discrete": ["b"]})
    got = sampled(block, 0.25, 16)  # 0 .. 4 s
    t = got.index.to_numpy()
    a = [0, 0, 0, 0, 0, 1, 2, 3, 10, 9.5, 9, 8.5, 8, 8, 8, 8, 8]  # (t-1)*4, then 10 - 2 (t-2)
    b = [5, 5, 5, 5, 5, 5, 5, 5, 7, 7, 7, 7, 8, 8, 8, 8, 8]
    c = [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1]
    np.testing.assert_allclose(got["a"], a, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got["b"], b)
    np.testing.assert_array_equal(got["c"], c)
    assert t[8] == 2.0 and got["a"].iloc[8] == 10  # at the repeated time: the later row
    assert block.variable("b").variability == "discrete"
    assert block.variable("c").variability == "discrete"
    assert block.variable("a").variability == "continuous"


def test_just_before_an_event_the_rows_before_it_apply(tmp_path):
    """Linear toward the first row of the event (4 at 2 s) up to just before it."""
    path = table(tmp_path, "time,a\n0,0\n2,4\n2,10\n3,10\n")
    got = sampled(TableSource("src", {"table_file": str(path)}), 0.5 - 2**-20, 4)
    t = got.index.to_numpy()
    assert t[-1] < 2
    np.testing.assert_allclose(got["a"], 2 * t, rtol=1e-15)


def test_state_rolls_back(tmp_path):
    path = table(tmp_path, "time,a\n0,0\n1,1\n")
    block = TableSource("src", {"table_file": str(path)})
    block.initialize(0.0)
    block.do_step(0.0, 0.25)
    snapshot = block.get_state()
    block.do_step(0.25, 0.5)
    assert block.get_outputs()["a"] == 0.75
    block.set_state(snapshot)
    assert block.get_outputs()["a"] == 0.25


def test_a_clock_without_drift(tmp_path):
    """Row times that the steps meet only as t0 + k h (0.1 * 3 = 0.30000000000000004): the
    hold changes exactly there, as on the master's clock."""
    path = table(tmp_path, "time,a\n0,0\n0.30000000000000004,1\n0.7000000000000001,2\n")
    got = sampled(TableSource("src", {"table_file": str(path), "discrete": "a"}), 0.1, 10)
    np.testing.assert_array_equal(got["a"], [0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2])


# -- the Reference FMU Feedthrough driven by the published input table ---------------------------
def feedthrough_scenario(folder: Path, version: int, csv: Path, duration_s: float, step_s: float):
    path = folder / f"ft_table_{version}.toml"
    path.write_text(
        f'[scenario]\nname = "ft_table_{version}"\nduration_s = {duration_s!r}\n'
        f'macro_step_s = {step_s!r}\nconnections = ["inputs -> ft"]\n'
        f'[components.inputs]\ntype = "source.table:TableSource"\n'
        f"parameters = {{ table_file = {json.dumps(str(csv))} }}\n"
        f'[components.ft]\ntype = "{DATA / f"fmi{version}" / "Feedthrough.fmu"}"\n'
    )
    return str(path)


FMPY_DTYPES = {
    "time": np.float64,
    "Float64_continuous_input": np.float64,
    "Float64_discrete_input": np.float64,
    "Boolean_input": np.bool_,
    **{f"{s}Int{b}_input": np.dtype(f"{s.lower()}int{b}") for s in ("", "U") for b in (8, 16, 64)},
    "Int32_input": np.int32,
    "UInt32_input": np.uint32,
}


def fmpy_value(cell: str, dtype) -> object:
    """A table cell as FMPy's input array holds it: exact integers, Booleans, floats."""
    if np.dtype(dtype) == np.bool_:
        return cell.lower() == "true"
    return int(cell) if np.issubdtype(dtype, np.integer) else float(cell)


def fmpy_run(version: int, csv: Path, duration_s: float, step_s: float, outputs: list[str]):
    """FMPy's simulate_fmu with the table as its input (its integer types exact)."""
    fmpy = pytest.importorskip("fmpy")
    text = pd.read_csv(csv, dtype=str)
    signals = np.array(
        [
            tuple(fmpy_value(v, FMPY_DTYPES[c]) for c, v in row.items())
            for _, row in text.iterrows()
        ],
        dtype=[(c, FMPY_DTYPES[c]) for c in text.columns],
    )
    return fmpy.simulate_fmu(
        str(DATA / f"fmi{version}" / "Feedthrough.fmu"),
        stop_time=duration_s,
        step_size=step_s,
        output_interval=step_s,
        input=signals,
        output=outputs,
        fmi_type="CoSimulation",
    )


def by_hand(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Feedthrough_in.csv: Float64 3 until 1 s, 2 at 1 s (event) rising linearly to 3 at 2 s,
    then 3; Int32 1, 2 from 3 s on."""
    x = np.where(t < 1, 3.0, np.where(t < 2, 2.0 + (t - 1), 3.0))
    return x, np.where(t < 3, 1, 2)


@needs_fmus
@pytest.mark.parametrize("version", (2, 3))
def test_feedthrough_from_the_published_input_table(version, tmp_path):
    """cosim's run of Feedthrough fed by Feedthrough_in.csv, against hand values, the values
    the FMI project's fmusim tests assert for that file, FMPy's run with the same input, and
    the published Feedthrough_out.csv for the outputs the table does not feed.

    FMPy records the outputs at t + h as its step from t left them (fed the input of t),
    cosim after refreshing the FMU's direct feedthrough with the input at t + h: cosim's row
    k is FMPy's row k + 1.  (Feedthrough has no state, so this does not show which input its
    step from t was given: under the scenario default, Gauss-Seidel, the table is stepped
    first and hands the FMU its value at t + h; FMPy, and cosim under Jacobi, the value at t.)"""
    csv, stop, h = DATA / "Feedthrough_in.csv", 5.0, 0.1
    series = run(load_scenario(feedthrough_scenario(tmp_path, version, csv, stop, h))).series
    t = series.index.to_numpy()
    x, n = series["ft.Float64_continuous_output"], series["ft.Int32_output"]
    hand_x, hand_n = by_hand(t)
    np.testing.assert_allclose(x, hand_x, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(n, hand_n)
    # fmusim's published test of this file: start value, interpolation, extrapolation
    assert x.iloc[0] == 3 and x.iloc[-1] == 3 and n.iloc[0] == 1 and n.iloc[-1] == 2
    inside = x[(t > 1.25) & (t < 1.75)]
    assert len(inside) == 5 and ((inside > 2) & (inside < 3)).all()

    names = ["Float64_continuous_output", "Int32_output"]
    theirs = fmpy_run(version, csv, stop, h, names)
    np.testing.assert_allclose(theirs["time"], t, rtol=0, atol=1e-12)
    for name in names:
        ours = series[f"ft.{name}"].to_numpy()
        assert ours[0] == theirs[name][0]
        np.testing.assert_array_equal(ours[:-1], theirs[name][1:])  # bit for bit, one row on

    published = pd.read_csv(DATA / "reference" / "Feedthrough_out.csv", index_col=0)
    unfed = [c for c in published.columns if f"ft.{c}" in series and c not in names]
    assert len(unfed) >= 4
    first = series.loc[: published.index[-1] + 1e-9]
    np.testing.assert_allclose(first.index, published.index, rtol=0, atol=1e-12)
    for c in unfed:
        ours, expected = first[f"ft.{c}"], published[c]
        if pd.api.types.is_numeric_dtype(expected):  # a Boolean as cosim holds it, 0.0 / 1.0
            np.testing.assert_array_equal(ours.to_numpy(float), expected.to_numpy(float), c)
        else:  # text
            assert list(ours) == list(expected), c


@needs_fmus
@pytest.mark.parametrize("version", (2, 3))
def test_columns_take_the_kind_of_the_input_they_feed(version, tmp_path):
    """The same ramp held for the FMU's discrete Float64 input, interpolated for its
    continuous one; true / false for its Boolean; as FMPy feeds them."""
    csv = table(
        tmp_path,
        "time,Float64_continuous_input,Float64_discrete_input,Boolean_input\n"
        "0,0,0,false\n1,1,1,true\n",
    )
    scenario = load_scenario(feedthrough_scenario(tmp_path, version, csv, 1.5, 0.25))
    source = scenario.build().components["inputs"]
    kinds = {n: source.variable(n).variability for n in source.names("output")}
    assert kinds == {
        "Float64_continuous_input": "continuous",
        "Float64_discrete_input": "discrete",
        "Boolean_input": "discrete",
    }
    series = run(scenario).series
    ramp = [0, 0.25, 0.5, 0.75, 1, 1, 1]
    np.testing.assert_array_equal(series["ft.Float64_continuous_output"], ramp)
    np.testing.assert_array_equal(series["ft.Float64_discrete_output"], [0, 0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(series["ft.Boolean_output"], [0, 0, 0, 0, 1, 1, 1])
    names = ["Float64_continuous_output", "Float64_discrete_output", "Boolean_output"]
    theirs = fmpy_run(version, csv, 1.5, 0.25, names)
    for name in names:
        np.testing.assert_array_equal(series[f"ft.{name}"][:-1], theirs[name][1:].astype(float))


@needs_fmus
def test_integers_exact_through_the_table(tmp_path):
    """Feedthrough_in_integers.csv: each integer type of FMI 3.0 at its minimum at 0 s and
    its maximum at 1 s, held (discrete: the FMU inputs are integers), given to the FMU from
    the file's digits: -2^63, 2^63 - 1 and 2^64 - 1 exactly, as FMPy gives them."""
    csv, stop, h = DATA / "Feedthrough_in_integers.csv", 2.0, 0.5
    scenario = load_scenario(feedthrough_scenario(tmp_path, 3, csv, stop, h))
    system = scenario.build()
    assert system.components["inputs"].exact == {"UInt64_input": "uint64"} | {
        c: "int" for c in pd.read_csv(csv, nrows=0).columns[1:] if c != "UInt64_input"
    }
    scenario.record = ["inputs.Int64_input", "inputs.UInt64_input"]
    series = run(scenario).series
    extremes = pd.read_csv(csv, dtype=str)
    assert list(series["inputs.UInt64_input"]) == [0, 0] + [2**64 - 1] * 3  # its own record
    outputs = [c.replace("_input", "_output") for c in extremes.columns[1:]]
    theirs = fmpy_run(3, csv, stop, h, outputs)
    for column, name in zip(extremes.columns[1:], outputs):
        low, high = (int(v) for v in extremes[column])
        ours = series[f"ft.{name}"]
        assert [int(v) for v in ours] == [low, low, high, high, high], name
        assert [int(v) for v in ours[:-1]] == [int(v) for v in theirs[name][1:]], name
    assert series["ft.UInt64_output"].dtype == np.uint64
    assert series["ft.Int64_output"].dtype == np.int64
    assert series["ft.UInt64_output"].iloc[-1] == 2**64 - 1


def cli(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True
    )


@pytest.mark.slow
@needs_fmus
def test_shipped_scenario_through_the_cli(tmp_path):
    """tests/data/reference-fmus/feedthrough_table.toml, its table path relative to it, run
    from another folder; the integer table's extremes written with all their digits."""
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(DATA / "feedthrough_table.toml"), "--out", out],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    series = pd.read_csv(out / "timeseries.csv", index_col=0)
    hand_x, hand_n = by_hand(series.index.to_numpy())
    np.testing.assert_allclose(series["ft.Float64_continuous_output"], hand_x, atol=1e-12)
    np.testing.assert_array_equal(series["ft.Int32_output"], hand_n)

    csv = DATA / "Feedthrough_in_integers.csv"
    done = cli("run", feedthrough_scenario(tmp_path, 3, csv, 2.0, 0.5), "--out", tmp_path / "i")
    assert done.returncode == 0, done.stderr
    text = pd.read_csv(tmp_path / "i" / "timeseries.csv", dtype=str)
    assert list(text["ft.Int64_output"]) == [str(-(2**63))] * 2 + [str(2**63 - 1)] * 3
    assert list(text["ft.UInt64_output"]) == ["0"] * 2 + [str(2**64 - 1)] * 3


# -- the kernel form: a table feeding cosim's own blocks runs on the compiled engine -------------
def test_compiled_engine_gives_the_python_engines_values(tmp_path):
    csv = table(tmp_path, "time,a,b\n0,0,1\n0.5,1,2\n0.5,3,4\n1,2,3\n")
    path = tmp_path / "alone.toml"
    path.write_text(
        '[scenario]\nname = "alone"\nduration_s = 1.5\nmacro_step_s = 0.125\nconnections = []\n'
        'record = ["src.a", "src.b"]\n[components.src]\ntype = "source.table:TableSource"\n'
        f'parameters = {{ table_file = "{csv.name}", discrete = ["b"] }}\n'
    )
    results = {}
    for engine in ("compiled", "python"):
        scenario = load_scenario(str(path))
        scenario.engine = engine
        results[engine] = run(scenario)
    assert results["compiled"].engine == "compiled"
    pd.testing.assert_frame_equal(results["compiled"].series, results["python"].series)
    a = results["python"].series["src.a"].to_numpy()
    np.testing.assert_allclose(a, [0, 0.25, 0.5, 0.75, 3, 2.75, 2.5, 2.25, 2, 2, 2, 2, 2])


# -- bad input: one line naming the file, the line / column and what was expected ----------------
def source_scenario(tmp_path: Path, csv_text: str | None, extra: str = "", connect: str = ""):
    if csv_text is not None:
        table(tmp_path, csv_text)
    path = tmp_path / "bad.toml"
    path.write_text(
        '[scenario]\nname = "bad"\nduration_s = 1.0\nmacro_step_s = 0.5\n'
        f"connections = [{connect}]\n"
        '[components.src]\ntype = "source.table:TableSource"\n'
        f'parameters = {{ table_file = "in.csv"{extra} }}\n'
    )
    return str(path)


@pytest.mark.parametrize(
    ("csv_text", "extra", "message"),
    [
        (None, "", r"table file .*in\.csv not found"),
        ("t,a\n0,1\n", "", r"in\.csv: the first column is 't'; expected 'time'"),
        ("time,a\n0,1\n2,2\n1,3\n", "", r"in\.csv, line 4: time 1 s is before .* 2 s"),
        ("time,a\n0,1\n1,x\n", "", r"in\.csv, line 3, column 'a': 'x' is not a number"),
        ("time,a\n0,1\n1,\n", "", r"in\.csv, line 3, column 'a': '' is not a number"),
        ("time,a\n0,1\n1,2,3\n", "", r"in\.csv, line 3: 3 cells; expected 2"),
        ("time,a,a\n0,1,2\n", "", r"in\.csv: column names empty or repeated: \['a'\]"),
        ("time\n0\n", "", r"in\.csv: only a time column"),
        ("time,a\n0,1\n", ', discrete = ["b"]', r"src\.discrete: no column 'b' in table file"),
    ],
)
def test_bad_tables_are_config_errors(csv_text, extra, message, tmp_path):
    with pytest.raises(ConfigError, match=message):
        load_scenario(source_scenario(tmp_path, csv_text, extra)).build()


@needs_fmus
def test_bad_tables_for_an_fmu(tmp_path):
    """A connection from a column the file lacks, and a non-integer for an integer input."""
    ft = DATA / "fmi3" / "Feedthrough.fmu"
    fmu_table = f'\n[components.ft]\ntype = "{ft}"\n'
    path = source_scenario(
        tmp_path, "time,Int32_input\n0,1\n1,1.5\n", connect='"src.nope -> ft.Int32_input"'
    )
    Path(path).write_text(Path(path).read_text() + fmu_table)
    with pytest.raises(
        ConfigError, match=r"src.*in\.csv has no column 'nope'; columns: Int32_input"
    ):
        load_scenario(path).build()
    Path(path).write_text(Path(path).read_text().replace("src.nope", "src.Int32_input"))
    text = Path(path).read_text()
    Path(path).write_text(text.replace("-> ft.Int32_input", "-> ft.String_input"))
    with pytest.raises(ConfigError, match=r"column 'Int32_input' holds numbers; ft.String_input"):
        load_scenario(path).build()
    Path(path).write_text(text)
    with pytest.raises(
        ConfigError,
        match=r"line 3, column 'Int32_input': '1\.5'; expected an integer .* ft\.Int32_input",
    ):
        load_scenario(path).build()


@pytest.mark.slow
def test_cli_says_it_in_one_line(tmp_path):
    done = cli("run", source_scenario(tmp_path, "time,a\n0,1\n1,oops\n"), "--out", tmp_path / "o")
    assert done.returncode == 2
    assert "line 3, column 'a': 'oops' is not a number" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_table_file_is_relative_to_the_file_that_writes_it(tmp_path):
    """A part included from another folder names its table relative to itself."""
    parts = tmp_path / "parts"
    parts.mkdir()
    table(parts, "time,a\n0,1\n1,2\n")
    (parts / "source.toml").write_text(
        '[components.src]\ntype = "source.table:TableSource"\n'
        'parameters = { table_file = "in.csv" }\n'
    )
    main = tmp_path / "main.toml"
    main.write_text(
        '[scenario]\nname = "m"\nduration_s = 1.0\nmacro_step_s = 0.5\nconnections = []\n'
        'include = ["parts/source.toml"]\n'
    )
    block = load_scenario(str(main)).build().components["src"]
    assert block.table.path == (parts / "in.csv").resolve()


@pytest.mark.slow
def test_as_fmu_leaves_the_table_in_process(tmp_path):
    """``--as-fmu all`` keeps the table source in process (it used to try to export it and
    fail): the run is the plain one; naming the table source is a one-line error."""
    scenario_file = str(DATA / "feedthrough_table.toml")
    assert main(["run", scenario_file, "--out", str(tmp_path / "a")]) == 0
    assert main(["run", scenario_file, "--as-fmu", "all", "--out", str(tmp_path / "b")]) == 0
    plain, fmus = (pd.read_csv(tmp_path / f / "timeseries.csv", index_col=0) for f in ("a", "b"))
    pd.testing.assert_frame_equal(plain, fmus)
    refused = cli("run", scenario_file, "--as-fmu", "inputs", "--out", tmp_path / "o")
    assert refused.returncode == 2 and "inputs cannot be an FMU" in refused.stderr


@pytest.mark.parametrize(
    "algorithm, expected",
    # x(1) = sum of h u over the four steps from 0, 0.25, 0.5, 0.75 of u = t
    [
        ("jacobi", 0.25 * (0.0 + 0.25 + 0.5 + 0.75)),
        ("gauss-seidel", 0.25 * (0.25 + 0.5 + 0.75 + 1.0)),
    ],
)
def test_what_a_stateful_consumer_gets_under_each_algorithm(tmp_path, algorithm, expected):
    """Jacobi hands a consumer the table at the start of its step (the FMI cross-check's and
    FMPy's convention); Gauss-Seidel steps the source first, so the consumer's step from t
    gets the table at t + h (docs/fmus.md says which to use)."""
    from python_blocks import Integrator

    from cosim.master import Master
    from cosim.system import System

    source = TableSource("inputs", {"table_file": str(table(tmp_path, "time,u\n0,0\n1,1\n"))})
    system = System({"inputs": source, "x": Integrator("x")}, ["inputs.u -> x.u"])
    series = Master(system, 0.25, algorithm).run(1.0, record=["x.y"])
    assert series["x.y"].iloc[-1] == pytest.approx(expected, rel=1e-12)
