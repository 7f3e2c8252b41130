"""``bpfsim generate SCENE.toml -o SEQ.mcap``: render a scene into a sequence file.

Steps: load (parse the scene, build the motion and cameras) -> render (with
degradations and evidence) -> write (one MCAP, atomically; see :mod:`bpfsim.generate`
and :mod:`bpfsim.seqio`).  Progress goes to stderr (a bar on a terminal, a plain line every few seconds in a log:
:mod:`bpfsim.progress`); a one-line summary
(frames, cameras, size, rate) to stdout.  Frames are rendered by worker processes, one per
core, when the run is long enough (``--processes``; see :func:`bpfsim.generate.generate`).
"""

from __future__ import annotations

from pathlib import Path

from bpfsim.cli import add_force, check_output, int_at_least


_positive_int = int_at_least(1)
_count = int_at_least(0)


def add_parser(sub) -> None:
    p = sub.add_parser("generate", help="render a scene (TOML) into a sequence (MCAP)",
                       description="Render a scene (TOML) into a sequence file (MCAP), with a progress bar.")
    p.add_argument("scene", type=Path, help="scene file (TOML, see bpfsim/scene.py)")
    p.add_argument("-o", "--output", type=Path, required=True, help="sequence file to write (.mcap)")
    p.add_argument("--frames", type=_positive_int, default=None, help="only the first N frames")
    p.add_argument("--processes", type=_positive_int, default=None,
                   help="worker processes that render and encode frames while this one writes them in order "
                        "(1: none; default: one per core for runs of at least "
                        "24 frames per process); the file is the same either way")
    p.add_argument("--workers", type=_count, default=None,
                   help="without worker processes: threads for degradation, evidence and PNG encoding, "
                        "overlapping rendering (0: none, all in one thread; default 2, or 0 on one core)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bpfsim.generate import GenerateStats, generate
    from bpfsim.scene import load_scene

    check_output(args.output, [args.scene], args.force, "sequence file")
    stale = args.output.with_name(f".{args.output.name}.partial")
    if stale.exists():
        import sys

        print(f"bpfsim: replacing {stale}, left by an earlier generate that did not finish", file=sys.stderr)
    spec = load_scene(args.scene)                                   # load
    stats = GenerateStats()
    out = generate(spec, args.output, frames=args.frames, workers=args.workers,   # render -> write
                   processes=args.processes, progress=not args.no_progress, stats=stats)
    size_mb = out.stat().st_size / 1e6
    how = f"{stats.processes} worker processes" if stats.processes > 1 else "in-process"
    print(f"wrote {out}: {stats.frames} frames x {stats.cameras} cameras, {size_mb:.1f} MB, "
          f"{stats.fps:.1f} frames/s ({how}; load {stats.stages['load']:.1f} s, "
          f"{stats.fps_total:.1f} frames/s with start-up)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``bpfsim generate`` on its own: ``main(["SCENE.toml", "-o", "SEQ.mcap"])``."""
    from bpfsim.cli import main as cli_main

    return cli_main(["generate", *(argv or [])])
