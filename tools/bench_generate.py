"""Benchmark scene -> sequence generation: frames/s and where the time goes.

Usage::

    PYOPENGL_PLATFORM=osmesa .venv/bin/python tools/bench_generate.py [--scene scenes/walk-s16.toml]
        [--frames 60] [--runs 3] [--workers 2]

Steps: load (parse the scene and build the motion once; not timed in the rate) ->
run (``--runs`` times :func:`bpfsim.generate.generate` of the first ``--frames``
frames into a temporary folder, each with a fresh renderer) -> report (median
frames/s over the runs, counting a frame as all its cameras, and the median time
per frame of each stage; worker-thread stages overlap rendering, so they can add
up to more than the wall time per frame).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", type=Path, default=ROOT / "scenes" / "walk-s16.toml")
    p.add_argument("--frames", type=int, default=60, help="frames per run")
    p.add_argument("--runs", type=int, default=3, help="runs; the median is reported")
    p.add_argument("--workers", type=int, default=2, help="generate()'s worker threads (0: serial)")
    args = p.parse_args(argv)
    if args.frames < 1 or args.runs < 1 or args.workers < 0:
        p.error("--frames and --runs must be >= 1, --workers >= 0")
    return args


def load(scene: Path):
    from bpfsim.generate import prepare
    from bpfsim.scene import load_scene

    spec = load_scene(scene)
    return spec, prepare(spec)


def run(spec, prepared, frames: int, runs: int, workers: int) -> list:
    from bpfsim.generate import GenerateStats, generate

    out = []
    with tempfile.TemporaryDirectory(prefix="bench_generate_") as tmp:
        for k in range(runs):
            stats = GenerateStats()
            path = generate(spec, Path(tmp) / f"run{k}.mcap", frames=frames, workers=workers,
                            prepared=prepared, stats=stats)
            stats.size_mb = path.stat().st_size / 1e6
            out.append(stats)
            print(f"run {k + 1}/{runs}: {stats.fps:.2f} frames/s", file=sys.stderr)
    return out


def report(spec, prepared, runs: list, workers: int) -> None:
    from bpfsim.generate import STAGES

    cams = prepared.cameras
    fps = statistics.median(s.fps for s in runs)
    print(f"scene {spec.name}: {runs[0].frames} frames x {len(cams)} cameras at "
          f"{cams[0].width} x {cams[0].height}, {spec.render.backend} renderer, {workers} workers")
    print(f"generation rate: {fps:.2f} frames/s (median of {len(runs)} runs: "
          + ", ".join(f"{s.fps:.2f}" for s in runs) + ")")
    print(f"wall time per frame: {1000.0 / fps:.1f} ms; stage time per frame (median):")
    for st in STAGES:
        if st == "load":
            continue
        ms = statistics.median(s.per_frame_ms()[st] for s in runs)
        print(f"  {st:9s} {ms:7.1f} ms")
    size = statistics.median(s.size_mb for s in runs)
    print(f"MCAP size: {size:.1f} MB for {runs[0].frames} frames ({size / runs[0].frames:.3f} MB/frame)")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    spec, prepared = load(args.scene)                                   # load
    runs = run(spec, prepared, args.frames, args.runs, args.workers)    # run
    report(spec, prepared, runs, args.workers)                          # report
    return 0


if __name__ == "__main__":
    sys.exit(main())
