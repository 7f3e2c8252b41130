"""Progress: a bar on a terminal, but plain lines every few seconds in a log file, so a
redirected log stays small (no carriage-return redraws)."""

import io

import pytest

from bpfsim.progress import INTERVAL_S, LineProgress, progress


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_log_gets_a_line_every_interval_and_one_at_the_end():
    out, clock = io.StringIO(), Clock()
    bar = LineProgress(235, "walk-s16", "frame", file=out, interval_s=INTERVAL_S, clock=clock)
    for _ in range(235):            # walk-s16 at about 3 frames/s: 78 s
        clock.t += 1 / 3
        bar.update(1)
    bar.close()
    bar.close()                     # closing twice writes nothing more
    lines = out.getvalue().splitlines()
    assert len(lines) == int(235 / 3 // INTERVAL_S) + 1
    assert "\r" not in out.getvalue() and len(out.getvalue()) < 1000
    assert lines[0].startswith("walk-s16: 30/235 frames (13%), 3 frames/s, about 68 s left")
    assert lines[-1] == "walk-s16: 235/235 frames in 78.3 s (3 frames/s)"


def test_unknown_totals_postfix_and_disable():
    out, clock = io.StringIO(), Clock()
    bar = LineProgress(None, "train walk", "iter", file=out, interval_s=5.0, clock=clock)
    for k in range(12):
        clock.t += 1.0
        bar.set_postfix_str(f"loglik {-100 + k:.1f}")
        bar.update()
    bar.close()
    assert out.getvalue().splitlines()[0] == "train walk: 5 iters, 1 iters/s, loglik -96.0"
    quiet = io.StringIO()
    with progress(10, "x", disable=True, file=quiet) as b:
        b.update(10)
    assert quiet.getvalue() == ""


def test_a_terminal_gets_tqdm_and_a_file_gets_lines():
    from tqdm import tqdm

    assert isinstance(progress(3, "x", file=io.StringIO()), LineProgress)   # StringIO is no terminal
    bar = progress(3, "x", file=io.StringIO(), tty=True)
    assert isinstance(bar, tqdm)
    bar.close()


@pytest.mark.osmesa
def test_generate_writes_plain_lines_to_a_redirected_stderr(tmp_path, capsys):
    from bpfsim.cli import main
    from bpfsim.render.pyrender_backend import osmesa_library_available

    ok, why = osmesa_library_available()
    if not ok:
        pytest.skip(why)
    scene = __import__("pathlib").Path(__file__).resolve().parents[2] / "scenes" / "regress-s16.toml"
    assert main(["generate", str(scene), "-o", str(tmp_path / "s.mcap"), "--frames", "4", "--workers", "0"]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err, "a progress bar redrew itself into a non-terminal stream"
    assert err.strip().splitlines()[-1].startswith("regress-s16: 4/4 frames in ")
