"""Benchmark ``bpfsim track`` end to end: whole-run frames/s and start-up time, start-up included.

Usage::

    tools/run python tools/bench_run.py [--sequence out/walk-s16.mcap] [--method apf] [--particles 40]
        [--layers 5] [--runs 5] [--cores 1 2] [--tree /tmp/e-base --tree .] [--json]

What is timed: the ``bpfsim track`` *process*, as a user runs it (``python -m bpfsim.cli track SEQ
-o RUN --seed 1``; ``tools/run``'s setup check left out), from its start to its exit: Python's
own start, imports, opening the sequence, loading the compiled kernels from numba's cache,
every frame (decoding, filtering, health, error, the run-file record) and closing the run file.

* ``fps_whole`` -- frames tracked (the summary's ``frames``: frame 0 is the start, not tracked)
  over the process's wall time;
* ``startup_s`` -- wall time of the same command with ``--frames 1``: everything up to the
  first tracked frame (the process ends after frame 0 and the run file's close);
* ``cpu_s`` -- user + system CPU time of the whole-run process (all its threads): on a machine
  shared with other work the wall time includes waiting, the CPU time does not;
* ``fps_filter`` -- the summary's ``fps``: the filter step alone (its wall time per frame).

Steps: setup (a sequence is generated into ``out/`` when the default one is missing; one untimed
3-frame run per tree, so that numba's cache holds its kernels, as ``tools/setup.sh`` makes sure) -> run
(``--runs`` rounds; in each round every ``--tree`` at every ``--cores`` value in turn, so a noisy
machine slows all settings alike; ``--cores N`` pins the process to the first ``N`` CPUs this
process may use, and sets ``OMP_NUM_THREADS=OPENBLAS_NUM_THREADS=1``, ``NUMBA_NUM_THREADS=N``)
-> check (every setting's run file is the same run as the first's, timing fields aside:
:func:`bpfsim.runlog.same_run`) -> report (medians, and every run; ``--json``: one JSON object).

``--tree PATH`` runs the code of another checkout (``PYTHONPATH=PATH``, run from ``PATH``),
e.g. a detached worktree of an older commit (``git worktree add --detach /tmp/e-base COMMIT``),
with this checkout's virtual environment; repeat it to compare.  Default: this checkout.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sequence", type=Path, default=ROOT / "out" / "walk-s16.mcap",
                   help="sequence to track (default out/walk-s16.mcap, generated when missing)")
    p.add_argument("--method", default="apf", help="tracking method (default apf)")
    p.add_argument("--models", type=Path, default=None, help="activity models, for hmm and hybrid")
    p.add_argument("--particles", type=int, default=40)
    p.add_argument("--layers", type=int, default=5)
    p.add_argument("--frames", type=int, default=None, help="track only the first N frames (default all)")
    p.add_argument("--runs", type=int, default=5, help="rounds; medians are reported (default 5)")
    p.add_argument("--cores", type=int, nargs="+", default=[1, 2],
                   help="pin to this many CPUs, one setting each (default 1 2)")
    p.add_argument("--tree", type=Path, action="append", default=None,
                   help="checkout whose code runs (repeat to compare; default this one)")
    p.add_argument("--python", default=sys.executable, help="interpreter (default this one)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    a = p.parse_args(argv)
    if a.runs < 1 or any(c < 1 for c in a.cores):
        p.error("--runs and --cores must be >= 1")
    allowed = sorted(os.sched_getaffinity(0))
    if max(a.cores) > len(allowed):
        p.error(f"--cores {max(a.cores)}: this process may use {len(allowed)} CPU(s) ({allowed})")
    return a


def ensure_sequence(path: Path) -> Path:
    if not path.exists():
        if path != ROOT / "out" / "walk-s16.mcap":
            raise SystemExit(f"bench_run: {path}: no such sequence file")
        subprocess.run([sys.executable, "-m", "bpfsim.cli", "generate", str(ROOT / "scenes" / "walk-s16.toml"),
                        "-o", str(path)], check=True, cwd=ROOT)
    return path.resolve()


def run_once(a, tree: Path, cores: int, out: Path, frames: int | None) -> dict:
    """One ``bpfsim track`` process: wall and CPU seconds, and its summary."""
    cpus = sorted(os.sched_getaffinity(0))[:cores]
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1", NUMBA_NUM_THREADS=str(cores), PYOPENGL_PLATFORM="osmesa")
    cmd = [a.python, "-m", "bpfsim.cli", "track", str(a.sequence), "-o", str(out), "--method", a.method,
           "--particles", str(a.particles), "--layers", str(a.layers), "--seed", "1", "--force", "--quiet"]
    if a.models:
        cmd += ["--models", str(a.models.resolve())]
    if frames:
        cmd += ["--frames", str(frames)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True,
                          preexec_fn=lambda: os.sched_setaffinity(0, cpus))
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"bench_run: {' '.join(cmd)} (in {tree}) failed:\n{proc.stderr[-3000:]}")
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "summary": summary}


def main(argv=None) -> int:
    a = parse_args(argv)
    a.sequence = ensure_sequence(a.sequence)
    trees = [t.resolve() for t in (a.tree or [ROOT])]
    settings = [(t, c) for t in trees for c in a.cores]
    runs = {s: [] for s in settings}
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        tmp = Path(tmp)
        firsts = {}
        for tree in trees:            # untimed: fills numba's cache for that tree's kernels, if not yet there
            run_once(a, tree, max(a.cores), tmp / "warm.mcap", 3)
        for r in range(a.runs):
            for k, (tree, cores) in enumerate(settings):
                out = tmp / f"run-{k}.mcap"
                whole = run_once(a, tree, cores, out, a.frames)
                start = run_once(a, tree, cores, tmp / f"start-{k}.mcap", 1)
                s = whole["summary"]
                runs[(tree, cores)].append({
                    "fps_whole": s["frames"] / whole["wall_s"], "wall_s": whole["wall_s"], "cpu_s": whole["cpu_s"],
                    "startup_s": start["wall_s"], "startup_cpu_s": start["cpu_s"], "fps_filter": s["fps"],
                    "frames": s["frames"], "mean_mm": s["mean_mm"]})
                if r == 0:
                    firsts[(tree, cores)] = tmp / f"first-{k}.mcap"
                    out.replace(firsts[(tree, cores)])
        from bpfsim.runlog import read_run, same_run

        ref = read_run(firsts[settings[0]])
        same = {s: not same_run(ref, read_run(firsts[s])) for s in settings}
    keys = ("fps_whole", "wall_s", "cpu_s", "startup_s", "startup_cpu_s", "fps_filter")
    report = {
        "sequence": str(a.sequence), "method": a.method, "particles": a.particles, "layers": a.layers,
        "frames": runs[settings[0]][0]["frames"], "runs": a.runs, "threads": 1,
        "settings": [{"tree": str(t), "cores": c, "same_run_as_first": same[(t, c)],
                      "median": {k: statistics.median(x[k] for x in runs[(t, c)]) for k in keys},
                      "runs": runs[(t, c)]} for t, c in settings],
    }
    if a.json:
        print(json.dumps(report))
    else:
        print(f"bpfsim track {Path(a.sequence).name}, {a.method} {a.particles} x {a.layers}, "
              f"{report['frames']} frames tracked, seed 1; medians of {a.runs} runs, one BLAS/OpenMP thread; "
              "start-up included")
        for st in report["settings"]:
            m = st["median"]
            print(f"  {st['tree']}  {st['cores']} core(s): whole run {m['fps_whole']:.1f} frames/s "
                  f"({m['wall_s']:.2f} s wall, {m['cpu_s']:.2f} s CPU); start-up to frame 1 {m['startup_s']:.2f} s "
                  f"({m['startup_cpu_s']:.2f} s CPU); filter step alone {m['fps_filter']:.1f} frames/s; "
                  f"same run as the first setting: {'yes' if st['same_run_as_first'] else 'NO'}")
            print("      whole-run frames/s per run: " + ", ".join(f"{x['fps_whole']:.1f}" for x in st["runs"]))
    return 0 if all(same.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
