"""The ``bpfsim`` command line: one sub-command per module in :mod:`bpfsim.commands`.

Each command module defines ``add_parser(subparsers)`` (which registers its
arguments and sets ``func``) and does its work in named steps (load ->
compute -> write).  ``main(argv)`` returns the exit status; user errors
(bad files, bad options) print ``bpfsim: error: ...`` and return 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: sub-command name -> module under bpfsim.commands (each registers its own name)
COMMANDS = {
    "mocap": "mocap",
    "generate": "generate",
    "contact-sheet": "contact_sheet",
    "train": "train",
    "track": "track",
    "inspect": "inspect",
    "compare": "compare",
    "score": "score",
    "export": "export",
    "view": "view",
    "experiment": "experiment",
    "demo": "demo",
}


class UserError(Exception):
    """An error caused by the user's input; printed without a traceback."""


def int_at_least(low: int, what: str = "an integer"):
    """An argparse ``type`` accepting integers ``>= low``, with a readable error."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what} >= {low}, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"expected {what} >= {low}, got {v}")
        return v
    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bpfsim",
        description="Synthetic multi-camera harness for the bpf tracker: MoCap clips -> rendered "
                    "sequences -> tracking runs -> summaries, figures and regression checks.")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMANDS.values():
        importlib.import_module(f"bpfsim.commands.{module}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        # ValueError covers MocapError, scene and calibration errors, which name file and line.
        print(f"bpfsim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bpfsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
