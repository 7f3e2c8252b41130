"""``bpfsim view FILE.mcap -o FILE.rrd``: a sequence or run file for the Rerun viewer.

Needs the optional extra ``rerun`` (``uv sync --extra rerun``, or ``pip
install rerun-sdk``), which brings the ``rerun`` program.  Steps: load (check
the file is an MCAP the harness wrote) -> convert (``rerun mcap convert``,
Rerun's own MCAP importer: the Foxglove protobuf channels become Rerun
archetypes -- images ``EncodedImage``, calibrations ``Pinhole``, ``/tf``
``Transform3D``, the joints ``foxglove.PointCloud`` -> ``Points3D``) -> write
(under a temporary name, renamed when complete).

Open the result with ``rerun FILE.rrd``; ``rerun FILE.mcap`` opens the MCAP
directly too, the ``.rrd`` only loads faster.  Rerun does not draw
``foxglove.SceneUpdate`` (the cones) and keeps the JSON channels
(``/run/frame``, ``/gt/*``) as raw bytes; the joints show as points.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from bpfsim.cli import add_force, check_output


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="convert a sequence or run file to a Rerun recording (.rrd; needs rerun-sdk)")
    p.add_argument("file", type=Path, help="sequence or run MCAP")
    p.add_argument("-o", "--output", type=Path, default=None, help="recording to write (default FILE.rrd)")
    add_force(p)
    p.set_defaults(func=run)


def rerun_program() -> str | None:
    """The ``rerun`` executable of this environment (beside the Python running us), else on ``PATH``."""
    here = Path(sys.executable).parent / "rerun"
    if here.is_file() and os.access(here, os.X_OK):
        return str(here)
    return shutil.which("rerun")


def convert(path: Path, output: Path) -> Path:
    """Convert MCAP ``path`` to the Rerun recording ``output`` (atomically)."""
    from bpfsim.cli import UserError
    from bpfsim.mcapio import header

    exe = rerun_program()
    if exe is None:
        raise UserError("bpfsim view needs rerun-sdk (the optional extra 'rerun'): run 'uv sync --extra rerun' "
                        "or 'pip install rerun-sdk'; or open the MCAP file directly with 'rerun FILE.mcap'")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        header(path)
    except Exception as exc:
        raise ValueError(f"{path}: not an MCAP file ({exc})") from None
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(f".{output.name}.partial.rrd")
    try:
        res = subprocess.run([exe, "mcap", "convert", str(path), "-o", str(tmp)], capture_output=True, text=True)
        if res.returncode != 0 or not tmp.is_file():
            raise ValueError(f"{path}: rerun mcap convert failed ({res.returncode}): "
                             f"{(res.stderr or res.stdout).strip()[-2000:]}")
        os.replace(tmp, output)
    finally:
        tmp.unlink(missing_ok=True)
    return output


def run(args) -> int:
    output = args.output or args.file.with_suffix(".rrd")
    check_output(output, [args.file], args.force, "recording")
    out = convert(args.file, output)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB); open it with: rerun {out}")
    return 0
