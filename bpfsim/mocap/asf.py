"""Acclaim ASF skeleton reader (the CMU motion-capture database's skeleton format).

An ASF file describes the skeleton in its bind pose; an AMC file (see :mod:`.amc`)
animates it. What :func:`read_asf` returns:

* **Units.** Lengths in metres: a file length ``v`` becomes ``v / scale * unit_m`` with
  ``scale`` from ``:units length`` and ``unit_m`` = 0.0254 (CMU's inches), so CMU's
  ``length 0.45`` gives metres = v * (1/0.45) * 2.54/100. Angles in radians (the file's
  ``:units angle`` says whether it wrote degrees).
* **Frame.** The file's global frame: CMU is y up.
* **Bones.** ``direction`` is the bone's unit vector in the *global* bind pose (normalised
  here), ``length`` its length, ``axis`` the Euler angles (rad, extrinsic, in
  ``axis_order``) of the bone's local frame ``C`` relative to the global frame, and
  ``dofs`` the rotational DOFs in the order AMC lists their values.
* **Acclaim convention.** With ``M`` built from a frame's AMC values (extrinsic rotations
  in the ``dof`` order: ``rx ry rz`` gives ``M = Rz @ Ry @ Rx``), the bone's rotation
  relative to its parent in world-aligned rest frames is ``L = C @ M @ C^-1``; the global
  rotation is ``G = G_parent @ L`` and the bone ends at ``start + length * G @ direction``.

:meth:`Skeleton.joint_layout` turns bones into the point joints of a
:class:`~bpfsim.mocap.clip.Clip`: joint b sits at the start of bone b, and every leaf
bone gets an extra ``<bone>_end`` joint at its tip.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .clip import MocapError

__all__ = ["Bone", "Root", "Skeleton", "read_asf", "CMU_UNIT_M"]

#: Metres per ASF length unit once the ``:units length`` scale is divided out (CMU: inches).
CMU_UNIT_M = 0.0254

_ROT_DOFS = ("rx", "ry", "rz")
_SECTIONS = ("version", "name", "units", "documentation", "root", "bonedata", "hierarchy", "skin")
_ROOT_CH = ("tx", "ty", "tz", "rx", "ry", "rz")


@dataclass(frozen=True, eq=False)
class Bone:
    """One ASF bone.

    Attributes
    ----------
    name : str
    id : int
        ``id`` from the file.
    direction : (3,) ndarray
        Unit bone direction in the global bind pose.
    length : float
        Bone length, m.
    axis : (3,) ndarray
        Euler angles of the bone's local frame, rad, in ``axis_order``.
    axis_order : str
        E.g. ``"XYZ"``; ``axis`` is extrinsic (``XYZ`` -> ``C = Rz @ Ry @ Rx``).
    dofs : tuple of str
        Rotational DOFs in AMC value order, e.g. ``("rx", "rz")``; empty if the bone is fixed.
    limits : (len(dofs), 2) ndarray
        Lower/upper limit of each DOF, rad.
    parent : str
        Parent bone name, ``"root"`` for bones attached to the root.
    line : int
        Line of the bone's ``begin`` in the file.
    """

    name: str
    id: int
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dofs: tuple[str, ...]
    limits: np.ndarray
    parent: str
    line: int = 0

    @property
    def C(self) -> Rotation:
        """Rotation of the bone's local (DOF) frame relative to the global frame."""
        return Rotation.from_euler(self.axis_order.lower(), self.axis)


@dataclass(frozen=True, eq=False)
class Root:
    """The ASF ``:root`` section.

    Attributes
    ----------
    order : tuple of str
        AMC value order of the root, e.g. ``("tx", "ty", "tz", "rx", "ry", "rz")``.
    axis_order : str
        Order of ``orientation``, e.g. ``"XYZ"``.
    position : (3,) ndarray
        Rest position, m.
    orientation : (3,) ndarray
        Euler angles of the root's local frame, rad (extrinsic, ``axis_order``).
    """

    order: tuple[str, ...]
    axis_order: str
    position: np.ndarray
    orientation: np.ndarray

    @property
    def C(self) -> Rotation:
        """Rotation of the root's local (DOF) frame relative to the global frame."""
        return Rotation.from_euler(self.axis_order.lower(), self.orientation)


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A parsed ASF file.

    Attributes
    ----------
    name : str
        ``:name`` (CMU: ``VICON``).
    root : Root
    bones : tuple of Bone
        In file order (the root is not a bone).
    length_scale : float
        ``:units length`` (file units per ``unit_m`` metres; CMU 0.45).
    unit_m : float
        Metres per unscaled unit (CMU 0.0254).
    angle_unit : str
        ``"deg"`` or ``"rad"``, from ``:units angle``.
    source : str
        Path read.
    """

    name: str
    root: Root
    bones: tuple[Bone, ...]
    length_scale: float
    unit_m: float
    angle_unit: str
    source: str = ""

    @property
    def metres_per_unit(self) -> float:
        """Factor from file lengths (and AMC root translations) to metres."""
        return self.unit_m / self.length_scale

    def bone(self, name: str) -> Bone:
        """The bone called ``name`` (``KeyError`` if absent)."""
        for b in self.bones:
            if b.name == name:
                return b
        raise KeyError(f"no bone {name!r} in {self.source or 'skeleton'}")

    def children(self, name: str) -> tuple[str, ...]:
        """Names of the bones whose parent is ``name`` (``"root"`` for the root), file order."""
        return tuple(b.name for b in self.bones if b.parent == name)

    @property
    def amc_bones(self) -> tuple[str, ...]:
        """Names an AMC frame must list: ``"root"`` and every bone with DOFs."""
        return ("root",) + tuple(b.name for b in self.bones if b.dofs)

    def joint_layout(self) -> tuple[tuple[str, ...], tuple[int, ...], np.ndarray, tuple[str | None, ...]]:
        """Point joints of the skeleton, depth first from the root.

        Returns
        -------
        names : tuple of str, length J
            ``"root"``, the bones, and ``"<bone>_end"`` after every leaf bone.
        parents : tuple of int, length J
            Parent joint index (-1 for the root).
        offsets : (J, 3) ndarray, m
            ``offsets[j]`` = parent bone's ``length * direction`` (0 under the root,
            the ASF root ``position`` for the root itself).
        bone : tuple of (str or None), length J
            Bone whose rotation the joint carries, ``None`` for end sites.
        """
        names, parents, offsets, bone = ["root"], [-1], [self.root.position], ["root"]
        by_name = {b.name: b for b in self.bones}

        def visit(name: str, j: int) -> None:
            kids = self.children(name)
            tip = by_name[name].length * by_name[name].direction if name != "root" else np.zeros(3)
            if not kids and name != "root":
                names.append(f"{name}_end"), parents.append(j), offsets.append(tip), bone.append(None)
            for k in kids:
                names.append(k), parents.append(j), offsets.append(tip), bone.append(k)
                visit(k, len(names) - 1)

        visit("root", 0)
        return tuple(names), tuple(parents), np.array(offsets, dtype=float), tuple(bone)


# --------------------------------------------------------------------- parsing
def _num(path, line, tok: str, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise MocapError(path, line, f"{what}: {tok!r} is not a number") from None
    if not np.isfinite(v):
        raise MocapError(path, line, f"{what}: {tok!r} is not finite")
    return v


def _limit(path, line, tok: str) -> float:
    if tok.lower().lstrip("+-") == "inf":
        return float(tok)
    return _num(path, line, tok, "bone limits")


def _nums(path, line, toks, n: int, what: str) -> np.ndarray:
    if len(toks) != n:
        raise MocapError(path, line, f"{what} needs {n} numbers, got {len(toks)}")
    return np.array([_num(path, line, t, what) for t in toks])


def _order(path, line, tok: str) -> str:
    if not re.fullmatch(r"[XYZ]{3}", tok.upper()) or len(set(tok.upper())) != 3:
        raise MocapError(path, line, f"axis order {tok!r} is not a permutation of XYZ")
    return tok.upper()


def read_asf(path, unit_m: float = CMU_UNIT_M) -> Skeleton:
    """Read an Acclaim ASF skeleton.

    Parameters
    ----------
    path : str or os.PathLike
        ASF file (LF or CRLF line endings).
    unit_m : float, optional
        Metres per file length unit after dividing by ``:units length``; CMU's files are
        in inches (0.0254, the default).

    Returns
    -------
    Skeleton
        Lengths in metres, angles in radians, directions normalised.

    Raises
    ------
    MocapError
        ``"PATH:LINE: ..."`` for anything malformed: unknown or missing sections,
        non-numeric values, bad DOF names, hierarchy naming unknown bones, bones not
        reachable from the root, a bone with two parents.
    """
    path = str(path)
    lines = Path(path).read_text(encoding="latin-1").splitlines()
    # sections: keyword -> list of (line number, tokens) of the lines following it
    sections: dict[str, list] = {}
    first_line: dict[str, int] = {}
    current = None
    for n, raw in enumerate(lines, 1):
        toks = raw.split("#", 1)[0].split()
        if not toks:
            continue
        if toks[0].startswith(":"):
            current = toks[0][1:].lower()
            if current not in _SECTIONS:
                raise MocapError(path, n, f"unknown section {toks[0]}")
            if current in sections:
                raise MocapError(path, n, f"section :{current} appears twice (first at line {first_line[current]})")
            sections[current], first_line[current] = [], n
            if len(toks) > 1:
                sections[current].append((n, toks[1:]))
        elif current is None:
            raise MocapError(path, n, f"{toks[0]!r} before the first ':' section")
        else:
            sections[current].append((n, toks))
    for need in ("root", "bonedata", "hierarchy"):
        if need not in sections:
            raise MocapError(path, len(lines) or 1, f"no :{need} section")

    # :units
    scale, angle = 1.0, "deg"
    for n, toks in sections.get("units", []):
        key = toks[0].lower()
        if key == "length":
            scale = _num(path, n, toks[1] if len(toks) > 1 else "", "units length")
            if scale <= 0:
                raise MocapError(path, n, f"units length must be positive, got {scale}")
        elif key == "angle":
            angle = (toks[1].lower() if len(toks) > 1 else "")[:3]
            if angle not in ("deg", "rad"):
                raise MocapError(path, n, f"units angle must be deg or rad, got {' '.join(toks[1:])!r}")
    to_m = unit_m / scale
    to_rad = np.pi / 180.0 if angle == "deg" else 1.0

    # :root
    root = {}
    for n, toks in sections["root"]:
        key, args = toks[0].lower(), toks[1:]
        if key == "order":
            order = tuple(a.lower() for a in args)
            if sorted(order) != sorted(_ROOT_CH):
                raise MocapError(path, n, f"root order must list TX TY TZ RX RY RZ once each, got {' '.join(args)}")
            root["order"] = order
        elif key == "axis":
            root["axis_order"] = _order(path, n, args[0] if args else "")
        elif key == "position":
            root["position"] = _nums(path, n, args, 3, "root position") * to_m
        elif key == "orientation":
            root["orientation"] = _nums(path, n, args, 3, "root orientation") * to_rad
        else:
            raise MocapError(path, n, f"unknown root keyword {toks[0]!r}")
    rline = first_line["root"]
    for key in ("order", "axis_order"):
        if key not in root:
            raise MocapError(path, rline, f"root has no {key.split('_')[0]} line")
    root.setdefault("position", np.zeros(3))
    root.setdefault("orientation", np.zeros(3))

    # :bonedata
    raw_bones, cur = [], None
    for n, toks in sections["bonedata"]:
        key, args = toks[0].lower(), toks[1:]
        if key == "begin":
            if cur is not None:
                raise MocapError(path, n, f"'begin' inside the bone begun at line {cur['line']} (missing 'end')")
            cur = {"line": n, "dofs": (), "limits": []}
        elif cur is None:
            raise MocapError(path, n, f"{toks[0]!r} outside a begin/end bone block")
        elif key == "end":
            for need in ("name", "direction", "length", "axis"):
                if need not in cur:
                    raise MocapError(path, cur["line"], f"bone {cur.get('name', '?')!r} has no {need} line")
            lim, nd = cur["limits"], len(cur["dofs"])
            if not lim:
                cur["limits"] = [-np.inf, np.inf] * nd
            elif len(lim) != 2 * nd:
                raise MocapError(path, cur["limits_line"], f"bone {cur['name']!r} has {nd} dofs "
                                 f"but {len(lim) / 2:g} limit pairs")
            raw_bones.append(cur)
            cur = None
        elif key == "id":
            cur["id"] = int(_num(path, n, args[0] if args else "", "bone id"))
        elif key == "name":
            if len(args) != 1:
                raise MocapError(path, n, "bone name must be one word")
            cur["name"] = args[0]
        elif key == "direction":
            d = _nums(path, n, args, 3, "bone direction")
            if np.linalg.norm(d) == 0:
                raise MocapError(path, n, "bone direction is the zero vector")
            cur["direction"] = d / np.linalg.norm(d)
        elif key == "length":
            cur["length"] = _num(path, n, args[0] if args else "", "bone length") * to_m
            if len(args) != 1 or cur["length"] < 0:
                raise MocapError(path, n, "bone length must be one non-negative number")
        elif key == "axis":
            if len(args) != 4:
                raise MocapError(path, n, "bone axis needs three angles and an order, e.g. '0 0 20 XYZ'")
            cur["axis"] = _nums(path, n, args[:3], 3, "bone axis") * to_rad
            cur["axis_order"] = _order(path, n, args[3])
        elif key == "dof":
            dofs = tuple(a.lower() for a in args)
            bad = [d for d in dofs if d not in _ROT_DOFS]
            if bad or len(set(dofs)) != len(dofs):
                raise MocapError(path, n, f"dof {' '.join(args)!r}: only rx, ry, rz (each once) are supported")
            cur["dofs"] = dofs
        elif key == "limits" or toks[0].startswith("("):  # limits may continue over several lines
            cur.setdefault("limits_line", n)
            vals = " ".join(args if key == "limits" else toks).replace("(", " ").replace(")", " ").split()
            cur["limits"] += [_limit(path, n, v) for v in vals]
        elif key == "bodymass" or key == "cofmass":
            pass
        else:
            raise MocapError(path, n, f"unknown bone keyword {toks[0]!r}")
    if cur is not None:
        raise MocapError(path, cur["line"], f"bone {cur.get('name', '?')!r} has no 'end'")

    names = [b["name"] for b in raw_bones]
    for b in raw_bones:
        if b["name"] == "root" or names.count(b["name"]) > 1:
            raise MocapError(path, b["line"], f"bone name {b['name']!r} is used twice (or is 'root')")

    # :hierarchy
    parent: dict[str, str] = {}
    known = set(names) | {"root"}
    for n, toks in sections["hierarchy"]:
        if toks[0].lower() in ("begin", "end"):
            continue
        for name in toks:
            if name not in known:
                raise MocapError(path, n, f"hierarchy names {name!r}, which is not a bone")
        for child in toks[1:]:
            if child == "root" or child in parent:
                raise MocapError(path, n, f"{child!r} is given a parent twice (or is the root)")
            parent[child] = toks[0]
    hline = first_line["hierarchy"]
    for b in raw_bones:
        p, seen = b["name"], set()
        while p != "root":
            if p not in parent:
                raise MocapError(path, hline, f"bone {b['name']!r} is not connected to the root in :hierarchy")
            if p in seen:
                raise MocapError(path, hline, f"bone {b['name']!r} is in a cycle in :hierarchy")
            seen.add(p)
            p = parent[p]

    bones = tuple(Bone(name=b["name"], id=b.get("id", i + 1), direction=b["direction"], length=b["length"],
                       axis=b["axis"], axis_order=b["axis_order"], dofs=b["dofs"],
                       limits=np.array(b["limits"], dtype=float).reshape(-1, 2) * to_rad,
                       parent=parent[b["name"]], line=b["line"])
                  for i, b in enumerate(raw_bones))
    name_toks = sections.get("name", [])
    return Skeleton(name=" ".join(name_toks[0][1]) if name_toks else "", root=Root(**root), bones=bones,
                    length_scale=scale, unit_m=unit_m, angle_unit=angle, source=path)
