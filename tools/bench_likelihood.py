"""Benchmark the weighting function and the filter step on a generated sequence.

    tools/run python tools/bench_likelihood.py [--sequence SEQ.mcap] [--runs 7] [--threads 1,2] [--json]

Measures, on real evidence (frame 10 of ``out/walk-s16.mcap``, generated from
``scenes/walk-s16.toml`` first if missing; 4 cameras):

* **microseconds per likelihood evaluation**: wall time (and CPU time of the
  process, which load from other processes inflates less) of one call of
  ``tracker.weighting.log_weights(model, x, evidence)`` (the default terms,
  edge + silhouette; forward kinematics, joint limits and the intersection
  test included) on N particles near the ground truth, divided by N, for
  N = 40 and N = 4000, with one numba thread;
* **samples per evaluation**: the edge and silhouette sample points of one
  configuration over all cameras (:class:`tracker.weighting.SamplePattern`);
* **filter frames/s**: standard APF (:class:`tracker.apf.AnnealedPF`,
  Gaussian dispersion with the default ``P``) at 40 particles x 5 layers,
  frames 1..F of the sequence, frames / sum of the ``FrameResult.seconds`` of
  the steps (evidence building excluded), for each thread count of
  ``--threads`` (numba threads; pin the process with ``taskset`` to control
  the cores).

Every figure is the median of ``--runs`` runs; the thread counts are
interleaved within each run so that load from other processes hits them
alike.  Runs with another ``PYTHONPATH`` (an older worktree) measure older
code with the same script: it uses only the public API.  Set
``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from bench_track import load  # noqa: E402  (the same sequence, generated once when missing)


def us_per_evaluation(seq, ev, n: int, target_s: float = 0.25) -> tuple[float, float]:
    """Wall time and CPU time (this process) per configuration of log_weights on n particles, us."""
    from tracker.weighting import log_weights

    rng = np.random.default_rng(n)
    x = seq.gt_config[10] + 0.02 * rng.standard_normal((n, 31))
    log_weights(seq.body, x, ev)                       # compile / warm up
    t = time.perf_counter()
    log_weights(seq.body, x, ev)
    one = max(time.perf_counter() - t, 1e-6)
    repeats = max(3, int(target_s / one))
    t, c = time.perf_counter(), time.process_time()
    for _ in range(repeats):
        log_weights(seq.body, x, ev)
    return 1e6 * (time.perf_counter() - t) / (repeats * n), 1e6 * (time.process_time() - c) / (repeats * n)


def filter_fps(seq, P, evidences, n: int, layers: int, seed: int) -> float:
    """Frames/s of AnnealedPF.step (standard APF) over the given frames' evidence."""
    from tracker.apf import AnnealedPF
    from tracker.dynamics import GaussianDynamics
    from tracker.weighting import log_weights

    pf = AnnealedPF(GaussianDynamics(P), n, layers, 0.5, "systematic", np.random.default_rng(seed))
    pf.start(seq.gt_config[0])
    secs = [pf.step(partial(log_weights, seq.body, evidence=ev)).seconds for ev in evidences]
    return len(secs) / sum(secs)


def samples_per_evaluation(n_cameras: int) -> dict:
    from tracker.weighting import SamplePattern

    p = SamplePattern.default()
    edge = 10 * n_cameras * 2 * p.edge_s.size
    sil = 10 * n_cameras * p.sil_s.size * p.sil_u.size
    return {"edge": edge, "silhouette": sil, "total": edge + sil}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", type=Path, default=None)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--sizes", default="40,4000", help="particle counts of the evaluation benchmark")
    ap.add_argument("--threads", default="1,2", help="numba thread counts of the filter benchmark")
    ap.add_argument("--particles", type=int, default=40)
    ap.add_argument("--layers", type=int, default=5)
    ap.add_argument("--frames", type=int, default=60, help="frames per filter run")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    a = ap.parse_args(argv)
    import numba

    from tracker.weighting import Evidence

    sizes = [int(s) for s in a.sizes.split(",") if s]
    threads = [int(s) for s in a.threads.split(",") if s]
    path, seq = load(a.sequence)
    from bpfsim.training import default_dispersion

    P = default_dispersion()
    C = len(seq.cameras)
    ev10 = Evidence(seq.cameras, seq.silhouettes[10], seq.edges[10])
    F = min(a.frames + 1, seq.gt_config.shape[0])
    evs = [Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t]) for t in range(1, F)]
    per_eval = {n: [] for n in sizes}
    per_eval_cpu = {n: [] for n in sizes}
    fps = {k: [] for k in threads}
    for run in range(a.runs):
        numba.set_num_threads(1)
        for n in sizes:
            wall, cpu = us_per_evaluation(seq, ev10, n)
            per_eval[n].append(wall)
            per_eval_cpu[n].append(cpu)
        for k in threads:
            numba.set_num_threads(k)
            fps[k].append(filter_fps(seq, P, evs, a.particles, a.layers, seed=run))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    out = {
        "sequence": path.name,
        "cameras": C,
        "image": [seq.cameras[0].width, seq.cameras[0].height],
        "runs": a.runs,
        "cpus_allowed": len(os.sched_getaffinity(0)),
        "omp_threads": os.environ.get("OMP_NUM_THREADS"),
        "samples_per_evaluation": samples_per_evaluation(C),
        "us_per_evaluation_1_thread": {str(n): {"median": statistics.median(v), "runs": v} for n, v in per_eval.items()},
        "cpu_us_per_evaluation_1_thread": {str(n): {"median": statistics.median(v), "runs": v}
                                           for n, v in per_eval_cpu.items()},
        "filter": {"particles": a.particles, "layers": a.layers, "frames": F - 1},
        "filter_frames_per_s": {str(k): {"median": statistics.median(v), "runs": v} for k, v in fps.items()},
    }
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    s = out["samples_per_evaluation"]
    print(f"sequence {path.name}: {C} cameras, {out['image'][0]} x {out['image'][1]} px; {a.runs} runs; "
          f"{out['cpus_allowed']} CPUs allowed")
    print(f"samples per evaluation: {s['edge']} edge + {s['silhouette']} silhouette = {s['total']}")
    for n, v in per_eval.items():
        print(f"us per evaluation, N = {n}, 1 thread: wall median {statistics.median(v):.2f} "
              f"(runs: {', '.join(f'{u:.2f}' for u in v)}); CPU median {statistics.median(per_eval_cpu[n]):.2f}")
    for k, v in fps.items():
        print(f"filter frames/s, APF {a.particles} x {a.layers}, {F - 1} frames, {k} thread(s): "
              f"median {statistics.median(v):.1f} (runs: {', '.join(f'{u:.1f}' for u in v)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
