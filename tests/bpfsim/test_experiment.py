"""Tests for bpfsim.experiment, bpfsim.figures and the experiment / compare / inspect --plot / demo commands.

One tiny experiment (scenes/regress-s16.toml: 40 frames at 328 x 245; models
trained on three clips with 8 states and 20 Baum-Welch iterations; apf and hmm
at 8 particles x 2 layers; seeds 1 and 2) is run once per module; the tests
read what it wrote.  Without OSMesa the scene is rendered by the fake backend.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from bpfsim.cli import main
from bpfsim.experiment import load_experiment, parse_experiment, pca_floor, run_experiment
from bpfsim.runlog import read_run, summarise

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
CMU = SCENES / "cmu"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def is_png(path: Path) -> bool:
    """A readable PNG with some pixels."""
    import cv2

    path = Path(path)
    if not path.is_file() or path.read_bytes()[:8] != PNG_MAGIC:
        return False
    img = cv2.imread(str(path))
    return img is not None and img.shape[0] > 50 and img.shape[1] > 50


def scene_file(tmp: Path) -> Path:
    """scenes/regress-s16.toml, or a fake-backend copy of it when OSMesa is missing."""
    from bpfsim.render.pyrender_backend import osmesa_library_available

    scene = SCENES / "regress-s16.toml"
    assert scene.is_file(), "scenes/regress-s16.toml is missing"
    if osmesa_library_available()[0]:
        return scene
    text = scene.read_text().replace('"cmu/', f'"{CMU.as_posix()}/').replace('"pyrender"', '"fake"')
    out = tmp / "regress-fake.toml"
    out.write_text(text)
    return out


def experiment_text(scene: Path, output: Path, extra: str = "") -> str:
    return f'''
name = "tiny"
scene = "{scene.as_posix()}"
output = "{output.as_posix()}"
seeds = [1, 2]
pca_floor = true
{extra}
[models]
seed = 0
states = 8
max_iter = 20
[models.activities]
walk = ["{(CMU / '35_01.amc').as_posix()}", "{(CMU / '07_01.amc').as_posix()}"]
jog = ["{(CMU / '35_17.amc').as_posix()}"]

[figures]
overlay_every = 20

[[run]]
label = "apf"
method = "apf"
particles = 8
layers = 2
noise_cov = "diagonal"

[[run]]
label = "hmm"
method = "hmm"
particles = 8
layers = 2
terms = ["edge", "silhouette", "coverage"]
'''


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny experiment, run once: (experiment file, ExperimentResult)."""
    d = tmp_path_factory.mktemp("exp")
    path = d / "tiny.toml"
    path.write_text(experiment_text(scene_file(d), d / "out"))
    return path, run_experiment(load_experiment(path), progress=False)


# ------------------------------------------------------------------ file errors
def _parse(tmp_path: Path, text: str):
    seq = tmp_path / "seq.mcap"
    seq.write_bytes(b"")      # parse_experiment only checks that input files exist
    path = tmp_path / "bad.toml"
    return parse_experiment(text.replace("SEQ", seq.as_posix()), path)


GOOD = '''name = "x"
sequence = "SEQ"
seeds = [1]
[[run]]
label = "a"
method = "apf"
'''


def test_minimal_file_parses_with_defaults(tmp_path):
    exp = _parse(tmp_path, GOOD)
    assert exp.output == Path("out") / "x" and exp.seeds == (1,) and not exp.needs_models
    r = exp.runs[0]
    assert (r.method, r.particles, r.layers, r.survival, r.terms, r.noise_cov) == \
        ("apf", 40, 5, 0.5, ("edge", "silhouette"), "full")
    cov = _parse(tmp_path, GOOD + 'terms = ["edge", "silhouette", "coverage"]\n').runs[0]
    assert cov.terms == ("edge", "silhouette", "coverage")


@pytest.mark.parametrize("text, key", [
    (GOOD + "partcles = 3\n", "'run[0].partcles'"),
    ('colour = 1\n' + GOOD, "'colour'"),
    (GOOD + '[models]\nseeed = 1\n', "'models.seeed'"),
    (GOOD + '[figures]\nevery = 1\n', "'figures.every'"),
    (GOOD + '[[run]]\nlabel = "b"\nmethod = "hmm"\nlayer = 2\n', "'run[1].layer'"),
])
def test_unknown_key_names_file_and_key(tmp_path, text, key):
    with pytest.raises(ValueError) as exc:
        _parse(tmp_path, text)
    msg = str(exc.value)
    assert msg.startswith(str(tmp_path / "bad.toml")) and "unknown key" in msg and key in msg


@pytest.mark.parametrize("text, needle", [
    (GOOD.replace('"apf"', '"pf"'), "run[0].method: must be one of"),
    (GOOD.replace("seeds = [1]\n", ""), "missing required key 'seeds'"),
    (GOOD.replace("seeds = [1]", "seeds = [1, 1]"), "seeds: must be distinct"),
    (GOOD.replace("seeds = [1]", "seeds = [-1]"), "seeds[0]: must be an integer >= 0"),
    (GOOD + '[[run]]\nlabel = "a"\nmethod = "hmm"\n', "run[1].label: 'a' is used"),
    (GOOD.replace('sequence = "SEQ"', 'sequence = "SEQ"\nscene = "s.toml"'), "exactly one of 'scene'"),
    (GOOD.replace('"SEQ"', '"nope.mcap"'), "sequence: no such file 'nope.mcap'"),
    (GOOD + "[[run]]\nlabel = \"b\"\nmethod = \"apf\"\nsurvival = 1.5\n", "run[1].survival: must be a number in (0"),
    (GOOD + "[models]\ndir = \"m\"\n", "models.dir: 'm' is not an activity-model directory"),
    (GOOD.replace("[[run]]", "frames = 1\n[[run]]"), "frames: must be an integer >= 2"),
    (GOOD + "[[run]\n", "not valid TOML"),
    (GOOD + 'terms = ["edge", "shading"]\n', "run[0].terms: must be a non-empty list of names from"),
    (GOOD + "terms = []\n", "run[0].terms: must be a non-empty list"),
    (GOOD + 'noise_cov = "diag"\n', "run[0].noise_cov: must be one of ['full', 'diagonal'], got 'diag'"),
    (GOOD + "residual_decay = 0.9\n", "run[0].residual_decay: applies to method 'hybrid' only"),
    (GOOD + "state_drift = true\n", "run[0].state_drift: applies to methods 'hmm' and 'hybrid' only"),
    (GOOD + '[[run]]\nlabel = "b"\nmethod = "hmm"\nstate_drift = 1\n', "run[1].state_drift"),
    (GOOD + '[[run]]\nlabel = "b"\nmethod = "hybrid"\nresidual_decay = 1.5\n', "run[1].residual_decay: must be a number in [0, 1]"),
    (GOOD + '[figures]\nruns = ["b"]\n', "figures.runs: no [[run]] is labelled 'b' (labels: a)"),
    (GOOD + '[figures]\nruns = []\n', "figures.runs: must be a non-empty list of run labels"),
    (GOOD + '[budget]\nparticles = []\n', "budget.particles: must be a non-empty list of particle counts"),
    (GOOD + '[budget]\nparticles = [10, 0]\n', "budget.particles: must be a non-empty list of particle counts"),
    (GOOD + '[budget]\nparticles = [10, 10]\n', "budget.particles: must be distinct, got [10, 10]"),
    (GOOD + "particles = 20\n[budget]\nparticles = [10]\n", "run[0].particles: cannot be combined with [budget]"),
    (GOOD + '[[run]]\nlabel = "a-p10"\nmethod = "apf"\n[budget]\nparticles = [10]\n',
     "budget: the expanded label 'a-p10' is also a [[run]] label"),
    (GOOD + '[budget]\nparticles = [10]\n[figures]\nruns = ["a"]\n', "figures.runs: no [[run]] is labelled 'a' (labels: a-p10)"),
])
def test_bad_values_name_file_and_key(tmp_path, text, needle):
    with pytest.raises(ValueError) as exc:
        _parse(tmp_path, text)
    assert str(exc.value).startswith(str(tmp_path / "bad.toml")) and needle in str(exc.value)


def test_budget_crosses_every_run_with_every_particle_count(tmp_path):
    exp = _parse(tmp_path, GOOD + '[[run]]\nlabel = "h"\nmethod = "hmm"\nlayers = 3\n[budget]\nparticles = [10, 20]\n')
    assert exp.budget == (10, 20)
    assert [(r.label, r.method, r.particles, r.layers, r.budget_of) for r in exp.runs] == [
        ("a-p10", "apf", 10, 5, "a"), ("a-p20", "apf", 20, 5, "a"), ("h-p10", "hmm", 10, 3, "h"), ("h-p20", "hmm", 20, 3, "h")]


def test_shipped_budget_experiment():
    exp = load_experiment(SCENES / "budget-walk.toml")
    assert exp.budget == (10, 20, 40, 80, 160) and exp.seeds == (1, 2, 3, 4, 5) and exp.scene.name == "walk-s16.toml"
    assert exp.frames is None and exp.pca_floor                         # the whole walk
    assert [(r.budget_of, r.method, r.particles, r.layers, r.noise_cov) for r in exp.runs] == [
        (lab, m, n, 5, "diagonal") for lab, m in (("apf-diag", "apf"), ("hmm-diag", "hmm"), ("hybrid-diag", "hybrid"))
        for n in (10, 20, 40, 80, 160)]
    assert exp.figures.runs == ("apf-diag-p20", "hmm-diag-p20", "hybrid-diag-p20")


def test_shipped_experiment_files_parse():
    paper = ["apf", "hmm", "apf-diag", "hmm-diag", "apf-cov", "hmm-cov"]
    beyond = ["hybrid-diag", "hybrid-cov", "apf-diag-vel", "hmm-diag-vel", "hybrid-diag-vel",
              "hybrid-diag-vel-decay", "hmm-diag-vel-drift", "hybrid-diag-vel-decay-drift"]
    for name, particles, hybrid in (("fig1-walk", 20, True), ("fig23-combo", 40, True),
                                    ("fig1-walk-degraded", 20, False)):
        exp = load_experiment(SCENES / f"{name}.toml")
        assert exp.name == name and exp.seeds == (1, 2, 3, 4, 5) and exp.output == Path("out") / name
        runs = {r.label: r for r in exp.runs}
        assert list(runs) == paper + (beyond if hybrid else [])
        assert all((r.particles, r.layers) == (particles, 5) for r in exp.runs)
        assert [runs[k].method for k in paper] == ["apf", "hmm"] * 3
        for k, r in runs.items():
            assert r.method == k.split("-")[0]
            assert r.terms[-1] == ("coverage" if k.endswith("-cov") else "silhouette")
            assert r.noise_cov == ("full" if k in ("apf", "hmm", "apf-cov", "hmm-cov", "hybrid-cov") else "diagonal")
            assert r.root_velocity_s == (0.33 if "-vel" in k else 0.0)
            assert r.residual_decay == (0.95 if "-decay" in k else 1.0)
            assert r.state_drift == k.endswith("-drift")
        # the figures show the paper's pair (and the hybrid where it runs)
        assert exp.figures.runs == ("apf-diag", "hmm-diag") + (("hybrid-diag",) if hybrid else ())
        assert exp.scene.is_file() and exp.pca_floor


# ------------------------------------------------------------------ the tiny experiment
def test_results_match_the_run_files(tiny):
    _, res = tiny
    out = res.experiment.output
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [r["label"] for r in rows] == ["apf", "hmm"]
    md = (out / "results.md").read_text()
    for row in rows:
        files = res.run_files[row["label"]]
        assert sorted(files) == [1, 2] and row["n_seeds"] == "2" and row["complete"] == "True"
        sums = [summarise(read_run(files[s])) for s in (1, 2)]
        spec = next(r for r in res.experiment.runs if r.label == row["label"])
        for s in (1, 2):          # every setting of the [[run]] reached the tracker
            cfg = read_run(files[s]).run["config"]
            assert (cfg["method"], cfg["particles"], cfg["layers"], cfg["survival"], tuple(cfg["terms"]),
                    cfg["noise_cov"], cfg["seed"]) \
                == (spec.method, spec.particles, spec.layers, spec.survival, spec.terms, spec.noise_cov, s)
        assert all(s["complete"] and s["frames"] == 39 for s in sums)
        for q in ("mean_mm", "pelvis_aligned_mm", "max_mm", "lost_frames", "fps") + \
                (("activity_accuracy",) if row["label"] == "hmm" else ()):
            v = np.array([s[q] for s in sums], float)
            assert float(row[q]) == pytest.approx(v.mean(), rel=1e-12)
            assert float(row[f"{q}_std"]) == pytest.approx(v.std(ddof=1), rel=1e-9, abs=1e-12)
        m = np.mean([s["mean_mm"] for s in sums])
        sd = np.std([s["mean_mm"] for s in sums], ddof=1)
        assert f"| {m:.1f} ± {sd:.1f} |" in md
        for s, seed in zip(sums, (1, 2)):
            assert f"| {row['label']} | {seed} | 39 | {s['mean_mm']:.1f} | {s['median_mm']:.1f} |" in md
    assert rows[0]["activity_accuracy"] == ""          # plain APF: no classifier
    assert [r["terms"] for r in rows] == ["edge+silhouette", "edge+silhouette+coverage"]
    assert [r["noise_cov"] for r in rows] == ["diagonal", "full"]
    j = json.loads((out / "results.json").read_text())
    assert j["runs"]["hmm"]["2"]["summary"]["mean_mm"] == summarise(read_run(res.run_files["hmm"][2]))["mean_mm"]


def test_pca_floor(tiny):
    from bpfsim.seqio import read_sequence

    _, res = tiny
    assert res.floor is not None and 1.0 < res.floor < 100.0
    assert f"PCA floor of the sequence (ground truth through the activity space): {res.floor:.1f} mm" in \
        (res.experiment.output / "results.md").read_text()
    seq = read_sequence(res.sequence_path)
    assert pca_floor(seq, res.models_dir) == pytest.approx(res.floor)
    # fewer frames: a different mean, still finite
    assert math.isfinite(pca_floor(seq, res.models_dir, frames=10))


def test_figures_are_pngs(tiny):
    _, res = tiny
    d = res.experiment.output / "figures"
    assert sorted(p.name for p in res.figures) == ["error.png", "overlay.png", "share-hmm.png"]
    assert all(p.parent == d and is_png(p) for p in res.figures)
    assert not list(d.glob(".*"))                      # no temporary files left


def test_figures_show_only_the_chosen_runs(tiny, tmp_path):
    import dataclasses

    from bpfsim.experiment import write_figures
    from bpfsim.seqio import read_sequence

    _, res = tiny
    exp = dataclasses.replace(res.experiment, output=tmp_path,
                              figures=dataclasses.replace(res.experiment.figures, runs=("apf",)))
    logs = {lab: {s: read_run(p) for s, p in per.items()} for lab, per in res.run_files.items()}
    figs = write_figures(exp, logs, read_sequence(res.sequence_path))
    assert sorted(p.name for p in figs) == ["error.png", "overlay.png"]      # no hmm run shown: no share plot
    assert all(is_png(p) for p in figs)


def test_rerun_reuses_everything(tiny, capsys):
    path, res = tiny
    files = [res.sequence_path, res.models_dir / "manifest.json"] + \
            [p for per in res.run_files.values() for p in per.values()]
    before = [p.stat().st_mtime_ns for p in files]
    assert main(["experiment", str(path), "--quiet", "--no-figures", "--workers", "1"]) == 0
    assert [p.stat().st_mtime_ns for p in files] == before
    out = capsys.readouterr().out
    assert "| apf | apf | 8 x 2 | edge+silhouette | diagonal | 2 |" in out \
        and "| hmm | hmm | 8 x 2 | edge+silhouette+coverage | full | 2 |" in out
    assert "wrote " in out and "results.csv" in out


def test_run_keys_cover_the_sequence_and_models_contents(tiny, tmp_path):
    """A run is reused by its key: settings, frames and the bytes of sequence and models."""
    import dataclasses

    from bpfsim.experiment import (ModelsRef, SequenceRef, dir_sha256, file_sha256, finished_run, key_file,
                                   track_jobs)

    _, res = tiny
    seq = SequenceRef(res.sequence_path, file_sha256(res.sequence_path), len(read_run(res.run_files["apf"][1]).frames))
    models = ModelsRef(res.models_dir, dir_sha256(res.models_dir))
    jobs = track_jobs(res.experiment)
    assert [finished_run(j, seq, models) for j in jobs] == ["key"] * 4
    job = jobs[0]
    assert finished_run(job, dataclasses.replace(seq, sha256="0" * 64), models) is None     # other sequence bytes
    assert finished_run(job, seq, dataclasses.replace(models, sha256="0" * 64)) is None     # other models
    assert finished_run(job, dataclasses.replace(seq, n_frames=seq.n_frames - 1), models) is None   # other frames
    assert finished_run(dataclasses.replace(job, seed=7), seq, models) is None               # no such run
    # a key file from before the run file was replaced does not count
    kf = key_file(job.output)
    rec = json.loads(kf.read_text())
    assert rec["key"] and rec["inputs"]["sequence_sha256"] == seq.sha256 and rec["run_file"] == job.output.name
    kf.write_text(json.dumps(dict(rec, mtime_ns=rec["mtime_ns"] - 1)))
    assert finished_run(job, seq, models) is None
    # a run file from before run keys passes the earlier rule and is given its key
    kf.unlink()
    assert finished_run(job, seq, models) == "adopted" and json.loads(kf.read_text())["key"] == rec["key"]
    assert finished_run(job, seq, models) == "key"


def test_compare_prints_both_runs(tiny, capsys, tmp_path):
    _, res = tiny
    a, h = res.run_files["apf"][1], res.run_files["hmm"][1]
    plot = tmp_path / "cmp.png"
    assert main(["compare", str(a), str(h), "-o", str(plot)]) == 0
    out = capsys.readouterr().out
    assert a.name in out and h.name in out and "apf 8x2 seed 1, P diagonal" in out
    assert "hmm 8x2 seed 1, + coverage" in out                # the settings that differ from the paper's
    for row in ("frames", "mean (mm)", "median (mm)", "max (mm)", "pelvis-aligned (mm)", "lost frames", "frames/s",
                "activity accuracy (%)", "complete"):
        assert row in out
    sa = summarise(read_run(a))
    assert f"{sa['mean_mm']:.1f}" in out and is_png(plot)
    assert main(["compare", str(a), str(h), "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert [r["summary"]["mean_mm"] for r in j["runs"]] == [sa["mean_mm"], summarise(read_run(h))["mean_mm"]]


def test_compare_needs_two_runs(tiny, capsys):
    _, res = tiny
    assert main(["compare", str(res.run_files["apf"][1])]) == 2
    assert "at least two" in capsys.readouterr().err


def test_inspect_plot_writes_figures(tiny, tmp_path, capsys):
    _, res = tiny
    run = res.run_files["hmm"][1]
    assert main(["inspect", str(run), "--plot", str(tmp_path / "plots"), "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    names = sorted(Path(f).name for f in j["figures"])
    assert names == ["hmm-seed1-error.png", "hmm-seed1-overlay.png", "hmm-seed1-share.png"]
    assert all(is_png(f) for f in j["figures"])
    assert j["mean_mm"] == summarise(read_run(run))["mean_mm"]


def test_figure_functions(tiny, tmp_path):
    import dataclasses

    from bpfsim import figures
    from bpfsim.seqio import read_sequence

    _, res = tiny
    logs = {lab: read_run(per[1]) for lab, per in res.run_files.items()}
    assert is_png(figures.error_figure(logs, tmp_path / "e.png", every=5, pca_floor=20.0))
    assert is_png(figures.error_figure(logs["apf"], tmp_path / "e1.png"))
    assert is_png(figures.share_figure(logs["hmm"], tmp_path / "s.png"))
    assert is_png(figures.compare_figure(list(logs.values()), tmp_path / "c.png"))
    # a sequence without images whose file is gone: the silhouettes are drawn
    seq = dataclasses.replace(read_sequence(res.sequence_path), path=tmp_path / "gone.mcap")
    assert is_png(figures.overlay_figure(seq, logs, tmp_path / "o.png", cameras=(0, 3), every=200))
    with pytest.raises(ValueError):
        figures.error_figure({}, tmp_path / "none.png")
    assert figures.label_spans(["walk", "walk", "jog", "jog", "jog", "walk"]) == \
        [("walk", 0, 2), ("jog", 2, 5), ("walk", 5, 6)]


def test_demo_table_equals_inspect(tiny, capsys):
    """The demo prints summarise() of its run files, formatted: the same numbers as inspect --json."""
    from bpfsim.commands.demo import demo_experiment, summary_markdown

    _, res = tiny
    rows = []
    for lab in ("apf", "hmm"):
        assert main(["inspect", str(res.run_files[lab][1]), "--json"]) == 0
        rows.append((lab, json.loads(capsys.readouterr().out)))
    table = summary_markdown(rows).splitlines()
    assert table[0] == "| method | frames | mean mm | median mm | max mm | lost | activity accuracy | frames/s |"
    for line, (lab, s) in zip(table[2:], rows):
        acc = "–" if "activity_accuracy" not in s else f"{100 * s['activity_accuracy']:.1f} %"
        assert line == (f"| {lab} | {s['frames']} | {s['mean_mm']:.1f} | {s['median_mm']:.1f} | {s['max_mm']:.1f} "
                        f"| {s['lost_frames']} | {acc} | {s['fps']:.1f} |")
    exp = demo_experiment(Path("out/demo"), particles=40, layers=5, seed=0)
    assert exp.scene.name == "combo-s16.toml" and [r.method for r in exp.runs] == ["apf", "hmm", "apf"]
    assert [r.noise_cov for r in exp.runs] == ["diagonal", "diagonal", "full"]     # standard APF first
    assert exp.models is not None and exp.models.activities is None      # the default training set
