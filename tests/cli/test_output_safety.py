"""Output safety: cosim never deletes or overwrites what it did not write, and says so
before simulating (exit 2, one line, nothing altered: checked with file hashes)."""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import with_duration

from cosim import scenario
from cosim.cli import main
from cosim.output import MANIFEST, TEMP_INFIX

DEFAULT = (importlib.resources.files("cosim.scenarios") / "thesis_transient.toml").read_text()


def tiny_scenario(folder: Path) -> Path:
    """The default scenario for 0.05 s, held to 5 %: its start-up's harvest is 2 % off at
    1 ms, and at the default 1 % its estimate would warn on the stderr these tests read."""
    path = folder / "tiny.toml"
    path.write_text(
        with_duration(DEFAULT, 0.05).replace(
            "[scenario]\n", "[scenario]\nerror_tolerance = 0.05\n", 1
        )
    )
    assert scenario.load(str(path)).error_tolerance == 0.05
    return path


def tree_hashes(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        if p.is_file()
        else "dir"
        for p in sorted(folder.rglob("*"))
    }


@pytest.fixture()
def user_tree(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mydata").mkdir()
    (tmp_path / "mydata" / "measurements.csv").write_text("t,v\n0,1\n")
    (tmp_path / "notes.txt").write_text("mine")
    tiny_scenario(tmp_path)
    return tmp_path


def refused(capsys, argv, root: Path, expected: str):
    before = tree_hashes(root)
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err and expected in err, err
    assert tree_hashes(root) == before


@pytest.mark.parametrize(
    "out, expected",
    [
        ("mydata", "not a cosim results folder"),  # a user's folder is never replaced
        (".", "is the current folder or holds it"),  # nor the current folder
        ("notes.txt", "exists and is not a folder"),  # nor a file
        ("notes.txt/sub", "is not a folder"),  # a path under a file
    ],
)
@pytest.mark.parametrize("command", ["run", "budget", "sweep"])
def test_a_folder_cosim_did_not_write_is_refused_before_simulating(
    user_tree, capsys, out, expected, command
):
    extra = {
        "run": [],
        "budget": ["--profile", "park:1"],
        "sweep": ["--vary", "load.resistance_ohm=10,20", "--jobs", "1"],
    }[command]
    refused(capsys, [command, "tiny.toml", *extra, "--out", out], user_tree, expected)


@pytest.mark.slow
def test_a_results_folder_is_replaced_but_not_once_a_user_added_a_file(user_tree, capsys):
    assert main(["run", "tiny.toml", "--out", "res"]) == 0
    assert (user_tree / "res" / MANIFEST).is_file()
    first = tree_hashes(user_tree / "res")
    assert main(["run", "tiny.toml", "--out", "res", "--set", "load.resistance_ohm=100"]) == 0
    assert tree_hashes(user_tree / "res").keys() == first.keys()
    assert tree_hashes(user_tree / "res") != first
    (user_tree / "res" / "my_analysis.py").write_text("print('mine')")
    capsys.readouterr()
    refused(capsys, ["run", "tiny.toml", "--out", "res"], user_tree, "not a cosim results folder")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_parent_is_refused_before_simulating(user_tree, capsys):
    locked = user_tree / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        refused(capsys, ["run", "tiny.toml", "--out", "locked/res"], user_tree, "permission denied")
    finally:
        locked.chmod(0o755)


@pytest.mark.slow
def test_single_file_outputs_never_overwrite_a_users_file(user_tree, capsys):
    refused(capsys, ["report", "mydata", "--out", "notes.txt"], user_tree, "not written by cosim")
    refused(
        capsys,
        ["profile", "wltc_class3b", "--plot", "notes.txt"],
        user_tree,
        "not written by cosim",
    )
    assert main(["profile", "wltc_class3b", "--plot", "speed.png"]) == 0
    assert main(["profile", "wltc_class3b", "--plot", "speed.png"]) == 0  # its own file: replaced


def test_a_folder_as_scenario_is_named_as_such(user_tree, capsys):
    assert main(["run", "mydata"]) == 2
    assert "is a folder; expected a scenario file" in capsys.readouterr().err


def test_ctrl_c_prints_one_line_and_exits_130(user_tree, capsys, monkeypatch):
    import cosim.run

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cosim.run, "run", interrupted)
    before = tree_hashes(user_tree)
    assert main(["run", "tiny.toml", "--out", "res"]) == 130
    err = capsys.readouterr().err.strip()
    assert err == "tpms-cosim: interrupted; no output written"
    assert tree_hashes(user_tree) == before


# -- the marker: a hash of what cosim wrote, not a text search ------------------------------


def test_a_users_file_that_mentions_cosim_is_not_taken_for_cosims(user_tree, capsys):
    (user_tree / "notes.html").write_text("<title>my tpms-cosim notes</title>")
    refused(capsys, ["report", "mydata", "--out", "notes.html"], user_tree, "not written by cosim")
    refused(
        capsys, ["profile", "wltc_class3b", "--plot", "notes.html"], user_tree, "not written by"
    )


def test_a_file_cosim_wrote_is_refused_once_someone_changed_it(user_tree, capsys):
    assert main(["profile", "wltc_class3b", "--plot", "speed.png"]) == 0
    assert (user_tree / ".speed.png.cosim.json").is_file()
    with open(user_tree / "speed.png", "ab") as handle:
        handle.write(b"an edit")
    capsys.readouterr()
    refused(capsys, ["profile", "wltc_class3b", "--plot", "speed.png"], user_tree, "changed since")


@pytest.mark.slow
def test_a_results_folder_whose_file_was_edited_is_refused(user_tree, capsys):
    assert main(["run", "tiny.toml", "--out", "res"]) == 0
    with open(user_tree / "res" / "summary.json", "a") as handle:
        handle.write(" ")
    capsys.readouterr()
    refused(capsys, ["run", "tiny.toml", "--out", "res"], user_tree, "changed since")


@pytest.mark.slow
def test_the_scenario_name_is_one_path_component(user_tree, capsys):
    """A scenario named ``../../x`` (or ``/``, or with a newline) writes under results/."""
    text = (user_tree / "tiny.toml").read_text()
    outside = sorted(p.name for p in user_tree.parent.iterdir())
    for name, folder in [("../../up", "_.._up"), ("/", "scenario"), ("a\\nb", "a_b")]:
        odd = text.replace('name = "thesis_transient"', f'name = "{name}"')
        assert odd != text
        (user_tree / "odd.toml").write_text(odd)
        assert main(["run", "odd.toml"]) == 0, name
        assert (user_tree / "results" / folder / "summary.json").is_file(), name
    assert sorted(p.name for p in user_tree.parent.iterdir()) == outside
    assert sorted(p.name for p in (user_tree / "results").iterdir()) == [
        "_.._up",
        "a_b",
        "scenario",
    ]


# -- a kill at any instant costs neither the old results nor a byte of debris ---------------


def test_a_replacement_cut_between_its_two_renames_is_undone_by_the_next_claim(user_tree, capsys):
    """Where renameat2 cannot exchange, a folder is replaced in two renames recorded in
    the lock file: a run killed between them left no output, only the old results moved
    aside; the next claim puts them back."""
    from cosim.output import LOCK_SUFFIX, claim, is_results_folder, write_manifest

    aside = user_tree / ".res.cosim-tmp.999999.deadbeef"
    aside.mkdir()
    (aside / "summary.json").write_text("{}")
    write_manifest(aside)
    before = tree_hashes(aside)
    state = {"pid": 999999, "temporaries": [aside.name], "restore": str(aside)}
    (user_tree / f".res{LOCK_SUFFIX}").write_text(json.dumps(state))
    with claim(user_tree / "res"):
        pass
    assert is_results_folder(user_tree / "res") and tree_hashes(user_tree / "res") == before
    assert not aside.exists() and not (user_tree / f".res{LOCK_SUFFIX}").exists()
    assert "restored the previous results" in capsys.readouterr().err


def test_scratch_folders_of_dead_runs_are_removed_and_live_ones_kept(tmp_path, capsys):
    from cosim.output import SCRATCH_LOCK, SCRATCH_PREFIX, remove_dead_scratch, scratch_folder

    dead = tmp_path / f"{SCRATCH_PREFIX}as-fmu-dead"
    dead.mkdir()
    (dead / SCRATCH_LOCK).write_text("999999")  # nobody holds its lock: its owner is gone
    (dead / "Load.fmu").write_bytes(bytes(2_000_000))
    users = tmp_path / "cosim-notes"  # not a scratch folder of cosim's
    users.mkdir()
    with scratch_folder("ssp") as alive:
        moved = tmp_path / alive.name  # the same folder, held by this process
        alive.rename(moved)
        remove_dead_scratch(tmp_path)
        assert moved.is_dir()
        moved.rename(alive)
    assert not dead.exists() and users.is_dir()
    assert "removed 1 temporary folder(s)" in capsys.readouterr().err


HOLDER = """
import pathlib, sys, time
import cosim.commands.run as command

def slow_write(result, study, folder):  # half-written results, then wait to be stopped
    (folder / "summary.json").write_text("half")
    pathlib.Path(sys.argv[1]).write_text("writing")
    time.sleep(300)

command._write = slow_write
from cosim.cli import main
sys.exit(main(sys.argv[2:]))
"""


def hold(tmp_path: Path, cwd: Path, *argv) -> tuple[subprocess.Popen, Path]:
    """A real ``tpms-cosim`` process stopped in the middle of writing its results."""
    ready = tmp_path / f"ready-{len(list(tmp_path.glob('ready-*')))}"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(ready), *argv],
        cwd=cwd,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
    )
    deadline = time.monotonic() + 240
    while not ready.exists():
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline
        time.sleep(0.1)
    return proc, ready


@pytest.fixture()
def results(tmp_path, monkeypatch):
    """A folder with a scenario and earlier results ``res`` of cosim's."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    tiny_scenario(work)
    assert main(["run", "tiny.toml", "--out", "res"]) == 0
    return work


@pytest.mark.slow
@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_stop_cleanly_and_keep_the_old_results(stop, results, tmp_path, capsys):
    before = tree_hashes(results)
    proc, _ = hold(tmp_path, results, "run", "tiny.toml", "--out", "res")
    assert any(TEMP_INFIX in p.name for p in results.iterdir())  # it was half-way
    proc.send_signal(stop)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 128 + stop, err
    assert err == f"tpms-cosim: stopped by {stop.name}; no output written\n"
    assert tree_hashes(results) == before


@pytest.mark.slow
def test_sigkill_debris_is_removed_by_the_next_run_which_says_so(results, tmp_path, capsys):
    before, old_results = tree_hashes(results), tree_hashes(results / "res")
    proc, _ = hold(tmp_path, results, "run", "tiny.toml", "--out", "res")
    proc.kill()
    proc.communicate(timeout=60)
    assert tree_hashes(results) != before  # a temporary folder and the lock file are left
    assert tree_hashes(results / "res") == old_results
    assert main(["run", "tiny.toml", "--out", "res"]) == 0
    err = capsys.readouterr().err
    assert f"leftover(s) of a killed run (pid {proc.pid})" in err
    assert not [p for p in results.iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_two_runs_on_one_out_give_one_result_and_one_refusal(results, tmp_path, capsys):
    proc, _ = hold(tmp_path, results, "run", "tiny.toml", "--out", "res")
    try:
        before = tree_hashes(results)
        code = main(["run", "tiny.toml", "--out", "res"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert f"another tpms-cosim (pid {proc.pid}) is writing it now" in err
        assert tree_hashes(results) == before
    finally:
        proc.terminate()
        proc.communicate(timeout=60)


# -- the system says no: one line, exit 2, the previous results kept --------------------------


@pytest.mark.slow
def test_a_full_disk_while_writing_keeps_the_old_results(results, capsys, monkeypatch):
    import errno

    import cosim.commands.run as command

    def full(result, study, folder):
        (folder / "summary.json").write_text("half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(folder / "timeseries.csv"))

    monkeypatch.setattr(command, "_write", full)
    before = tree_hashes(results)
    capsys.readouterr()
    assert main(["run", "tiny.toml", "--out", "res"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "timeseries.csv: No space left on device" in err, err
    assert tree_hashes(results) == before


def cli(cwd: Path, *argv, env=None, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cosim", *argv],
        cwd=cwd,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2]), **(env or {})},
        **kwargs,
    )


@pytest.mark.slow
@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full")
def test_stdout_to_a_full_device_is_one_line_exit_2(tmp_path):
    with open("/dev/full", "w") as full:
        proc = cli(tmp_path, "profile", "wltc_class3b", stdout=full)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == "tpms-cosim: error: output: No space left on device\n"


@pytest.mark.slow
def test_an_unusable_cache_folder_is_one_line(user_tree):
    """A cache folder under a file (as a read-only or odd $HOME gives): one line, before
    anything is compiled, nothing written."""
    before = tree_hashes(user_tree)
    proc = cli(
        user_tree, "run", "tiny.toml", env={"COSIM_CACHE_DIR": str(user_tree / "notes.txt" / "c")}
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "cannot use the cache folder" in proc.stderr and "COSIM_CACHE_DIR" in proc.stderr
    assert tree_hashes(user_tree) == before


@pytest.mark.slow
def test_a_damaged_compile_cache_is_named_with_its_remedy(tmp_path):
    """numba's compiled code in the cache folder, overwritten with garbage: every run would
    fail with a traceback; it is one line that names the folder, and deleting it helps."""
    import shutil

    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    tiny_scenario(work)
    env = {"COSIM_CACHE_DIR": str(cache)}
    assert cli(work, "run", "tiny.toml", "--out", "a", env=env).returncode == 0
    compiled = list(cache.rglob("*.nbc"))
    assert compiled
    for path in compiled:
        path.write_bytes(b"garbage")
    before = tree_hashes(work)
    proc = cli(work, "run", "tiny.toml", "--out", "b", env=env)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert f"the compile cache in {cache} is damaged" in proc.stderr
    assert "delete that folder" in proc.stderr
    assert tree_hashes(work) == before
    shutil.rmtree(cache)
    assert cli(work, "run", "tiny.toml", "--out", "b", env=env).returncode == 0


LONG_SWEEP = ["sweep", "tiny.toml", "--vary", "load.resistance_ohm=10:200:200", "--jobs", "2"]


def sweeping(folder: Path) -> subprocess.Popen:
    """A real sweep of 200 points of 300 s on ``--out sw``, once two rows are done."""
    tiny_scenario(folder).write_text(with_duration(DEFAULT, 300.0))
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", *LONG_SWEEP, "--out", "sw"],
        cwd=folder,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
        start_new_session=True,  # its own process group, as a terminal's foreground job
        # with Ctrl-C's default action, as a terminal's foreground job has it: a suite started
        # in the background (`(pytest &)`) passes SIGINT on ignored, and the sweep then ran on
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    partial = folder / "sw.partial.jsonl"
    deadline = time.monotonic() + 240
    while not (partial.exists() and partial.read_text().count("\n") >= 3):  # header, 2 rows
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
        time.sleep(0.2)
    return proc


@pytest.mark.slow
def test_a_second_sweep_on_one_out_is_refused_and_sigterm_keeps_the_rows(
    tmp_path, capsys, monkeypatch
):
    """Two sweeps on one --out shared the progress file: a row was overwritten while the
    first claimed it kept.  The second is refused at once; SIGTERM stops the first."""
    proc = sweeping(tmp_path)
    try:
        monkeypatch.chdir(tmp_path)
        assert main([*LONG_SWEEP, "--out", "sw", "--resume"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"(pid {proc.pid}) is writing it now" in err, err
    finally:
        proc.terminate()
        err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert err.count("\n") == 1 and err.startswith("tpms-cosim: stopped by SIGTERM; "), err
    kept = int(err.split("; ")[1].split()[0])
    lines = (tmp_path / "sw.partial.jsonl").read_text().splitlines()
    assert len(lines) == kept + 1 and all(json.loads(line) for line in lines)


@pytest.mark.slow
def test_ctrl_c_in_a_terminal_during_a_sweep_is_one_line_and_keeps_the_rows(tmp_path):
    """Ctrl-C goes to the terminal's whole process group, Dask's workers too: one line,
    exit 130, the finished rows kept for --resume, no output folder, nothing else left."""
    proc = sweeping(tmp_path)
    os.killpg(proc.pid, signal.SIGINT)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, err
    assert err.count("\n") == 1 and err.startswith("tpms-cosim: interrupted; "), err
    assert "finished rows kept in sw.partial.jsonl, --resume runs the rest" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sw.partial.jsonl", "tiny.toml"]


@pytest.mark.slow
def test_a_sweep_whose_external_workers_all_died_stops_with_exit_3(tmp_path, capsys, monkeypatch):
    """An external Dask cluster (real scheduler and worker processes) whose only worker is
    killed mid-sweep: the sweep waited for a worker forever; now it gives up after the
    timeout, one line, exit 3, the finished rows kept for --resume."""
    import threading

    import cosim.sweep

    monkeypatch.setattr(cosim.sweep, "NO_WORKERS_TIMEOUT_S", 3.0)
    monkeypatch.chdir(tmp_path)
    tiny_scenario(tmp_path).write_text(with_duration(DEFAULT, 300.0))
    dask = [str(Path(sys.executable).parent / "dask")]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    spec = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        [
            *dask,
            "scheduler",
            "--scheduler-file",
            str(spec),
            "--port",
            "0",
            "--dashboard-address",
            ":0",
        ],
        **quiet,
    )
    worker = subprocess.Popen(
        [*dask, "worker", "--scheduler-file", str(spec), "--no-nanny", "--nthreads", "1"]
        + ["--dashboard-address", ":0"],
        **quiet,
    )
    partial = tmp_path / "sw.partial.jsonl"

    def kill_the_worker_once_a_row_is_done():
        deadline = time.monotonic() + 240
        while not (partial.exists() and partial.read_text().count("\n") >= 2):
            if time.monotonic() > deadline:
                break
            time.sleep(0.2)
        worker.kill()

    try:
        deadline = time.monotonic() + 60
        while not spec.exists():
            assert time.monotonic() < deadline
            time.sleep(0.2)
        address = json.loads(spec.read_text())["address"]
        killer = threading.Thread(target=kill_the_worker_once_a_row_is_done)
        killer.start()
        argv = [*LONG_SWEEP[:-2], "--scheduler", address, "--out", "sw"]
        code = main(argv)
        killer.join()
    finally:
        worker.kill()
        scheduler.terminate()
        scheduler.communicate(timeout=60)
        worker.communicate(timeout=60)
    err = capsys.readouterr().err
    assert code == 3, err
    assert err.count("\n") == 1 and "no Dask worker at the scheduler for 3 s" in err, err
    assert "finished rows are kept in sw.partial.jsonl" in err
    assert not (tmp_path / "sw").exists()
