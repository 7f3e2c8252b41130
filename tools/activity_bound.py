"""How well can an activity-space tracker do on a sequence, with a given weighting function?

    tools/run python tools/activity_bound.py SEQ.mcap MODELS [--terms edge,silhouette] [--every 5]

Prints the representation floor, the PCA floor, the fitted PCA floor and the
weighting function's resolution (mm); see :mod:`bpfsim.bounds`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", type=Path)
    ap.add_argument("models", type=Path)
    ap.add_argument("--terms", default="edge,silhouette", help="weighting terms (tracker.weighting.TERMS)")
    ap.add_argument("--every", type=int, default=5, help="use every N-th frame (default 5)")
    a = ap.parse_args(argv)

    from bpfsim.bounds import activity_bounds
    from bpfsim.seqio import read_sequence

    b = activity_bounds(read_sequence(a.sequence), a.models, a.terms.split(","), a.every)
    print(f"{a.sequence.name}: {b['frames']} frames (every {a.every}), models {a.models}, terms {a.terms}")
    print(f"  representation floor (true 31-D pose)      {b['representation_mm']:6.1f} mm")
    print(f"  PCA floor (projected truth, true root)     {b['pca_floor_mm']:6.1f} mm")
    print(f"  fitted PCA floor (projected, root fitted)  {b['fitted_pca_floor_mm']:6.1f} mm")
    print(f"  likelihood resolution (truth, root fitted) {b['likelihood_resolution_mm']:6.1f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
