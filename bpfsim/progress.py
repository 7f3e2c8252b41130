"""Progress reports that suit where they go: a bar on a terminal, plain lines in a log.

:func:`progress` returns a tqdm bar when its stream is a terminal.  When it
is not (output redirected to a file, CI, a pipe), a redrawn bar becomes
hundreds of carriage-return updates in the log; instead it writes one plain
line at most every ``interval_s`` seconds and a last line when it closes::

    walk-s16: 120/235 frames (51%), 3.1 frames/s, about 37 s left
    walk-s16: 235/235 frames in 75.8 s (3.1 frames/s)

Both have the same small interface (the part of tqdm's that the harness
uses): ``update(n)``, ``set_postfix_str(text)``, ``close()``, and use as a
context manager.  ``disable=True`` gives an object that does nothing.
"""

from __future__ import annotations

import sys
import time

__all__ = ["progress", "LineProgress", "INTERVAL_S"]

#: seconds between two plain progress lines
INTERVAL_S = 10.0


def _isatty(file) -> bool:
    try:
        return bool(file.isatty())
    except (AttributeError, ValueError):   # no isatty, or a closed stream
        return False


def progress(total: int | None = None, desc: str = "", unit: str = "it", *, disable: bool = False,
             file=None, leave: bool = True, interval_s: float = INTERVAL_S, tty: bool | None = None):
    """A progress reporter for ``total`` steps of ``unit`` (None: unknown total).

    Parameters
    ----------
    total : int, optional
    desc : str
        What is being done; starts every line.
    unit : str
        Name of one step (``"frame"``); plural lines add an ``s``.
    disable : bool
        Report nothing.
    file : text stream, optional
        Where to write (``sys.stderr`` by default, looked up at call time).
    leave : bool
        Keep the tqdm bar on screen when done (plain lines always stay).
    interval_s : float
        Least time between two plain lines, s.
    tty : bool, optional
        Force the bar (True) or plain lines (False); by default ``file.isatty()``.
    """
    file = sys.stderr if file is None else file
    if disable:
        return LineProgress(total, desc, unit, file=file, interval_s=interval_s, disable=True)
    if _isatty(file) if tty is None else tty:
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, file=file, leave=leave)
    return LineProgress(total, desc, unit, file=file, interval_s=interval_s)


class LineProgress:
    """Plain-line progress: a line at most every ``interval_s`` seconds, and one at the end.

    Parameters are those of :func:`progress`; ``clock`` (seconds, monotonic)
    can be replaced for tests.
    """

    def __init__(self, total, desc: str = "", unit: str = "it", *, file=None, interval_s: float = INTERVAL_S,
                 disable: bool = False, clock=time.monotonic):
        self.total = None if total is None else int(total)
        self.desc, self.unit = desc, unit
        self.file = sys.stderr if file is None else file
        self.interval_s = float(interval_s)
        self.disable = disable
        self.n = 0
        self.postfix = ""
        self._clock = clock
        self._t0 = clock()
        self._last = self._t0
        self._closed = False

    def _units(self, n: float) -> str:
        return self.unit if n == 1 else f"{self.unit}s"

    def _line(self, final: bool) -> str:
        elapsed = self._clock() - self._t0
        rate = self.n / elapsed if elapsed > 0 else float("nan")
        head = f"{self.desc}: " if self.desc else ""
        count = f"{self.n}/{self.total}" if self.total is not None else f"{self.n}"
        if final:
            text = f"{head}{count} {self._units(self.total or self.n)} in {elapsed:.1f} s"
            if rate == rate:
                text += f" ({rate:.3g} {self._units(2)}/s)"
        else:
            text = f"{head}{count} {self._units(self.total or self.n)}"
            if self.total:
                text += f" ({100.0 * self.n / self.total:.0f}%)"
            if rate == rate and rate > 0:
                text += f", {rate:.3g} {self._units(2)}/s"
                if self.total:
                    text += f", about {max(self.total - self.n, 0) / rate:.0f} s left"
        if self.postfix:
            text += f", {self.postfix}"
        return text

    def _write(self, final: bool) -> None:
        print(self._line(final), file=self.file, flush=True)

    def update(self, n: int = 1) -> None:
        """``n`` more steps done; writes a line if ``interval_s`` has passed since the last one."""
        self.n += n
        if self.disable or self._closed:
            return
        now = self._clock()
        if now - self._last >= self.interval_s:
            self._last = now
            self._write(final=False)

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        """Text appended to the next line (e.g. the current log-likelihood)."""
        self.postfix = str(s)

    def close(self) -> None:
        """Write the closing line (once)."""
        if self._closed:
            return
        self._closed = True
        if not self.disable and self.n:
            self._write(final=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
