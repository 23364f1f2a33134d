"""Subcommands of synthetic_capture: ``facedetail head`` and ``facedetail capture``."""

from __future__ import annotations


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
    """Export one head's detailed mesh for one expression (PLY with normals and UVs) and its
    albedo as an 8-bit sRGB PNG beside it (``<stem>_albedo.png``, image top = v = 1, as mesh
    viewers expect; the PLY names it in a ``TextureFile`` comment)."""
    from pathlib import Path

    import numpy as np

    from facedetail.errors import InputError
    from facedetail.formats.atomic import write_bytes
    from facedetail.formats.images import linear_to_srgb, write_png
    from facedetail.formats.mesh_io import ply_bytes

    from .head import PRESETS, make_head

    if args.preset not in PRESETS:
        raise InputError(None, "--preset", f"unknown preset {args.preset!r}; expected one of {', '.join(PRESETS)}")
    if args.seed < 0:
        raise InputError(None, "--seed", f"expected a non-negative integer, got {args.seed}")
    known = {**PRESETS["default"].expressions, **PRESETS["default"].held_out}
    if args.expression not in known:
        raise InputError(None, "--expression", f"unknown expression {args.expression!r}; expected one of "
                                               f"{', '.join(known)}")
    out = Path(args.out)
    if out.suffix.lower() != ".ply":
        raise InputError(None, "--out", f"expected a path ending in .ply, got {str(out)!r}")
    png = out.with_name(out.stem + "_albedo.png")
    head = make_head(args.seed, PRESETS[args.preset].resolution)
    g = head.geometry(known[args.expression])
    data = ply_bytes(g.mesh(detailed=True), g.normals_detailed)
    data = data.replace(b"format binary_little_endian 1.0\n",
                        b"format binary_little_endian 1.0\ncomment TextureFile " + png.name.encode() + b"\n", 1)
    rgb = np.round(linear_to_srgb(head.albedo()[::-1]) * 255.0).astype(np.uint8)
    write_png(png, rgb)
    write_bytes(out, data)
    print(f"{out}: {len(head.uv)} vertices, {len(head.faces)} faces, expression {args.expression}; "
          f"albedo {png}")
    return 0


def _capture(args) -> int:
    from .capture import run_capture  # Mitsuba loads only when the command runs

    stats = run_capture(args.out, preset=args.preset, config=args.config, seed=args.seed,
                        resume=args.resume)
    print(f"{args.out}: {stats.views_rendered} of {stats.views_total} views rendered"
          + (f" in {stats.seconds['total']:.1f} s" if "total" in stats.seconds else ""))
    return 0
