"""How different are the two bodies?  Silhouette IoU of the mesh render against the cone render.

Usage::

    tools/run python tools/mesh_iou.py [scenes/walk-s16-mesh.toml scenes/combo-s16-mesh.toml]
        [--every 1] [--backend pyrender|fake] [--json]

Steps: load (each mesh scene's motion, cameras and retargeted mesh, :func:`bpfsim.generate.prepare`)
-> render (every ``--every``-th frame twice through the same true cameras and renderer: the
skinned mesh, and the tracker's cone body in the ground-truth configuration -- exactly what the
scene's cone twin renders) -> report (per camera the mean and minimum over frames of
``|mesh & cones| / |mesh | cones|``, and the shares of each silhouette the other does not cover).

An IoU of 1 would mean the tracker's cones explain the evidence exactly, as they do on the
cone scenes; the lower it is, the more of the evidence the tracker's model cannot match even in
the true pose.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCENES = [ROOT / "scenes" / "walk-s16-mesh.toml", ROOT / "scenes" / "combo-s16-mesh.toml"]


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenes", type=Path, nargs="*", help="mesh scenes (default: walk-s16-mesh, combo-s16-mesh)")
    p.add_argument("--every", type=int, default=1, help="every N-th frame (default 1: all)")
    p.add_argument("--backend", choices=("pyrender", "fake"), default="pyrender", help="renderer (default pyrender)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    if args.every < 1:
        p.error("--every must be >= 1")
    args.scenes = args.scenes or DEFAULT_SCENES
    return args


def load(path: Path):
    from bpfsim.generate import prepare
    from bpfsim.scene import load_scene

    spec = load_scene(path)
    if spec.body.model != "mesh":
        raise SystemExit(f"{path}: body.model is {spec.body.model!r}; give a mesh scene")
    return spec, prepare(spec)


def render(prep, renderer, every: int) -> dict:
    """Per frame and camera: IoU, mesh pixels outside the cones, cone pixels outside the mesh."""
    frames = range(0, prep.motion.n_frames, every)
    iou, mesh_only, cone_only = [], [], []
    for f in frames:
        a = renderer.render_surface(prep.mesh.surface, prep.mesh.vertices(f), prep.cameras)["silhouette"]
        b = renderer.render(prep.motion.body, prep.motion.configs[f], prep.cameras)["silhouette"]
        inter = (a & b).sum(axis=(1, 2)).astype(float)
        union = (a | b).sum(axis=(1, 2)).astype(float)
        ok = union > 0
        iou.append(np.where(ok, inter / np.where(ok, union, 1), np.nan))
        mesh_only.append(np.where(ok, (a & ~b).sum(axis=(1, 2)) / np.maximum(a.sum(axis=(1, 2)), 1), np.nan))
        cone_only.append(np.where(ok, (b & ~a).sum(axis=(1, 2)) / np.maximum(b.sum(axis=(1, 2)), 1), np.nan))
    return {"frames": len(frames), "iou": np.array(iou), "mesh_only": np.array(mesh_only),
            "cone_only": np.array(cone_only)}


def summary(spec, prep, r: dict) -> dict:
    cams = [c.name for c in prep.cameras]
    return {
        "scene": spec.name, "frames": r["frames"],
        "cameras": {c: {"iou_mean": float(np.nanmean(r["iou"][:, i])), "iou_min": float(np.nanmin(r["iou"][:, i])),
                        "mesh_outside_cones": float(np.nanmean(r["mesh_only"][:, i])),
                        "cones_outside_mesh": float(np.nanmean(r["cone_only"][:, i]))}
                    for i, c in enumerate(cams)},
        "iou_mean": float(np.nanmean(r["iou"])), "iou_min": float(np.nanmin(r["iou"])),
    }


def report(rows: list, backend: str, every: int) -> None:
    print(f"silhouette IoU, mesh render vs cone render ({backend}, every {every} frame(s)):")
    print("| scene | camera | mean IoU | min IoU | mesh outside cones | cones outside mesh |")
    print("|---|---|---:|---:|---:|---:|")
    for s in rows:
        for c, v in s["cameras"].items():
            print(f"| {s['scene']} | {c} | {v['iou_mean']:.3f} | {v['iou_min']:.3f} | "
                  f"{100 * v['mesh_outside_cones']:.1f} % | {100 * v['cones_outside_mesh']:.1f} % |")
        print(f"| {s['scene']} | all ({s['frames']} frames) | {s['iou_mean']:.3f} | {s['iou_min']:.3f} | | |")


def main(argv: list[str] | None = None) -> int:
    from bpfsim.render import make_renderer

    args = parse_args(argv)
    rows = []
    with make_renderer(args.backend) as renderer:
        for path in args.scenes:
            spec, prep = load(path)                                   # load
            r = render(prep, renderer, args.every)                    # render
            rows.append(summary(spec, prep, r))
            print(f"{spec.name}: {r['frames']} frames done", file=sys.stderr)
    if args.json:                                                     # report
        print(json.dumps({"backend": args.backend, "every": args.every, "scenes": rows}, indent=1))
    else:
        report(rows, args.backend, args.every)
    return 0


if __name__ == "__main__":
    sys.exit(main())
