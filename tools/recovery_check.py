"""Start and recovery figures of run files (issue 16): error after the start, and after a blackout.

    tools/run python tools/recovery_check.py RUN.mcap [RUN.mcap ...] [--after-s 0.5] [--json]

Per run file: how it started (``init``), the mean error (mm) over the frames after
``--after-s`` seconds, and, when the sequence has a blackout (``[degradations.blackout]``),
the error level over the 0.5 s before it (``pre_mm``), the first frame after the person
reappears whose error is under 1.5 x that level (``recovered_s``: seconds after the
reappearance; None: never), the mean over the second after it (``post_mm``), and the
re-initialisations the run file logs.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def blackout_of(run_path: str):
    """(start, frames) of the tracked sequence's blackout, or None."""
    from bpfsim.runlog import read_run
    from bpfsim.seqio import sequence_info

    log = read_run(run_path)
    deg = (sequence_info(log.run["sequence"]).get("degradations") or {}).get("blackout")
    return None if not deg else (int(deg["start"]), int(deg["frames"]))


def check(run_path: str, after_s: float = 0.5, factor: float = 1.5) -> dict:
    from bpfsim.runlog import read_run, summarise

    log = read_run(run_path)
    fps = float(log.run.get("fps", 60.0))
    e = log.array("error_mm")
    k0 = int(round(after_s * fps))
    s = summarise(log)
    out = {"run": run_path, "method": log.run["config"]["method"], "seed": log.run["config"]["seed"],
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
        out.update(pre_mm=pre, recovered_s=None if not hit.size else float(hit[0] / fps),
                   post_mm=float(np.mean(win)), blackout_max_mm=float(e[start:back].max()))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--after-s", type=float, default=0.5)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    rows = [check(r, a.after_s) for r in a.runs]
    for r in rows:
        print(json.dumps(r) if a.json else "  ".join(f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}"
                                                      for k, v in r.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
