"""How well can an activity-space tracker do on a sequence, with a given weighting function?

    tools/run python tools/activity_bound.py SEQ.mcap MODELS [--terms edge,silhouette] [--every 5]

Prints three figures (mean over every ``--every``-th frame, mm, HumanEva error):

* **PCA floor**: the ground truth projected into the activity space
  (omega', f; eta PCA features) and back -- what `bpfsim experiment` reports
  with ``pca_floor = true``.  It assumes the global pose is known exactly.
* **fitted PCA floor**: the same projected pose, with the root translation
  moved to where the weighting function scores it best (a +-40 mm grid at
  10 mm, then +-10 mm at 2.5 mm round the best).  A tracker confined to the
  activity space must also place the body in the images; with limbs it
  cannot bend exactly as the subject did, the evidence pulls the root away
  from the truth.  This is a better estimate of the error an HMM-guided run
  can reach with unlimited particles.
* **likelihood resolution**: the true pose, root translation fitted the same
  way -- how far the weighting function's best root offset lies from the truth
  even with every limb right (the one-sided silhouette term leaves it loose).

The subject mean comes from the tracked subject's other clips, as for tracking
(:func:`bpfsim.training.tracked_subject_mean`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _grid(half: float, step: float) -> np.ndarray:
    g = np.arange(-half, half + 1e-9, step)
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


COARSE = _grid(0.04, 0.01)
FINE = _grid(0.01, 0.0025)


def fit_translation(body, x: np.ndarray, evidence, terms) -> np.ndarray:
    """``x`` (31,) with its root translation (m) moved to the best-scoring point of a coarse-to-fine grid."""
    from tracker.weighting import log_weights

    best = x.copy()
    for grid in (COARSE, FINE):
        X = np.repeat(best[None], len(grid), axis=0)
        X[:, :3] += grid
        ll = log_weights(body, X, evidence, terms=terms)
        best = X[int(np.argmax(ll))]
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", type=Path)
    ap.add_argument("models", type=Path)
    ap.add_argument("--terms", default="edge,silhouette", help="weighting terms (tracker.weighting.TERMS)")
    ap.add_argument("--every", type=int, default=5, help="use every N-th frame (default 5)")
    a = ap.parse_args(argv)

    from bpfsim.seqio import read_sequence
    from bpfsim.tracking import sequence_clips
    from bpfsim.training import tracked_subject_mean
    from tracker.activity import ActivityModels
    from tracker.body import joint_centres
    from tracker.weighting import Evidence, check_terms

    terms = check_terms(a.terms.split(","))
    seq = read_sequence(a.sequence)
    models = ActivityModels.load(a.models)
    mean = tracked_subject_mean(models, sequence_clips(seq))
    space = models.space

    def err(x, t):
        return float(np.linalg.norm(joint_centres(seq.body, x)[0] - seq.gt_joints[t], axis=-1).mean() * 1000.0)

    rows = []
    for t in range(1, seq.n_frames, a.every):
        ev = Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t])
        truth = np.asarray(seq.gt_config[t], float)
        proj = space.from_features(space.to_features(truth[None], mean), mean)[0]
        rows.append((err(proj, t), err(fit_translation(seq.body, proj, ev, terms), t),
                     err(fit_translation(seq.body, truth, ev, terms), t), err(truth, t)))
    r = np.array(rows)
    print(f"{a.sequence.name}: {len(rows)} frames (every {a.every}), models {a.models}, terms {'+'.join(terms)}")
    print(f"  representation floor (true 31-D pose)      {r[:, 3].mean():6.1f} mm")
    print(f"  PCA floor (projected truth, true root)     {r[:, 0].mean():6.1f} mm")
    print(f"  fitted PCA floor (projected, root fitted)  {r[:, 1].mean():6.1f} mm")
    print(f"  likelihood resolution (truth, root fitted) {r[:, 2].mean():6.1f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
