"""The project's one error type for bad input: :class:`InputError`.

Every reader of the harness (MoCap, BVH, calibrations, scenes, activity
models, sequence and run files) reports a file it cannot use by raising
:class:`InputError` whose message starts with the file's path and names the
place -- line, frame, key or record -- and the reason::

    scenes/x.toml: rig.cameras: must be 1..4 (the rig has 4 cameras), got 6
    calib.yml:7: camera_matrix: expected a 3 x 3 camera matrix, got 8 values
    run.mcap: frame 12: error_mm is not a finite number

It subclasses :class:`ValueError`, so code (and tests) that catch
``ValueError`` keep working; the command line prints it as
``bpfsim: error: ...`` and exits with status 2.  No raw exception from a
parser (``UnicodeDecodeError``, ``OverflowError``, ``cv2.error``,
``BadZipFile``, protobuf's ``DecodeError``, ...) is meant to escape a reader:
:func:`wrap` turns them into this error at the reader's boundary.
"""

from __future__ import annotations

from contextlib import contextmanager

__all__ = ["InputError", "wrap", "READER_ERRORS"]


class InputError(ValueError):
    """A file (or value) the harness cannot use; the message names the file and the place."""


def _reader_errors() -> tuple[type[BaseException], ...]:
    import struct
    import zipfile

    errs: list[type[BaseException]] = [ValueError, KeyError, IndexError, TypeError, OverflowError,
                                       UnicodeError, EOFError, zipfile.BadZipFile, struct.error,
                                       MemoryError, AttributeError, RecursionError]
    try:
        from google.protobuf.message import DecodeError

        errs.append(DecodeError)
    except ImportError:  # pragma: no cover - protobuf is a dependency
        pass
    return tuple(errs)


#: exception types a parser may raise on malformed input (turned into :class:`InputError` by :func:`wrap`)
READER_ERRORS = _reader_errors()


@contextmanager
def wrap(path, what: str = ""):
    """Turn any parser exception inside the block into an :class:`InputError` naming ``path``.

    Every ``Exception`` is converted (parsers raise many kinds: see
    :data:`READER_ERRORS` for the usual ones, plus MCAP's, zstd's and
    OpenCV's own).
    An :class:`InputError` (already naming the file) or ``FileNotFoundError``
    passes through unchanged; ``what`` says what was being read
    (``"frame 12"``, ``"hmm_walk.npz"``).
    """
    try:
        yield
    except (InputError, FileNotFoundError, IsADirectoryError, PermissionError):
        raise
    except Exception as exc:  # noqa: BLE001 - the reader's boundary: every parser error names the file
        where = f"{what}: " if what else ""
        detail = str(exc) if str(exc).startswith(str(path)) else f"{where}{type(exc).__name__}: {exc}"
        if str(exc).startswith(str(path)):
            raise InputError(detail) from None
        raise InputError(f"{path}: {detail}") from None
