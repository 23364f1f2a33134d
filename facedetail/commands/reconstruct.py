"""``facedetail reconstruct``: thesis Ch. 3 on a capture."""

from __future__ import annotations

import sys

from facedetail.formats.capture_format import read_capture


def register(sub) -> None:
    from facedetail.acquisition.methods import METHODS
    from facedetail.synthesis.rbf import DEFORMATIONS

    p = sub.add_parser("reconstruct", help="recover markers, normals and NDMs from a capture "
                                           "(thesis Ch. 3)",
                       description="Read DATASET (the capture only, never its truth), "
                                   "triangulate the markers, deform the generic head, recover "
                                   "normals and NDMs, and write RECON (replaced whole on success).")
    p.add_argument("dataset", help="dataset folder with capture.json")
    p.add_argument("--out", required=True, help="output folder for the reconstruction")
    p.add_argument("--method", default="thesis", choices=list(METHODS),
                   help="method (default: thesis, Eq. (1)-(2)); stereo_* methods refine the "
                        "coarse head by dense stereo from the three views first")
    p.add_argument("--stereo-frames", choices=("auto", "speckle", "plain"), default="auto",
                   help="frames the stereo_* methods match: the capture's speckle frames "
                        "(light.stereo_pattern = \"speckle\") where it has them (auto), or "
                        "insist on them, or use the ordinary frames")
    p.add_argument("--stereo-views", choices=("auto", "sides", "center"), default="auto",
                   help="views the stereo_* methods take depths in: the center view, and the "
                        "left and right views where the center camera sees the head at a "
                        "grazing angle (sides), or the center view alone (center); auto, the "
                        "default: sides on the speckle frames, center on the ordinary ones")
    p.add_argument("--stereo-prior-rbf", choices=DEFORMATIONS, default="rigid_gauss16",
                   help="how the head the stereo stage starts from is moved onto the markers: "
                        "rigid_gauss16, the default, the neutral's size and place, the rigid "
                        "motion of the markers that moved together, then gauss16 kernels with "
                        "no affine part; sim_gauss16, a least-squares similarity instead; "
                        "gauss16, the RBF with a kernel reaching about one marker spacing; "
                        "exp64, the thesis's (the markers' head itself); r, the biharmonic "
                        "spline")
    p.add_argument("--uv-size", type=int, default=512, help="side of the UV maps (default 512)")
    p.add_argument("--no-filter", action="store_true", help="skip the adaptive Gaussian (3.4)")
    p.add_argument("--prototypes-only", action="store_true",
                   help="skip the capture's held-out expressions")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from facedetail.acquisition.reconstruct import ReconParams, reconstruct

    capture = read_capture(args.dataset)
    params = ReconParams(method=args.method, uv_size=args.uv_size, filter=not args.no_filter,
                         prototypes_only=args.prototypes_only, stereo_frames=args.stereo_frames,
                         stereo_views=args.stereo_views,
                         stereo_prior_rbf=args.stereo_prior_rbf)
    doc = reconstruct(capture, params, args.out)
    bad = [(e, d) for e, x in doc["expressions"].items() for d in x["degradations"]]
    for e, d in bad:
        print(f"facedetail reconstruct: warning: {e}: {d}", file=sys.stderr)
    print(f"wrote {args.out} ({len(doc['expressions'])} expressions, method {args.method}, "
          f"{doc['timings']['total_s']:.1f} s)")
    return 0
