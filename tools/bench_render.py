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
    tools/run python tools/bench_render.py --png-study [--frames 30 --repeats 5] [--json]

``--png-study`` renders the frames once and compares PNG settings for the colour image,
the silhouette and the edge map (:func:`png_study_settings`; "seqio" is what
:func:`bpfsim.seqio.encode_png` does now): median CPU time per frame (all cameras, one
thread), size per frame, and whether each decodes back to the same pixels.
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


#: PNG settings compared by ``--png-study``: name -> (colour image params, silhouette params, edge-map params);
#: "seqio" is what bpfsim.seqio.encode_png uses now
def png_study_settings() -> dict:
    from bpfsim.seqio import PNG_PARAMS

    c = cv2
    none_rle = [c.IMWRITE_PNG_COMPRESSION, 1, c.IMWRITE_PNG_FILTER, c.IMWRITE_PNG_FILTER_NONE,
                c.IMWRITE_PNG_STRATEGY, c.IMWRITE_PNG_STRATEGY_RLE]
    return {
        "seqio": (list(PNG_PARAMS), list(PNG_PARAMS), list(PNG_PARAMS)),
        "level 1, libpng default filters": ([c.IMWRITE_PNG_COMPRESSION, 1],) * 3,
        "image UP level 1; maps NONE + RLE": ([c.IMWRITE_PNG_COMPRESSION, 1, c.IMWRITE_PNG_FILTER,
                                               c.IMWRITE_PNG_FILTER_UP], none_rle, none_rle),
        "image UP + RLE level 2; maps NONE + RLE": ([c.IMWRITE_PNG_COMPRESSION, 2, c.IMWRITE_PNG_FILTER,
                                                     c.IMWRITE_PNG_FILTER_UP, c.IMWRITE_PNG_STRATEGY,
                                                     c.IMWRITE_PNG_STRATEGY_RLE], none_rle, none_rle),
        "image SUB level 1; maps NONE + RLE": ([c.IMWRITE_PNG_COMPRESSION, 1, c.IMWRITE_PNG_FILTER,
                                                c.IMWRITE_PNG_FILTER_SUB], none_rle, none_rle),
    }


def png_study(renderer, model, xs, cameras, repeats: int) -> dict:
    """Encode time (ms per frame, all cameras, one thread) and size of every setting; lossless check."""
    from bpfsim.evidence import silhouette_and_edges

    cv2.setNumThreads(1)
    frames = []
    for x in xs:
        out = renderer.render(model, x, cameras)
        sil, edges = silhouette_and_edges(out["image"], out["silhouette"])
        frames.append([(cv2.cvtColor(im, cv2.COLOR_RGB2BGR), s, e) for im, s, e in zip(out["image"], sil, edges)])
    res = {}
    for name, params in png_study_settings().items():
        times, size, lossless = {k: [] for k in ("image", "silhouette", "edges")}, dict.fromkeys(("image", "silhouette", "edges"), 0), True
        for r in range(repeats):
            for kind_i, kind in enumerate(("image", "silhouette", "edges")):
                t0 = time.process_time()
                bufs = [cv2.imencode(".png", cams[kind_i], params[kind_i])[1] for fr in frames for cams in fr]
                times[kind].append(time.process_time() - t0)
                if r == 0:
                    size[kind] = sum(b.size for b in bufs)
                    lossless &= all(np.array_equal(cv2.imdecode(b, cv2.IMREAD_UNCHANGED), cams[kind_i])
                                    for b, cams in zip(bufs, (c for fr in frames for c in fr)))
        n = len(frames)
        res[name] = {"ms_per_frame": {k: 1000.0 * statistics.median(v) / n for k, v in times.items()},
                     "kib_per_frame": {k: v / 1024 / n for k, v in size.items()}, "lossless": bool(lossless),
                     "params": {k: list(map(int, p)) for k, p in zip(("image", "silhouette", "edges"), params)}}
        res[name]["ms_per_frame"]["total"] = sum(res[name]["ms_per_frame"].values())
        res[name]["kib_per_frame"]["total"] = sum(res[name]["kib_per_frame"].values())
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
    p.add_argument("--png-study", action="store_true",
                   help="instead: PNG settings of the three image kinds compared on rendered frames "
                        "(CPU ms per frame on one thread, KiB per frame, lossless round trip)")
    p.add_argument("--json", action="store_true", help="with --png-study: print one JSON object")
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
    if args.png_study:
        import json

        with make_renderer(args.backend, **kw) as renderer:
            res = png_study(renderer, model, xs, cameras, args.repeats)
        if args.json:
            print(json.dumps({"frames": args.frames, "repeats": args.repeats, "cameras": len(cameras),
                              "width": args.width, "height": args.height, "settings": res}, indent=1))
        else:
            for name, r in res.items():
                ms, kib = r["ms_per_frame"], r["kib_per_frame"]
                print(f"{name:42s} {ms['total']:5.1f} ms/frame (image {ms['image']:.1f}, silhouette "
                      f"{ms['silhouette']:.1f}, edges {ms['edges']:.1f}); {kib['total']:5.0f} KiB/frame (image "
                      f"{kib['image']:.0f}, silhouette {kib['silhouette']:.0f}, edges {kib['edges']:.0f}); "
                      f"lossless {r['lossless']}")
        return 0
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
