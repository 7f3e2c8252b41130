"""Scene -> sequence: render every frame of a scene and write it as one MCAP.

The pipeline, in named stages (each one a replaceable piece):

1. **load** -- :func:`bpfsim.scene.build_motion` (spliced MoCap clip, body model,
   configurations, ground truth, labels) and :func:`bpfsim.scene.build_cameras`;
   cameras dropped by the scene's degradations are removed once, here.  With
   ``[body] model = "mesh"`` the MakeHuman mesh is retargeted to the subject and its
   skinning matrices computed for every frame (:mod:`bpfsim.mesh`); with a
   ``[rig.calibration_error]`` the calibrations the tracker is given are drawn
   (:func:`bpfsim.rig.calibration_error`).
2. **render** -- one :class:`bpfsim.render.Renderer`, created once (or passed in),
   reused for every frame and closed at the end; it runs in the calling thread
   (a GL context belongs to its thread).  It draws the tracker's cones
   (``Renderer.render``; radii times ``girth_scale`` if the scene asks) or the skinned
   mesh (``Renderer.render_surface``), always through the *true* cameras.
3. **degrade** -- :func:`bpfsim.degrade.apply_degradations` with the frame's own
   generator (below).
4. **evidence** -- :func:`bpfsim.evidence.silhouette_and_edges` with the scene's
   ``[evidence]`` settings (:class:`bpfsim.evidence.EvidenceSpec`).
5. **encode** -- PNG, or JPEG camera images if the scene asks (:func:`bpfsim.seqio.encode_frame`).
6. **write** -- :class:`bpfsim.seqio.SequenceWriter`, in frame order, atomically: an
   exception anywhere (including in the renderer) leaves no output file and no
   partial file.

Stages 3-5 of frame ``f`` run in a small thread pool while frame ``f + 1`` renders;
OpenGL (OSMesa), OpenCV and NumPy release the GIL, so on two cores this overlaps
rendering with encoding. At most ``workers + 1`` frames are in flight.

Randomness: one ``numpy.random.Generator`` from the scene seed. It first draws the
random camera drops (if any), then ``spawn`` s one child generator per frame of the
whole motion; frame ``f`` always uses child ``f``, so the output does not depend on
thread timing, and a run limited to the first ``N`` frames reproduces the first
``N`` frames of the full run exactly.  The calibration error comes from a generator
of its own (:data:`CALIBRATION_SEED_KEY` spawned off the scene seed), so adding one
changes no frame's degradations.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


__all__ = ["STAGES", "GenerateStats", "generate", "prepare", "Prepared", "MeshMotion", "CALIBRATION_SEED_KEY"]

#: spawn key of the calibration error's generator: ``SeedSequence(seed, spawn_key=(key,))``
CALIBRATION_SEED_KEY = 0xCA11

#: stage names of :class:`GenerateStats`, in pipeline order
STAGES = ("load", "render", "degrade", "evidence", "encode", "write")


@dataclass
class GenerateStats:
    """Timings of one :func:`generate` run.

    Attributes
    ----------
    frames : int
        Frames written.
    cameras : int
        Cameras per frame.
    wall_s : float
        Wall time of the frame loop (render to last write), s; excludes ``load``.
    stages : dict of str -> float
        Summed time spent in each stage of :data:`STAGES`, s (threads' times add up,
        so the sum can exceed ``wall_s``).
    """

    frames: int = 0
    cameras: int = 0
    wall_s: float = 0.0
    stages: dict = field(default_factory=lambda: {s: 0.0 for s in STAGES})
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def add(self, stage: str, seconds: float) -> None:
        """Add ``seconds`` to ``stage`` (thread-safe)."""
        with self._lock:
            self.stages[stage] += seconds

    @property
    def fps(self) -> float:
        """Frames per second of the frame loop (all cameras of a frame count as one frame)."""
        return self.frames / self.wall_s if self.wall_s > 0 else float("nan")

    def per_frame_ms(self) -> dict:
        """Each stage's mean time per frame, ms (``load`` is per run)."""
        n = max(self.frames, 1)
        return {s: (t * 1000.0 if s == "load" else t * 1000.0 / n) for s, t in self.stages.items()}


@dataclass(frozen=True, eq=False)
class MeshMotion:
    """The skinned mesh of a scene (``[body] model = "mesh"``).

    Attributes
    ----------
    subject : bpfsim.mesh.SubjectMesh
        The rig mesh retargeted to the scene's skeleton.
    surface : bpfsim.render.Surface
        Its triangles and region colours.
    matrices : (F, K, 4, 4) ndarray
        Skinning matrices of every frame, rig rest -> world.
    """

    subject: object
    surface: object
    matrices: np.ndarray

    def vertices(self, f: int) -> np.ndarray:
        """World vertices (V, 3) m of frame ``f``."""
        from bpfsim.mesh import skin

        return skin(self.subject.rig, self.matrices[f])


@dataclass(frozen=True, eq=False)
class Prepared:
    """What the *load* stage produced (see :func:`prepare`).

    ``cameras`` are the true cameras (the renderer's); ``given_cameras`` those the
    sequence hands the tracker (``cameras`` itself without a calibration error);
    ``mesh`` is a :class:`MeshMotion` or None (cones).
    """

    motion: object
    cameras: list
    frame_rngs: list
    given_cameras: list | None = None
    mesh: MeshMotion | None = None

    def __post_init__(self):
        if self.given_cameras is None:
            object.__setattr__(self, "given_cameras", self.cameras)


def mesh_motion(spec, motion) -> MeshMotion:
    """Retarget the MakeHuman mesh to ``motion``'s skeleton and skin every frame's bones."""
    from bpfsim.mesh import REGIONS, bone_matrices, load_rig_mesh, retarget
    from bpfsim.render.base import Surface

    rig = load_rig_mesh()
    subject = retarget(rig, motion.clip, girth_scale=spec.body.girth_scale)
    colours = np.array([spec.body.colours[r] for r in REGIONS], dtype=np.uint8)
    surface = Surface(rig.faces, rig.face_region, colours)
    return MeshMotion(subject=subject, surface=surface, matrices=bone_matrices(subject, motion.clip))


def prepare(spec) -> Prepared:
    """The *load* stage: motion, cameras (after camera drops) and one generator per frame.

    Parameters
    ----------
    spec : bpfsim.scene.SceneSpec

    Returns
    -------
    Prepared
        ``motion`` (:class:`bpfsim.scene.Motion`), ``cameras`` (list of Camera, true),
        ``frame_rngs`` (one ``numpy.random.Generator`` per motion frame),
        ``given_cameras`` and ``mesh`` (see :class:`Prepared`).
    """
    from bpfsim.degrade import drop_cameras
    from bpfsim.rig import calibration_error
    from bpfsim.scene import build_cameras, build_motion

    motion = build_motion(spec)
    cameras = build_cameras(spec.rig)
    rng = spec.rng()
    deg = spec.degradations
    if deg.drop_cameras or deg.drop_random:
        cameras = drop_cameras(cameras, rng, names=deg.drop_cameras or (), count=deg.drop_random)
    given = None
    err = spec.rig.calibration_error
    if err is not None:
        cal_rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(CALIBRATION_SEED_KEY,)))
        given = calibration_error(cameras, cal_rng, rotation_deg=err.rotation_deg,
                                  translation_mm=err.translation_mm, focal_pct=err.focal_pct)
    mesh = mesh_motion(spec, motion) if spec.body.model == "mesh" else None
    return Prepared(motion=motion, cameras=cameras, frame_rngs=rng.spawn(motion.n_frames), given_cameras=given,
                    mesh=mesh)


def _post(frame: dict, cameras, joints_model, deg, rng, stats: GenerateStats, evidence=None,
          image_format=("png", 90), index: int | None = None):
    """Stages 3-5 for one frame (runs in a worker thread)."""
    from bpfsim.degrade import apply_degradations
    from bpfsim.evidence import silhouette_and_edges
    from bpfsim.seqio import encode_frame

    t0 = time.perf_counter()
    if deg.active:
        frame = apply_degradations(frame, cameras, joints_model, deg, rng, index=index)
    t1 = time.perf_counter()
    sil, edges = silhouette_and_edges(frame["image"], frame["silhouette"], **(evidence.kwargs() if evidence else {}))
    t2 = time.perf_counter()
    enc = encode_frame(frame["image"], sil, edges, *image_format)
    t3 = time.perf_counter()
    stats.add("degrade", t1 - t0)
    stats.add("evidence", t2 - t1)
    stats.add("encode", t3 - t2)
    return enc


class _Done:
    """A finished result with the ``Future`` interface the write loop uses."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value

    def cancel(self):
        return False


def generate(spec, out_path, *, frames: int | None = None, renderer=None, workers: int = 2,
             progress: bool = False, stats: GenerateStats | None = None, prepared: Prepared | None = None) -> Path:
    """Render a scene and write its sequence MCAP (see the module docs).

    Parameters
    ----------
    spec : bpfsim.scene.SceneSpec
    out_path : str or os.PathLike
        Sequence file to write; its folder is created if needed.
    frames : int, optional
        Only the first ``frames`` frames (default: all).
    renderer : bpfsim.render.Renderer, optional
        Use this renderer (the caller keeps ownership and closes it); default: one
        made from ``spec.render.backend`` and closed here.
    workers : int, optional
        Threads for degrade + evidence + encode; 0 runs them in the calling thread, one
        frame after the other (no overlap with rendering).
    progress : bool, optional
        Show progress on stderr (:func:`bpfsim.progress.progress`: a bar on a terminal, plain lines in a log).
    stats : GenerateStats, optional
        Filled with timings.
    prepared : Prepared, optional
        Reuse the output of :func:`prepare` (skips the *load* stage).

    Returns
    -------
    Path
        ``out_path``, complete.

    Raises
    ------
    ValueError
        Bad ``frames``/``workers``, or any error of the stages; no output file is left.
    ImportError
        The pyrender backend without pyrender/OSMesa.
    """
    from bpfsim.progress import progress as progress_bar
    from bpfsim.seqio import SequenceWriter
    from tracker.body import joint_centres

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ValueError(f"generate: workers must be an integer >= 0, got {workers!r}")
    stats = GenerateStats() if stats is None else stats
    out_path = Path(out_path)

    t0 = time.perf_counter()
    prep = prepare(spec) if prepared is None else prepared
    stats.add("load", time.perf_counter() - t0)
    motion, cameras = prep.motion, prep.cameras
    F = motion.n_frames
    if frames is not None:
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= F:
            raise ValueError(f"generate: frames must be an integer in 1..{F} (the scene has {F}), got {frames!r}")
        F = frames
    stats.cameras = len(cameras)
    deg = spec.degradations
    with_depth = deg.occluder is not None
    fmt = (spec.render.image_format, spec.render.jpeg_quality)
    model_joints = joint_centres(motion.body, motion.configs[:F]) if deg.shadow else None

    mesh = prep.mesh
    render_body = motion.body
    if mesh is None and spec.body.girth_scale != 1.0:      # cones wider/thinner than the tracker's
        render_body = dataclasses.replace(motion.body, radii=motion.body.radii * spec.body.girth_scale)
    true_cameras = None if prep.given_cameras is cameras else cameras

    own_renderer = renderer is None
    if own_renderer:
        from bpfsim.render import make_renderer

        renderer = make_renderer(spec.render.backend)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    pending: deque = deque()
    bar = progress_bar(total=F, unit="frame", desc=spec.name, disable=not progress, leave=False)
    pool = ThreadPoolExecutor(max_workers=max(workers, 1), thread_name_prefix="bpfsim-generate")
    try:
        with SequenceWriter(out_path, scene_toml=spec.text, scene=spec.to_dict(), body=motion.body,
                            cameras=prep.given_cameras, fps=motion.fps, true_cameras=true_cameras) as writer:

            def write_oldest():
                f, fut = pending.popleft()
                enc = fut.result()
                tw = time.perf_counter()
                writer.write_frame(f, enc, motion.configs[f], motion.joints[f], motion.labels[f])
                stats.add("write", time.perf_counter() - tw)
                stats.frames += 1
                bar.update(1)

            t_loop = time.perf_counter()
            for f in range(F):
                tr = time.perf_counter()
                if mesh is None:
                    frame = renderer.render(render_body, motion.configs[f], cameras, with_depth=with_depth)
                else:
                    frame = renderer.render_surface(mesh.surface, mesh.vertices(f), cameras, with_depth=with_depth)
                stats.add("render", time.perf_counter() - tr)
                jm = None if model_joints is None else model_joints[f]
                if workers:
                    pending.append((f, pool.submit(_post, frame, cameras, jm, deg, prep.frame_rngs[f], stats,
                                                          spec.evidence, fmt, f)))
                else:
                    pending.append((f, _Done(_post(frame, cameras, jm, deg, prep.frame_rngs[f], stats, spec.evidence, fmt,
                                                   f))))
                while len(pending) > workers:
                    write_oldest()
            while pending:
                write_oldest()
        stats.wall_s += time.perf_counter() - t_loop
    finally:
        for _, fut in pending:
            fut.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
        bar.close()
        if own_renderer:
            renderer.close()
    return out_path
