"""Benchmark the tracker: likelihood evaluations per second and frames per second.

    .venv/bin/python tools/bench_track.py [--sequence SEQ.mcap] [--particles 40] [--layers 5]
                                          [--terms edge,silhouette,coverage] [--threads N] [--json]

Without ``--sequence`` it generates ``scenes/walk-s16.toml`` into ``out/``
first (once).  Prints the median over ``--runs`` runs of: the weighting
function alone (log_weights on N particles, all cameras), and a whole
standard-APF run through ``bpfsim.tracking.track_sequence`` (filter wall time
per frame, evidence decoding excluded), with ``--threads`` numba threads
(default: numba's, one per allowed CPU).  ``tools/bench_likelihood.py``
measures the evaluation per particle at 40 and 4000 particles and the bare
filter step on 1 and 2 threads.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def walk_sequence() -> Path:
    """out/walk-s16.mcap, generated from scenes/walk-s16.toml the first time."""
    sequence = ROOT / "out" / "walk-s16.mcap"
    if not sequence.exists():
        from bpfsim.cli import main as cli

        cli(["generate", str(ROOT / "scenes" / "walk-s16.toml"), "-o", str(sequence)])
    return sequence


def load(sequence: Path | None):
    from bpfsim.seqio import read_sequence

    sequence = walk_sequence() if sequence is None else sequence
    return sequence, read_sequence(sequence)


def bench_likelihood(seq, n: int, terms, repeats: int = 200) -> float:
    from tracker.weighting import Evidence, log_weights

    rng = np.random.default_rng(0)
    ev = Evidence(seq.cameras, seq.silhouettes[10], seq.edges[10])
    x = seq.gt_config[10] + 0.02 * rng.standard_normal((n, 31))
    log_weights(seq.body, x, ev, terms=terms)  # compile / warm up
    t = time.perf_counter()
    for _ in range(repeats):
        log_weights(seq.body, x, ev, terms=terms)
    return n * repeats / (time.perf_counter() - t)


def bench_run(seq, n: int, layers: int, frames: int, seed: int, terms) -> float:
    from bpfsim.tracking import RunConfig, track_sequence

    res = track_sequence(seq, RunConfig(method="apf", particles=n, layers=layers, seed=seed, terms=terms), stop=frames)
    return float(np.sum(res.seconds[1:]) and (len(res.seconds) - 1) / np.sum(res.seconds[1:]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", type=Path, default=None)
    ap.add_argument("--particles", type=int, default=40)
    ap.add_argument("--layers", type=int, default=5)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--terms", default="edge,silhouette", help="weighting terms (tracker.weighting.TERMS)")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    a = ap.parse_args(argv)
    import numba

    if a.threads is not None:
        numba.set_num_threads(a.threads)
    terms = tuple(a.terms.split(","))
    path, seq = load(a.sequence)
    C = len(seq.cameras)
    ev = [bench_likelihood(seq, a.particles, terms) for _ in range(a.runs)]
    fps = [bench_run(seq, a.particles, a.layers, a.frames, seed=s, terms=terms) for s in range(a.runs)]
    if a.json:
        print(json.dumps({"sequence": path.name, "cameras": C, "terms": list(terms), "threads": numba.get_num_threads(),
                          "runs": a.runs, "evaluations_per_s": {"median": statistics.median(ev), "runs": ev,
                                                                 "particles_per_call": a.particles},
                          "frames_per_s": {"median": statistics.median(fps), "runs": fps, "particles": a.particles,
                                           "layers": a.layers, "frames": a.frames}}, indent=1))
        return 0
    print(f"numba threads: {numba.get_num_threads()}")
    print(f"sequence {path.name}: {C} cameras, {seq.cameras[0].width} x {seq.cameras[0].height} px; "
          f"terms {'+'.join(terms)}")
    print(f"likelihood evaluations/s ({a.particles} particles per call): median {statistics.median(ev):,.0f} "
          f"(runs: {', '.join(f'{v:,.0f}' for v in ev)})")
    print(f"tracking frames/s (APF {a.particles} x {a.layers}, {a.frames} frames): median {statistics.median(fps):.1f} "
          f"(runs: {', '.join(f'{v:.1f}' for v in fps)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
