"""Subcommands of synthetic_capture: ``facedetail head`` and ``facedetail capture``."""

from __future__ import annotations

from facedetail.errors import NotImplementedStage


def register_head(sub) -> None:
    p = sub.add_parser("head", help="export one procedural head as PLY with its albedo PNG",
                       description="Generate a head from a seed and export one expression.")
    p.add_argument("--seed", type=int, default=0, help="identity seed (default 0)")
    p.add_argument("--expression", default="neutral", help="expression name (default neutral)")
    p.add_argument("--preset", default="default", help="mesh resolution preset: default or tiny")
    p.add_argument("--out", required=True, help="output PLY path; the albedo PNG goes beside it")
    p.set_defaults(func=_head)


def register_capture(sub) -> None:
    p = sub.add_parser("capture", help="render a synthetic capture with complete ground truth",
                       description="Render the prototype set of a procedural head with the "
                                   "three-camera, one-projector rig and write DATASET.")
    p.add_argument("--preset", default="default", help="preset: default or tiny")
    p.add_argument("--config", help="rig TOML file overriding the preset")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--resume", action="store_true", help="finish an interrupted capture")
    p.add_argument("--out", required=True, help="output dataset folder")
    p.set_defaults(func=_capture)


def _head(args) -> int:
    raise NotImplementedStage("facedetail head is not implemented yet (issue: procedural heads)")


def _capture(args) -> int:
    from .capture import run_capture  # Mitsuba loads only when the command runs

    stats = run_capture(args.out, preset=args.preset, config=args.config, seed=args.seed,
                        resume=args.resume)
    print(f"{args.out}: {stats.views_rendered} of {stats.views_total} views rendered"
          + (f" in {stats.seconds['total']:.1f} s" if "total" in stats.seconds else ""))
    return 0
