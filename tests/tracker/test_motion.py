"""The root's constant-velocity prediction (tracker/motion.py)."""

from __future__ import annotations

import numpy as np
import pytest

from tracker.dynamics import GaussianDynamics
from tracker.motion import RootVelocity

#: a walker's ground speed, m per frame (1.2 m/s at 60 Hz)
STEP = np.array([0.02, -0.01])


def _walk(n_frames: int) -> list[np.ndarray]:
    x0 = np.zeros(31)
    x0[2] = 0.9
    out = []
    for t in range(n_frames):
        x = x0.copy()
        x[:2] = t * STEP
        out.append(x)
    return out


def _pair(k: int = 5):
    P = np.diag(np.full(31, 1e-4))
    return GaussianDynamics(P), RootVelocity(GaussianDynamics(P), k)


def test_the_prediction_moves_the_ground_position_by_the_estimates_velocity():
    """After k frames of estimates walking STEP per frame, the temporal prediction (r = R) is the
    wrapped method's plus STEP on (tx, ty) exactly -- same noise, nothing else changes -- and the
    annealing layers after it are the wrapped method's alone."""
    plain, moving = _pair(k=5)
    walk = _walk(12)
    for d in (plain, moving):
        d.reset(walk[0])
        for x in walk[1:]:
            d.end_frame(x)
    x = np.repeat(walk[-1][None], 50, axis=0)
    labels = np.zeros(50, int)
    a, _ = plain.disperse(x, labels, 5, 5, 0.5, np.random.default_rng(3))
    b, _ = moving.disperse(x, labels, 5, 5, 0.5, np.random.default_rng(3))
    np.testing.assert_allclose(b[:, :2] - a[:, :2], np.broadcast_to(STEP, (50, 2)), atol=1e-12)
    np.testing.assert_array_equal(b[:, 2:], a[:, 2:])
    a, _ = plain.disperse(x, labels, 3, 5, 0.5, np.random.default_rng(4))
    b, _ = moving.disperse(x, labels, 3, 5, 0.5, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)


def test_the_velocity_averages_over_the_window_and_restarts_from_zero():
    """A one-frame jump of 5 cm among steady steps moves the k = 10 average by 5 mm only; a reset
    (a re-initialisation) forgets the history, so the next prediction adds nothing."""
    _, moving = _pair(k=10)
    walk = _walk(15)
    walk[-1] = walk[-1].copy()
    walk[-1][0] += 0.05
    moving.reset(walk[0])
    for x in walk[1:]:
        moving.end_frame(x)
    np.testing.assert_allclose(moving.velocity, STEP + [0.005, 0.0], atol=1e-12)
    moving.reset(walk[-1])
    np.testing.assert_array_equal(moving.velocity, [0.0, 0.0])
    x, labels = moving.initial(walk[-1], 4, np.random.default_rng(0))
    np.testing.assert_array_equal(moving.velocity, [0.0, 0.0])


def test_bad_settings_are_refused():
    inner = GaussianDynamics(np.eye(31) * 1e-4)
    for k in (0, -1, 2.5):
        with pytest.raises(ValueError, match="window_frames"):
            RootVelocity(inner, k)
    with pytest.raises(ValueError, match="window_s"):
        RootVelocity.from_seconds(inner, 0.0, 60.0)
    assert RootVelocity.from_seconds(inner, 1 / 3, 60.0).window_frames == 20
    with pytest.raises(ValueError, match="finite"):
        RootVelocity(inner, 3).reset(np.full(31, np.nan))
