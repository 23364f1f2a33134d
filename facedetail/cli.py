"""The one console script, ``facedetail``.

Each subcommand lives with the package it belongs to and is found through the entry-point group
``facedetail.commands`` (see pyproject.toml), so this module never imports the layers above it.
An entry point is a function ``register(subparsers)`` that adds its parser and sets
``func=handler``; the handler takes the parsed arguments and returns an exit code.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points

from facedetail import __version__
from facedetail.errors import FaceDetailError

#: The order in which subcommands are listed in --help.
ORDER = ("run", "capture", "head", "reconstruct", "synthesize", "edit", "score", "compare",
         "sweep")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="facedetail",
        description="Facial-detail validation harness: synthetic capture with ground truth, the "
                    "Chuang & Lin (2006) method and its variants, and scoring against the truth.")
    parser.add_argument("--version", action="version", version=f"facedetail {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    eps = {ep.name: ep for ep in entry_points(group="facedetail.commands")}
    for name in sorted(eps, key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n)):
        try:
            register = eps[name].load()
        except Exception as exc:  # a broken install of one layer must not hide the others
            p = sub.add_parser(name, help=f"(unavailable: {exc})")
            p.set_defaults(func=_unavailable(name, exc))
            continue
        register(sub)
    return parser


def _unavailable(name, exc):
    def handler(_args):
        raise FaceDetailError(f"facedetail {name}: cannot load this command ({exc}); "
                              "reinstall the project with `pip install -e .`")
    return handler


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FaceDetailError as err:
        _close_bars()
        print(f"facedetail {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        _close_bars()
        print(f"facedetail {args.command}: interrupted", file=sys.stderr)
        return 130
    except BaseException:
        _close_bars()        # then the traceback, on its own line too
        raise


def _close_bars() -> None:
    """Close the progress bars still drawn, so that the message printed next starts on its own
    line, not after a bar's last carriage-return update (no bar exists if progress was never
    loaded)."""
    if "facedetail.progress" in sys.modules:
        sys.modules["facedetail.progress"].close_bars()


if __name__ == "__main__":
    sys.exit(main())
