"""Starting a track from the evidence alone (no ground truth), and starting it again.

The paper starts every run from the true pose of frame 0; on real video there
is none.  This module finds the person in three steps, each from the
silhouettes and calibrations only (:class:`tracker.weighting.Evidence`) and the
subject's cone body (:class:`tracker.body.BodyModel`: the proportions are
known, the pose is not):

1. **Where** -- a coarse *visual hull* on the floor plane
   (:func:`locate`).  A grid of floor cells (``step_m`` apart) is lifted to a
   few torso heights (:data:`TORSO_HEIGHTS_M`); each 3-D point is projected
   into every camera and counts as inside the hull where every camera that
   sees it (has it inside its image) has foreground there, and at least
   ``min_views`` cameras see it.  A
   cell's occupancy is the share of its heights inside the hull, and the
   root's ground position ``(tx, ty)`` is the occupancy-weighted centroid of
   the occupied cells -- first on a coarse grid over the whole area the
   cameras surround, then on a fine grid round the coarse answer.  The
   torso heights keep the legs' stride and the arms' swing out of the
   centroid.  No occupied cell means no person: :func:`locate` returns None.
2. **Which way** -- the heading (yaw) from the first frames' motion
   (:func:`heading_from_motion`): the hull centroid of each of the first
   ``heading_s`` seconds of frames, a straight line fitted through them, and
   the direction of travel if it moved more than ``min_travel_m``.  A person
   standing still gives no heading, and the search below then tries every
   direction.  (This reads a few frames ahead: on a live rig the start is
   that much late.)
3. **The limbs** -- an annealed search on the frame's own weighting function
   (:func:`anneal_pose`).  The initial population puts the root at the hull
   centroid, at the pelvis height that puts the model's head at the hull's
   top (:func:`pelvis_height`), facing the heading, and draws its 22 limb
   angles from a *bank* of plausible poses: the activity models' HMM state
   means mapped back to limb angles (:func:`limb_bank`; 30 states a model,
   one per phase of the gait cycle), or, for plain APF without models, the
   neutral standing pose.  Then ``layers`` annealing layers on the same
   frame: weight, choose beta for survival rate alpha
   (:func:`tracker.annealing.next_beta`), resample, disperse with Gaussian
   noise of standard deviations ``sd * shrink**l`` at layer ``l``.  The
   weighted mean of the last layer is the start.

:func:`auto_start` runs the three steps for the first frame of a sequence;
:func:`reinitialise` runs the same search around the *last good estimate* of
a track that was lost (:mod:`tracker.health` says when): the hull is searched
within ``radius_m`` of where that estimate was, the heading is its yaw (with
a spread), and its own limbs join the bank.  A re-initialisation searches with
:data:`REINIT_PARTICLES` particles a layer (0.4-0.7 s on one core), ten times
the start's 400: on the reappearance frame of ``combo-s16-blackout`` (15
restarts, apf/hmm/hybrid x 5 seeds) 400 particles left the estimate 27-36 mm
off on average (up to 73 mm, a wrist 316 mm off: an arm swung the wrong way),
4000 left it 21-27 mm (at most 37) and 8000 21-22 mm; in whole runs 8000
recovered no better than 4000.  Both return the search's last population and
its weights (:attr:`InitResult.particles`, :attr:`InitResult.weights`), which a
filter can restart from (:meth:`tracker.apf.AnnealedPF.start_from`).

Everything is vectorised over grid cells x heights x cameras (the hull) and
over particles (the search, through :func:`tracker.weighting.log_weights`).
Randomness comes from the one ``numpy.random.Generator`` passed in; the same
seed gives the same start.  Units: m, rad.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from tracker import body as B
from tracker import resampling as _resampling
from tracker.annealing import next_beta
from tracker.estimate import weighted_mean
from tracker.weighting import DEFAULT_TERMS, Evidence, log_weights

__all__ = ["TORSO_HEIGHTS_M", "Hull", "InitResult", "locate", "heading_from_motion", "standing_height",
           "head_above_pelvis", "pelvis_height",
           "limb_bank", "initial_spread", "GROUPS", "SCHEDULE", "REINIT_PARTICLES", "anneal_pose", "auto_start",
           "reinitialise"]

#: heights (m above the floor) at which the hull is sampled: the torso of an adult
TORSO_HEIGHTS_M = (0.95, 1.05, 1.15, 1.25, 1.35)


@dataclass(frozen=True)
class Hull:
    """Where the silhouettes agree, on the floor plane.

    Attributes
    ----------
    xy : (2,) ndarray
        Occupancy-weighted centroid of the occupied cells, m (world x, y).
    cells : int
        Occupied cells of the fine grid.
    area_m2 : float
        Their floor area, m^2 (``cells * step^2``).
    top_m : float
        Height of the hull's top within 6 cm of ``xy``, m: the top of the head.
    """

    xy: np.ndarray
    cells: int
    area_m2: float
    top_m: float


@dataclass
class InitResult:
    """What a start (or a restart) found.

    Attributes
    ----------
    estimate : (31,) ndarray
        The configuration to start the filter from (m, rad).
    root_xy : (2,) ndarray
        The hull centroid the search started from, m.
    yaw_prior : float or None
        The heading the search started from, rad (None: every direction).
    seconds : float
        Wall time of the whole start, s.
    evaluations : int
        Weighting-function evaluations of the search.
    best_loglik : (L,) ndarray
        Best log-likelihood per search layer.
    particles : (N, 31) ndarray or None
        The search's last population (m, rad): a filter can start from it
        (:meth:`tracker.apf.AnnealedPF.start_from`) and still choose between
        the hypotheses it holds (an arm forward or back), which ``estimate``
        alone has decided.
    weights : (N,) ndarray or None
        Their normalised weights on the frame (sum 1).
    """

    estimate: np.ndarray
    root_xy: np.ndarray
    yaw_prior: float | None
    seconds: float
    evaluations: int
    best_loglik: np.ndarray = field(default_factory=lambda: np.zeros(0))
    particles: np.ndarray | None = None
    weights: np.ndarray | None = None

    def to_dict(self) -> dict:
        """JSON-ready summary (no arrays but the root position)."""
        return {"root_xy_m": [float(v) for v in self.root_xy],
                "yaw_prior_rad": None if self.yaw_prior is None else float(self.yaw_prior),
                "seconds": float(self.seconds), "evaluations": int(self.evaluations),
                "best_loglik": float(self.best_loglik[-1]) if self.best_loglik.size else None}


# ---------------------------------------------------------------------------- where
def _area(evidence: Evidence) -> tuple[float, float, float, float]:
    """The floor box the cameras surround: the bounding box of their centres, m."""
    c = evidence.centres
    return float(c[:, 0].min()), float(c[:, 0].max()), float(c[:, 1].min()), float(c[:, 1].max())


def _occupancy(evidence: Evidence, gx: np.ndarray, gy: np.ndarray, heights, min_views: int) -> np.ndarray:
    """Share of ``heights`` inside the hull for every cell of the grid ``gx`` x ``gy`` -> (len(gy), len(gx))."""
    C, H, W = evidence.shape
    X, Y = np.meshgrid(gx, gy)
    z = np.asarray(heights, float)
    pts = np.stack(np.broadcast_arrays(X[..., None], Y[..., None], z[None, None, :]), axis=-1)   # (Gy, Gx, Z, 3)
    idx, ok = evidence.project(np.broadcast_to(pts, (C,) + pts.shape))                             # (C, Gy, Gx, Z)
    fg = (evidence.sil[idx] >= 128) & ok
    views = ok.sum(axis=0)
    inside = (fg.sum(axis=0) == views) & (views >= min_views)
    return inside.mean(axis=-1)


def locate(evidence: Evidence, near=None, radius_m: float | None = None, step_m: float = 0.1,
           fine_step_m: float = 0.02, heights=TORSO_HEIGHTS_M, min_views: int | None = None,
           min_area_m2: float = 0.005) -> Hull | None:
    """The person's ground position from the visual hull of the silhouettes (module docs, step 1).

    Parameters
    ----------
    evidence : Evidence
        One frame.
    near : (2,) array, optional
        Search only within ``radius_m`` of this ground point, m (a restart);
        default: the whole box the camera centres span.
    radius_m : float, optional
        Half-width of the search box round ``near``, m.
    step_m, fine_step_m : float
        Cell size of the coarse grid and of the fine grid round its answer, m.
    heights : sequence of float
        Heights above the floor sampled in each cell of the fine grid, m (every
        other one on the coarse grid).
    min_views : int, optional
        Cameras that must see a point for it to count (default 2; a person at the
        edge of the capture area may be outside the others' images).
    min_area_m2 : float
        Below this occupied floor area there is no person, m^2.

    Returns
    -------
    Hull or None
        None where the silhouettes agree nowhere (nobody there).
    """
    C = evidence.shape[0]
    if min_views is None:
        min_views = min(2, C)
    if step_m <= 0 or fine_step_m <= 0:
        raise ValueError(f"locate: grid steps must be positive, got {step_m}, {fine_step_m} m")
    if near is None:
        x0, x1, y0, y1 = _area(evidence)
    else:
        if radius_m is None or radius_m <= 0:
            raise ValueError(f"locate: a search round a point needs radius_m > 0, got {radius_m!r}")
        nx, ny = (float(v) for v in np.asarray(near, float)[:2])
        x0, x1, y0, y1 = nx - radius_m, nx + radius_m, ny - radius_m, ny + radius_m
    gx, gy = np.arange(x0, x1 + 1e-9, step_m), np.arange(y0, y1 + 1e-9, step_m)
    occ = _occupancy(evidence, gx, gy, heights[1::2] or heights, min_views)   # every other height
    if occ.sum() * step_m ** 2 < min_area_m2:
        return None
    # the fine grid is centred on the most occupied cell nearest the coarse centroid
    X, Y = np.meshgrid(gx, gy)
    w = occ.ravel()
    cx, cy = float(w @ X.ravel() / w.sum()), float(w @ Y.ravel() / w.sum())
    j = np.argmax(occ.ravel() - 1e-6 * np.hypot(X.ravel() - cx, Y.ravel() - cy))
    cx, cy = float(X.ravel()[j]), float(Y.ravel()[j])
    half = 0.5
    fx = np.arange(cx - half, cx + half + 1e-9, fine_step_m)
    fy = np.arange(cy - half, cy + half + 1e-9, fine_step_m)
    occ = _occupancy(evidence, fx, fy, heights, min_views)
    if occ.sum() * fine_step_m ** 2 < min_area_m2:
        return None
    X, Y = np.meshgrid(fx, fy)
    w = occ.ravel()
    xy = np.array([w @ X.ravel(), w @ Y.ravel()]) / w.sum()
    cells = int(np.count_nonzero(w))
    # the hull's top over a 12 cm square round the centroid, at 1 cm
    around = np.arange(-0.06, 0.06 + 1e-9, 0.02)
    z = np.arange(1.0, 2.5, 0.01)
    Xc, Yc = np.meshgrid(xy[0] + around, xy[1] + around)
    pts = np.stack(np.broadcast_arrays(Xc[..., None], Yc[..., None], z), axis=-1)
    idx, ok = evidence.project(np.broadcast_to(pts, (C,) + pts.shape))
    views = ok.sum(axis=0)
    inside = (((evidence.sil[idx] >= 128) & ok).sum(axis=0) == views) & (views >= min_views)
    top = float(z[np.flatnonzero(inside.any(axis=(0, 1)))].max()) if inside.any() else float("nan")
    return Hull(xy=xy, cells=cells, area_m2=cells * fine_step_m ** 2, top_m=top)


# ---------------------------------------------------------------------------- which way
def heading_from_motion(xy: np.ndarray, min_travel_m: float = 0.1) -> float | None:
    """Direction of travel (yaw, rad) of ground positions ``xy`` (K, 2) m, one per frame.

    A least-squares line through the positions against time; None when it
    covers less than ``min_travel_m`` (standing still) or there are fewer
    than 2 positions.
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(xy) < 2:
        return None
    t = np.arange(len(xy), dtype=float)
    t -= t.mean()
    v = (t @ (xy - xy.mean(axis=0))) / (t @ t)          # m per frame
    if np.hypot(*v) * (len(xy) - 1) < min_travel_m:
        return None
    return float(math.atan2(v[1], v[0]))


# ---------------------------------------------------------------------------- the limbs
def head_above_pelvis(model: B.BodyModel) -> float:
    """Height (m) of the top of the head above the pelvis of ``model`` standing upright."""
    j = B.joint_centres(model, np.zeros(B.N_DOF))[0]
    return float(j[B.JOINTS.index("head"), 2] - j[B.JOINTS.index("pelvis"), 2])


def pelvis_height(model: B.BodyModel, hull: Hull | None = None) -> float:
    """Pelvis height (m) to start from: below the hull's top by the model's head height
    (:func:`head_above_pelvis`), or :func:`standing_height` without a usable hull top."""
    if hull is not None and np.isfinite(hull.top_m):
        return float(hull.top_m - head_above_pelvis(model))
    return standing_height(model)


def standing_height(model: B.BodyModel) -> float:
    """Pelvis height (m) of ``model`` standing upright with straight legs, soles on the floor.

    The ankle is taken to be one shin distal radius above the floor.
    """
    j = B.joint_centres(model, np.zeros(B.N_DOF))[0]
    ankles = [B.JOINTS.index("lankle"), B.JOINTS.index("rankle")]
    shin = B.SEGMENTS.index("lshin")
    return float(-j[ankles, 2].min() + model.radii[shin, 1])


def limb_bank(models=None, subject_mean=None) -> np.ndarray:
    """Candidate limb poses (K, 22) rad to seed the search with.

    With activity models (:class:`tracker.activity.ActivityModels`) and the
    tracked subject's mean limb vector (22,), every HMM state mean of every
    model, mapped back from the activity space; otherwise the neutral
    standing pose (one row of zeros).
    """
    if models is None:
        return np.zeros((1, len(B.LIMB_INDEX)))
    space = models.space
    mean = space.population_mean() if subject_mean is None else np.asarray(subject_mean, float)
    f = np.concatenate([h.means_ for h in models.hmms.values()])
    return space.inverse(f, mean)


def initial_spread(bank: np.ndarray) -> np.ndarray:
    """Standard deviations (31,) of the search's first layer (m, rad).

    Root position 2 cm, height 3 cm, heading 0.15 rad, torso tilt 0.08 rad,
    head 0.1 rad; every limb angle 0.1 rad with a bank of poses to choose from
    (the search refines the best of them, rather than wander to a limb folded
    into another's silhouette, which the one-sided silhouette term does not
    penalise), 0.25 rad for a bank of one pose.
    """
    sd = np.empty(B.N_DOF)
    sd[:2], sd[2], sd[3], sd[4:6], sd[6:9] = 0.02, 0.03, 0.15, 0.08, 0.1
    bank = np.asarray(bank, float)
    sd[B.LIMB_INDEX] = 0.1 if len(bank) > 1 else 0.25
    return sd


#: the search's parts of the body: which elements of x each stage disperses
GROUPS = {
    "all": np.arange(B.N_DOF),
    "torso": np.r_[0:9, 21:23],          # root, torso, head, hip line
    "legs": np.arange(23, 31),
    "arms": np.arange(9, 21),
}

#: default search schedule: (group of :data:`GROUPS`, layers), in order
SCHEDULE = (("all", 4), ("torso", 4), ("legs", 6), ("arms", 5), ("all", 5))

#: particles per layer of a re-initialisation's search (:func:`reinitialise`)
REINIT_PARTICLES = 4000


def anneal_pose(model: B.BodyModel, evidence: Evidence, root_xy, yaw, bank: np.ndarray,
                rng: np.random.Generator, *, n_particles: int = 400, schedule=SCHEDULE,
                survival: float = 0.5, shrink: float = 0.75, height_m: float | None = None,
                centre: np.ndarray | None = None, sd: np.ndarray | None = None,
                terms: tuple = DEFAULT_TERMS, resampling: str = "systematic", return_particles: bool = False):
    """Annealed, partitioned search for the pose of one frame (module docs, step 3).

    Every layer weights the particles on the frame's weighting function,
    picks beta for survival rate ``survival``, resamples, and disperses the
    elements of one part of the body (``schedule``: first everything, then the
    torso, the legs, the arms, then everything again -- Deutscher & Reid's
    partitioned annealing, so that a good leg is not thrown away for a bad
    arm).  An element's noise shrinks by ``shrink`` every layer that disperses it.

    Parameters
    ----------
    model : BodyModel
    evidence : Evidence
    root_xy : (2,) array
        Ground position to start from, m.
    yaw : float or None
        Heading to start from, rad; None draws it uniformly from [-pi, pi).
    bank : (K, 22) ndarray
        Limb poses the particles start from (drawn uniformly), rad.
    rng : numpy.random.Generator
    n_particles : int
        Particles per layer.
    schedule : sequence of (str, int)
        Body part (a key of :data:`GROUPS`) and layers, in order.
    survival : float
        alpha, the survival rate every layer's beta is chosen for.
    shrink : float
        Factor on an element's noise standard deviation each time it is dispersed.
    height_m : float, optional
        Pelvis height to start from, m (default :func:`standing_height`).
    centre : (31,) ndarray, optional
        Head and torso-tilt angles to start from (default zero), e.g. the last good estimate.
    sd : (31,) ndarray, optional
        First-layer standard deviations (default :func:`initial_spread` of ``bank``).
    terms : tuple of str
        Weighting-function terms (:data:`tracker.weighting.TERMS`).
    resampling : str
        Scheme of :mod:`tracker.resampling`.
    return_particles : bool
        Also return the last layer's population and its weights.

    Returns
    -------
    estimate : (31,) ndarray
    best : (L,) ndarray
        Best log-likelihood per layer (L = total layers of ``schedule``).
    particles : (N, 31) ndarray
        Only with ``return_particles``: the last layer's particles.
    weights : (N,) ndarray
        Only with ``return_particles``: their normalised weights.
    """
    if n_particles < 1:
        raise ValueError(f"anneal_pose: need n_particles >= 1, got {n_particles}")
    if not 0.0 < shrink <= 1.0:
        raise ValueError(f"anneal_pose: shrink must lie in (0, 1], got {shrink}")
    plan = []
    for name, n in schedule:
        if name not in GROUPS:
            raise ValueError(f"anneal_pose: unknown body part {name!r} in the schedule; choose from {list(GROUPS)}")
        plan += [GROUPS[name]] * int(n)
    if not plan:
        raise ValueError("anneal_pose: the schedule has no layers")
    bank = np.asarray(bank, float).reshape(-1, len(B.LIMB_INDEX))
    resample = _resampling.get(resampling)
    N = int(n_particles)
    sd = (initial_spread(bank) if sd is None else np.asarray(sd, float)).copy()
    x = np.zeros((N, B.N_DOF)) if centre is None else np.repeat(np.asarray(centre, float)[None], N, axis=0)
    x[:, :2] = np.asarray(root_xy, float)[:2]
    x[:, 2] = standing_height(model) if height_m is None else float(height_m)
    x[:, 3] = rng.uniform(-np.pi, np.pi, N) if yaw is None else float(yaw)
    x[:, B.LIMB_INDEX] = bank[rng.integers(len(bank), size=N)]
    first_sd = sd.copy()
    if yaw is None:
        first_sd[3] = 0.0                     # already uniform
    x = np.clip(x + rng.standard_normal(x.shape) * first_sd, B.LIMITS[:, 0], B.LIMITS[:, 1])
    best = np.empty(len(plan))
    for l, group in enumerate(plan):
        if l:
            sd[group] *= shrink
            x[:, group] += rng.standard_normal((N, group.size)) * sd[group]
        ll = log_weights(model, x, evidence, terms=terms)
        if not np.isfinite(ll).any():
            ll = np.zeros(N)
        beta = next_beta(ll, survival)
        lw = np.where(np.isfinite(ll), beta * ll, -np.inf)
        W = np.exp(lw - lw.max())
        W /= W.sum()
        best[l] = ll.max()
        if l < len(plan) - 1:
            x = x[resample(W, N, rng)]
    # the mean of the best particles: the last population may still hold two
    # modes (a limb forward or back), whose plain mean is neither
    top = np.argsort(-W)[:max(1, N // 10)]
    est = weighted_mean(x[top], W[top] / W[top].sum())
    if return_particles:
        return est, best, x, W
    return est, best


def _hull_track(evidences, near=None, radius_m=None) -> tuple[list, list]:
    """Hull centroids of several frames: (list of (2,) for the frames with a person, their indices)."""
    xy, idx = [], []
    for k, ev in enumerate(evidences):
        h = locate(ev, near=near, radius_m=radius_m)
        if h is not None:
            xy.append(h.xy)
            idx.append(k)
            near, radius_m = h.xy, 0.5          # the next frame is close by
    return xy, idx


def auto_start(model: B.BodyModel, evidences, rng: np.random.Generator, bank: np.ndarray | None = None, *,
               n_particles: int = 400, schedule=SCHEDULE, survival: float = 0.5,
               terms: tuple = DEFAULT_TERMS) -> InitResult | None:
    """Start a track from the evidence alone (module docs, steps 1-3).

    Parameters
    ----------
    model : BodyModel
    evidences : sequence of Evidence
        The frame to start on first, then the following frames whose motion
        gives the heading (e.g. the first 0.25 s).
    rng : numpy.random.Generator
    bank : (K, 22) ndarray, optional
        Limb poses to seed the search (:func:`limb_bank`; default the neutral pose).
    n_particles, schedule, survival, terms
        The search (:func:`anneal_pose`).

    Returns
    -------
    InitResult or None
        None when the first frame shows nobody.
    """
    t0 = time.perf_counter()
    evidences = list(evidences)
    if not evidences:
        raise ValueError("auto_start: need at least one frame of evidence")
    first = locate(evidences[0])
    if first is None:
        return None
    xy, idx = _hull_track(evidences[1:], near=first.xy, radius_m=0.5)
    yaw = heading_from_motion(np.array([first.xy] + xy)) if len(idx) == len(evidences) - 1 else None
    bank = limb_bank() if bank is None else bank
    est, best, x, W = anneal_pose(model, evidences[0], first.xy, yaw, bank, rng, n_particles=n_particles,
                                  schedule=schedule, survival=survival, terms=terms,
                                  height_m=pelvis_height(model, first), return_particles=True)
    return InitResult(estimate=est, root_xy=first.xy, yaw_prior=yaw, seconds=time.perf_counter() - t0,
                      evaluations=n_particles * best.size, best_loglik=best, particles=x, weights=W)


def reinitialise(model: B.BodyModel, evidence: Evidence, last_good: np.ndarray, rng: np.random.Generator,
                 bank: np.ndarray | None = None, *, radius_m: float = 1.5, yaw_sd: float = 0.35,
                 n_particles: int | None = None, schedule=SCHEDULE, survival: float = 0.5,
                 terms: tuple = DEFAULT_TERMS) -> InitResult | None:
    """Start again around the last good estimate (module docs).

    Parameters
    ----------
    last_good : (31,) ndarray
        The last estimate the health signal trusted (m, rad); its ground
        position centres the hull search, its yaw is the heading, its head and
        torso tilt start the search and its limbs join the bank.
    radius_m : float
        Half-width of the hull search box round ``last_good``, m.
    yaw_sd : float
        Spread of the heading round ``last_good``'s yaw, rad.
    n_particles : int, optional
        Particles a layer of the search (default :data:`REINIT_PARTICLES`).
    schedule, survival, terms
        The search (:func:`anneal_pose`).

    Returns
    -------
    InitResult or None
        None when nobody is within ``radius_m`` of the last good estimate;
        else with the search's last population and weights.
    """
    t0 = time.perf_counter()
    n_particles = REINIT_PARTICLES if n_particles is None else int(n_particles)
    last_good = np.asarray(last_good, float)
    if last_good.shape != (B.N_DOF,) or not np.all(np.isfinite(last_good)):
        raise ValueError(f"reinitialise: last_good must be a finite ({B.N_DOF},) configuration")
    hull = locate(evidence, near=last_good[:2], radius_m=radius_m)
    if hull is None:
        return None
    bank = limb_bank() if bank is None else np.asarray(bank, float)
    bank = np.concatenate([bank, last_good[B.LIMB_INDEX][None]])
    sd = initial_spread(bank)
    sd[3] = yaw_sd
    est, best, x, W = anneal_pose(model, evidence, hull.xy, float(last_good[3]), bank, rng,
                                  n_particles=n_particles, schedule=schedule, survival=survival, centre=last_good,
                                  sd=sd, terms=terms, height_m=pelvis_height(model, hull), return_particles=True)
    return InitResult(estimate=est, root_xy=hull.xy, yaw_prior=float(last_good[3]),
                      seconds=time.perf_counter() - t0, evaluations=n_particles * best.size, best_loglik=best,
                      particles=x, weights=W)
