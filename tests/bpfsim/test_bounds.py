"""bpfsim.bounds on real rendered evidence (scenes/regress-s16.toml) and quick activity models."""

from __future__ import annotations

import numpy as np
import pytest

from bpfsim.bounds import activity_bounds, fit_translation
from tracker.weighting import Evidence

pytestmark = pytest.mark.osmesa


def test_floors_are_ordered_and_the_coverage_term_sharpens_the_likelihood(regress_seq, small_models):
    paper = activity_bounds(regress_seq, small_models, every=8)
    cov = activity_bounds(regress_seq, small_models, terms=("edge", "silhouette", "coverage"), every=8)
    assert paper["frames"] == cov["frames"] == 5
    for b in (paper, cov):
        # the true pose is the best there is; the activity space costs; fitting the root to the images costs more
        assert b["representation_mm"] < b["pca_floor_mm"] < b["fitted_pca_floor_mm"]
        assert b["representation_mm"] <= b["likelihood_resolution_mm"]
    assert paper["pca_floor_mm"] == cov["pca_floor_mm"]            # the weighting does not enter the PCA floor
    assert cov["likelihood_resolution_mm"] < paper["likelihood_resolution_mm"]
    with pytest.raises(ValueError, match="every"):
        activity_bounds(regress_seq, small_models, every=0)


def test_fit_translation_finds_a_known_offset(regress_seq):
    seq = regress_seq
    t = 20
    ev = Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t])
    moved = seq.gt_config[t].copy()
    moved[:3] += [0.03, -0.02, 0.01]
    before = moved.copy()
    fitted = fit_translation(seq.body, moved, ev, ("edge", "silhouette", "coverage"))
    np.testing.assert_array_equal(moved, before)                    # input untouched
    np.testing.assert_array_equal(fitted[3:], moved[3:])            # only the root moves
    assert np.linalg.norm(fitted[:3] - seq.gt_config[t][:3]) < 0.01  # back within 1 cm of the truth
