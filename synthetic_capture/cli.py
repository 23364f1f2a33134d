"""Subcommands of synthetic_capture: ``facedetail head`` and ``facedetail capture``."""

from __future__ import annotations


def register_head(sub) -> None:
    from argparse import RawDescriptionHelpFormatter

    from .head_package.help import HEAD_TOML_HELP
    p = sub.add_parser("head", help="export one procedural head as PLY with its albedo PNG",
                       description="Generate a head from a seed (or read a head package with "
                                   "--from) and export one expression; or write the procedural "
                                   "head as a head package (--export-package).",
                       epilog=HEAD_TOML_HELP, formatter_class=RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=0, help="identity seed (default 0)")
    p.add_argument("--expression", default="neutral", help="expression name (default neutral)")
    p.add_argument("--preset", default="default", help="mesh resolution preset: default or tiny")
    p.add_argument("--out", help="output PLY path; the albedo PNG goes beside it")
    p.add_argument("--from", dest="head", metavar="PATH",
                   help="a head package (folder with head.toml): export what the rig renders")
    p.add_argument("--export-package", metavar="DIR",
                   help="write the procedural head (--seed, --preset's expressions) as a head "
                        "package of OBJ files and head.toml into DIR")
    p.add_argument("--blendshapes", action="store_true",
                   help="with --export-package: one blendshape per control and expressions "
                        "as weights, instead of full expression meshes")
    p.add_argument("--as-scan", action="store_true",
                   help="with --export-package: write it as a user's scan-fitted template "
                        "comes: meshes at a template's density (the method's generic layout, "
                        "~5.5 mm edges over the face; the import subdivides them), a 2 mm smooth "
                        "change of shape, centimetres in another frame (aligned by the "
                        "landmarks), the harness's layers placed through the landmarks")
    p.set_defaults(func=_head)


def register_capture(sub) -> None:
    from argparse import RawDescriptionHelpFormatter

    from .head_package.help import HEAD_TOML_HELP
    p = sub.add_parser("capture", help="render a synthetic capture with complete ground truth",
                       description="Render the prototype set of a procedural head (or of a "
                                   "head package, --head) with the three-camera, one-projector "
                                   "rig and write DATASET.",
                       epilog=HEAD_TOML_HELP, formatter_class=RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="default", help="preset: default or tiny")
    p.add_argument("--config", help="rig TOML file overriding the preset")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--resume", action="store_true", help="finish an interrupted capture")
    p.add_argument("--head", metavar="PATH",
                   help="a head package (folder with head.toml) instead of the procedural head")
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

    if args.export_package:
        return _export_package(args)
    if not args.out:
        raise InputError(None, "--out", "required (the output PLY path), unless "
                                        "--export-package DIR")
    if args.head:
        return _head_from_package(args)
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


def _export_package(args) -> int:
    from .head_package import export_package

    toml = export_package(args.export_package, args.seed, args.preset,
                          blendshapes=args.blendshapes, user_style=args.as_scan,
                          density="template" if args.as_scan else "render")
    print(f"{toml}: head package of procedural head {args.seed} ({args.preset})")
    return 0


def _head_from_package(args) -> int:
    """``--from PATH``: one expression of a head package as the rig renders it (subdivided,
    displaced), PLY and albedo PNG as for a procedural head."""
    from pathlib import Path

    import numpy as np

    from facedetail.errors import InputError
    from facedetail.formats.atomic import write_bytes
    from facedetail.formats.images import linear_to_srgb, write_png
    from facedetail.formats.mesh_io import ply_bytes

    from .head_package import load_package

    out = Path(args.out)
    if out.suffix.lower() != ".ply":
        raise InputError(None, "--out", f"expected a path ending in .ply, got {str(out)!r}")
    pkg = load_package(args.head)
    if args.preset not in pkg.PRESETS:
        raise InputError(None, "--preset", f"expected one of {', '.join(pkg.PRESETS)}, got "
                                           f"{args.preset!r}")
    hp = pkg.PRESETS[args.preset]
    known = {**hp.expressions, **hp.held_out}
    if args.expression not in known:
        raise InputError(None, "--expression", f"unknown expression {args.expression!r}; "
                                               f"expected one of {', '.join(known)}")
    head = pkg.make_head(args.seed, hp.resolution)
    g = head.geometry(known[args.expression])
    png = out.with_name(out.stem + "_albedo.png")
    data = ply_bytes(g.mesh(detailed=True), g.normals_detailed)
    data = data.replace(b"format binary_little_endian 1.0\n",
                        b"format binary_little_endian 1.0\ncomment TextureFile "
                        + png.name.encode() + b"\n", 1)
    write_png(png, np.round(linear_to_srgb(head.albedo()[::-1]) * 255.0).astype(np.uint8))
    write_bytes(out, data)
    print(f"{out}: {len(head.uv)} vertices, {len(head.faces)} faces, expression "
          f"{args.expression} of {pkg.spec.name}; albedo {png}")
    return 0


def _capture(args) -> int:
    from .capture import run_capture  # Mitsuba loads only when the command runs

    heads = None
    if args.head:
        from .head_package import load_package
        heads = load_package(args.head)          # every check before anything is written
    stats = run_capture(args.out, preset=args.preset, config=args.config, seed=args.seed,
                        resume=args.resume, heads=heads)
    print(f"{args.out}: {stats.views_rendered} of {stats.views_total} views rendered"
          + (f" in {stats.seconds['total']:.1f} s" if "total" in stats.seconds else ""))
    return 0
