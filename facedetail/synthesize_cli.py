"""``facedetail synthesize``: thesis Ch. 4 from a reconstruction and edited feature points."""

from __future__ import annotations

from .errors import NotImplementedStage


def register(sub) -> None:
    p = sub.add_parser("synthesize", help="synthesise a novel detailed expression from feature "
                                          "points (thesis Ch. 4)",
                       description="Blend the prototypes of RECON to match edited marker "
                                   "positions and write the synthesised expression to --out.")
    p.add_argument("dataset", help="dataset folder with capture.json")
    p.add_argument("recon", help="reconstruction folder")
    p.add_argument("--markers", required=True, help="edit.json: marker id -> [x, y, z] in mm")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_run)


def _run(args) -> int:
    raise NotImplementedStage("facedetail synthesize is not implemented yet "
                              "(issue: feature-point-driven synthesis, thesis Ch. 4)")
