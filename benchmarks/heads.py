"""Time to generate the default head with all its expressions (target: under 30 s on 2 cores).

    python benchmarks/heads.py [--resolution default] [--seed 0] [--edges] [--no-cache]

Prints the time of each stage: the mesh layout (computed once per code version and resolution
and then read from the on-disk cache, see synthetic_capture/head/cache.py; --no-cache computes
it), the head (identity, neutral mesh), the albedo layers and labels, the UV lookup, and every
expression of the preset with its UV maps (normal maps and height map), then the totals; first
the vertex count of each part of the head (the face region, the ears, the neck, the rest).
--edges also prints the longest edge over the face for the neutral and each prototype (the
scan-density target is 0.5 mm) and checks a few more seeds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="default", choices=("default", "tiny"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--edges", action="store_true", help="also report edge lengths over the face")
    ap.add_argument("--no-cache", action="store_true", help="compute the mesh layout, do not read it")
    ap.add_argument("--workers", type=int, default=2, help="expressions computed at a time (default 2)")
    args = ap.parse_args()
    if args.no_cache:
        import os
        os.environ["FACEDETAIL_CACHE"] = "off"

    from synthetic_capture.head import PRESETS, make_head
    from synthetic_capture.head.head import _texels
    from synthetic_capture.head.layout import build_layout

    preset = PRESETS[args.resolution]
    times, cpu = {}, {}
    t0, c0 = time.perf_counter(), time.process_time()
    clock = {"cpu": c0}

    def lap(name, t):
        times[name] = time.perf_counter() - t
        c = time.process_time()
        cpu[name] = c - clock["cpu"]
        clock["cpu"] = c
        return time.perf_counter()

    t = time.perf_counter()
    build_layout(args.resolution)
    build_layout("generic")
    t = lap("layout (mesh in UV: " + ("computed" if args.no_cache else "cache or computed") + ")", t)
    head = make_head(args.seed, args.resolution)
    t = lap("head (identity, neutral)", t)
    head.albedo(), head.labels
    t = lap("albedo layers and labels", t)
    _texels(args.resolution)
    t = lap("texel lookup (once per process)", t)
    head.generic_head()
    t = lap("generic head", t)
    per = []
    longest = {}
    for group in ("expressions", "held_out"):
        t_group = te = time.perf_counter()
        for name, g in head.geometries(getattr(preset, group), workers=args.workers):
            per.append(time.perf_counter() - te)
            if args.edges and group == "expressions":
                longest[name] = _longest_face_edge(head, g.smooth)
            del g
            te = time.perf_counter()
        name = f"{len(getattr(preset, group))} {group.replace('_', '-')} with UV maps ({args.workers} at a time)"
        lap(name, t_group)
    total = time.perf_counter() - t0
    total_cpu = time.process_time() - c0
    V, F = len(head.uv), len(head.faces)
    print(f"head seed {args.seed}, resolution {args.resolution}: {V} vertices, {F} faces, "
          f"texture {head.texture_size}^2")
    print("  vertices by part: " + ", ".join(f"{k} {n}" for k, n in _vertices_by_part(head).items()))
    print(f"  {'stage':50s} {'wall':>8s} {'cpu':>8s}")
    for k, v in times.items():
        print(f"  {k:50s} {v:7.2f}s {cpu[k]:7.2f}s")
    print(f"  per expression (wall, {args.workers} at a time): median {np.median(per):.2f} s, "
          f"max {np.max(per):.2f} s")
    print(f"  {'total':50s} {total:7.2f}s {total_cpu:7.2f}s   (target < 30 s on 2 cores)")
    try:
        import os
        print(f"  load average during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    except OSError:
        pass
    if args.edges:
        print("longest edge over the face, wrinkle-free mesh (mm):")
        for k, v in longest.items():
            print(f"  {k:28s} {v:.3f}")
        for s in (2, 3, 4, 5):
            h = make_head(s, args.resolution)
            print(f"  seed {s} neutral             {_longest_face_edge(h, h.neutral_vertices):.3f}")


def _vertices_by_part(head) -> dict:
    """Vertex counts of the face region, the ears, the neck (below the jaw) and the rest."""
    from synthetic_capture.head import anatomy, coords
    from synthetic_capture.head.layout import FACE_Y
    mx, my = coords.u_to_x(head.uv[:, 0]), coords.v_to_y(head.uv[:, 1])
    face = head.face_vertex_mask
    ears = ~face & (anatomy.ear_rho(mx, my, anatomy.EAR_MAX_SIZE) < anatomy.EAR_REACH)
    neck = ~face & ~ears & (my < FACE_Y[0])
    return {"face": int(face.sum()), "ears": int(ears.sum()), "neck": int(neck.sum()),
            "rest": int((~face & ~ears & ~neck).sum())}


def _longest_face_edge(head, P: np.ndarray) -> float:
    f = head.faces[head.face_vertex_mask[head.faces].all(axis=1)]
    e = np.concatenate([P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 1]], P[f[:, 0]] - P[f[:, 2]]])
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", e, e))))


if __name__ == "__main__":
    main()
