"""The clip index: a data file, not code, says what each bundled motion clip is.

A folder of MoCap clips (``scenes/cmu``) holds an ``index.toml`` with one
``[[clip]]`` table per clip::

    [[clip]]
    name = "16_15"            # the clip name: the file stem
    file = "16_15.amc"        # the motion file in this folder (.amc + SS.asf, or .bvh)
    subject = "16"            # CMU subject number
    activity = "walk"         # what the performer does ("walk", "jog", "run", ...)
    first_frame = 3           # optional: first file frame of real motion (default 1)
    unit_m = 0.05644          # optional, BVH only: metres per length unit (default 0.01)
    notes = "..."             # optional: free text

The index drives everything that picks clips by itself: the default training
set (:func:`bpfsim.training.default_training_set`), the search for a tracked
subject's reference clips and the leave-one-subject-out sweeps of
:mod:`bpfsim.experiment`.  A motion file in the folder that the index does not
list is never picked up by those; it can still be named explicitly (a scene's
``[[clip]] path``, ``bpfsim train --activity walk=FILE``).

:func:`load_indexed_clip` reads a clip the way its index entry says: a BVH in
CMU's ASF length units gets ``unit_m``, and frames before ``first_frame`` (a
reset pose, a converter's T-pose) are dropped.  The joints of a cgspeed BVH
(``LeftUpLeg``, ...) get CMU's ASF bone names (``lfemur``, ...;
:data:`CGSPEED_TO_ASF`), which :mod:`bpfsim.bodyfit` looks for.  A clip the index does not list
is read with :func:`bpfsim.mocap.load_clip`'s defaults.

Errors name the index file and the key (``clip[3].activity``).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

__all__ = ["INDEX_NAME", "CGSPEED_TO_ASF", "ClipEntry", "ClipIndex", "read_index", "index_for", "entry_for", "load_indexed_clip"]

#: file name of the index inside a clip folder
INDEX_NAME = "index.toml"
_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
#: joint names of the cgspeed (B. Hahne) BVH conversion of the CMU database -> CMU's ASF bone names,
#: one for one in the same depth-first order (end sites follow their joint: ``Head_end`` -> ``head_end``)
CGSPEED_TO_ASF = {
    "Hips": "root", "LHipJoint": "lhipjoint", "LeftUpLeg": "lfemur", "LeftLeg": "ltibia", "LeftFoot": "lfoot",
    "LeftToeBase": "ltoes", "RHipJoint": "rhipjoint", "RightUpLeg": "rfemur", "RightLeg": "rtibia",
    "RightFoot": "rfoot", "RightToeBase": "rtoes", "LowerBack": "lowerback", "Spine": "upperback",
    "Spine1": "thorax", "Neck": "lowerneck", "Neck1": "upperneck", "Head": "head", "LeftShoulder": "lclavicle",
    "LeftArm": "lhumerus", "LeftForeArm": "lradius", "LeftHand": "lwrist", "LeftFingerBase": "lhand",
    "LeftHandIndex1": "lfingers", "LThumb": "lthumb", "RightShoulder": "rclavicle", "RightArm": "rhumerus",
    "RightForeArm": "rradius", "RightHand": "rwrist", "RightFingerBase": "rhand", "RightHandIndex1": "rfingers",
    "RThumb": "rthumb",
}
_KEYS = {"name", "file", "subject", "activity", "first_frame", "unit_m", "notes"}


@dataclass(frozen=True)
class ClipEntry:
    """One ``[[clip]]`` of an index.

    Attributes
    ----------
    name : str
        Clip name (file stem), e.g. ``"16_15"``.
    path : Path
        The motion file (resolved against the index's folder).
    subject : str
    activity : str
    first_frame : int
        First file frame of real motion (1: the whole file).
    unit_m : float or None
        BVH only: metres per file length unit (None: the reader's default, cm).
    notes : str
    """

    name: str
    path: Path
    subject: str
    activity: str
    first_frame: int = 1
    unit_m: float | None = None
    notes: str = ""


@dataclass(frozen=True)
class ClipIndex:
    """The parsed index of one folder (``entries`` in file order)."""

    path: Path
    entries: tuple

    def get(self, clip) -> ClipEntry | None:
        """The entry of a clip name or path (by file stem), or None."""
        stem = Path(str(clip)).stem
        for e in self.entries:
            if e.name == stem:
                return e
        return None

    def select(self, activities=None, subjects=None, exclude_subjects=()) -> list[ClipEntry]:
        """Entries whose activity is in ``activities`` and subject in ``subjects`` (None: any),
        leaving out ``exclude_subjects``; in index order."""
        excl = {str(s) for s in exclude_subjects}
        subj = None if subjects is None else {str(s) for s in subjects}
        return [e for e in self.entries
                if (activities is None or e.activity in activities) and (subj is None or e.subject in subj)
                and e.subject not in excl]

    def subjects(self, activity: str | None = None) -> list[str]:
        """Subjects with at least one clip (of ``activity``), in order of first appearance."""
        return list(dict.fromkeys(e.subject for e in self.entries if activity is None or e.activity == activity))


def read_index(path) -> ClipIndex:
    """Parse an ``index.toml`` (see the module docs).

    Raises
    ------
    FileNotFoundError
        No such file, or an entry names a motion file that is not there.
    ValueError
        Bad TOML, an unknown or missing key, a bad value, a duplicate name
        (the message names the file and the key).
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    extra = sorted(set(raw) - {"clip"})
    if extra:
        raise ValueError(f"{path}: unknown key '{extra[0]}' (known: clip)")
    clips = raw.get("clip", [])
    if not isinstance(clips, list) or not clips:
        raise ValueError(f"{path}: needs at least one [[clip]] table")
    entries, seen = [], set()
    for k, c in enumerate(clips):
        key = f"clip[{k}]"
        unknown = sorted(set(c) - _KEYS)
        if unknown:
            raise ValueError(f"{path}: unknown key '{key}.{unknown[0]}' (known: {', '.join(sorted(_KEYS))})")
        for req in ("name", "file", "subject", "activity"):
            if req not in c:
                raise ValueError(f"{path}: missing required key '{key}.{req}'")
            if not isinstance(c[req], str) or not c[req]:
                raise ValueError(f"{path}: {key}.{req}: must be a non-empty string, got {c[req]!r}")
        name, file = c["name"], c["file"]
        if name in seen:
            raise ValueError(f"{path}: {key}.name: {name!r} is listed twice")
        seen.add(name)
        if Path(file).stem != name or Path(file).suffix.lower() not in (".amc", ".bvh"):
            raise ValueError(f"{path}: {key}.file: must be {name}.amc or {name}.bvh, got {file!r}")
        if not _NAME_RE.match(c["activity"]):
            raise ValueError(f"{path}: {key}.activity: must be letters, digits, '_' or '-', got {c['activity']!r}")
        first = c.get("first_frame", 1)
        if isinstance(first, bool) or not isinstance(first, int) or first < 1:
            raise ValueError(f"{path}: {key}.first_frame: must be an integer >= 1, got {first!r}")
        unit = c.get("unit_m")
        if unit is not None:
            if isinstance(unit, bool) or not isinstance(unit, (int, float)) or not unit > 0:
                raise ValueError(f"{path}: {key}.unit_m: must be a number > 0, got {unit!r}")
            if Path(file).suffix.lower() != ".bvh":
                raise ValueError(f"{path}: {key}.unit_m: only BVH files take a length unit ({file} is AMC)")
        notes = c.get("notes", "")
        if not isinstance(notes, str):
            raise ValueError(f"{path}: {key}.notes: must be a string, got {notes!r}")
        p = path.parent / file
        if not p.is_file():
            raise FileNotFoundError(f"{path}: {key}.file: no such file {p}")
        entries.append(ClipEntry(name=name, path=p, subject=c["subject"], activity=c["activity"],
                                 first_frame=first, unit_m=None if unit is None else float(unit), notes=notes))
    return ClipIndex(path=path, entries=tuple(entries))


@lru_cache(maxsize=32)
def _cached(path: Path, mtime: float) -> ClipIndex:
    return read_index(path)


def index_for(folder) -> ClipIndex | None:
    """The index of a clip folder (its ``index.toml``), or None when it has none."""
    p = Path(folder).resolve() / INDEX_NAME
    if not p.is_file():
        return None
    return _cached(p, p.stat().st_mtime)


def entry_for(clip_path) -> ClipEntry | None:
    """The index entry of a motion file, from the index in its folder (None: not listed)."""
    idx = index_for(Path(clip_path).parent)
    if idx is None:
        return None
    e = idx.get(clip_path)
    return e if e is not None and e.path.resolve() == Path(clip_path).resolve() else None


def _asf_names(names) -> tuple:
    """cgspeed BVH joint names -> ASF bone names (:data:`CGSPEED_TO_ASF`); other names are kept."""
    out = []
    for n in names:
        base, end = (n[:-4], "_end") if n.endswith("_end") else (n, "")
        out.append(CGSPEED_TO_ASF[base] + end if base in CGSPEED_TO_ASF else n)
    return tuple(out)


def load_indexed_clip(path, asf=None):
    """Read a motion file as its index entry says (BVH length unit, frames before
    ``first_frame`` dropped); a clip not in an index is read with the loader's defaults.

    Returns
    -------
    bpfsim.mocap.Clip
    """
    from dataclasses import replace

    from bpfsim.mocap import load_clip
    from bpfsim.mocap.bvh import read_bvh

    entry = entry_for(path)
    if entry is None:
        return load_clip(path, asf=asf)
    if entry.unit_m is not None:
        clip = read_bvh(path, length_scale=entry.unit_m)
        clip = replace(clip, subject=entry.subject, names=_asf_names(clip.names))
    else:
        clip = load_clip(path, asf=asf)
    skip = entry.first_frame - clip.first_frame
    if skip >= clip.n_frames:
        raise ValueError(f"{path}: first_frame {entry.first_frame} (in its {INDEX_NAME}) is past "
                         f"the clip's last frame {clip.first_frame + clip.n_frames - 1}")
    if skip > 0:
        clip = clip.slice(skip, clip.n_frames)
    return clip
