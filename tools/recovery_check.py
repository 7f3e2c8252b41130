"""Start and recovery figures of run files (issue 16): error after the start, and after a blackout.

    tools/run python tools/recovery_check.py RUN.mcap [RUN.mcap ...] [--after-s 0.5] [--json]
        [--reference DIR [--reference-name '{method}-gt-seed{seed}.mcap']] [--table]

Per run file: how it started (``init``), the mean error (mm) over the frames after
``--after-s`` seconds, and, when the sequence has a blackout (``[degradations.blackout]``):

``pre_mm``
    the error level over the 0.5 s before the blackout;
``recovered_s``
    the first frame after the person reappears whose error is under 1.5 x that level
    (seconds after the reappearance; None: not within 1 s) -- one good frame is enough;
``stays_s``
    the stricter figure: the time after the reappearance from which the error *stays*
    under 1.5 x ``pre_mm`` on every frame to the end of the activity the blackout fell
    in (``walk_end``: the first frame with another ground-truth label, e.g. the walk's
    switch to the jog; the sequence's end without one); None when the last of those
    frames is over it;
``post_mm``
    the mean error over the second after the reappearance;

and the re-initialisations the run file logs.  With ``--reference DIR``, the undisturbed
run of the same method and seed (``DIR/<reference-name>``, e.g. the same sequence without
the blackout, tracked from the same start) adds ``ref_post_mm`` (its mean over the same
second), ``post_ratio`` (``post_mm / ref_post_mm``) and ``stays_ref_s``: the time after the
reappearance from which the error stays under 1.5 x the reference run's error *of the same
frame*, on every frame to ``walk_end``.  ``--table`` ends with one line per method: runs,
how many recover by ``recovered_s`` (within 1 s), by ``stays_s`` (within 1 s) and by
``stays_ref_s``, and the mean ``post_mm``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def blackout_of(run_path: str):
    """(start, frames) of the tracked sequence's blackout, or None."""
    from bpfsim.runlog import read_run
    from bpfsim.seqio import sequence_info

    log = read_run(run_path)
    deg = (sequence_info(log.run["sequence"]).get("degradations") or {}).get("blackout")
    return None if not deg else (int(deg["start"]), int(deg["frames"]))


def stays_under(e: np.ndarray, limit, back: int, end: int, fps: float):
    """Seconds after frame ``back`` from which ``e[k] <= limit[k]`` (or a scalar ``limit``) holds on
    every frame ``k`` up to ``end`` (exclusive); None when it fails on frame ``end - 1``."""
    seg = np.asarray(e[back:end], float)
    lim = np.broadcast_to(np.asarray(limit, float), np.shape(e))[back:end]
    if not seg.size:
        return None
    bad = np.flatnonzero(~(seg <= lim))
    if not bad.size:
        return 0.0
    if bad[-1] == seg.size - 1:
        return None
    return float((bad[-1] + 1) / fps)


def activity_end(labels, start: int) -> int:
    """First frame after ``start`` whose label differs from frame ``start``'s (len(labels) without one)."""
    for k in range(start, len(labels)):
        if labels[k] != labels[start]:
            return k
    return len(labels)


def check(run_path: str, after_s: float = 0.5, factor: float = 1.5, reference: str | None = None,
          reference_name: str = "{method}-gt-seed{seed}.mcap") -> dict:
    from bpfsim.runlog import read_run, summarise

    log = read_run(run_path)
    fps = float(log.run.get("fps", 60.0))
    e = log.array("error_mm")
    k0 = int(round(after_s * fps))
    s = summarise(log)
    method, seed = log.run["config"]["method"], log.run["config"]["seed"]
    out = {"run": run_path, "method": method, "seed": seed,
           "init": s.get("init", {}).get("method", "gt"), "init_s": s.get("init", {}).get("seconds"),
           "mean_after_mm": float(np.mean(e[k0:])), "reinit_frames": s.get("reinit_frames", []),
           "absent_frames": s.get("absent_frames")}
    bo = blackout_of(run_path)
    if bo is not None:
        start, n = bo
        back = start + n
        pre = float(np.mean(e[max(1, start - int(round(0.5 * fps))):start]))
        win = e[back:back + int(round(fps))]
        hit = np.flatnonzero(win <= factor * pre)
        end = activity_end([f.get("label", "") for f in log.frames], max(0, start - 1))
        out.update(pre_mm=pre, recovered_s=None if not hit.size else float(hit[0] / fps),
                   stays_s=stays_under(e, factor * pre, back, end, fps), walk_end=end,
                   post_mm=float(np.mean(win)), blackout_max_mm=float(e[start:back].max()))
        if reference is not None:
            ref_path = Path(reference) / reference_name.format(method=method, seed=seed)
            r = read_run(str(ref_path)).array("error_mm")
            if r.size < min(end, back + win.size):
                raise ValueError(f"{ref_path}: {r.size} frames, fewer than the run's {min(end, back + win.size)}")
            ref_post = float(np.mean(r[back:back + win.size]))
            lim = np.full(e.shape, np.inf)
            m = min(e.size, r.size)
            lim[:m] = factor * r[:m]
            out.update(reference=str(ref_path), ref_post_mm=ref_post, post_ratio=float(np.mean(win)) / ref_post,
                       stays_ref_s=stays_under(e, lim, back, end, fps))
    return out


def table(rows: list) -> list:
    """One summary line per method (see the module docs)."""
    lines = []
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method and "pre_mm" in r]
        if not rs:
            continue
        within = lambda k: sum(1 for r in rs if r.get(k) is not None and r[k] < 1.0)   # noqa: E731
        line = (f"{method}: runs={len(rs)}  recovered_1s={within('recovered_s')}  stays_1s={within('stays_s')}  "
                f"post_mm={np.mean([r['post_mm'] for r in rs]):.1f}")
        if all("stays_ref_s" in r for r in rs):
            line += (f"  stays_ref_1s={within('stays_ref_s')}  "
                     f"post_ratio={np.mean([r['post_ratio'] for r in rs]):.2f}")
        lines.append(line)
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--after-s", type=float, default=0.5)
    p.add_argument("--reference", metavar="DIR", help="folder of undisturbed runs of the same methods and seeds")
    p.add_argument("--reference-name", default="{method}-gt-seed{seed}.mcap",
                   help="file name of a run's reference in DIR ({method}, {seed}; default %(default)s)")
    p.add_argument("--table", action="store_true", help="end with one summary line per method")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    rows = [check(r, a.after_s, reference=a.reference, reference_name=a.reference_name) for r in a.runs]
    for r in rows:
        print(json.dumps(r) if a.json else "  ".join(f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}"
                                                      for k, v in r.items()))
    if a.table:
        print("\n".join(table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
