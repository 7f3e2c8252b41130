"""Regression checks of tracking error against a committed baseline.

A regression check tracks the small scene ``scenes/regress-s16.toml`` (40
frames of subject 16 walking, 4 cameras at 328 x 245) with fixed settings and
seeds, writes every run as an MCAP run file, reads the files back and compares
their error summaries with ``tests/baselines/regress-s16.json``.

A summary passes when, for every run, the mean and max error are within
``TOLERANCE`` of the baseline (the larger of an absolute and a relative
margin) and the lost-frame count is within one frame.  The margins absorb
floating-point differences between machines (BLAS, numba), not real changes:
dropping the silhouette term or switching the annealing off moves the mean
error far outside them, and the test suite checks that it does.  (Dropping
the *edge* term does not: on clean synthetic silhouettes the silhouette term
alone tracks this short walk as well.)

The runs (:data:`RUNS`) are the default settings, the paper's standard APF (diagonal
P) and the HMM method with the coverage term. Refresh the baseline after an
intended change with::

    tools/run python tools/regress_baseline.py

and commit the new JSON with a note on why the figures moved.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "regress-s16.toml"
BASELINE = ROOT / "tests" / "baselines" / "regress-s16.json"

#: (label, method, particles, layers, seed, other RunConfig settings) of every run in the check:
#: the defaults, the paper's standard APF (diagonal P) and the HMM method with the coverage term
RUNS = (
    ("apf-40x5-s1", "apf", 40, 5, 1, {}),
    ("apf-40x5-s2", "apf", 40, 5, 2, {}),
    ("hmm-40x5-s1", "hmm", 40, 5, 1, {}),
    ("apf-diag-40x5-s1", "apf", 40, 5, 1, {"noise_cov": "diagonal"}),
    ("hmm-cov-40x5-s1", "hmm", 40, 5, 1, {"terms": ("edge", "silhouette", "coverage")}),
)
#: clips of the quick activity models used by the check (subject 16 never)
MODEL_CLIPS = {"walk": ["35_01", "35_02", "35_03", "35_04", "07_01"], "jog": ["35_17", "35_18", "35_19"]}
MODEL_ITERATIONS = 30
#: (absolute mm, relative) margins for mean and max error
TOLERANCE = {"mean_mm": (3.0, 0.15), "max_mm": (10.0, 0.25)}


def train_check_models(out_dir: Path) -> Path:
    """Train (once) the small, seeded activity models the check uses."""
    from bpfsim.training import load_training_clip, train_activity_models

    out = Path(out_dir) / "models"
    if not (out / "manifest.json").exists():
        cmu = ROOT / "scenes" / "cmu"
        clips = {a: [load_training_clip(cmu / f"{c}.amc") for c in cs] for a, cs in MODEL_CLIPS.items()}
        train_activity_models(clips, random_state=0, n_iter=MODEL_ITERATIONS).save(out)
    return out


def run_check(sequence, out_dir: Path, models: Path | None = None, **overrides) -> dict:
    """Track every run of :data:`RUNS`, write the run files, read them back: label -> summary.

    ``overrides`` change every run's settings (``layers=1``, ``terms=("silhouette",)``):
    that is how the test suite shows the check bites.
    """
    from bpfsim.commands.track import run_tracking
    from bpfsim.runlog import read_run, summarise
    from bpfsim.tracking import RunConfig

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if models is None and any(m == "hmm" for _, m, *_ in RUNS):
        models = train_check_models(out_dir)
    results = {}
    for label, method, particles, layers, seed, settings in RUNS:
        cfg = replace(RunConfig(method=method, particles=particles, layers=layers, seed=seed,
                                models=str(models) if method == "hmm" else None, **settings), **overrides)
        path = out_dir / f"{label}.mcap"
        run_tracking(sequence.path, path, sequence=sequence, config=cfg)
        s = summarise(read_run(path))
        results[label] = {k: s[k] for k in ("frames", "mean_mm", "max_mm", "lost_frames")}
    return results


def compare(results: dict, baseline: dict) -> list[str]:
    """Differences beyond the tolerance, as readable lines (empty: the check passes)."""
    problems = []
    for label, base in baseline["runs"].items():
        got = results.get(label)
        if got is None:
            problems.append(f"{label}: missing from the results")
            continue
        if got["frames"] != base["frames"]:
            problems.append(f"{label}: {got['frames']} frames, baseline {base['frames']}")
        for key, (absolute, relative) in TOLERANCE.items():
            margin = max(absolute, relative * base[key])
            if abs(got[key] - base[key]) > margin:
                problems.append(f"{label}: {key} {got[key]:.1f}, baseline {base[key]:.1f} (tolerance +-{margin:.1f})")
        if abs(got["lost_frames"] - base["lost_frames"]) > 1:
            problems.append(f"{label}: {got['lost_frames']} lost frames, baseline {base['lost_frames']}")
    return problems


def load_baseline(path: Path = BASELINE) -> dict:
    return json.loads(Path(path).read_text())


def write_baseline(results: dict, path: Path = BASELINE) -> None:
    from bpfsim.fileio import write_text_atomic

    data = {"scene": str(SCENE.relative_to(ROOT)), "tolerance": TOLERANCE,
            "runs": {k: {kk: (round(v, 3) if isinstance(v, float) else v) for kk, v in r.items()}
                     for k, r in results.items()}}
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")
