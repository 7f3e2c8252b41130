"""PCA floor of every subject's leave-one-subject-out sequence, at several eta (no rendering).

    tools/run python tools/pca_floor_subjects.py [scenes/loso-walk.toml] [--eta 4 8] [--json OUT.json]

For each subject an experiment's ``[sweep]`` tracks (:mod:`bpfsim.sweep`: the
template scene for its own subject, a generated scene for the others), the
shared PCA space is fitted on the same training clips as the sweep's models
(the clip index's default set for ``[models] index_activities``, without that
subject), and the scene's ground truth is projected through it and back
(:func:`bpfsim.bounds.motion_pca_floor`).  Two subject means: the one tracking
uses (``auto``: the subject's other indexed clips, else the training
population's mean) and the population's mean (no MoCap of the person).
Prints a Markdown table (mm).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment", type=Path, nargs="?", default=ROOT / "scenes" / "loso-walk.toml")
    ap.add_argument("--eta", type=int, nargs="+", default=[4, 8], help="principal components (default 4 8)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    a = ap.parse_args(argv)

    from bpfsim.bodyfit import clip_configurations
    from bpfsim.bounds import motion_pca_floor
    from bpfsim.experiment import _training_clips, load_experiment
    from bpfsim.scene import build_motion, load_scene, parse_scene
    from bpfsim.sweep import subject_scene_text, sweep_subjects
    from bpfsim.training import clip_subject, load_training_clip, tracked_subject_mean
    from tracker.activity import ActivitySpace

    exp = load_experiment(a.experiment)
    if exp.sweep is None:
        raise SystemExit(f"{a.experiment}: no [sweep] table")
    spec = exp.models
    cache: dict = {}

    def configs(p):
        if p not in cache:
            cache[p] = clip_configurations(load_training_clip(p))
        return cache[p]

    class _Models:        # what tracked_subject_mean needs: .space
        def __init__(self, space):
            self.space = space

    rows = []
    for subj in sweep_subjects(exp.sweep):
        text = subject_scene_text(exp.sweep, subj, f"{exp.name}-s{subj}")
        scene = load_scene(exp.scene) if text is None else parse_scene(text, exp.scene)
        motion = build_motion(scene)
        clips = _training_clips(spec, (subj,), drop=True)
        paths = [p for ps in clips.values() for p in ps]
        acts = [act for act, ps in clips.items() for _ in ps]
        row = {"subject": subj, "clips": [c.path.stem for c in scene.clips], "frames": motion.n_frames}
        for eta in a.eta:
            space = ActivitySpace(eta).fit([configs(p) for p in paths], [clip_subject(p) for p in paths], acts)
            own, src = tracked_subject_mean(_Models(space), [c.path for c in scene.clips], with_source=True)
            row["mean_from"] = src.split(";")[0].split(" (")[0]
            row[f"eta{eta}_mm"] = motion_pca_floor(space, own, motion.configs, motion.joints, motion.body)
            row[f"eta{eta}_population_mm"] = motion_pca_floor(space, space.population_mean(), motion.configs,
                                                              motion.joints, motion.body)
        rows.append(row)
        print(f"[floor] subject {subj}: " + ", ".join(f"{k} {v:.1f}" for k, v in row.items() if k.endswith("_mm")),
              file=sys.stderr, flush=True)

    head = " | ".join(f"eta={e} (mm) | eta={e}, population mean (mm)" for e in a.eta)
    print(f"| subject | clips | frames | {head} | subject mean from |")
    print("|---|---|---|" + "---|" * (2 * len(a.eta)) + "---|")
    for r in rows:
        vals = " | ".join(f"{r[f'eta{e}_mm']:.1f} | {r[f'eta{e}_population_mm']:.1f}" for e in a.eta)
        print(f"| {r['subject']} | {', '.join(r['clips'])} | {r['frames']} | {vals} | {r['mean_from']} |")
    means = " | ".join(f"{sum(r[f'eta{e}_mm'] for r in rows) / len(rows):.1f} | "
                       f"{sum(r[f'eta{e}_population_mm'] for r in rows) / len(rows):.1f}" for e in a.eta)
    print(f"| mean | | | {means} | |")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
