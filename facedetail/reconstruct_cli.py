"""``facedetail reconstruct``: thesis Ch. 3 on a capture."""

from __future__ import annotations

from .errors import NotImplementedStage


def register(sub) -> None:
    p = sub.add_parser("reconstruct", help="recover markers, normals and NDMs from a capture "
                                           "(thesis Ch. 3)",
                       description="Read DATASET (the capture only, never its truth), "
                                   "triangulate the markers, recover normals and NDMs, write RECON.")
    p.add_argument("dataset", help="dataset folder with capture.json")
    p.add_argument("--out", required=True, help="output folder for the reconstruction")
    p.add_argument("--method", default="thesis", help="normal-recovery method (default: thesis)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    raise NotImplementedStage("facedetail reconstruct is not implemented yet "
                              "(issue: acquisition of expression details, thesis Ch. 3)")
