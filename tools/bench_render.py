"""Benchmark the rendering half of ``bpfsim generate``: frames per second and where the time goes.

Per frame, for every camera of the default HumanEva-like rig (4 x 656 x 490):
render the cone body (pyrender/OSMesa by default), apply the lens distortion
(remap), compute the evidence (silhouette + edge map) and PNG-encode the
image, the silhouette and the edge map with ``cv2.imencode`` (in memory).
The run is repeated and the median frames/s printed, with a breakdown in
ms per frame (median over repeats).

Poses: the CMU 16_15 walk resampled to 60 Hz through ``bpfsim.mocap`` and
``bpfsim.bodyfit`` (its path centred on the capture area); if those cannot
be imported, a standing pose of a plausible body.

Usage::

    PYOPENGL_PLATFORM=osmesa .venv/bin/python tools/bench_render.py [--frames 60] [--repeats 5]
        [--backend pyrender|fake] [--shading pbr|flat] [--png fast|default] [--png-level 1]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import cv2  # noqa: E402
import numpy as np  # noqa: E402


def standing_pose():
    """A plausible standing subject and its configuration (used when the MoCap layer is missing)."""
    from tracker.body import BodyModel, N_DOF

    rest = np.array([[0, 0, 0.50], [0, 0, 0.26], [0, 0, -0.29], [0, 0, -0.25], [0, 0, -0.29], [0, 0, -0.25],
                     [0, 0, -0.42], [0, 0, -0.42], [0, 0, -0.42], [0, 0, -0.42]], float)
    clav = np.array([[0.0, 0.18, -0.03], [0.0, -0.18, -0.03]])
    hip = np.array([[0.0, 0.09, -0.05], [0.0, -0.09, -0.05]])
    hinge = np.array([[0, 1.0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, -1.0, 0]])
    model = BodyModel.from_lengths(rest, clav, hip, hinge, name="standing")
    x = np.zeros(N_DOF)
    x[2] = 0.05 + 0.84 + 0.05
    return model, x[None]


def load_poses(frames: int):
    """``(model, x (F, 31), source)``: the 16_15 walk if the MoCap layer imports, else a standing pose."""
    try:
        from bpfsim.bodyfit import clip_configurations, fit_body_model
        from bpfsim.mocap import load_clip
    except ImportError as exc:
        model, x = standing_pose()
        return model, np.repeat(x, frames, axis=0), f"standing pose (MoCap layer not importable: {exc})"
    clip = load_clip(ROOT / "scenes" / "cmu" / "16_15.amc").resample(60)
    model = fit_body_model(clip)
    x = clip_configurations(clip)
    lo, hi = x[:, :2].min(axis=0), x[:, :2].max(axis=0)
    x = x.copy()
    x[:, :2] -= 0.5 * (lo + hi)  # centre the walk on the capture area
    idx = np.arange(frames) % x.shape[0]
    return model, x[idx], f"CMU 16_15 walk at 60 Hz ({clip.n_frames if hasattr(clip, 'n_frames') else len(x)} frames)"


def png_params(mode: str, level: int) -> tuple[list, list]:
    """cv2.imencode parameters for (colour image, silhouette/edge map).

    ``"fast"``: one fixed PNG filter instead of libpng's adaptive choice
    (``UP`` for the colour image; none and run-length coding for the
    single-channel maps, which are mostly flat): 2-3 x faster, similar size.
    ``"default"``: only the compression level.
    """
    if mode == "default":
        return [cv2.IMWRITE_PNG_COMPRESSION, level], [cv2.IMWRITE_PNG_COMPRESSION, level]
    return ([cv2.IMWRITE_PNG_COMPRESSION, level, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP],
            [cv2.IMWRITE_PNG_COMPRESSION, level, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE,
             cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE])


def run_once(renderer, model, xs, cameras, png: tuple) -> dict:
    from bpfsim.evidence import silhouette_and_edges

    t = {"render": 0.0, "remap": 0.0, "evidence": 0.0, "encode": 0.0}
    p_image, p_map = png
    start = time.perf_counter()
    nbytes = 0
    for x in xs:
        t0 = time.perf_counter()
        out = renderer.render(model, x, cameras)
        t1 = time.perf_counter()
        timing = getattr(renderer, "last_timing", None)
        if timing:
            t["render"] += timing["render"]
            t["remap"] += timing["remap"]
        else:
            t["render"] += t1 - t0
        sil, edges = silhouette_and_edges(out["image"], out["silhouette"])
        t2 = time.perf_counter()
        for c in range(len(cameras)):
            for a, params in ((cv2.cvtColor(out["image"][c], cv2.COLOR_RGB2BGR), p_image),
                              (sil[c], p_map), (edges[c], p_map)):
                ok, buf = cv2.imencode(".png", a, params)
                if not ok:
                    raise RuntimeError("PNG encoding failed")
                nbytes += buf.size
        t3 = time.perf_counter()
        t["evidence"] += t2 - t1
        t["encode"] += t3 - t2
    total = time.perf_counter() - start
    n = len(xs)
    res = {k: 1000.0 * v / n for k, v in t.items()}
    res["total"] = 1000.0 * total / n
    res["fps"] = n / total
    res["png_kib"] = nbytes / n / 1024
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_render", description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=60, help="frames per run (default 60)")
    p.add_argument("--repeats", type=int, default=5, help="runs; the median is reported (default 5)")
    p.add_argument("--backend", choices=("pyrender", "fake"), default="pyrender")
    p.add_argument("--shading", choices=("pbr", "flat"), default="pbr", help="pyrender shading (default pbr)")
    p.add_argument("--png-level", type=int, default=1, help="cv2 PNG compression level 0-9 (default 1)")
    p.add_argument("--png", choices=("fast", "default"), default="fast",
                   help="PNG filter settings (see png_params; default fast)")
    p.add_argument("--width", type=int, default=656)
    p.add_argument("--height", type=int, default=490)
    args = p.parse_args(argv)
    if args.frames < 1 or args.repeats < 1:
        p.error("--frames and --repeats must be >= 1")

    from bpfsim.render import make_renderer
    from bpfsim.rig import humaneva_rig

    model, xs, source = load_poses(args.frames)
    cameras = humaneva_rig(width=args.width, height=args.height)
    kw = {"shading": args.shading} if args.backend == "pyrender" else {}
    print(f"poses: {source}")
    print(f"rig: {len(cameras)} cameras {args.width} x {args.height}; backend {args.backend}"
          + (f" ({args.shading})" if args.backend == "pyrender" else "")
          + f"; LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', '(default)')}; PNG {args.png}, level {args.png_level}")
    runs = []
    with make_renderer(args.backend, **kw) as renderer:
        renderer.render(model, xs[0], cameras)  # warm-up: GL contexts, shaders, remap maps
        for r in range(args.repeats):
            res = run_once(renderer, model, xs, cameras, png_params(args.png, args.png_level))
            runs.append(res)
            print(f"  run {r + 1}: {res['fps']:.2f} frames/s ({res['total']:.1f} ms/frame)")
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    print(f"median: {med['fps']:.2f} frames/s over {args.repeats} x {args.frames} frames")
    print("breakdown, ms per frame (all cameras): "
          + ", ".join(f"{k} {med[k]:.1f}" for k in ("render", "remap", "evidence", "encode"))
          + f"; total {med['total']:.1f}; PNG output {med['png_kib']:.0f} KiB/frame")
    return 0


if __name__ == "__main__":
    sys.exit(main())
