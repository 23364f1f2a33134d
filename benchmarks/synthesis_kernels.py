"""Timings of the Chapter 4 kernels, printed (no assertions; the tests check correctness).

- the 4.1 blend-weight QP: the active-set solver beside SciPy's SLSQP on the same problems in
  the same run, at the thesis' size (m = 20 prototypes, d = 3 x the markers of one region);
- the 4.3 RBF deformation per 100k vertices (26 centres), direct and precomputed;
- the 4.2 per-region blend of m prototypes at T^2 (one UV map), and the one-off region masks.

Run: python benchmarks/synthesis_kernels.py [--size 1024] [--repeat 200]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from timing import median_seconds

from facedetail.synthesis.blend_weights import blend_weights_active_set, blend_weights_reference
from facedetail.synthesis.rbf import MeshDeformer, RBFDeformer
from facedetail.synthesis.regions import (
    REGION_MARKERS,
    RegionBlender,
    blend_regions,
    region_weight_maps,
)

# A face-like marker layout in UV (u right, v up) for the region masks.
LAYOUT_UV = {
    "forehead_l": (0.62, 0.85), "forehead_c": (0.50, 0.87), "forehead_r": (0.38, 0.85), "glabella": (0.50, 0.72),
    "brow_inner_l": (0.56, 0.70), "brow_outer_l": (0.68, 0.71), "brow_inner_r": (0.44, 0.70), "brow_outer_r": (0.32, 0.71),
    "eye_outer_l": (0.67, 0.63), "eye_inner_l": (0.56, 0.63), "eye_inner_r": (0.44, 0.63), "eye_outer_r": (0.33, 0.63),
    "cheekbone_l": (0.68, 0.55), "cheekbone_r": (0.32, 0.55), "cheek_l": (0.66, 0.42), "cheek_r": (0.34, 0.42),
    "nose_tip": (0.50, 0.50), "nose_wing_l": (0.55, 0.47), "nose_wing_r": (0.45, 0.47),
    "mouth_corner_l": (0.57, 0.35), "mouth_corner_r": (0.43, 0.35), "lip_upper": (0.50, 0.38), "lip_lower": (0.50, 0.32),
    "chin": (0.50, 0.20), "jaw_l": (0.66, 0.25), "jaw_r": (0.34, 0.25),
}
IDS = tuple(LAYOUT_UV)


def _prototype_markers(rng, m=20):
    """(m, 26, 3) mm: a rest face on a 95 mm sphere plus smooth per-expression offsets (0-8 mm)."""
    u, v = np.array(list(LAYOUT_UV.values())).T
    theta, phi = (u - 0.5) * 2.2, (v - 0.5) * 1.8
    rest = 95.0 * np.column_stack([np.sin(theta) * np.cos(phi), np.sin(phi), np.cos(theta) * np.cos(phi)])
    protos = [rest]
    for _ in range(m - 1):
        centre = rest[rng.integers(len(rest))]
        falloff = np.exp(-np.linalg.norm(rest - centre, axis=1) / 30.0)
        protos.append(rest + falloff[:, None] * rng.normal(scale=4.0, size=3))
    return np.array(protos)


def bench_qp(rng, repeat):
    P = _prototype_markers(rng)
    m = P.shape[0]
    print(f"4.1 blend-weight QP, m = {m} prototypes (median per solve)")
    print(f"  {'region':<11} {'d':>3} {'case':<8} {'active set':>10} {'iters':>5} {'SLSQP 1e-16':>12} {'SLSQP 1e-6':>11}"
          f"   objective mm^2: {'active set':>10} {'SLSQP 1e-16':>11} {'1e-6':>9}")
    edit_cold = edit_warm = 0.0
    for region, names in REGION_MARKERS.items():
        idx = [IDS.index(n) for n in names]
        G = P[:, idx].reshape(m, -1).T  # (d, m): prototype i's region markers stacked
        inside = G @ rng.dirichlet(np.full(m, 0.3))
        outside = inside + rng.normal(scale=2.0, size=G.shape[0])  # an edit beyond the hull
        for case, g in (("inside", inside), ("outside", outside)):
            a = blend_weights_active_set(G, g)
            r = blend_weights_reference(G, g)
            r6 = blend_weights_reference(G, g, ftol=1e-6)
            t_a = median_seconds(lambda: blend_weights_active_set(G, g), repeat, warmup=True)
            t_r = median_seconds(lambda: blend_weights_reference(G, g), max(5, repeat // 20),
                                 warmup=True)
            t_r6 = median_seconds(lambda: blend_weights_reference(G, g, ftol=1e-6),
                                  max(5, repeat // 20), warmup=True)
            print(f"  {region:<11} {G.shape[0]:>3} {case:<8} {t_a * 1e6:>7.0f} us {a.iterations:>5} "
                  f"{t_r * 1e6:>9.0f} us {t_r6 * 1e6:>8.0f} us {'':>17}{a.objective:>10.3e} {r.objective:>11.3e} "
                  f"{r6.objective:>9.3e}")
            if case == "outside":
                edit_cold += t_a
                step = outside + rng.normal(scale=0.3, size=G.shape[0])  # the next drag step
                edit_warm += median_seconds(lambda: blend_weights_active_set(G, step, w0=a.w),
                                            repeat, warmup=True)
    print(f"  one edit, 8 regional QPs: {edit_cold * 1e3:.2f} ms cold, {edit_warm * 1e3:.2f} ms warm-started "
          f"(w0 = the previous drag step's weights)")


def bench_rbf(rng, repeat):
    P = _prototype_markers(rng)
    src = P[0]
    dst = P[5]
    print("4.3 RBF deformation, 26 centres, phi(r) = exp(-r/64)")
    for n in (100_000, 8_000):
        vertices = rng.uniform(-100, 100, (n, 3))
        t_direct = median_seconds(lambda: vertices + RBFDeformer(src, dst - src)(vertices),
                                  max(3, repeat // 20), warmup=True)
        deformer = MeshDeformer(vertices, src)
        t_pre = median_seconds(lambda: deformer(dst), max(3, repeat // 10), warmup=True)
        t_build = median_seconds(lambda: MeshDeformer(vertices, src), 3, warmup=True)
        print(f"  {n:>7} vertices: solve + evaluate {t_direct * 1e3:6.2f} ms; precomputed per edit "
              f"{t_pre * 1e3:6.2f} ms (built once in {t_build * 1e3:.0f} ms)")


def bench_blend(rng, size, repeat):
    m, C = 20, 3
    print(f"4.2 per-region synthesis of one {size}x{size}x{C} float32 UV map from m = {m} prototypes")
    uv = np.array(list(LAYOUT_UV.values()))
    t0 = time.perf_counter()
    weights = region_weight_maps(uv, IDS, size, ramp_width=0.03)
    print(f"  region masks (once per UV layout): {(time.perf_counter() - t0) * 1e3:.0f} ms")
    protos = rng.uniform(0, 1, (m, size, size, C)).astype(np.float32)
    W = np.zeros((8, m))
    for k in range(8):  # sparse QP-like weights: 6 prototypes per region
        pick = rng.choice(m, 6, replace=False)
        W[k, pick] = rng.dirichlet(np.ones(6))
    reps = max(3, repeat // 40)
    dense = np.full((8, m), 1.0 / m)
    # the face only: an ellipse around the markers (the rest of the head's UV layout is not synthesised)
    c = (np.arange(size) + 0.5) / size
    vv, uu = np.meshgrid(c, c, indexing="ij")
    lo, hi = uv.min(axis=0) - 0.05, uv.max(axis=0) + 0.05
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    face = ((uu - mid[0]) / half[0]) ** 2 + ((vv - mid[1]) / half[1]) ** 2 <= 1.0
    for name, wmap in (("whole map", weights), (f"face mask ({face.mean():.0%} of texels)", weights * face)):
        blender = RegionBlender(wmap)
        t_sparse = median_seconds(lambda: blender.blend(protos, W), reps, warmup=True)
        t_dense = median_seconds(lambda: blender.blend(protos, dense), reps, warmup=True)
        print(f"  RegionBlender.blend, {name}: 6 of {m} prototypes per region {t_sparse * 1e3:.1f} ms; "
              f"all {m} {t_dense * 1e3:.1f} ms")
    per_region = rng.uniform(0, 1, (8, size, size, C)).astype(np.float32)
    t_regions = median_seconds(lambda: blend_regions(per_region, weights), reps, warmup=True)
    print(f"  blend_regions of 8 ready region images (whole map): {t_regions * 1e3:.1f} ms")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"cores available: {len(os.sched_getaffinity(0))}; numpy {np.__version__}")
    rng = np.random.default_rng(args.seed)
    bench_qp(rng, args.repeat)
    bench_rbf(rng, args.repeat)
    bench_blend(rng, args.size, args.repeat)


if __name__ == "__main__":
    main()
