"""Speed of the acquisition kernels (thesis Ch. 3) on this machine.

Prints megapixels/s of the normal-recovery methods at SIZE² beside a plain numpy copy of the same
input arrays (the memory-bound floor, measured in the same run), and triangles/s of the
rasteriser.

    python benchmarks/acquisition_kernels.py [--size 1024] [--repeat 3] [--triangles 200000]
"""

from __future__ import annotations

import argparse

import numpy as np
from timing import call_seconds

from facedetail.acquisition.normal_methods import NORMAL_METHODS
from facedetail.geometry.raster import rasterize


def _sphere_scene(size):
    """A lit Lambertian sphere with ripples filling most of the image, and its smooth normals."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    c, r = (size - 1) / 2, 0.47 * size
    x, y = xx - c, yy - c
    disc = x ** 2 + y ** 2 < (r - 1) ** 2
    h = np.sqrt(np.maximum(r ** 2 - x ** 2 - y ** 2, 1e-9))
    zx, zy = x / h, y / h
    rip = 0.3 * np.sin(x / 3.0)

    def normals(ax, ay):
        n = np.stack([ax, ay, -np.ones_like(ax)], axis=2)
        return n / np.linalg.norm(n, axis=2, keepdims=True)

    L = np.array([0.35, -0.3, -0.89])
    L /= np.linalg.norm(L)
    n_true, n_coarse = normals(zx + rip, zy), normals(zx, zy)
    img = np.repeat(np.maximum(n_true @ L, 0)[..., None], 3, axis=2).astype(np.float32)
    return img, L, disc, n_coarse.astype(np.float32)


def _grid_mesh(n_tri, size):
    k = int(np.sqrt(n_tri / 2))
    u, v = np.meshgrid(np.linspace(0, size - 1, k + 1), np.linspace(0, size - 1, k + 1))
    xy = np.stack([u.ravel(), v.ravel()], axis=1)
    depth = 500.0 + 50.0 * np.sin(xy[:, 0] / 50.0) * np.cos(xy[:, 1] / 70.0)
    i = (np.arange(k)[:, None] * (k + 1) + np.arange(k)[None, :]).ravel()
    faces = np.concatenate([np.stack([i, i + 1, i + k + 2], 1),
                            np.stack([i, i + k + 2, i + k + 1], 1)])
    return xy, depth, faces


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--triangles", type=int, default=200_000)
    ap.add_argument("--methods", default=",".join(NORMAL_METHODS))
    args = ap.parse_args()
    S = args.size
    img, L, disc, n_coarse = _sphere_scene(S)
    mp = S * S / 1e6
    floor = min(call_seconds(lambda: (img.copy(), disc.copy(), n_coarse.copy()), args.repeat))
    print(f"normal recovery at {S}x{S} ({disc.mean() * 100:.0f}% of pixels in the mask)")
    print(f"  numpy copy of the inputs (floor)  {floor * 1e3:9.1f} ms  {mp / floor:9.1f} MP/s")
    for name in args.methods.split(","):
        fn = NORMAL_METHODS[name]
        rep = 1 if name == "coarse_guided" else args.repeat
        t = min(call_seconds(lambda: fn(img, L, disc, n_coarse), rep))
        print(f"  {name:32s}  {t * 1e3:9.1f} ms  {mp / t:9.2f} MP/s  ({t / floor:.0f}x floor)")
    xy, depth, faces = _grid_mesh(args.triangles, S)
    t = min(call_seconds(lambda: rasterize(xy, depth, faces, S, S), args.repeat))
    print(f"rasterise {len(faces)} triangles into {S}x{S}: {t * 1e3:.1f} ms, "
          f"{len(faces) / t / 1e6:.2f} M triangles/s, {mp / t:.1f} MP/s")
    t = min(call_seconds(lambda: rasterize(xy, depth, faces, S, S, perspective=True), args.repeat))
    print(f"  same with perspective correction: {t * 1e3:.1f} ms, "
          f"{len(faces) / t / 1e6:.2f} M triangles/s")


if __name__ == "__main__":
    main()
