"""An error raised while a progress bar is drawn is printed on its own line (facedetail/cli.py
closes the live bars first; facedetail/progress.py ends a bar with a newline off a terminal)."""

import io

import pytest
from capture_factory import make_capture

from facedetail.cli import main
from facedetail.progress import close_bars, progress


@pytest.fixture
def bars_on(monkeypatch):
    monkeypatch.setenv("FACEDETAIL_QUIET", "0")        # tests/conftest.py turns bars off


def test_error_during_a_live_bar_starts_its_own_line(tmp_path, capsys, bars_on):
    """reconstruct draws its bar over the expressions, then finds no marker in the neutral's
    flat random images (an InputError) while the bar is still live."""
    make_capture(tmp_path / "dataset")
    rc = main(["reconstruct", str(tmp_path / "dataset"), "--out", str(tmp_path / "recon"),
               "--uv-size", "32"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "reconstruct [thesis]:" in err and "\r" in err, err   # the bar was drawn
    assert "Traceback" not in err
    error = "facedetail reconstruct: error: "
    lines = err.split("\n")
    hits = [ln for ln in lines if error in ln]
    assert len(hits) == 1 and hits[0].startswith(error), repr(err)   # not after a '\r' fragment
    assert "markers were found" in hits[0]
    assert err.endswith("\n") and lines[-2] == hits[0], repr(err)   # nothing drawn after it


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_close_bars_clears_a_terminal_and_ends_a_log_with_a_newline(monkeypatch, bars_on):
    for stream, tty in ((_Terminal(), True), (io.StringIO(), False)):
        monkeypatch.setattr("sys.stderr", stream)
        bar = progress(desc="step", total=3)
        bar.update(1)
        close_bars()
        text = stream.getvalue()
        assert "step:" in text
        if tty:   # cleared: the last thing written blanks the line and returns to its start
            assert "\n" not in text and text.endswith("\r") and text.split("\r")[-2].strip() == ""
        else:     # the bar's last state stays in the log, then a newline
            last = text.split("\r")[-1]
            assert last.startswith("step:") and "1/3" in last and last.endswith("\n"), repr(text)
        assert bar.disable                                    # closed
        close_bars()                                          # no live bar left: writes nothing
        assert stream.getvalue() == text
