"""Regression checks of the tracker against a committed baseline: tracking runs and the method's rules.

The check has two parts, both compared with ``tests/baselines/regress-s16.json``.

Tracking runs (:data:`RUNS`)
    Short scenes at half the HumanEva resolution: ``scenes/regress-s16.toml`` (40
    frames of subject 16 walking) and ``scenes/regress-combo-s16.toml`` (60 frames,
    walking then jogging).  Each run group -- the default APF, the paper's standard
    APF (diagonal P), the HMM method (on both scenes) and the HMM method with the
    coverage term -- is tracked with several seeds; every run is written as an MCAP
    run file and read back.  Per group, the mean over the seeds of the mean error,
    the max error, and on the combo scene the activity accuracy and switch delay,
    must lie within :data:`SIGMAS` standard errors of the baseline's mean over the
    same seeds (the standard error from the baseline's spread over its seeds; never
    below the floors of :data:`FLOOR`).  Lost frames (error > 150 mm) may not exceed
    the baseline's worst seed in any run, so a method that loses the jogger even once
    fails.

Rules of the HMM method (:func:`rule_stats`)
    One dispersion step from fixed poses of subject 16 (a walking and a jogging
    frame) with :data:`RULE_PARTICLES` particles and :data:`RULE_SEEDS`: the
    prediction of layer R after a walking and after a walk-to-jog history, and an
    annealing layer.  Its statistics (mean predicted features, step sizes, model
    shares, distance to the state means) move when any rule is broken; each must
    stay within :data:`RULE_SIGMAS` standard errors of the baseline's.  End-to-end
    error alone cannot see some rule faults: on 40-60 frames started from the truth,
    layer R with E[x_{t-1}] instead of E[x_{t-2}] tracks within a few mm of the
    real method.

The test suite runs the check on the real method and shows it fails on broken
settings (annealing off, silhouette term dropped) and on the five broken variants
of :data:`BROKEN` (history, emission centre, model allocation, alpha scaling,
transition).  Refresh the baseline after an intended change with::

    tools/run python tools/regress_baseline.py

and commit the new JSON with a note on why the figures moved.
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "regress-s16.toml"
#: scene name -> scene file of the check
SCENES = {"walk": SCENE, "combo": ROOT / "scenes" / "regress-combo-s16.toml"}
BASELINE = ROOT / "tests" / "baselines" / "regress-s16.json"

#: (label, scene, method, particles, layers, seeds, other RunConfig settings) of every run group:
#: the defaults, the paper's standard APF (diagonal P), the HMM method (walk, and walk then jog)
#: and the HMM method with the coverage term
RUNS = (
    ("apf-40x5", "walk", "apf", 40, 5, (1, 2, 3), {}),
    ("hmm-40x5", "walk", "hmm", 40, 5, (1, 2, 3), {}),
    ("apf-diag-40x5", "walk", "apf", 40, 5, (1, 2), {"noise_cov": "diagonal"}),
    ("hmm-cov-40x5", "walk", "hmm", 40, 5, (1, 2), {"terms": ("edge", "silhouette", "coverage")}),
    ("hmm-combo-40x5", "combo", "hmm", 40, 5, (1, 2, 3), {}),
)
#: clips of the quick activity models used by the check (subject 16 never)
MODEL_CLIPS = {"walk": ["35_01", "35_02", "35_03", "35_04", "07_01"], "jog": ["35_17", "35_18", "35_19"]}
MODEL_ITERATIONS = 30
#: summary keys compared per run group
KEYS = ("mean_mm", "max_mm", "activity_accuracy", "switch_delay_s")
#: tolerance of a group mean: this many standard errors of the baseline's mean over its seeds ...
SIGMAS = 4.0
#: ... but at least this much (mm, mm, fraction of frames, s): floating-point noise between machines
FLOOR = {"mean_mm": 0.5, "max_mm": 2.0, "activity_accuracy": 0.02, "switch_delay_s": 1.0 / 60.0}


def train_check_models(out_dir: Path) -> Path:
    """Train (once) the small, seeded activity models the check uses."""
    from bpfsim.training import load_training_clip, train_activity_models

    out = Path(out_dir) / "models"
    if not (out / "manifest.json").exists():
        cmu = ROOT / "scenes" / "cmu"
        clips = {a: [load_training_clip(cmu / f"{c}.amc") for c in cs] for a, cs in MODEL_CLIPS.items()}
        train_activity_models(clips, random_state=0, n_iter=MODEL_ITERATIONS).save(out)
    return out


def run_check(sequences, out_dir: Path, models: Path | None = None, groups=None, rules: bool = True,
              **overrides) -> dict:
    """Track every run of :data:`RUNS` (or the ``groups`` named), write and read back the run files.

    Parameters
    ----------
    sequences : dict of str -> bpfsim.seqio.Sequence, or one Sequence
        The loaded sequences of :data:`SCENES` (one sequence: the walk).
    out_dir : path
        Where the run files (and the check's models, if not given) go.
    models : path, optional
        Activity models (default: :func:`train_check_models` into ``out_dir``).
    groups : collection of str, optional
        Only these run groups.
    rules : bool
        Also run the rule check (:func:`run_rule_check`).
    overrides
        Change every run's settings (``layers=1``, ``terms=("silhouette",)``): that is how
        the test suite shows the check bites.

    Returns
    -------
    dict
        ``{"runs": {group: {"seeds": [...], key: [value per seed], "lost_frames": [...],
        "frames": [...]}}, "rules": ...}``.
    """
    from bpfsim.commands.track import run_tracking
    from bpfsim.runlog import read_run, summarise
    from bpfsim.tracking import RunConfig

    if not isinstance(sequences, dict):
        sequences = {"walk": sequences}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if models is None:
        models = train_check_models(out_dir)
    results: dict = {"runs": {}}
    for label, scene, method, particles, layers, seeds, settings in RUNS:
        if groups is not None and label not in groups:
            continue
        seq = sequences[scene]
        group: dict = {"seeds": list(seeds), "frames": [], "lost_frames": [], **{k: [] for k in KEYS}}
        for seed in seeds:
            cfg = replace(RunConfig(method=method, particles=particles, layers=layers, seed=seed,
                                    models=str(models) if method != "apf" else None, **settings), **overrides)
            path = out_dir / f"{label}-s{seed}.mcap"
            path.unlink(missing_ok=True)
            run_tracking(seq.path, path, sequence=seq, config=cfg)
            s = summarise(read_run(path))
            group["frames"].append(s["frames"])
            group["lost_frames"].append(s["lost_frames"])
            for k in KEYS:
                group[k].append(s.get(k))
        results["runs"][label] = group
    if rules:
        results["rules"] = run_rule_check(models)
    return results


def compare(results: dict, baseline: dict) -> list[str]:
    """Differences beyond the tolerance, as readable lines (empty: the check passes)."""
    import numpy as np

    problems = []
    for label, got in results.get("runs", {}).items():
        base = baseline["runs"].get(label)
        if base is None:
            problems.append(f"{label}: not in the baseline")
            continue
        if got["seeds"] != base["seeds"] or got["frames"] != base["frames"]:
            problems.append(f"{label}: seeds {got['seeds']} with {got['frames']} frames, baseline "
                            f"{base['seeds']} with {base['frames']}")
            continue
        for key in KEYS:
            b = [v for v in base.get(key, []) if v is not None]
            g = [v for v in got.get(key, []) if v is not None]
            if not b:
                continue
            if len(g) != len(b):
                problems.append(f"{label}: {key} given for {len(g)} seeds, baseline {len(b)}")
                continue
            se = float(np.std(b, ddof=1) / np.sqrt(len(b))) if len(b) > 1 else 0.0
            tol = max(SIGMAS * se, FLOOR[key])
            if abs(np.mean(g) - np.mean(b)) > tol:
                problems.append(f"{label}: {key} {np.mean(g):.3f} over seeds {got['seeds']}, baseline "
                                f"{np.mean(b):.3f} (tolerance +-{tol:.3f}: {SIGMAS:g} x the seeds' standard "
                                f"error {se:.3f}, at least {FLOOR[key]:g})")
        worst = max(base["lost_frames"])
        for seed, lost in zip(got["seeds"], got["lost_frames"]):
            if lost > worst:
                problems.append(f"{label}: seed {seed} lost {lost} frames (error > 150 mm); the baseline's "
                                f"worst seed lost {worst}")
    if "rules" in results:
        problems += compare_rules(results["rules"], baseline["rules"])
    return problems


def load_baseline(path: Path = BASELINE) -> dict:
    return json.loads(Path(path).read_text())


def write_baseline(results: dict, path: Path = BASELINE, note: str = "") -> None:
    from bpfsim.fileio import write_text_atomic

    data = {"scenes": {k: str(v.relative_to(ROOT)) for k, v in SCENES.items()},
            "note": note, "sigmas": SIGMAS, "floor": FLOOR, "rule_sigmas": RULE_SIGMAS, "rule_floor": RULE_FLOOR,
            "runs": {k: {kk: ([round(v, 4) if isinstance(v, float) else v for v in vv] if isinstance(vv, list) else vv)
                         for kk, vv in r.items()} for k, r in results["runs"].items()},
            "rules": {"seeds": results["rules"]["seeds"],
                      "stats": {k: [round(v, 6) for v in vs] for k, vs in results["rules"]["stats"].items()}}}
    write_text_atomic(path, json.dumps(data, indent=1) + "\n")

# --------------------------------------------------------------------------- broken variants

def _predict_t1(self, f, rng):
    """Layer R with E[x_{t-1}] where the paper has E[x_{t-2}] (the history's two entries swapped)."""
    saved = self._history
    self._history = [saved[-1], saved[-1]]
    try:
        return _ORIGINAL["_predict"](self, f, rng)
    finally:
        self._history = saved


def _predict_no_transition(self, f, rng):
    """Layer R emitting from the two-step Viterbi state itself: the HMM transition is missing."""
    import numpy as np

    from tracker.activity import N_OMEGA

    n, M, d = f.shape[0], len(self.model_names), self.eta
    labels = rng.integers(M, size=n)
    rng.random(n)
    eps = rng.standard_normal((n, d))
    f_prev2 = self.space.to_features(self._history[-2][None], self.subject_mean)[:, N_OMEGA:]
    f_new = np.empty((n, d))
    for m in range(M):
        idx = np.nonzero(labels == m)[0]
        if idx.size == 0:
            continue
        bank = self._banks[m]
        delta1 = self._log_pi[m] + bank.logpdf(f_prev2)[0]
        v = np.max(delta1[:, None] + self._log_A[m], axis=0)
        state = np.argmax(v[None] + bank.logpdf(f[idx]), axis=1)
        f_new[idx] = bank.means[state] + np.einsum("nij,nj->ni", bank.chol[state], eps[idx])
    return f_new, labels


def _anneal_variant(centre_on_mean: bool = False, uniform_models: bool = False):
    """Annealing layers with one rule broken: emission around the state mean, or uniform model allocation."""
    def anneal(self, f, scale, rng):
        import numpy as np

        from tracker.activity import N_OMEGA

        n, M, d = f.shape[0], len(self.model_names), self.eta
        u = rng.random(n)
        eps = rng.standard_normal((n, d))
        best_state = np.empty((n, M), dtype=int)
        best_logp = np.empty((n, M))
        f_prev = self.space.to_features(self._history[-1][None], self.subject_mean)[:, N_OMEGA:]
        for m, bank in enumerate(self._banks):
            delta1 = self._log_pi[m] + bank.logpdf(f_prev)[0]
            v = np.max(delta1[:, None] + self._log_A[m], axis=0)
            lp = v[None] + bank.logpdf(f)
            best_state[:, m] = np.argmax(lp, axis=1)
            best_logp[:, m] = lp[np.arange(n), best_state[:, m]]
        if uniform_models:
            labels = np.minimum((u * M).astype(int), M - 1)
        else:
            w = np.exp(best_logp - best_logp.max(axis=1, keepdims=True))
            cum = np.cumsum(w / w.sum(axis=1, keepdims=True), axis=1)
            labels = np.minimum((cum < u[:, None]).sum(axis=1), M - 1)
        f_new = np.empty((n, d))
        for m, bank in enumerate(self._banks):
            idx = np.nonzero(labels == m)[0]
            if idx.size == 0:
                continue
            chol = bank.scaled(scale)[0]
            centre = bank.means[best_state[idx, m]] if centre_on_mean else f[idx]
            f_new[idx] = centre + np.einsum("nij,nj->ni", chol[best_state[idx, m]], eps[idx])
        return f_new, labels
    return anneal


def _disperse_unscaled(self, x, labels, r, R, alpha, rng):
    """Every layer with the full covariance: the alpha^(R-r) scaling is missing."""
    return _ORIGINAL["disperse"](self, x, labels, r, R, 1.0, rng)


_ORIGINAL: dict = {}

#: deliberately broken variants of the HMM method: name -> (what is wrong, {HMMDynamics method: replacement})
BROKEN = {
    "history-t1": ("layer R uses E[x_{t-1}] where the paper has E[x_{t-2}]", {"_predict": _predict_t1}),
    "emission-at-state-mean": ("annealing-layer emissions centred on the state mean instead of the particle's f",
                               {"_anneal": _anneal_variant(centre_on_mean=True)}),
    "uniform-allocation": ("uniform random model allocation instead of allocation by state probability",
                           {"_anneal": _anneal_variant(uniform_models=True)}),
    "no-alpha-scaling": ("the alpha^(R-r) covariance scaling is missing", {"disperse": _disperse_unscaled}),
    "no-transition": ("the transition in layer R is missing (emission from the Viterbi state)",
                      {"_predict": _predict_no_transition}),
}


@contextmanager
def broken_variant(name: str):
    """Inside the block, :class:`tracker.activity.HMMDynamics` runs the broken variant ``name`` of :data:`BROKEN`.

    For showing that the check catches rule faults; the real methods are put back on leaving.
    """
    from tracker.activity import HMMDynamics

    if name not in BROKEN:
        raise ValueError(f"unknown broken variant {name!r}; choose one of {list(BROKEN)}")
    patches = BROKEN[name][1]
    saved = {k: getattr(HMMDynamics, k) for k in patches}
    _ORIGINAL.update(saved)
    try:
        for k, fn in patches.items():
            setattr(HMMDynamics, k, fn)
        yield
    finally:
        for k, fn in saved.items():
            setattr(HMMDynamics, k, fn)


# --------------------------------------------------------------------------- rule check

#: particles per statistic of the rule check, and its seeds
RULE_PARTICLES = 2000
RULE_SEEDS = (1, 2, 3, 4, 5)
#: (clip, frame at 60 Hz) of the poses the rule check starts from: two walking frames and a jogging one,
#: far apart (subject 16, never trained on)
RULE_POSES = {"walk_a": ("16_15", 40), "walk_b": ("16_15", 44), "jog": ("16_35", 20)}
#: rule-check tolerance: this many standard errors (the seeds' spread / sqrt(seeds)), at least FLOOR
RULE_SIGMAS = 5.0
RULE_FLOOR = 1e-3


def _rule_setup(models_dir):
    from bpfsim.bodyfit import clip_configurations
    from bpfsim.training import load_training_clip, tracked_subject_mean
    from tracker.activity import ActivityModels, HMMDynamics

    models = ActivityModels.load(models_dir)
    poses = {}
    for key, (clip, frame) in RULE_POSES.items():
        poses[key] = clip_configurations(load_training_clip(ROOT / "scenes" / "cmu" / f"{clip}.amc"))[frame]
    mean = tracked_subject_mean(models, mode="population")
    return models, poses, (lambda: HMMDynamics.from_models(models, subject_mean=mean))


def rule_stats(models_dir, seed: int, n: int = RULE_PARTICLES, setup=None) -> dict:
    """Statistics of one HMM dispersion step from fixed poses: name -> float.

    Three situations, each with ``n`` particles and one seeded generator:

    * ``R.*`` -- layer R (the temporal prediction) with a two-step history far apart:
      E[x_{t-2}] a walking pose, E[x_{t-1}] a jogging pose, particles at the jogging pose.
      ``R.f{k}``: mean of feature k of the prediction; ``R.step``: rms feature step.
    * ``Rw.*`` -- the same with a walking history (E[x_{t-2}], E[x_{t-1}] two walking frames).
    * ``a.*`` -- an annealing layer (r = 1 of R = 5, alpha 0.5) with particles spread
      round the walking pose: ``a.share_{model}`` the share of particles allocated to each
      model, ``a.step`` the rms feature step, ``a.to_mean`` the rms distance of the new
      features from the nearest state mean, ``a.omega_step`` the rms global (omega') step.

    Every rule of the method moves one of them: which frames the history uses, the
    transition of layer R, emission centred on f, allocation by state probability and the
    alpha^(R-r) scaling.
    """
    import numpy as np

    from tracker.activity import N_OMEGA

    models, poses, make = setup or _rule_setup(models_dir)
    out = {}
    rng = np.random.default_rng(seed)
    for tag, (prev2, prev1) in (("R", ("walk_a", "jog")), ("Rw", ("walk_a", "walk_b"))):
        dyn = make()
        dyn.reset(poses[prev2])
        dyn.end_frame(poses[prev1])                     # history: [prev2, prev1]
        x = np.repeat(poses[prev1][None], n, axis=0)
        f0 = dyn.space.to_features(x, dyn.subject_mean)[:, N_OMEGA:]
        x1, labels = dyn.disperse(x, np.zeros(n, int), 5, 5, 0.5, rng)
        f1 = dyn.space.to_features(x1, dyn.subject_mean)[:, N_OMEGA:]
        for k in range(f1.shape[1]):
            out[f"{tag}.f{k}"] = float(f1[:, k].mean())
        out[f"{tag}.step"] = float(np.sqrt(np.mean(np.sum((f1 - f0) ** 2, axis=1))))
    dyn = make()
    dyn.reset(poses["walk_b"])
    x = np.repeat(poses["walk_b"][None], n, axis=0)
    x, labels = dyn.disperse(x, np.zeros(n, int), 5, 5, 0.5, rng)   # spread round the pose
    z0 = dyn.space.to_features(x, dyn.subject_mean)
    x1, labels1 = dyn.disperse(x, labels, 1, 5, 0.5, rng)
    z1 = dyn.space.to_features(x1, dyn.subject_mean)
    f0, f1 = z0[:, N_OMEGA:], z1[:, N_OMEGA:]
    for m, name in enumerate(dyn.model_names):
        out[f"a.share_{name}"] = float(np.mean(labels1 == m))
    out["a.step"] = float(np.sqrt(np.mean(np.sum((f1 - f0) ** 2, axis=1))))
    means = np.concatenate([b.means for b in dyn._banks])
    d2 = ((f1[:, None, :] - means[None]) ** 2).sum(-1).min(axis=1)
    out["a.to_mean"] = float(np.sqrt(d2.mean()))
    out["a.omega_step"] = float(np.sqrt(np.mean(np.sum((z1[:, :N_OMEGA] - z0[:, :N_OMEGA]) ** 2, axis=1))))
    return out


def run_rule_check(models_dir, seeds=RULE_SEEDS) -> dict:
    """:func:`rule_stats` for every seed: ``{"seeds": [...], "stats": {name: [value per seed]}}``."""
    setup = _rule_setup(models_dir)
    per = [rule_stats(models_dir, s, setup=setup) for s in seeds]
    return {"seeds": list(seeds), "stats": {k: [p[k] for p in per] for k in per[0]}}


def compare_rules(result: dict, baseline: dict) -> list[str]:
    """Rule statistics whose mean over the seeds moved beyond the tolerance (empty: the check passes).

    The tolerance of each statistic is :data:`RULE_SIGMAS` standard errors of the mean over
    the seeds, the standard error from the baseline's spread over its seeds (at least
    :data:`RULE_FLOOR`).
    """
    import numpy as np

    problems = []
    for key, base in baseline["stats"].items():
        got = result["stats"].get(key)
        if got is None:
            problems.append(f"rule {key}: missing")
            continue
        b = np.asarray(base, float)
        se = b.std(ddof=1) / np.sqrt(len(b)) if len(b) > 1 else 0.0
        tol = max(RULE_SIGMAS * se, RULE_FLOOR)
        if abs(np.mean(got) - b.mean()) > tol:
            problems.append(f"rule {key}: {np.mean(got):.4f}, baseline {b.mean():.4f} (tolerance +-{tol:.4f})")
    return problems
