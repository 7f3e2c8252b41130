"""Benchmark scene -> sequence generation: frames/s, in-process against worker processes, cones against mesh.

Usage::

    tools/run python tools/bench_generate.py [--scene scenes/walk-s16.toml --scene scenes/walk-s16-mesh.toml]
        [--frames 60] [--runs 3] [--processes 1 2] [--workers 2] [--cores 2] [--lp-threads N] [--json]

Steps: setup (``--cores N`` pins the process -- and so the worker processes it starts -- to
its first ``N`` allowed CPUs with ``os.sched_setaffinity``; ``--lp-threads`` sets Mesa's
llvmpipe render threads, ``LP_NUM_THREADS``, read when a GL context is made: by default
``N`` for the in-process path and ``N // processes`` in each worker process) -> run
(``--runs`` rounds; each round calls :func:`bpfsim.generate.generate` on the first
``--frames`` frames of every scene with every ``--processes`` value in turn, into a
temporary folder, so a noisy shared machine slows all settings alike; every call is
complete and cold: scene load, worker start-up and GL contexts included) -> report.

Three rates per setting, each the median over the runs, a frame counting all its cameras:

* ``fps_total`` -- start-up included: frames / the whole ``generate()`` call (scene load,
  mesh skinning set-up, worker processes' start-up, GL contexts, writing, closing); what
  ``bpfsim generate`` achieves on a run of ``--frames`` frames, less Python's own start.
* ``fps_steady`` -- start-up excluded: frames after the first written batch (one frame, or
  one worker chunk of :data:`bpfsim.generate.CHUNK_FRAMES`) / the time after it; what a
  long sequence approaches.
* ``fps_loop`` -- :attr:`GenerateStats.fps`: frames / the frame loop (after the load stage;
  worker start-up that outlasts the load is in it).

Also the median time per frame of each stage, summed over threads and processes (so on
several cores they add up to more than the wall time per frame).  ``--processes 1`` is the
in-process path (render here, ``--workers`` threads for the rest); ``--json`` prints one
JSON object instead of the text report.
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
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
DEFAULT_SCENES = [ROOT / "scenes" / "walk-s16.toml", ROOT / "scenes" / "walk-s16-mesh.toml"]
RATES = ("fps_total", "fps_steady", "fps_loop")


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", type=Path, action="append", default=None,
                   help="scene file; repeat to compare (default: walk-s16 and walk-s16-mesh)")
    p.add_argument("--frames", type=int, default=60, help="frames per run")
    p.add_argument("--runs", type=int, default=3, help="runs per setting; the median is reported")
    p.add_argument("--processes", type=int, nargs="+", default=[1, 2],
                   help="generate()'s worker processes, one setting each (1: in-process; default 1 2)")
    p.add_argument("--workers", type=int, default=2, help="threads of the in-process path (0: serial)")
    p.add_argument("--cores", type=int, default=None, help="pin to this many CPUs (default: all allowed)")
    p.add_argument("--lp-threads", type=int, default=None,
                   help="llvmpipe threads (LP_NUM_THREADS) everywhere (default: cores, split between processes)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    args = p.parse_args(argv)
    if (args.frames < 1 or args.runs < 1 or args.workers < 0 or min(args.processes) < 1
            or (args.cores is not None and args.cores < 1) or (args.lp_threads is not None and args.lp_threads < 0)):
        p.error("--frames, --runs, --processes and --cores must be >= 1, --workers and --lp-threads >= 0")
    args.scene = args.scene or DEFAULT_SCENES
    return args


def pin(cores: int | None) -> dict:
    """Restrict the process (and its future children) to ``cores`` CPUs; what it runs on."""
    allowed = sorted(os.sched_getaffinity(0))
    if cores is not None:
        if cores > len(allowed):
            raise SystemExit(f"bench_generate: --cores {cores}, but only {len(allowed)} CPUs are allowed")
        os.sched_setaffinity(0, allowed[:cores])
    used = sorted(os.sched_getaffinity(0))
    return {"cpus": used, "cores": len(used)}


def lp_threads(cores: int, processes: int, chosen: int | None) -> str:
    """LP_NUM_THREADS for one setting (what generate() itself picks unless ``--lp-threads``)."""
    return str(chosen if chosen is not None else max(1, cores // processes))


def run(specs, args, cores: int) -> dict:
    from bpfsim.generate import GenerateStats, generate

    out = {(spec.name, p): [] for spec in specs for p in args.processes}
    with tempfile.TemporaryDirectory(prefix="bench_generate_") as tmp:
        for k in range(args.runs):
            for spec in specs:
                for p in args.processes:
                    # the in-process path reads it at its first GL context; workers inherit it
                    os.environ["LP_NUM_THREADS"] = lp_threads(cores, p, args.lp_threads)
                    stats = GenerateStats()
                    path = generate(spec, Path(tmp) / f"{spec.name}-{p}-{k}.mcap", frames=args.frames,
                                    workers=args.workers, processes=p, stats=stats)
                    stats.size_mb = path.stat().st_size / 1e6
                    out[(spec.name, p)].append(stats)
                    print(f"run {k + 1}/{args.runs} {spec.name} processes={p}: {stats.fps_total:.2f} frames/s "
                          f"total, {stats.fps_steady:.2f} steady", file=sys.stderr)
    return out


def summary(specs, results: dict, args, where: dict) -> dict:
    from bpfsim.generate import STAGES
    from bpfsim.scene import build_cameras

    scenes = {}
    for spec in specs:
        cams = build_cameras(spec.rig)
        settings = {}
        for p in args.processes:
            runs = results[(spec.name, p)]
            settings[str(p)] = {
                "processes": p, "llvmpipe_threads": int(lp_threads(where["cores"], p, args.lp_threads)),
                "worker_threads": args.workers if p == 1 else 0,
                **{f"{r}_median": statistics.median(getattr(s, r) for s in runs) for r in RATES},
                **{f"{r}_runs": [getattr(s, r) for s in runs] for r in RATES},
                "startup_s_median": statistics.median(s.first_s for s in runs),
                "stage_ms_per_frame": {st: statistics.median(s.per_frame_ms()[st] for s in runs) for st in STAGES},
                "mcap_mb": statistics.median(s.size_mb for s in runs),
            }
        scenes[spec.name] = {"body": spec.body.model, "renderer": spec.render.backend, "frames": args.frames,
                             "cameras": len(cams), "width": cams[0].width, "height": cams[0].height,
                             "settings": settings}
    return {**where, "runs": args.runs, "scenes": scenes}


def report(res: dict) -> None:
    print(f"{res['cores']} core(s) (CPUs {res['cpus']}), medians of {res['runs']} runs; "
          f"total = start-up included, steady = start-up excluded")
    for name, r in res["scenes"].items():
        print(f"scene {name} ({r['body']}): {r['frames']} frames x {r['cameras']} cameras at "
              f"{r['width']} x {r['height']}, {r['renderer']} renderer")
        for p, s in r["settings"].items():
            what = (f"in-process, {s['worker_threads']} worker threads" if s["processes"] == 1
                    else f"{s['processes']} worker processes")
            print(f"  {what}, llvmpipe threads {s['llvmpipe_threads']}:")
            print(f"    {s['fps_total_median']:6.2f} frames/s total (runs: "
                  + ", ".join(f"{v:.2f}" for v in s["fps_total_runs"]) + f"; first batch after "
                  f"{s['startup_s_median']:.2f} s)")
            print(f"    {s['fps_steady_median']:6.2f} frames/s steady (runs: "
                  + ", ".join(f"{v:.2f}" for v in s["fps_steady_runs"]) + ")")
            print("    stage ms/frame: " + ", ".join(f"{st} {ms:.1f}" for st, ms in s["stage_ms_per_frame"].items())
                  + f"; MCAP {s['mcap_mb'] / r['frames']:.3f} MB/frame")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    where = pin(args.cores)                                             # setup
    from bpfsim.scene import load_scene

    specs = [load_scene(path) for path in args.scene]
    results = run(specs, args, where["cores"])                          # run
    res = summary(specs, results, args, where)                          # report
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        report(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
