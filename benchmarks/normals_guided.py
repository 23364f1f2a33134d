"""Speed of the "coarse_guided" solver (multigrid-preconditioned CG) against Jacobi-preconditioned
CG, the solver it replaced, on the same Gauss-Newton problem.

The scene, built here: a Lambertian sphere on ~30% of a SIZE² image, with grooves and bumps,
a non-uniform albedo and sensor noise under a directional light; the coarse normals are the
smooth sphere's. Prints the seconds of each, the angles between their normals over the valid
pixels (median, 99th percentile) and each one's median error against the true normals.

    python benchmarks/normals_guided.py [--size 1024] [--repeat 2]
"""

from __future__ import annotations

import argparse
import time
from unittest import mock

import numpy as np

from facedetail.acquisition import normals_guided
from facedetail.acquisition.normals_guided import recover_normals_guided


def _scene(size, seed=0):
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    c, r = (size - 1) / 2, 0.31 * size                  # ~30% of the pixels, like a face
    x, y = xx - c, yy - c
    disc = x ** 2 + y ** 2 < (r - 1) ** 2
    h = np.sqrt(np.maximum(r ** 2 - x ** 2 - y ** 2, 1e-9))
    zx, zy = x / h, y / h
    s = x * np.cos(0.35) + y * np.sin(0.35)             # grooves across s, 2.5 px wide
    d = s - np.round(s / 12.0) * 12.0
    g = 1.5 * d / 2.5 ** 2 * np.exp(-d ** 2 / (2 * 2.5 ** 2))
    f = 2 * np.pi / 23.0
    gx = g * np.cos(0.35) + 0.6 * f * np.cos(f * x) * np.sin(f * y)
    gy = g * np.sin(0.35) + 0.6 * f * np.sin(f * x) * np.cos(f * y)

    def normals(ax, ay):
        n = np.stack([ax, ay, -np.ones_like(ax)], axis=2)
        return n / np.linalg.norm(n, axis=2, keepdims=True)

    L = np.array([0.35, -0.3, -0.89])
    L /= np.linalg.norm(L)
    n_true = normals(zx + gx, zy + gy)
    albedo = 0.6 + 0.25 * np.sin(x / 17 + 0.3) * np.cos(y / 23)
    noise = np.random.default_rng(seed).normal(0.0, 0.005, disc.shape)
    img = np.repeat((albedo * np.maximum(n_true @ L, 0) + noise)[..., None], 3, axis=2)
    return img.astype(np.float32), L, disc, normals(zx, zy).astype(np.float32), n_true


def _angle_deg(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _jacobi(self, A):
    inv_diag = 1.0 / A.diagonal()
    return lambda r: inv_diag * r


def _best(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    img, L, disc, n_coarse, n_true = _scene(args.size)

    def run():
        return recover_normals_guided(img, L, disc, n_coarse, solver="sfs")

    t_mg, (n_mg, valid) = _best(run, args.repeat)
    with mock.patch.object(normals_guided._Multigrid, "preconditioner", _jacobi):
        t_jac, (n_jac, _) = _best(run, args.repeat)
    a = _angle_deg(n_mg, n_jac)[valid]
    print(f"coarse_guided at {args.size}x{args.size}, {disc.sum()} masked pixels, "
          f"best of {args.repeat}")
    print(f"  multigrid-preconditioned CG  {t_mg:7.2f} s   "
          f"median error {np.median(_angle_deg(n_mg, n_true)[valid]):.3f} deg")
    print(f"  Jacobi-preconditioned CG     {t_jac:7.2f} s   "
          f"median error {np.median(_angle_deg(n_jac, n_true)[valid]):.3f} deg")
    print(f"  speed-up {t_jac / t_mg:.1f}x; angle between the two: median {np.median(a):.4f} deg, "
          f"p99 {np.percentile(a, 99):.4f} deg, max {a.max():.3f} deg")


if __name__ == "__main__":
    main()
