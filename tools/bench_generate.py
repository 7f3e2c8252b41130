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
complete and cold, in a fresh ``python`` process of its own (as ``bpfsim generate`` runs):
scene load, worker start-up and GL contexts included) -> report.

``--baseline DIR`` adds one more setting: the same call with the code of another checkout
(``PYTHONPATH=DIR``, e.g. ``git worktree add --detach /tmp/g-base COMMIT``), in-process
with ``--workers`` threads, for before/after figures from the same run.

Three rates per setting, each the median over the runs, a frame counting all its cameras:

* ``fps_total`` -- start-up included: frames / the whole ``generate()`` call (scene load,
  mesh skinning set-up, worker processes' start-up, GL contexts, writing, closing); what
  ``bpfsim generate`` achieves on a run of ``--frames`` frames, less Python's own start.
* ``fps_steady`` -- start-up excluded: frames after the first written batch (one frame, or
  one worker chunk of :data:`bpfsim.generate.CHUNK_FRAMES`) / the time after it; what a
  long sequence approaches.
* ``fps_loop`` -- :attr:`GenerateStats.fps`: frames / the frame loop (after the load stage;
  worker start-up that outlasts the load is in it).

and the whole child process's wall time (Python's start and imports added), the CPU time
per frame summed over all processes and threads (start-up excluded:
:attr:`GenerateStats.cpu_s`), and
the median time per frame of each stage, summed over threads and processes (so on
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
    p.add_argument("--workers", type=int, default=None,
                   help="threads of the in-process path (0: serial; default: generate()'s, 2 or 0 on one core)")
    p.add_argument("--cores", type=int, default=None, help="pin to this many CPUs (default: all allowed)")
    p.add_argument("--lp-threads", type=int, default=None,
                   help="llvmpipe threads (LP_NUM_THREADS) everywhere (default: cores, split between processes)")
    p.add_argument("--baseline", type=Path, default=None,
                   help="also run the code of this other checkout (e.g. a git worktree of an older commit), "
                        "in-process, interleaved with the others")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    args = p.parse_args(argv)
    if (args.frames < 1 or args.runs < 1 or (args.workers is not None and args.workers < 0)
            or min(args.processes) < 1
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


def child(argv) -> int:
    """One generate() call in this fresh process; prints its stats as JSON (see :func:`run`).

    Works with older trees too (``--baseline``): a generate() without ``processes`` runs
    in-process, and the figures it does not keep are measured here around the call.
    """
    import inspect
    import time

    scene, out, frames, processes, workers = argv
    workers = None if workers == "None" else int(workers)
    from bpfsim.generate import GenerateStats, generate
    from bpfsim.scene import load_scene

    stats = GenerateStats()
    spec = load_scene(scene)
    if "processes" in inspect.signature(generate).parameters:
        path = generate(spec, out, frames=int(frames), workers=workers, stats=stats, processes=int(processes))
        d = {k: getattr(stats, k) for k in ("total_s", "first_s", "first_frames", "processes", "cpu_s")}
    else:   # an older generate(): the load stage apart, so that its CPU is left out as above
        from bpfsim.generate import prepare

        t0 = time.perf_counter()
        prepared = prepare(spec)
        t1, c1 = time.perf_counter(), time.process_time()
        # the old default: 2 threads
        path = generate(spec, out, frames=int(frames), workers=2 if workers is None else workers, stats=stats,
                        prepared=prepared)
        t2 = time.perf_counter()
        stats.stages["load"] = t1 - t0
        # start-up excluded = the frame loop (GL contexts made in it)
        d = {"total_s": t2 - t0, "first_s": t2 - t0 - stats.wall_s, "first_frames": 0, "processes": 1,
             "cpu_s": time.process_time() - c1}
    d.update(frames=stats.frames, cameras=stats.cameras, wall_s=stats.wall_s)
    print(json.dumps({**d, "stages": stats.stages, "size_mb": path.stat().st_size / 1e6}))
    return 0


def one_run(spec_path: Path, out: Path, args, processes: int, cores: int, tree: Path | None = None):
    """A fresh ``python`` running one generate() call (as ``bpfsim generate`` would) with the code
    of this checkout, or of ``tree`` (another checkout); its stats."""
    import subprocess
    import time
    from types import SimpleNamespace

    from bpfsim.generate import GenerateStats

    env = dict(os.environ, LP_NUM_THREADS=lp_threads(cores, processes, args.lp_threads))
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
        env["BENCH_GENERATE_TREE"] = str(tree)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, __file__, "--child", str(spec_path.resolve()), str(out), str(args.frames),
                          str(processes), str(args.workers)], env=env, capture_output=True, text=True,
                         cwd=tempfile.gettempdir())
    process_s = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"bench_generate: the run failed:\n{res.stderr}")
    d = json.loads(res.stdout.strip().splitlines()[-1])
    stats = GenerateStats()
    for k, v in d.items():
        if k not in ("stages", "size_mb"):
            setattr(stats, k, v)
    stats.stages.update(d["stages"])
    return SimpleNamespace(stats=stats, size_mb=d["size_mb"], process_s=process_s)


def settings(args) -> list:
    """``(key, processes, tree)`` of every setting: this checkout's ``--processes``, then the baseline's."""
    out = [(str(p), p, None) for p in args.processes]
    if args.baseline is not None:
        out.append(("baseline", 1, args.baseline))
    return out


def run(specs, args, cores: int) -> dict:
    out = {(spec.name, key): [] for spec, _ in specs for key, _, _ in settings(args)}
    with tempfile.TemporaryDirectory(prefix="bench_generate_") as tmp:
        for k in range(args.runs):
            for spec, path in specs:
                for key, p, tree in settings(args):
                    r = one_run(path, Path(tmp) / f"{spec.name}-{key}-{k}.mcap", args, p, cores, tree)
                    out[(spec.name, key)].append(r)
                    print(f"run {k + 1}/{args.runs} {spec.name} {key}: {r.stats.fps_total:.2f} frames/s "
                          f"total, {r.stats.fps_steady:.2f} steady, command {r.process_s:.1f} s", file=sys.stderr)
    return out


def summary(specs, results: dict, args, where: dict) -> dict:
    from bpfsim.generate import STAGES
    from bpfsim.scene import build_cameras

    med = statistics.median
    scenes = {}
    for spec, _ in specs:
        cams = build_cameras(spec.rig)
        table = {}
        for key, p, tree in settings(args):
            runs = results[(spec.name, key)]
            st = [r.stats for r in runs]
            table[key] = {
                "processes": p, "code": str(tree) if tree is not None else "this checkout", "llvmpipe_threads": int(lp_threads(where["cores"], p, args.lp_threads)),
                "worker_threads": (args.workers if args.workers is not None
                                   else 2 if where["cores"] > 1 or tree is not None else 0) if p == 1 else 0,
                **{f"{r}_median": med(getattr(s, r) for s in st) for r in RATES},
                **{f"{r}_runs": [getattr(s, r) for s in st] for r in RATES},
                "command_s_median": med(r.process_s for r in runs),
                "startup_s_median": med(s.first_s for s in st),
                "cpu_ms_per_frame_median": med(1000.0 * s.cpu_s / s.frames for s in st),
                "stage_ms_per_frame": {k: med(s.per_frame_ms()[k] for s in st) for k in STAGES},
                "mcap_mb": med(r.size_mb for r in runs),
            }
        scenes[spec.name] = {"body": spec.body.model, "renderer": spec.render.backend, "frames": args.frames,
                             "cameras": len(cams), "width": cams[0].width, "height": cams[0].height,
                             "settings": table}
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
            if p == "baseline":
                what = f"baseline {s['code']}: " + what
            print(f"  {what}, llvmpipe threads {s['llvmpipe_threads']}:")
            print(f"    {s['fps_total_median']:6.2f} frames/s total (runs: "
                  + ", ".join(f"{v:.2f}" for v in s["fps_total_runs"]) + f"; first batch after "
                  f"{s['startup_s_median']:.2f} s)")
            print(f"    {s['fps_steady_median']:6.2f} frames/s steady (runs: "
                  + ", ".join(f"{v:.2f}" for v in s["fps_steady_runs"]) + ")")
            print(f"    whole command {s['command_s_median']:.1f} s ({r['frames'] / s['command_s_median']:.2f} frames/s "
                  "with Python's start and imports)")
            print(f"    CPU {s['cpu_ms_per_frame_median']:.1f} ms/frame (all processes and threads, start-up excluded)")
            print("    stage ms/frame: " + ", ".join(f"{st} {ms:.1f}" for st, ms in s["stage_ms_per_frame"].items())
                  + f"; MCAP {s['mcap_mb'] / r['frames']:.3f} MB/frame")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        return child(argv[1:])
    args = parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    where = pin(args.cores)                                             # setup
    from bpfsim.scene import load_scene

    specs = [(load_scene(path), path) for path in args.scene]
    results = run(specs, args, where["cores"])                          # run
    res = summary(specs, results, args, where)                          # report
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        report(res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
