"""Leave-one-subject-out sweeps: one experiment file, every subject tracked in turn by models that never saw it.

An experiment with a ``[sweep]`` table (:mod:`bpfsim.experiment`) runs once
per subject.  Its ``scene`` is a *template*: for each swept subject a scene is
generated from it by replacing its ``[[clip]]`` tables with clips of that
subject, slot for slot (the k-th walk slot gets the subject's k-th walk in the
clip index, ``scenes/cmu/index.toml``), each no longer than its slot in the
template (or ``max_seconds``); everything else -- rig, placement, splice,
renderer, seed -- is the template's.  The template's own subject is tracked
with the template unchanged.  Each subject's run trains its own models
without that subject (``hold_out``) and writes a complete experiment under
``OUTPUT/s<subject>/``; the sweep's ``results.md`` / ``.csv`` / ``.json``
gather them: one row per run and subject (means over seeds), then per run the
mean over held-out subjects, the worst subject, and the ratio to standard APF
(the first ``apf`` run with ``noise_cov = "diagonal"``).

::

    [sweep]
    subjects = "all"        # or a list, e.g. ["35", "07"]; "all": every indexed subject with
                            #   clips for every slot of the template
    exclude = ["09"]        # optional: subjects never swept (they stay in training)
    max_seconds = 4.0       # optional: longest a clip with no length in the template may run, s

Generated scenes are written to ``OUTPUT/scenes/<name>-s<subject>.toml`` for
the record (their clip paths are relative to the template's folder, where
they are parsed).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["SweepSpec", "parse_sweep", "sweep_subjects", "subject_scene_text", "run_sweep", "sweep_rows",
           "sweep_markdown", "sweep_experiments", "finish_sweep"]

_CLIP_HEADER = re.compile(r"^\s*\[\[\s*clip\s*\]\]")
_ANY_HEADER = re.compile(r"^\s*\[")
_NAME_LINE = re.compile(r'^name\s*=\s*".*"\s*(#.*)?$')


@dataclass(frozen=True)
class SweepSpec:
    """A parsed ``[sweep]`` table.

    Attributes
    ----------
    template : Path
        The template scene.
    template_subject : str
        Subject of the template's clips.
    slots : tuple of (str, float or None)
        Activity and length (s; None: the whole clip) of each template clip.
    subjects : tuple of str or None
        Subjects to sweep (None: all that fit).
    exclude : tuple of str
    max_seconds : float
    """

    template: Path
    template_subject: str
    slots: tuple
    subjects: tuple | None = None
    exclude: tuple = ()
    max_seconds: float = 4.0


def parse_sweep(t, scene: Path) -> SweepSpec:
    """``[sweep]`` of an experiment file (``t`` is the experiment parser's table) for template ``scene``."""
    from bpfsim.clipindex import load_indexed_clip
    from bpfsim.scene import load_scene
    from bpfsim.training import clip_subject

    t.check_keys({"subjects", "exclude", "max_seconds"})
    subj = t.get("subjects", (str, list), "all")
    if isinstance(subj, str):
        if subj != "all":
            raise t.error("subjects", f"must be \"all\" or a list of subject numbers, got {subj!r}")
        subjects = None
    else:
        if not subj or not all(isinstance(s, str) and s for s in subj):
            raise t.error("subjects", f"must be a non-empty list of subject numbers (strings), got {subj!r}")
        subjects = tuple(subj)
    excl = t.get("exclude", (list,), [])
    if not all(isinstance(s, str) for s in excl):
        raise t.error("exclude", f"must be a list of subject numbers (strings), got {excl!r}")
    max_s = t.number("max_seconds", 4.0, lo=0.0)
    spec = load_scene(scene)
    owners = {clip_subject(c.path) for c in spec.clips}
    if len(owners) != 1:
        raise t.error("", f"the template {scene} must show one subject, its clips are of {sorted(owners)}")
    slots = []
    for c in spec.clips:
        if c.start is None and c.stop is None:
            slots.append((c.activity, None))
            continue
        clip = load_indexed_clip(c.path, asf=c.asf)
        lo, hi = clip.first_frame, clip.first_frame + clip.n_frames
        a, b = (lo if c.start is None else c.start), (hi if c.stop is None else c.stop)
        slots.append((c.activity, (b - a) / clip.fps))
    out = SweepSpec(template=scene, template_subject=owners.pop(), slots=tuple(slots), subjects=subjects,
                    exclude=tuple(excl), max_seconds=max_s)
    if subjects is not None:
        missing = [s for s in subjects if s not in sweep_subjects(out, strict=False)]
        if missing:
            raise t.error("subjects", f"no clips in the index for every slot of {scene.name} "
                                      f"({', '.join(a for a, _ in slots)}) for subject(s) {missing}")
    return out


def sweep_subjects(spec: SweepSpec, strict: bool = True) -> list[str]:
    """The subjects swept: those with an indexed clip of every slot's activity (the template's
    subject always), in index order; ``spec.subjects`` when given (``strict``)."""
    idx = _scene_index(spec)
    need = {a for a, _ in spec.slots}
    fit = [s for s in idx.subjects()
           if s == spec.template_subject or all(idx.select(activities=(a,), subjects=(s,)) for a in need)]
    fit = [s for s in fit if s not in spec.exclude]
    if strict and spec.subjects is not None:
        return [s for s in spec.subjects if s in fit]
    return fit


def _scene_index(spec: SweepSpec):
    from bpfsim.training import load_index

    d = spec.template.parent / "cmu"
    return load_index(d) if d.is_dir() else load_index()


def subject_scene_text(spec: SweepSpec, subject: str, name: str) -> str | None:
    """The template's TOML with its clips replaced by ``subject``'s (None for the template's own subject)."""
    from bpfsim.clipindex import load_indexed_clip

    if subject == spec.template_subject:
        return None
    idx = _scene_index(spec)
    used: dict = {}
    blocks = []
    for activity, seconds in spec.slots:
        clips = idx.select(activities=(activity,), subjects=(subject,))
        if not clips:
            raise ValueError(f"{spec.template}: subject {subject} has no {activity!r} clip in {idx.path}")
        k = used.get(activity, 0)
        used[activity] = k + 1
        e = clips[k % len(clips)]
        clip = load_indexed_clip(e.path)
        limit = spec.max_seconds if seconds is None else min(seconds, spec.max_seconds)
        rel = Path(os.path.relpath(e.path, spec.template.parent)).as_posix()
        lines = ["[[clip]]", f'path = "{rel}"', f'activity = "{activity}"']
        n = int(round(limit * clip.fps))
        if n < clip.n_frames:
            lines.append(f"stop = {clip.first_frame + n}")
        blocks.append("\n".join(lines) + "\n")
    src = spec.template.read_text().splitlines(keepends=True)
    out, in_clip, placed = [], False, False
    for line in src:
        if _CLIP_HEADER.match(line):
            in_clip = True
            if not placed:
                out.append(f"# clips of subject {subject} (generated by bpfsim.sweep from {spec.template.name})\n")
                out += [b + "\n" for b in blocks]
                placed = True
            continue
        if in_clip and _ANY_HEADER.match(line):
            in_clip = False
        if in_clip:
            continue
        if _NAME_LINE.match(line):
            line = f'name = "{name}"\n'
        out.append(line)
    return "".join(out)


def sweep_rows(exp, results: dict, sources: dict) -> list[dict]:
    """Rows per (run, subject) and per run over subjects (``subject`` = "mean")."""
    rows = []
    for r in exp.runs:
        per = []
        for subj, res in results.items():
            row = next(x for x in res.rows if x["label"] == r.label)
            per.append(row)
            rows.append({"label": r.label, "method": r.method, "noise_cov": r.noise_cov, "subject": subj,
                         "n_seeds": row["n_seeds"], "mean_mm": row["mean_mm"], "mean_mm_std": row["mean_mm_std"],
                         "max_mm": row["max_mm"], "lost_frames": row["lost_frames"],
                         "activity_accuracy": row["activity_accuracy"], "switch_delay_s": row["switch_delay_s"],
                         "pca_floor_mm": res.floor, "subject_mean": sources.get(subj, "")})

        def avg(k):
            v = np.array([np.nan if x[k] is None else x[k] for x in per], float)
            v = v[np.isfinite(v)]
            return float(v.mean()) if v.size else float("nan")

        means = np.array([x["mean_mm"] for x in per], float)
        floors = np.array([np.nan if res.floor is None else res.floor for res in results.values()], float)
        rows.append({"label": r.label, "method": r.method, "noise_cov": r.noise_cov, "subject": "mean",
                     "n_seeds": min((x["n_seeds"] for x in per), default=0), "mean_mm": avg("mean_mm"),
                     "mean_mm_std": float(means.std(ddof=1)) if means.size > 1 else float("nan"),
                     "max_mm": avg("max_mm"), "lost_frames": avg("lost_frames"),
                     "activity_accuracy": avg("activity_accuracy"), "switch_delay_s": avg("switch_delay_s"),
                     "pca_floor_mm": float(np.nanmean(floors)) if np.isfinite(floors).any() else float("nan"),
                     "worst_subject": list(results)[int(np.nanargmax(means))] if means.size else "",
                     "worst_mm": float(np.nanmax(means)) if means.size else float("nan"),
                     "subject_mean": ""})
    return rows


def _f(v, fmt, scale=1.0):
    return "–" if v is None or not math.isfinite(v) else format(v * scale, fmt)


def sweep_markdown(exp, rows: list[dict], subjects: list[str]) -> str:
    """``results.md`` of a sweep: per-subject table, then the mean over held-out subjects."""
    base = next((x for x in rows if x["subject"] == "mean" and x["method"] == "apf"
                 and x["noise_cov"] == "diagonal"), None)
    lines = [f"# {exp.name}", "",
             f"Leave-one-subject-out over subjects {', '.join(subjects)} (template {exp.scene.name}); "
             f"seeds {', '.join(map(str, exp.seeds))}; each subject tracked by models trained without it. "
             "Per subject: mean over seeds. Lost: error > 150 mm. Activity accuracy leaves out 12 frames "
             "(0.2 s) either side of a label change; switch delay: label change to the classifier's change.", "",
             "| run | subject | seeds | mean error (mm) | max error (mm) | lost frames | activity accuracy (%) "
             "| switch delay (s) | PCA floor (mm) | subject mean from |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for x in rows:
        if x["subject"] == "mean":
            continue
        mean = _f(x["mean_mm"], ".1f") + ("" if not math.isfinite(x["mean_mm_std"]) else f" ± {x['mean_mm_std']:.1f}")
        lines.append(f"| {x['label']} | {x['subject']} | {x['n_seeds']} | {mean} | {_f(x['max_mm'], '.1f')} "
                     f"| {_f(x['lost_frames'], '.1f')} | {_f(x['activity_accuracy'], '.1f', 100.0)} "
                     f"| {_f(x['switch_delay_s'], '.2f')} | {_f(x['pca_floor_mm'], '.1f')} | {x['subject_mean']} |")
    lines += ["", "## Mean over held-out subjects", "",
              "| run | method | P | mean error (mm) (s.d. over subjects) | worst subject (mm) | x standard APF "
              "| max error (mm) | lost frames | activity accuracy (%) | switch delay (s) | PCA floor (mm) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for x in rows:
        if x["subject"] != "mean":
            continue
        ratio = x["mean_mm"] / base["mean_mm"] if base and base["mean_mm"] else float("nan")
        lines.append(f"| {x['label']} | {x['method']} | {x['noise_cov']} | {_f(x['mean_mm'], '.1f')} "
                     f"({_f(x['mean_mm_std'], '.1f')}) | {x['worst_subject']} ({_f(x['worst_mm'], '.1f')}) "
                     f"| {_f(ratio, '.2f')} | {_f(x['max_mm'], '.1f')} | {_f(x['lost_frames'], '.1f')} "
                     f"| {_f(x['activity_accuracy'], '.1f', 100.0)} | {_f(x['switch_delay_s'], '.2f')} "
                     f"| {_f(x['pca_floor_mm'], '.1f')} |")
    return "\n".join(lines) + "\n"


def _mean_source(exp, sub) -> str:
    """Where the tracked subject's mean comes from in ``sub`` (short)."""
    from bpfsim.scene import load_scene, parse_scene
    from bpfsim.training import tracked_subject_mean
    from tracker.activity import ActivityModels

    spec = load_scene(sub.scene) if sub.scene_text is None else parse_scene(sub.scene_text, sub.scene)
    models = ActivityModels.load(sub.output / "models")
    _, src = tracked_subject_mean(models, [c.path for c in spec.clips],
                                  reference_clips=[str(p) for p in spec.subject.reference_clips], with_source=True)
    return src.split(";")[0].split(" (")[0]


def sweep_experiments(exp) -> list:
    """The sweep's per-subject experiments, ``[(subject, Experiment), ...]`` in sweep order;
    writes each generated scene to ``OUTPUT/scenes/`` for the record."""
    from bpfsim.experiment import write_text_atomic

    spec = exp.sweep
    subjects = sweep_subjects(spec)
    if not subjects:
        raise ValueError(f"{exp.path}: [sweep] leaves no subject to sweep")
    exp.output.mkdir(parents=True, exist_ok=True)
    out = []
    for subj in subjects:
        name = f"{exp.name}-s{subj}"
        text = subject_scene_text(spec, subj, name)
        if text is not None:
            write_text_atomic(exp.output / "scenes" / f"{name}.toml",
                              f"# generated by bpfsim.sweep; clip paths are relative to {spec.template.parent}\n"
                              + text)
        out.append((subj, dataclasses.replace(exp, name=name, output=exp.output / f"s{subj}", scene_text=text,
                                              hold_out=(subj,), sweep=None)))
    return out


def run_sweep(exp, fresh: bool = False, progress: bool = True, figures: bool = True):
    """Run ``exp`` (with ``exp.sweep``) once per subject, one after another; write the gathered results.

    A subject whose runs fail does not stop the others; the failures are
    raised together at the end (:class:`bpfsim.experiment.RunsFailed`).

    Returns
    -------
    bpfsim.experiment.ExperimentResult
        ``summaries`` and ``run_files`` keyed ``"<label>@<subject>"``; ``rows`` from :func:`sweep_rows`.
    """
    from bpfsim.experiment import RunsFailed, _say, describe_error, run_experiment

    subs = sweep_experiments(exp)
    results, failures, total = {}, [], 0
    for k, (subj, sub) in enumerate(subs, 1):
        _say(progress, f"==== sweep {k}/{len(subs)}: subject {subj} "
                       f"({'template' if sub.scene_text is None else 'generated scene'}; trained without {subj})")
        total += len(sub.runs) * len(sub.seeds)
        try:
            results[subj] = run_experiment(sub, fresh=fresh, progress=progress, figures=figures)
        except RunsFailed as exc:
            failures += exc.failures
        except Exception as exc:             # its sequence or models: none of its runs could run
            failures.append((f"{sub.name}: sequence/models", describe_error(exc)))
            _say(progress, f"==== subject {subj} FAILED: {describe_error(exc)}")
    if failures:
        raise RunsFailed(failures, total)
    return finish_sweep(exp, results, progress)


def finish_sweep(exp, results: dict, progress: bool = True):
    """The sweep's ``results.md`` / ``.csv`` / ``.json`` from each subject's
    :class:`bpfsim.experiment.ExperimentResult` (``results``: subject -> result, in sweep order)."""
    from bpfsim.experiment import ExperimentResult, _say, json_safe, write_text_atomic

    spec = exp.sweep
    subjects = list(results)
    sources = {}
    for subj, res in results.items():
        sub = res.experiment
        sources[subj] = _mean_source(exp, sub) if sub.needs_models else ""
    rows = sweep_rows(exp, results, sources)
    import csv
    import io

    buf = io.StringIO()
    keys = list(dict.fromkeys(k for r in rows for k in r))
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else repr(v) if isinstance(v, float)
                        else v) for k, v in r.items()})
    files = {
        "results_md": write_text_atomic(exp.output / "results.md", sweep_markdown(exp, rows, subjects)),
        "results_csv": write_text_atomic(exp.output / "results.csv", buf.getvalue()),
        "results_json": write_text_atomic(exp.output / "results.json", json.dumps(json_safe({
            "name": exp.name, "experiment": str(exp.path), "template": str(spec.template), "subjects": subjects,
            "seeds": list(exp.seeds), "rows": rows,
            "per_subject": {s: {"sequence": str(r.sequence_path), "results": str(r.files["results_json"])}
                            for s, r in results.items()},
        }), indent=1) + "\n"),
    }
    run_files = {f"{lab}@{s}": per for s, r in results.items() for lab, per in r.run_files.items()}
    summaries = {f"{lab}@{s}": per for s, r in results.items() for lab, per in r.summaries.items()}
    figs = [f for r in results.values() for f in r.figures]
    _say(progress, f"[sweep] {files['results_md']}")
    return ExperimentResult(experiment=exp, sequence_path=exp.output, models_dir=None, run_files=run_files,
                            summaries=summaries, rows=rows, floor=None, files=files, figures=figs)
