"""``bpfsim experiment FILE.toml [-o DIR] [--frames N] [--seeds 1,2] [--fresh]``: run an experiment.

Steps (see :mod:`bpfsim.experiment` for the file format and each step):
load (parse and check the experiment file) -> sequence (render the scene,
or reuse it) -> models (reuse or train) -> floor (PCA floor, if asked) ->
track (every run with every seed, one run file each) -> write
(``results.md``, ``results.csv``, ``results.json``, ``figures/``).

Progress (step headers; bars on a terminal, plain lines in a log: :mod:`bpfsim.progress`) goes to stderr; the results table
(Markdown) and the paths written to stdout.  Outputs that are up to date are
reused, so an interrupted experiment picks up where it stopped; ``--fresh``
redoes everything.
"""

from __future__ import annotations

import dataclasses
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
    result = run_experiment(exp, fresh=args.fresh, progress=not args.quiet,   # sequence .. write
                            figures=not args.no_figures)
    print(result.files["results_md"].read_text().split("\n## Per seed")[0].rstrip())
    print()
    for key in ("results_md", "results_csv", "results_json"):
        print(f"wrote {result.files[key]}")
    for f in result.figures:
        print(f"wrote {f}")
    return 0
