"""Benchmark scene -> sequence generation: frames/s and where the time goes, cones against mesh.

Usage::

    tools/run python tools/bench_generate.py [--scene scenes/walk-s16.toml --scene scenes/walk-s16-mesh.toml]
        [--frames 60] [--runs 3] [--workers 2] [--cores 1] [--json]

Steps: load (parse every scene and build its motion -- and, for a mesh scene, the
retargeted mesh and its skinning matrices -- once; not timed in the rate) -> run
(``--runs`` rounds; each round runs :func:`bpfsim.generate.generate` of the first
``--frames`` frames of every scene in turn into a temporary folder, each with a fresh
renderer, so a noisy shared machine slows all scenes alike) -> report (per scene the
median frames/s over the runs, counting a frame as all its cameras, and the median time
per frame of each stage; worker-thread stages overlap rendering, so they can add up to
more than the wall time per frame; ``--json`` prints one JSON object instead).

``--cores N`` pins the process to its first ``N`` allowed CPUs (``os.sched_setaffinity``)
and gives Mesa's llvmpipe ``N`` render threads (``LP_NUM_THREADS``, read when the first
GL context is made), so ``--cores 1`` measures generation on one core.  The report states
the cores, the llvmpipe threads and the worker threads it ran with.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCENES = [ROOT / "scenes" / "walk-s16.toml", ROOT / "scenes" / "walk-s16-mesh.toml"]


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", type=Path, action="append", default=None,
                   help="scene file; repeat to compare (default: walk-s16 and walk-s16-mesh)")
    p.add_argument("--frames", type=int, default=60, help="frames per run")
    p.add_argument("--runs", type=int, default=3, help="runs per scene; the median is reported")
    p.add_argument("--workers", type=int, default=2, help="generate()'s worker threads (0: serial)")
    p.add_argument("--cores", type=int, default=None, help="pin to this many CPUs (default: all allowed)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    args = p.parse_args(argv)
    if args.frames < 1 or args.runs < 1 or args.workers < 0 or (args.cores is not None and args.cores < 1):
        p.error("--frames, --runs and --cores must be >= 1, --workers >= 0")
    args.scene = args.scene or DEFAULT_SCENES
    return args


def pin(cores: int | None) -> dict:
    """Restrict the process to ``cores`` CPUs and llvmpipe to as many threads; what it runs on."""
    allowed = sorted(os.sched_getaffinity(0))
    if cores is not None:
        if cores > len(allowed):
            raise SystemExit(f"bench_generate: --cores {cores}, but only {len(allowed)} CPUs are allowed")
        os.sched_setaffinity(0, allowed[:cores])
        os.environ["LP_NUM_THREADS"] = str(cores)     # Mesa's own variable, read at GL start-up
    used = sorted(os.sched_getaffinity(0))
    return {"cpus": used, "cores": len(used), "llvmpipe_threads": os.environ.get("LP_NUM_THREADS", "default")}


def load(scenes):
    from bpfsim.generate import prepare
    from bpfsim.scene import load_scene

    out = []
    for path in scenes:
        spec = load_scene(path)
        out.append((spec, prepare(spec)))
    return out


def run(loaded, frames: int, runs: int, workers: int) -> dict:
    from bpfsim.generate import GenerateStats, generate

    out = {spec.name: [] for spec, _ in loaded}
    with tempfile.TemporaryDirectory(prefix="bench_generate_") as tmp:
        for k in range(runs):
            for spec, prepared in loaded:
                stats = GenerateStats()
                path = generate(spec, Path(tmp) / f"{spec.name}-{k}.mcap", frames=frames, workers=workers,
                                prepared=prepared, stats=stats)
                stats.size_mb = path.stat().st_size / 1e6
                out[spec.name].append(stats)
                print(f"run {k + 1}/{runs} {spec.name}: {stats.fps:.2f} frames/s", file=sys.stderr)
    return out


def summary(loaded, results: dict, workers: int, where: dict) -> dict:
    from bpfsim.generate import STAGES

    scenes = {}
    for spec, prepared in loaded:
        runs = results[spec.name]
        cams = prepared.cameras
        scenes[spec.name] = {
            "body": spec.body.model, "renderer": spec.render.backend, "frames": runs[0].frames,
            "cameras": len(cams), "width": cams[0].width, "height": cams[0].height,
            "fps_median": statistics.median(s.fps for s in runs), "fps_runs": [s.fps for s in runs],
            "stage_ms_per_frame": {st: statistics.median(s.per_frame_ms()[st] for s in runs)
                                   for st in STAGES if st != "load"},
            "mcap_mb": statistics.median(s.size_mb for s in runs),
        }
    return {"workers": workers, **where, "scenes": scenes}


def report(res: dict) -> None:
    print(f"{res['cores']} core(s) (CPUs {res['cpus']}), llvmpipe threads {res['llvmpipe_threads']}, "
          f"{res['workers']} worker threads")
    for name, r in res["scenes"].items():
        print(f"scene {name} ({r['body']}): {r['frames']} frames x {r['cameras']} cameras at "
              f"{r['width']} x {r['height']}, {r['renderer']} renderer")
        print(f"  generation rate: {r['fps_median']:.2f} frames/s (median of {len(r['fps_runs'])} runs: "
              + ", ".join(f"{v:.2f}" for v in r["fps_runs"]) + ")")
        print(f"  wall time per frame: {1000.0 / r['fps_median']:.1f} ms; stage time per frame (median):")
        for st, ms in r["stage_ms_per_frame"].items():
            print(f"    {st:9s} {ms:7.1f} ms")
        print(f"  MCAP size: {r['mcap_mb']:.1f} MB for {r['frames']} frames ({r['mcap_mb'] / r['frames']:.3f} MB/frame)")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    where = pin(args.cores)
    loaded = load(args.scene)                                           # load
    results = run(loaded, args.frames, args.runs, args.workers)         # run
    res = summary(loaded, results, args.workers, where)                 # report
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        report(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
