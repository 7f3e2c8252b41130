"""Benchmark an experiment's tracking runs: one process against dask.distributed workers.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 .venv/bin/python tools/bench_sweep.py
        [--seeds 4] [--frames 235] [--particles 40] [--layers 5] [--workers 2] [--repeats 3] [--json]

The sweep: standard APF (diagonal P) and the HMM method, ``--particles`` x
``--layers``, the first ``--frames`` frames (default all 235) of ``out/walk-s16.mcap`` (rendered
from ``scenes/walk-s16.toml`` first if missing), each with ``--seeds`` seeds:
2 x seeds tracking runs (8 by default).  The sequence and the models (a walking
model trained on CMU 35_01 and 07_01, 10 states) are made before any timing,
so only tracking is timed: each repeat deletes the run files and runs the
whole experiment in a new process (with ``OMP_NUM_THREADS=1
OPENBLAS_NUM_THREADS=1``), no figures, as

* ``serial``: ``bpfsim experiment FILE --workers 1`` -- every run in that
  process, one after another (numba's kernels with their default threads);
* ``dask-1``: ``run_distributed(exp, workers=1)`` -- a LocalCluster of one
  single-threaded worker process;
* ``dask-N``: ``bpfsim experiment FILE --workers N`` -- a LocalCluster of N
  single-threaded worker processes.

Every time counts the process start (imports), the reuse checks of sequence
and models and the results tables; the dask ones also the cluster's start
and stop, the workers' imports and each worker's decoding of the frames it
tracks.  ``speedup`` is ``dask-1 / dask-N`` (N workers against one, the same
code path), ``speedup_vs_serial`` is ``serial / dask-N``.

The settings alternate within each repeat so that both see the same load.
Prints the median wall time (s) of each, the speed-up ``serial / dask-N``,
and the machine's load average before and after (the machine is shared:
compare settings of the same run only).  Every run file of every repeat is
checked against the first serial one (``bpfsim.runlog.same_run``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def experiment_text(seq: Path, out: Path, seeds: int, frames: int, particles: int, layers: int) -> str:
    cmu = ROOT / "scenes" / "cmu"
    return f'''name = "bench-sweep"
sequence = "{seq.as_posix()}"
output = "{out.as_posix()}"
seeds = {list(range(1, seeds + 1))}
frames = {frames}

[models]
seed = 0
states = 10
max_iter = 50
[models.activities]
walk = ["{(cmu / '35_01.amc').as_posix()}", "{(cmu / '07_01.amc').as_posix()}"]

[[run]]
label = "apf-diag"
method = "apf"
particles = {particles}
layers = {layers}
noise_cov = "diagonal"

[[run]]
label = "hmm-diag"
method = "hmm"
particles = {particles}
layers = {layers}
noise_cov = "diagonal"
'''


def load_average() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:                       # pragma: no cover
        return []


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="seeds per run (2 runs: apf-diag, hmm-diag)")
    ap.add_argument("--frames", type=int, default=235, help="frames tracked per run (235: the whole walk)")
    ap.add_argument("--particles", type=int, default=40)
    ap.add_argument("--layers", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", type=Path, default=ROOT / "out" / "bench-sweep", help="working folder")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    from bpfsim.experiment import ensure_models, load_experiment
    from bpfsim.runlog import read_run, same_run

    sys.path.insert(0, str(ROOT / "tools"))
    from bench_track import walk_sequence

    seq = walk_sequence()
    args.work.mkdir(parents=True, exist_ok=True)
    path = args.work / "bench-sweep.toml"
    path.write_text(experiment_text(seq, args.work / "out", args.seeds, args.frames, args.particles, args.layers))
    exp = load_experiment(path)
    ensure_models(exp, progress=not args.json)             # trained once, before any timing
    runs = exp.output / "runs"
    n_runs = len(exp.runs) * len(exp.seeds)
    cli = Path(sys.executable).with_name("bpfsim")
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    base = [str(cli), "experiment", str(path), "--no-figures", "--quiet", "--workers"]
    one = [sys.executable, "-c", "import sys; from bpfsim.experiment import load_experiment; "
           "from bpfsim.distributed import run_distributed; "
           "run_distributed(load_experiment(sys.argv[1]), workers=1, progress=False, figures=False)", str(path)]
    settings = {"serial": base + ["1"], "dask-1": one, f"dask-{args.workers}": base + [str(args.workers)]}
    times: dict = {k: [] for k in settings}
    reference = None
    load_before = load_average()
    for rep in range(args.repeats):
        order = list(settings) if rep % 2 == 0 else list(settings)[::-1]      # alternate: same load for all
        for name in order:
            shutil.rmtree(runs, ignore_errors=True)
            t0 = time.perf_counter()
            subprocess.run(settings[name], env=env, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
            times[name].append(time.perf_counter() - t0)
            logs = {p.name: read_run(p) for p in sorted(runs.glob("*.mcap"))}
            assert len(logs) == n_runs, f"{name}: {len(logs)} run files, expected {n_runs}"
            if reference is None:
                reference = logs
            bad = {n: d for n, log in logs.items() if (d := same_run(reference[n], log))}
            assert not bad, f"{name}: run files differ from the first run: {bad}"
            if not args.json:
                print(f"repeat {rep + 1}/{args.repeats} {name}: {times[name][-1]:.1f} s", file=sys.stderr)
    med = {k: statistics.median(v) for k, v in times.items()}
    par = f"dask-{args.workers}"
    out = {"runs": n_runs, "frames": args.frames, "particles": args.particles, "layers": args.layers,
           "sequence": str(seq), "repeats": args.repeats, "cores": os.cpu_count(),
           "times_s": times, "median_s": med, "speedup": med["dask-1"] / med[par],
           "speedup_vs_serial": med["serial"] / med[par],
           "load_average_before": load_before, "load_average_after": load_average(),
           "identical_run_files": True}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{n_runs} tracking runs ({args.particles} x {args.layers}, {args.frames} frames of {seq.name}); "
              f"median of {args.repeats}:")
        for k, v in med.items():
            print(f"  {k:8s} {v:7.1f} s   ({', '.join(f'{t:.1f}' for t in times[k])})")
        print(f"  speed-up dask-1 / {par}: {out['speedup']:.2f} x, serial / {par}: {out['speedup_vs_serial']:.2f} x; "
              f"load average before {load_before}, after {out['load_average_after']}; "
              "run files identical in every repeat")
    return 0


if __name__ == "__main__":
    sys.exit(main())
