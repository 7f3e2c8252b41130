"""Experiments on dask.distributed (bpfsim.distributed): two worker processes write the run
files a serial run writes; a sweep killed part-way, started again, tracks only the runs it had
not finished; a failing run is reported by name and the others finish.

One small budget sweep (scenes/regress-s16.toml cut to its first 17 frames; models trained on two walks
with 6 states and 10 Baum-Welch iterations; apf with a diagonal P and hmm, [budget] 4 and 8
particles x 2 layers, seeds 1 and 2: 8 tracking runs) is run serially once per module; its run
files are kept aside and the other tests track it again, in the same output folder (run files
record the sequence and models paths), on a LocalCluster of 2 single-threaded workers.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bpfsim.cli import main
from bpfsim.experiment import RunsFailed, key_file, load_experiment, run_experiment
from bpfsim.runlog import read_run, same_run

from tests.bpfsim.test_experiment import CMU, is_png, scene_file

LABELS = [f"{r}-p{n}" for r in ("apf", "hmm") for n in (4, 8)]
RUNS = sorted(f"{lab}-seed{s}.mcap" for lab in LABELS for s in (1, 2))


def sweep_text(scene: Path, output: Path) -> str:
    return f'''
name = "small"
scene = "{scene.as_posix()}"
output = "{output.as_posix()}"
seeds = [1, 2]
frames = 16

[budget]
particles = [4, 8]

[models]
seed = 0
states = 6
max_iter = 10
[models.activities]
walk = ["{(CMU / '35_01.amc').as_posix()}", "{(CMU / '07_01.amc').as_posix()}"]

[[run]]
label = "apf"
method = "apf"
layers = 2
noise_cov = "diagonal"

[[run]]
label = "hmm"
method = "hmm"
layers = 2
'''


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 single-threaded worker processes; yields its scheduler address."""
    from distributed import LocalCluster

    from bpfsim.distributed import WORKER_ENV

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      env=dict(WORKER_ENV)) as c:
        yield c.scheduler_address


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The small sweep run serially: (experiment file, ExperimentResult, folder of its run files)."""
    d = tmp_path_factory.mktemp("dist")
    scene = scene_file(d)
    text = scene.read_text().replace('"cmu/', f'"{CMU.as_posix()}/')
    assert "stop = 83" in text
    (d / "short.toml").write_text(text.replace("stop = 83", "stop = 20"))      # 17 frames to render
    path = d / "small.toml"
    path.write_text(sweep_text(d / "short.toml", d / "out"))
    res = run_experiment(load_experiment(path), progress=False, workers=1)
    kept = d / "serial-runs"
    shutil.copytree(res.experiment.output / "runs", kept)
    return path, res, kept


def _clear_runs(res) -> Path:
    runs = res.experiment.output / "runs"
    shutil.rmtree(runs, ignore_errors=True)
    return runs


def _same_as_serial(runs: Path, kept: Path) -> None:
    for name in RUNS:
        assert same_run(read_run(kept / name), read_run(runs / name)) == [], name


def test_serial_budget_sweep_writes_the_budget_table_and_figure(serial):
    _, res, kept = serial
    assert sorted(p.name for p in kept.glob("*.mcap")) == RUNS
    assert all(key_file(kept / n).is_file() for n in RUNS)
    md = (res.experiment.output / "results.md").read_text()
    assert "## Error against particles" in md and "| particles | apf | hmm |" in md
    for n in (4, 8):
        row = next(line for line in md.splitlines() if line.startswith(f"| {n} | "))
        for lab in ("apf", "hmm"):
            m = sum(s["mean_mm"] for s in res.summaries[f"{lab}-p{n}"].values()) / 2
            assert f"{m:.1f} ± " in row
    assert any(p.name == "budget.png" and is_png(p) for p in res.figures)


def test_two_workers_give_the_serial_run_files(serial, cluster, capsys):
    path, res, kept = serial
    _clear_runs(res)
    dist = run_experiment(load_experiment(path), progress=True, figures=False, scheduler=cluster)
    _same_as_serial(res.experiment.output / "runs", kept)
    # the tables from the run files agree too, but for the filter speed
    for a, b in zip(res.rows, dist.rows):
        assert {k: repr(v) for k, v in a.items() if not k.startswith("fps")} == \
            {k: repr(v) for k, v in b.items() if not k.startswith("fps")}
    err = capsys.readouterr().err
    assert "[10/10 tasks" in err and "small: sequence" in err and "small: models" in err
    assert err.count(": tracked in ") == 8


def test_killed_sweep_started_again_tracks_only_the_unfinished_runs(serial, cluster, capsys):
    path, res, kept = serial
    runs = _clear_runs(res)
    cli = Path(sys.executable).with_name("bpfsim")
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([str(cli), "experiment", str(path), "--workers", "2", "--no-figures", "--quiet"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list(runs.glob("*.key.json")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)            # the driver and its workers, mid-sweep
        proc.wait()
    done = {p.name: p.stat().st_mtime_ns for p in runs.glob("*.mcap")}
    assert 1 <= len(done) < len(RUNS), f"kill came too late or too early: {sorted(done)}"
    assert list(runs.glob("*.partial")), "the kill should leave runs part-way"

    run_experiment(load_experiment(path), progress=True, figures=False, scheduler=cluster)
    err = capsys.readouterr().err
    reused = {line.split("small: ")[1].split(":")[0] for line in err.splitlines() if ": reused in " in line}
    tracked = {line.split("small: ")[1].split(":")[0] for line in err.splitlines() if ": tracked in " in line}
    as_names = {n.removesuffix(".mcap").replace("-seed", " seed ") for n in done}
    assert reused == as_names and len(tracked) == len(RUNS) - len(done) and not reused & tracked
    assert {n: (runs / n).stat().st_mtime_ns for n in done} == done      # finished runs untouched
    assert not list(runs.glob("*.partial"))
    _same_as_serial(runs, kept)


def test_a_failing_run_is_reported_and_the_others_finish(serial, cluster, capsys):
    path, res, kept = serial
    runs = _clear_runs(res)
    blocker = runs / "hmm-p4-seed2.mcap.partial"
    blocker.mkdir(parents=True)                       # the run file cannot be written there
    # the command line lists the failure, with the run's name and error, and exits 1
    assert main(["experiment", str(path), "--scheduler", cluster, "--no-figures", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "1 of 10 task(s)" in err and f"  small: hmm-p4 seed 2: IsADirectoryError: [Errno 21] Is a directory: " \
        f"'{blocker}'" in err
    others = [n for n in RUNS if n != "hmm-p4-seed2.mcap"]
    assert sorted(p.name for p in runs.glob("*.mcap")) == others          # the others finished
    assert all(key_file(runs / n).is_file() for n in others)
    # once fixed, only that run is tracked
    blocker.rmdir()
    before = {n: (runs / n).stat().st_mtime_ns for n in others}
    assert main(["experiment", str(path), "--scheduler", cluster, "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert err.count(": tracked in ") == 1 and "small: hmm-p4 seed 2: tracked in" in err
    assert {n: (runs / n).stat().st_mtime_ns for n in others} == before
    _same_as_serial(runs, kept)


def test_runs_failed_lists_every_failure():
    exc = RunsFailed([("x: apf seed 1", "ValueError: bad"), ("x: hmm seed 1", "not run: x: models failed")], 9)
    assert str(exc) == "2 of 9 task(s) failed: x: apf seed 1: ValueError: bad; x: hmm seed 1: not run: x: models failed"


def test_bad_workers_and_scheduler_are_clear_errors(serial, capsys):
    path, _, _ = serial
    assert main(["experiment", str(path), "--workers", "0"]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err
    assert main(["experiment", str(path), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["experiment", str(path), "--scheduler", "127.0.0.1:1"]) == 2
    assert "expected an address like tcp://host:8786" in capsys.readouterr().err
