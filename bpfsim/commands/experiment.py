"""``bpfsim experiment FILE.toml [-o DIR] [--frames N] [--seeds 1,2] [--fresh] [--workers N] [--scheduler ADDRESS]``: run an experiment.

Steps (see :mod:`bpfsim.experiment` for the file format and each step):
load (parse and check the experiment file) -> sequence (render the scene,
or reuse it) -> models (reuse or train) -> floor (PCA floor, if asked) ->
track (every run with every seed, one run file each) -> write
(``results.md``, ``results.csv``, ``results.json``, ``figures/``).

Progress (step headers; bars on a terminal, plain lines in a log: :mod:`bpfsim.progress`) goes to stderr; the results table
(Markdown) and the paths written to stdout.  Outputs that are up to date are
reused, so an interrupted experiment picks up where it stopped; ``--fresh``
redoes everything.

Rendering, training and every (run, seed) are tasks on dask.distributed
(:mod:`bpfsim.distributed`): ``--workers N`` starts a local cluster of N
single-threaded worker processes (default: one per core; ``--workers 1``
runs every task here, one after another, without a cluster), ``--scheduler
tcp://HOST:PORT`` sends the tasks to a running cluster.  A failed task is
reported with its run name and error, the others finish, and the command
exits with status 1 after listing the failures; running it again does only
what is missing.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("experiment", help="run an experiment file: runs x seeds, results table, figures")
    p.add_argument("file", type=Path, help="experiment file (TOML, see bpfsim/experiment.py)")
    p.add_argument("-o", "--output", type=Path, default=None, help="output folder (overrides the file's 'output')")
    p.add_argument("--frames", type=int, default=None, help="track only the first N frames (overrides 'frames')")
    p.add_argument("--seeds", default=None, help="comma-separated seeds (overrides 'seeds'), e.g. 1,2")
    p.add_argument("--fresh", action="store_true", help="render, train and track again even if outputs exist")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of a local dask cluster (default: one per core); 1: run every task "
                        "in this process, no cluster")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running dask.distributed scheduler, e.g. tcp://host:8786, whose workers run the tasks "
                        "(they need the project installed and this folder at the same path; bpfsim/distributed.py)")
    p.set_defaults(func=run)


def _seeds(text: str) -> tuple[int, ...]:
    from bpfsim.cli import UserError

    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise UserError(f"--seeds: expected comma-separated integers, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise UserError(f"--seeds: expected distinct integers >= 0, got {text!r}")
    return seeds


def run(args) -> int:
    from bpfsim.cli import UserError
    from bpfsim.experiment import load_experiment, run_experiment

    exp = load_experiment(args.file, output=args.output)                       # load
    changes = {}
    if args.frames is not None:
        if args.frames < 2:
            raise UserError(f"--frames must be >= 2, got {args.frames}")
        changes["frames"] = args.frames
    if args.seeds is not None:
        changes["seeds"] = _seeds(args.seeds)
    if changes:
        exp = dataclasses.replace(exp, **changes)
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise UserError("give --workers (a local cluster) or --scheduler (a running one), not both")
    workers = args.workers
    if workers is None and args.scheduler is None:
        from bpfsim.distributed import default_workers

        workers = default_workers()
    from bpfsim.experiment import RunsFailed

    try:
        result = run_experiment(exp, fresh=args.fresh, progress=not args.quiet,   # sequence .. write
                                figures=not args.no_figures, workers=workers, scheduler=args.scheduler)
    except RunsFailed as exc:
        print(f"bpfsim: {len(exc.failures)} of {exc.total} task(s) of {args.file} failed:", file=sys.stderr)
        for name, err in exc.failures:
            print(f"  {name}: {err}", file=sys.stderr)
        print("The other tasks finished and their run files are kept; run the same command again to do only "
              "what is missing.", file=sys.stderr)
        return 1
    print(result.files["results_md"].read_text().split("\n## Per seed")[0].rstrip())
    print()
    for key in ("results_md", "results_csv", "results_json"):
        print(f"wrote {result.files[key]}")
    for f in result.figures:
        print(f"wrote {f}")
    return 0
