"""Training the activity models from MoCap clips (the bpfsim side of :mod:`tracker.activity`).

:mod:`tracker.activity` learns from 31-D configurations and never reads
files; this module turns clips into those configurations and knows the CMU
clips bundled in ``scenes/cmu``:

* :func:`load_training_clip` -- read a clip, drop glitch frames at its start
  (:func:`bpfsim.mocap.first_clean_frame`; CMU 16_15's first two frames are a
  reset pose), resample to the training rate (60 Hz, as the paper tracks);
* :func:`train_activity_models` -- clips per activity -> :class:`ActivityModels`
  (shared PCA space, one HMM per activity, dispersion covariances);
* :data:`CMU_ACTIVITIES` and :func:`default_training_set` -- which bundled clip
  is which activity, and the default training set;
* :func:`held_out_subject_mean` -- the *tracked* subject's mean limb vector from
  its other clips (never the tracked clip itself);
* :func:`default_dispersion` -- the plain-APF covariance ``P`` (31, 31), cached
  on disk (below).

Cache
-----
Estimating the default ``P`` reads and fits some forty clips (about 6 s), so
the result is kept in the user's cache folder (:func:`default_cache_dir`:
``~/.cache/bpf``, or ``bpf`` in the platform's ``XDG_CACHE_HOME``) under a key
that hashes the clip files' contents, the frame rate and the source of the
code that computes it; change any of them and it is computed afresh.
``default_dispersion(cache=False)`` skips it; an unwritable cache folder is
skipped silently.

Default training set
--------------------
``walk``: subject 35's walks and subject 07's walks; ``jog``: subject 35's
jogs only (as in the paper, the jogging model comes from a single subject).
Subject 16 is the test subject and is never used for training.  Subject 09's
runs are left out: running is a different activity from jogging (faster,
longer flight phase), and 09 is probably the same performer as 35, so they
would add no subject variety; train a third model with
``--activity run=scenes/cmu/09_*.amc`` if wanted.
"""

from __future__ import annotations

import glob
import hashlib
import io
import os
from pathlib import Path
from typing import Callable

import numpy as np

from tracker.activity import ActivityModels, fit_activity_models

__all__ = [
    "TRAIN_FPS",
    "CMU_ACTIVITIES",
    "TEST_SUBJECTS",
    "DEFAULT_SCENES",
    "load_training_clip",
    "clip_name",
    "expand_clip_patterns",
    "default_training_set",
    "train_activity_models",
    "subject_clips",
    "held_out_subject_mean",
    "tracked_subject_mean",
    "default_dispersion",
]

#: training and tracking frame rate, Hz
TRAIN_FPS = 60.0

#: activity of each bundled CMU clip (names are file stems in scenes/cmu)
CMU_ACTIVITIES = {
    "walk": tuple([f"35_{i:02d}" for i in range(1, 17)] + [f"35_{i:02d}" for i in range(28, 35)]
                  + [f"07_{i:02d}" for i in range(1, 12)]
                  + ["16_15", "16_16", "16_21", "16_22", "16_31", "16_32"]),
    "jog": tuple([f"35_{i:02d}" for i in range(17, 27)] + ["16_35", "16_36", "16_45", "16_46", "16_56"]),
    "run": tuple([f"09_{i:02d}" for i in range(1, 10)] + ["09_11"]),
}

#: subjects held out for testing; never in the default training set
TEST_SUBJECTS = ("16",)

#: the bundled CMU clips
DEFAULT_SCENES = Path(__file__).resolve().parents[1] / "scenes" / "cmu"


def clip_name(path) -> str:
    """Clip name from a path: the file stem, e.g. ``"16_15"``."""
    return Path(path).stem


def _subject_of(name: str) -> str:
    return name.split("_")[0]


def load_training_clip(path, fps: float = TRAIN_FPS):
    """Read a clip (AMC/BVH), drop glitch frames at its start, resample to ``fps``.

    Returns
    -------
    bpfsim.mocap.Clip
    """
    from bpfsim.mocap import first_clean_frame, load_clip

    clip = load_clip(path)
    first = first_clean_frame(clip)
    if first:
        clip = clip.slice(first, clip.n_frames)
    if clip.fps != fps:
        clip = clip.resample(fps)
    return clip


def expand_clip_patterns(patterns) -> list[Path]:
    """Paths and globs -> sorted list of existing files (each pattern must match something)."""
    out = []
    for pat in patterns:
        pat = str(pat)
        hits = sorted(glob.glob(pat)) if any(c in pat for c in "*?[") else ([pat] if Path(pat).exists() else [])
        if not hits:
            raise FileNotFoundError(f"no clip matches {pat!r}")
        out += [Path(h) for h in hits if Path(h).suffix.lower() in (".amc", ".bvh")]
    seen, unique = set(), []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique


def default_training_set(scenes_dir=DEFAULT_SCENES) -> dict[str, list[Path]]:
    """The default clips per activity (see module docs): walk = 35 + 07 walks, jog = 35 jogs.

    Raises ``FileNotFoundError`` naming any missing clip.
    """
    d = Path(scenes_dir)
    sets = {
        "walk": [n for n in CMU_ACTIVITIES["walk"] if _subject_of(n) in ("35", "07")],
        "jog": [n for n in CMU_ACTIVITIES["jog"] if _subject_of(n) == "35"],
    }
    out = {}
    for act, names in sets.items():
        paths = [d / f"{n}.amc" for n in names]
        missing = [str(p) for p in paths if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"default training set: missing {', '.join(missing)}")
        out[act] = paths
    return out


def train_activity_models(clips_by_activity: dict, eta: int = 4, n_states: int = 30, *, random_state,
                          fps: float = TRAIN_FPS, min_covar: float = 1e-4, n_iter: int = 2000, tol: float = 1e-2,
                          exclude_subjects=TEST_SUBJECTS,
                          callback: Callable[[str, int, float], None] | None = None) -> ActivityModels:
    """Fit configurations to every clip and train the activity models.

    Parameters
    ----------
    clips_by_activity : dict of str -> list of Clip
        Training clips per activity (resampled to ``fps`` here if needed).
    eta, n_states : int
        PCA components kept and HMM states per model.
    random_state : int or numpy.random.Generator
        Seeds the k-means initialisations.
    fps : float
        Training frame rate, Hz.
    min_covar, n_iter, tol
        See :class:`tracker.activity.ActivityHMM`.
    exclude_subjects : sequence of str
        Subjects that must not be trained on (the test subjects); a clip of
        one raises ``ValueError``.
    callback : callable, optional
        ``callback(activity, iteration, loglik)`` after each Baum-Welch iteration.

    Returns
    -------
    ActivityModels
    """
    from bpfsim.bodyfit import clip_configurations

    configs, subjects, names = {}, {}, {}
    for act, clips in clips_by_activity.items():
        if not clips:
            raise ValueError(f"activity {act!r} has no clips")
        configs[act], subjects[act], names[act] = [], [], []
        for clip in clips:
            name = clip_name(clip.source) if clip.source else f"{clip.subject}_?"
            if str(clip.subject) in set(map(str, exclude_subjects)):
                raise ValueError(f"clip {name} is of test subject {clip.subject}; it must not be trained on "
                                 f"(excluded subjects: {list(exclude_subjects)})")
            if clip.fps != fps:
                clip = clip.resample(fps)
            configs[act].append(clip_configurations(clip))
            subjects[act].append(str(clip.subject))
            names[act].append(name)
    return fit_activity_models(configs, subjects, random_state=random_state, eta=eta, n_states=n_states,
                               min_covar=min_covar, n_iter=n_iter, tol=tol, fps=fps, clip_names=names,
                               callback=callback)


def subject_clips(subject: str, scenes_dir=DEFAULT_SCENES, activities=("walk", "jog"),
                  exclude=()) -> list[Path]:
    """Bundled clips of ``subject`` for ``activities`` (:data:`CMU_ACTIVITIES`), minus ``exclude`` names."""
    d = Path(scenes_dir)
    excl = {clip_name(e) for e in exclude}
    names = [n for a in activities for n in CMU_ACTIVITIES[a] if _subject_of(n) == str(subject) and n not in excl]
    return [d / f"{n}.amc" for n in names if (d / f"{n}.amc").is_file()]


def held_out_subject_mean(space, tracked_clips, scenes_dir=DEFAULT_SCENES, activities=("walk", "jog"),
                          fps: float = TRAIN_FPS) -> np.ndarray:
    """The tracked subject's mean limb vector (22,) rad from its *other* clips.

    For tracked clip 16_15: the mean over subject 16's other walking and
    jogging clips (16_16, 16_21, ..., 16_56), never 16_15 itself; for a
    spliced sequence (16_15 + 16_35 + 16_36) every clip in it is left out.

    Parameters
    ----------
    space : tracker.activity.ActivitySpace
        Trained space (its angle branch is used).
    tracked_clips : str, path, or a list of them
        Names or paths of the clips being tracked, e.g. ``"16_15"``.
    """
    from bpfsim.bodyfit import clip_configurations

    if isinstance(tracked_clips, (str, Path)):
        tracked_clips = [tracked_clips]
    names = [clip_name(c) for c in tracked_clips]
    subjects = {_subject_of(n) for n in names}
    if len(subjects) != 1:
        raise ValueError(f"tracked clips {names} are not all of one subject")
    subject = subjects.pop()
    paths = subject_clips(subject, scenes_dir, activities, exclude=names)
    if not paths:
        raise FileNotFoundError(f"no other {'/'.join(activities)} clips of subject {subject} in {scenes_dir} "
                                f"to take its mean from (tracked clips {names})")
    return space.subject_mean([clip_configurations(load_training_clip(p, fps)) for p in paths])


def tracked_subject_mean(models, tracked_clips, scenes_dir=DEFAULT_SCENES) -> np.ndarray:
    """:func:`held_out_subject_mean` over the activities ``models`` were trained on.

    The tracked subject's mean must be taken like the training subjects' means
    were: over the same activities (walking-only models: walking clips only).
    """
    acts = tuple(a for a in models.names if a in CMU_ACTIVITIES) or ("walk", "jog")
    return held_out_subject_mean(models.space, tracked_clips, scenes_dir, activities=acts)


def default_dispersion(models_dir=None, scenes_dir=DEFAULT_SCENES, fps: float = TRAIN_FPS,
                       cache: bool | Path = True) -> np.ndarray:
    """Plain-APF dispersion covariance ``P`` (31, 31), per frame at ``fps``.

    From ``models_dir`` (``P_full`` of saved :class:`ActivityModels`) when
    given, else estimated from the default training set's clips
    (:func:`tracker.dynamics.estimate_P`), through the disk cache (see "Cache";
    ``cache`` is as for :func:`cached_array`).
    """
    if models_dir is not None:
        return ActivityModels.load(models_dir).P_full
    from bpfsim.bodyfit import clip_configurations
    from tracker.dynamics import estimate_P

    paths = [Path(p) for ps in default_training_set(scenes_dir).values() for p in ps]
    return cached_array("default-P", paths, f"fps={float(fps)!r}",
                        lambda: estimate_P([clip_configurations(load_training_clip(p, fps)) for p in paths]),
                        cache=cache)


def default_cache_dir() -> Path:
    """The user's cache folder for bpf: ``bpf`` in ``XDG_CACHE_HOME``, else ``~/.cache/bpf``."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "bpf"


def cached_array(name: str, inputs, settings: str, compute: Callable[[], np.ndarray],
                 cache: bool | Path = True) -> np.ndarray:
    """``compute()``, or its result from the disk cache when ``inputs`` (files), ``settings``
    and the code that computes it are unchanged.

    ``cache``: True for :func:`default_cache_dir`, a folder, or False to compute
    without the cache.
    """
    import bpfsim.bodyfit
    import bpfsim.mocap
    import tracker.dynamics

    if cache is False or cache is None:
        return compute()
    try:
        d = default_cache_dir() if cache is True else Path(cache)
    except (RuntimeError, KeyError):       # no home folder to find: no cache
        return compute()
    h = hashlib.sha256(settings.encode())
    code = [Path(__file__), Path(tracker.dynamics.__file__), Path(bpfsim.bodyfit.__file__)]
    code += sorted(Path(bpfsim.mocap.__file__).parent.glob("*.py"))
    for p in list(code) + list(inputs):
        h.update(Path(p).name.encode())
        h.update(Path(p).read_bytes())
    path = d / f"{name}-{h.hexdigest()[:24]}.npy"
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        pass
    value = np.asarray(compute())
    try:
        from bpfsim.fileio import write_bytes_atomic

        buf = io.BytesIO()
        np.save(buf, value, allow_pickle=False)
        write_bytes_atomic(path, buf.getvalue())
    except OSError:
        pass
    return value
