"""The one console script: every subcommand is listed and documented; errors are one clear line."""

import subprocess
import sys

import pytest

from facedetail.cli import build_parser, main

COMMANDS = ("run", "capture", "head", "reconstruct", "synthesize", "score", "sweep")


def test_every_subcommand_is_registered_with_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(COMMANDS) <= set(sub.choices)
    for name in COMMANDS:
        text = sub.choices[name].format_help()
        assert "unavailable" not in text, text
        assert "--help" in text


def test_help_exits_zero():
    out = subprocess.run([sys.executable, "-m", "facedetail.cli", "--help"],
                         capture_output=True, text=True)
    assert out.returncode == 0
    for name in COMMANDS:
        assert name in out.stdout


def test_user_error_is_one_line_without_traceback(tmp_path, capsys):
    rc = main(["reconstruct", str(tmp_path / "missing"), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc != 0
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("facedetail reconstruct: error:")


@pytest.mark.parametrize("args,words", [(["--method", "nosuch"], "--method: expected some of"),
                                        (["--workers", "-1"], "--workers: expected an integer"),
                                        (["--relight-expressions", "-1"],
                                         "--relight-expressions: expected an integer"),
                                        (["--relight-spp", "-8"], "--relight-spp: expected")])
def test_run_refuses_bad_options_before_capturing(tmp_path, capsys, args, words):
    """A typo in `facedetail run` fails at once, with one line, and writes nothing."""
    rc = main(["run", "--preset", "tiny", "--out", str(tmp_path / "run"), *args])
    err = capsys.readouterr().err
    assert rc != 0 and words in err and err.count("\n") == 1, err
    assert not (tmp_path / "run").exists()
