"""tracker: behaviour-based annealed particle filtering of a 10-cone body.

It consumes silhouettes, edge maps and camera calibrations only
(:mod:`tracker.weighting`), so it runs on real video as well as on the
synthetic sequences of ``bpfsim``, which it never imports.

Modules: :mod:`tracker.body` (cone model, 31-D configuration, FK),
:mod:`tracker.camera`, :mod:`tracker.weighting`, :mod:`tracker.annealing`,
:mod:`tracker.resampling`, :mod:`tracker.dynamics` (Gaussian APF dispersion),
:mod:`tracker.activity` (PCA activity spaces, HMMs, synthesis),
:mod:`tracker.estimate`, :mod:`tracker.apf` (the filter).
"""

__version__ = "0.1.0"
