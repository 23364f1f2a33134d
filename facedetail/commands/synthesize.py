"""``facedetail synthesize``: thesis Ch. 4 from a reconstruction and edited feature points."""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from facedetail.errors import InputError

# facedetail.synthesis.composition.COMPOSITIONS, spelled here so that the command line's start
# does not import the synthesis (tests/test_composition.py checks the two agree)
COMPOSITION_CHOICES = ("thesis", "detail_once", "departure")


def register(sub) -> None:
    p = sub.add_parser("synthesize", help="synthesise a novel detailed expression from feature "
                                          "points (thesis Ch. 4)",
                       description="Blend the prototypes of RECON to match edited marker "
                                   "positions (each clamped to the range the prototypes span, "
                                   "4.3.1) and write the synthesised expression to --out. "
                                   "Markers not named in the edit stay where the neutral has them.")
    p.add_argument("dataset", help="dataset folder with capture.json")
    p.add_argument("recon", help="reconstruction folder (facedetail reconstruct)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--markers", help="edit.json: {marker id: [x, y, z] mm}")
    src.add_argument("--sequence", help="motion capture: JSON [{id: [x,y,z]}, ...] per frame, or "
                                        "CSV with columns frame,marker,x,y,z")
    p.add_argument("--temporal", type=float, default=1.0,
                   help="temporal coherence weight for --sequence (0 = frame by frame)")
    p.add_argument("--solver", choices=("daqp", "active_set"), default=None,
                   help="solver of the blend-weight QP (4.1): daqp (the default, a dual active-set "
                        "method in C) or active_set (the project's own, the tested reference)")
    p.add_argument("--composition", choices=COMPOSITION_CHOICES, default="thesis",
                   help="the detail map each prototype adds to a head: thesis (its NDM, Fig. 13; "
                        "the default), detail_once (its NDM less its coarse head's own change "
                        "from the neutral's, so the coarse change is not counted twice) or "
                        "departure (its recovered normals less its own head's; "
                        "facedetail.synthesis.composition)")
    p.add_argument("--strict", action="store_true",
                   help="fail (exit 5) if a blend-weight QP does not converge, instead of writing "
                        "its feasible weights with a warning and a 'degradations' entry")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_run)


def positions_from_json(obj, ids, base, where: str) -> np.ndarray:
    """{marker id: [x, y, z] mm} (parsed JSON) -> (M, 3): ``base`` with the named markers moved.
    An unknown id, or anything but three finite numbers, is an InputError naming ``where``."""
    if not isinstance(obj, dict):
        raise InputError(where, None, "expected an object mapping marker ids to [x, y, z] in mm")
    out = base.copy()
    for k, v in obj.items():
        if k not in ids:
            raise InputError(where, k, f"unknown marker id; expected one of {', '.join(ids)}")
        arr = np.asarray(v, dtype=object)
        if arr.shape != (3,) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                        and np.isfinite(x) for x in arr):
            raise InputError(where, k, f"expected [x, y, z] finite numbers in mm, got {v!r}")
        out[ids.index(k)] = np.asarray(v, np.float64)
    return out


def load_edit(path: str, ids: list[str], base: np.ndarray) -> np.ndarray:
    """edit.json -> (M, 3) target markers."""
    p = Path(path)
    if not p.is_file():
        raise InputError(str(p), None, "file not found (expected edit.json)")
    try:
        obj = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(str(p), None, f"not valid JSON ({exc})") from None
    return positions_from_json(obj, ids, base, str(p))


def load_sequence(path: str, ids: list[str], base: np.ndarray) -> np.ndarray:
    """A marker sequence (JSON list of frames, or CSV frame,marker,x,y,z) -> (F, M, 3)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(str(p), None, "file not found (expected a marker sequence)")
    if p.suffix.lower() == ".csv":
        frames: dict[int, dict] = {}
        with open(p, newline="") as fh:
            rows = csv.DictReader(fh)
            if rows.fieldnames is None or not {"frame", "marker", "x", "y", "z"} <= set(rows.fieldnames):
                raise InputError(str(p), "header", "expected columns frame,marker,x,y,z")
            for n, row in enumerate(rows, start=2):
                try:
                    f = int(row["frame"])
                    xyz = [float(row[c]) for c in "xyz"]
                except ValueError:
                    raise InputError(str(p), f"line {n}", "expected an integer frame and numbers "
                                                          "x, y, z") from None
                frames.setdefault(f, {})[row["marker"]] = xyz
        seq = [frames[k] for k in sorted(frames)]
    else:
        try:
            seq = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(str(p), None, f"not valid JSON ({exc})") from None
        if not isinstance(seq, list):
            raise InputError(str(p), None, "expected a list of frames")
    if not seq:
        raise InputError(str(p), None, "expected at least one frame")
    return np.stack([positions_from_json(f, ids, base, f"{p} frame {i}") for i, f in enumerate(seq)])


def load_inputs(dataset: str, recon_dir: str, composition: str = "thesis"):
    """DATASET and RECON -> (capture, reconstruction, PrototypeSet with the detail maps of
    ``composition``), as every command reads them."""
    from facedetail.formats.capture_format import read_capture
    from facedetail.formats.mesh_io import read_ply
    from facedetail.formats.recon_format import Reconstruction
    from facedetail.synthesis.synthesizer import PrototypeSet

    capture = read_capture(dataset)
    recon = Reconstruction(recon_dir)
    generic = read_ply(capture.root / capture.generic_head)
    protos = PrototypeSet.from_reconstruction(recon, generic, capture.markers.vertex_indices,
                                              composition=composition)
    return capture, recon, protos


def _run(args) -> int:
    from facedetail.formats.synthesis_io import write_sequence, write_synthesis
    from facedetail.synthesis.synthesizer import Synthesizer

    capture, recon, protos = load_inputs(args.dataset, args.recon, args.composition)
    synth = Synthesizer(protos, solver=args.solver, strict=args.strict)
    ids = protos.marker_ids
    t0 = time.perf_counter()
    if args.markers:
        target = load_edit(args.markers, ids, protos.neutral_markers)
        result = synth.synthesize(target)
        write_synthesis(args.out, synth, result, recon, capture, requested=target)
        for c in result.clamping:
            print(f"facedetail synthesize: clamped {c['marker']} by {c['distance_mm']:.2f} mm "
                  "to the prototypes' range")
        _warn(result.degradations)
        print(f"wrote {args.out} ({(time.perf_counter() - t0) * 1e3:.0f} ms)")
    else:
        seq = load_sequence(args.sequence, ids, protos.neutral_markers)
        summary = write_sequence(args.out, synth, seq, recon, capture, temporal=args.temporal)
        _warn(summary["degradations"])
        print(f"wrote {args.out} ({len(seq)} frames)")
    return 0


def _warn(degradations: list) -> None:
    """One warning line (stderr) per QP that did not converge; they are in the output JSON too."""
    for d in degradations:
        where = f"region {d['region']}" if d["stage"] == "blend_weights" else f"marker {d['marker']}"
        if "frame" in d:
            where = f"frame {d['frame']} ({d['pass']}) {where}"
        print(f"facedetail synthesize: warning: {where}: {d['message']} ({d['solver']}, "
              f"{d['iterations']} iterations)", file=sys.stderr)
