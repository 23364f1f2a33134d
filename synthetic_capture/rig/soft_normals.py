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
from scipy.sparse.linalg import LinearOperator, cg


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


class NormalSoftener:
    """Built once per mesh topology (from its neutral shape); ``soften`` per expression.

    vertices : (V, 3) mm; faces : (F, 3); scatter_mm : ℓ; weight : w in [0, 1].
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, scatter_mm: float,
                 weight: float):
        lap, area = cotangent_laplacian(vertices, faces)
        self.area = np.maximum(area, 1e-12)
        self.A = (sp.diags(self.area) + scatter_mm ** 2 * lap).tocsr()
        inv_diag = 1.0 / self.A.diagonal()
        self._precond = LinearOperator(self.A.shape, matvec=lambda x: inv_diag * x)
        self.weight = float(weight)

    def blur(self, normals: np.ndarray) -> np.ndarray:
        """n_soft, the resolvent-blurred (not renormalised) normal field, (V, 3) float64."""
        out = np.empty_like(np.asarray(normals, np.float64))
        for c in range(3):
            rhs = self.area * normals[:, c]
            x, info = cg(self.A, rhs, x0=normals[:, c].astype(np.float64), rtol=1e-10,
                         atol=0.0, maxiter=2000, M=self._precond)
            if info != 0:
                raise RuntimeError(f"NormalSoftener: conjugate gradients did not converge ({info})")
            out[:, c] = x
        return out

    def soften(self, normals: np.ndarray) -> np.ndarray:
        """Unit shading normals normalize((1 − w) n + w n_soft), (V, 3) float64."""
        n = np.asarray(normals, np.float64)
        mixed = (1.0 - self.weight) * n + self.weight * self.blur(n)
        return mixed / np.maximum(np.linalg.norm(mixed, axis=1, keepdims=True), 1e-12)
