"""Softened shading normals: the ``soft`` skin model's stand-in for subsurface scattering.

Light that enters skin leaves it a little further on, so shading detail finer than the scatter
length ℓ is washed out while the silhouette and the geometry stay sharp. Lambertian irradiance
from one light is linear in the normal (E ∝ n · l while unshadowed), so blurring the normal
field over the surface blurs the irradiance by the same kernel. We blur with the resolvent of
the surface Laplacian,

    (M + ℓ² L) n_soft = M n,

(L the cotangent Laplacian, M the lumped vertex areas), whose kernel in the plane decays like
e^(−r/ℓ), the shape of a diffusion profile, and which attenuates a shading ripple of wavelength
λ by 1 / (1 + (2πℓ/λ)²). The shading normal is then normalize((1 − w) n + w n_soft). The truth
keeps the geometric normals; only the rendered colour sees the softened ones.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray) -> tuple[sp.csr_matrix,
                                                                           np.ndarray]:
    """Cotangent Laplacian L (V, V) (positive semi-definite) and lumped areas (V,) float64."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    n = len(v)
    rows, cols, vals = [], [], []
    area = np.zeros(n)
    p = [v[f[:, k]] for k in range(3)]
    dbl_area = np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0]), axis=1)
    for k in range(3):
        i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]  # edge (i, j) opposite o
        a, b = v[i] - v[o], v[j] - v[o]
        cot = (a * b).sum(1) / np.maximum(dbl_area, 1e-300)
        w = 0.5 * np.clip(cot, -1e3, 1e3)
        rows += [i, j]
        cols += [j, i]
        vals += [-w, -w]
        np.add.at(area, o, dbl_area / 6.0)
    off = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                        shape=(n, n))
    lap = off - sp.diags(np.asarray(off.sum(axis=1)).ravel())
    return lap.tocsr(), area


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    # einsum's own loop, not BLAS: a threaded BLAS spins badly on short vectors under load
    return float(np.einsum("i,i->", a, b))


def conjugate_gradients(A: sp.csr_matrix, b: np.ndarray, x0: np.ndarray, inv_diag: np.ndarray,
                        rtol: float = 1e-10, maxiter: int = 2000) -> np.ndarray:
    """Solve A x = b (A symmetric positive definite) by Jacobi-preconditioned conjugate
    gradients from x0, to ‖b − A x‖ <= rtol ‖b‖. Deterministic. Returns x (N,) float64."""
    x = np.array(x0, np.float64)
    r = b - A @ x
    z = inv_diag * r
    p = z.copy()
    rz = _dot(r, z)
    stop = rtol * np.sqrt(_dot(b, b))
    for _ in range(maxiter):
        if np.sqrt(_dot(r, r)) <= stop:
            return x
        Ap = A @ p
        alpha = rz / _dot(p, Ap)
        x += alpha * p
        r -= alpha * Ap
        z = inv_diag * r
        rz, rz_old = _dot(r, z), rz
        p = z + (rz / rz_old) * p
    raise RuntimeError(f"conjugate gradients did not converge in {maxiter} iterations")


class NormalSoftener:
    """Built once per mesh topology (from its neutral shape); ``soften`` per expression.

    vertices : (V, 3) mm; faces : (F, 3); scatter_mm : ℓ; weight : w in [0, 1].
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, scatter_mm: float,
                 weight: float):
        lap, area = cotangent_laplacian(vertices, faces)
        self.area = np.maximum(area, 1e-12)
        self.A = (sp.diags(self.area) + scatter_mm ** 2 * lap).tocsr()
        self._inv_diag = 1.0 / self.A.diagonal()
        self.weight = float(weight)

    def blur(self, normals: np.ndarray) -> np.ndarray:
        """n_soft, the resolvent-blurred (not renormalised) normal field, (V, 3) float64."""
        n = np.asarray(normals, np.float64)
        return np.stack([conjugate_gradients(self.A, self.area * n[:, c], n[:, c],
                                             self._inv_diag) for c in range(3)], axis=1)

    def soften(self, normals: np.ndarray) -> np.ndarray:
        """Unit shading normals normalize((1 − w) n + w n_soft), (V, 3) float64."""
        n = np.asarray(normals, np.float64)
        mixed = (1.0 - self.weight) * n + self.weight * self.blur(n)
        return mixed / np.maximum(np.linalg.norm(mixed, axis=1, keepdims=True), 1e-12)
