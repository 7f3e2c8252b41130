"""``bpfsim train --activity walk=CLIPS... --activity jog=CLIPS... -o MODELS_DIR``: train activity models.

Steps: load (clips -> 60 Hz, glitch frames dropped) -> train (shared PCA
space, one Baum-Welch-trained HMM per activity, dispersion covariances) ->
write (``MODELS_DIR``: ``.npz`` files and ``manifest.json``; see
:class:`tracker.activity.ActivityModels`).

``CLIPS`` are AMC/BVH paths or quoted globs (``'scenes/cmu/35_0*.amc'``);
several may follow one ``--activity NAME=``.  Without ``--activity`` the
default training set of :func:`bpfsim.training.default_training_set` is used:
every walk and jog clip listed in the clip index (``scenes/cmu/index.toml``)
of every subject except the test subjects.  Clips of a test subject
(``--test-subjects``, subject 16 by default) are refused.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train activity models (PCA space + one HMM per activity)")
    p.add_argument("--activity", action="append", nargs="+", default=None, metavar="NAME=CLIP",
                   help="an activity and its clips: NAME=CLIP [CLIP ...] (paths or globs); repeat per activity")
    p.add_argument("--scenes", type=Path, default=None,
                   help="directory of the CMU clips for the default training set (default: scenes/cmu)")
    p.add_argument("-o", "--output", type=Path, required=True, help="directory to write the models to")
    p.add_argument("--eta", type=int, default=4, help="principal components kept")
    p.add_argument("--states", type=int, default=30, help="HMM states per activity")
    p.add_argument("--seed", type=int, default=None, help="random seed (drawn and recorded if omitted)")
    p.add_argument("--fps", type=float, default=60.0, help="training frame rate, Hz")
    p.add_argument("--max-iter", type=int, default=2000, help="Baum-Welch iteration limit per model")
    p.add_argument("--tol", type=float, default=1e-2, help="stop when the total log-likelihood gains less")
    p.add_argument("--min-covar", type=float, default=1e-4, help="floor on covariance eigenvalues, rad^2")
    p.add_argument("--test-subjects", default="16",
                   help="comma-separated subjects that must not be trained on ('' for none); the default "
                        "training set is every other indexed subject")
    p.add_argument("--every", type=int, default=10, help="report every N-th Baum-Welch iteration")
    p.add_argument("--quiet", action="store_true", help="no progress report")
    p.add_argument("--force", action="store_true", help="replace an existing model folder")
    p.set_defaults(func=run)


def parse_activities(groups) -> dict[str, list[str]]:
    """``[["walk=a.amc", "b.amc"], ["jog=c*.amc"]]`` -> ``{"walk": [...], "jog": [...]}`` (patterns)."""
    from bpfsim.cli import UserError

    out: dict[str, list[str]] = {}
    for group in groups:
        head, *rest = group
        if "=" not in head:
            raise UserError(f"--activity needs NAME=CLIP, got {head!r}")
        name, first = head.split("=", 1)
        name = name.strip()
        if not name:
            raise UserError(f"--activity {head!r}: empty activity name")
        pats = [pat for arg in [first, *rest] for pat in arg.split(",") if pat]
        if not pats:
            raise UserError(f"--activity {name}=: no clips given")
        out.setdefault(name, []).extend(pats)
    return out


def load_step(args) -> dict:
    """Resolve the clip lists and read every clip (60 Hz, glitch frames dropped)."""
    from bpfsim.cli import UserError
    from bpfsim.training import DEFAULT_SCENES, clip_name, default_training_set, expand_clip_patterns, load_training_clip

    if args.activity:
        paths = {a: expand_clip_patterns(p) for a, p in parse_activities(args.activity).items()}
    test = {s.strip() for s in args.test_subjects.split(",") if s.strip()}
    if not args.activity:
        paths = default_training_set(args.scenes if args.scenes is not None else DEFAULT_SCENES,
                                     exclude_subjects=tuple(test))
    clips = {}
    for act, ps in paths.items():
        if not ps:
            raise UserError(f"activity {act!r}: no .amc/.bvh clips among the given paths")
        clips[act] = []
        for p in ps:
            clip = load_training_clip(p, args.fps)
            if str(clip.subject) in test:
                raise UserError(f"{p}: subject {clip.subject} is a test subject and must not be trained on "
                                f"(--test-subjects {args.test_subjects!r})")
            clips[act].append(clip)
        if not args.quiet:
            n = sum(c.n_frames for c in clips[act])
            print(f"[load] {act}: {len(ps)} clips, {n} frames at {args.fps:g} Hz "
                  f"({', '.join(clip_name(p) for p in ps)})", file=sys.stderr)
    return clips


def train_step(args, clips, seed: int):
    from bpfsim.training import train_activity_models

    t0 = time.perf_counter()
    last = {}

    def progress(act, it, ll):
        prev = last.get(act)
        last[act] = ll
        if args.quiet or (it % max(1, args.every) and it > 1):
            return
        delta = "" if prev is None else f"  ({ll - prev:+.3f})"
        print(f"[train] {act:>6s} iter {it:5d}  loglik {ll:14.3f}{delta}  {time.perf_counter() - t0:6.1f} s",
              file=sys.stderr)

    models = train_activity_models(clips, eta=args.eta, n_states=args.states, random_state=seed, fps=args.fps,
                                   min_covar=args.min_covar, n_iter=args.max_iter, tol=args.tol,
                                   exclude_subjects=[s for s in args.test_subjects.split(",") if s.strip()],
                                   callback=progress)
    if not args.quiet:
        for act, h in models.hmms.items():
            state = "converged" if h.converged_ else f"NOT converged (hit --max-iter {args.max_iter})"
            print(f"[train] {act}: {state} after {h.n_iter_} iterations; loglik {h.loglik_curve_[-1]:.3f} "
                  f"({h.loglik_curve_[-1] / h.n_frames_:.3f} per frame, {h.n_frames_} frames); "
                  f"least-used state {h.occupancy_.min():.1f} frames", file=sys.stderr)
        ev = models.space.explained_variance_ratio_
        print(f"[train] PCA: eta={args.eta} keeps {100 * ev.sum():.1f}% of the limb-angle variance", file=sys.stderr)
    return models


def write_step(args, models, seed: int) -> Path:
    """Save into a temporary folder beside the output, then swap it in (:func:`bpfsim.training.save_models`)."""
    from bpfsim.training import save_models

    models.meta["seed"] = seed
    return save_models(models, args.output, force=args.force)


def run(args) -> int:
    import numpy as np

    from bpfsim.cli import check_output

    check_output(args.output, [], args.force, "model folder")
    seed = args.seed if args.seed is not None else int(np.random.SeedSequence().entropy % (2**31))
    if args.seed is None and not args.quiet:
        print(f"[train] seed {seed} (drawn)", file=sys.stderr)
    clips = load_step(args)
    models = train_step(args, clips, seed)
    out = write_step(args, models, seed)
    print(out)
    return 0
