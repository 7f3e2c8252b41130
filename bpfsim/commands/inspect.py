"""``bpfsim inspect RUN.mcap``: summary of a run file (works offline on any run file)."""

from __future__ import annotations

import json
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("inspect", help="summarise a run file")
    p.add_argument("run", type=Path, help="run MCAP from 'bpfsim track'")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write figures (PNG) to DIR")
    p.set_defaults(func=run)


def run(args) -> int:
    from bpfsim.runlog import read_run, summarise

    log = read_run(args.run)
    s = summarise(log)
    if args.plot is not None:
        from bpfsim.figures import run_figures

        s["figures"] = [str(p) for p in run_figures(log, args.plot)]
    if args.json:
        print(json.dumps(s))
        return 0
    cfg = log.run.get("config", {})
    print(f"run          {args.run}" + ("" if log.complete else "   ** INCOMPLETE: the run did not finish **"))
    print(f"method       {cfg.get('method')}  {cfg.get('particles')} particles x {cfg.get('layers')} layers, seed {cfg.get('seed')}")
    print(f"frames       {s['frames']}")
    print(f"error        mean {s['mean_mm']:.1f} mm, median {s['median_mm']:.1f} mm, max {s['max_mm']:.1f} mm")
    print(f"lost frames  {s['lost_frames']} (error > 150 mm)")
    print(f"speed        {s['fps']:.1f} frames/s (filter only)")
    if "activity_accuracy" in s:
        print(f"activity     {100 * s['activity_accuracy']:.1f}% of frames classified as labelled")
    for f in s.get("figures", []):
        print(f"figure       {f}")
    return 0
