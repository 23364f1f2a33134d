"""The skin's fine albedo from the neutral, divided out of an expression's image before its
shading solve (a ratio image; not in the thesis, whose Eq. (1)-(2) takes every intensity change
for shading; issue #15 of the project).

A freckle or a blemish darkens the image as a crease would, so a shape-from-shading step reads
it as relief, in the neutral and in the expression alike; the NDM's subtraction cancels it only
where the two estimates are aligned to the pixel. Here the neutral's center image is mapped into
UV space through its coarse head and divided by the coarse head's shading n·L there: what is
left is albedo times the detail the coarse head lacks. Its *fine* part — the ratio to its own
low-pass over ``sigma_mm`` on the surface (wider than a freckle) — is the skin's texture (the neutral has no wrinkles to mistake
for it; any relief of its own it does have is treated as texture, and so is cancelled, like the
NDM's subtraction would). An expression's image is divided by that fine albedo, looked up
through the expression's own coarse head, so its shading solve sees the wrinkles' shading on a
skin without freckles. The low frequencies stay the shading solve's own business.
"""

from __future__ import annotations

import cv2
import numpy as np

from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.surface_maps import sample_view_into_uv, uv_attribute, uv_texel_grid

#: UV side of the fine albedo: finer than the NDM's 512², so a 1 mm freckle keeps ~2 texels
ALBEDO_UV_SIZE = 1024
MIN_SHADING = 0.15          # n·L below this (grazing light) gives no albedo estimate


def mm_per_texel(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, size: int) -> float:
    """The median length (mm) of one texel of a (size, size) UV map on the mesh's surface."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    d3 = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    duv = np.linalg.norm(uv[e[:, 0]] - uv[e[:, 1]], axis=1) * size
    ok = duv > 1e-9
    return float(np.median(d3[ok] / duv[ok]))


def fine_albedo(image: np.ndarray, view, cam, vertices: np.ndarray, faces: np.ndarray,
                uv: np.ndarray, light, *, size: int = ALBEDO_UV_SIZE,
                sigma_mm: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """The neutral's fine albedo in UV space.

    image : (H, W, 3) linear center image; view : its coarse head's ViewMaps in ``cam``;
    vertices (V, 3), faces, uv (V, 2) : that head; light : the capture's Light. Returns
    ((size, size, 3) float32 ratio of the albedo to its low-pass over ``sigma_mm`` on the
    surface (1 = no texture), (size, size) bool where it is known)."""
    sigma_texels = sigma_mm / mm_per_texel(vertices, faces, uv, size)
    grid = uv_texel_grid(uv, faces, size)
    pos, pmask = uv_attribute(vertices, faces, grid)
    nrm, _ = uv_attribute(vertex_normals(vertices, faces), faces, grid)
    tex, ok = sample_view_into_uv(image, view.mask, cam, view, pos, pmask)
    n = nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-12)
    L = light.direction_to_light(pos.reshape(-1, 3)).reshape(pos.shape)
    shade = np.einsum("ijc,ijc->ij", n, L)
    ok &= shade > MIN_SHADING
    rho = np.where(ok[..., None], tex / np.maximum(shade, MIN_SHADING)[..., None], 0.0)
    w = ok.astype(np.float32)
    low = cv2.GaussianBlur(rho.astype(np.float32), (0, 0), sigma_texels)
    den = cv2.GaussianBlur(w, (0, 0), sigma_texels)[..., None]
    low = low / np.maximum(den, 1e-6)
    ok &= (den[..., 0] > 0.5) & np.all(low > 1e-4, axis=-1)
    fine = np.where(ok[..., None], rho / np.maximum(low, 1e-4), 1.0)
    return np.clip(fine, 0.2, 5.0).astype(np.float32), ok


def divide_fine_albedo(image: np.ndarray, view, fine: np.ndarray, known: np.ndarray) -> np.ndarray:
    """(H, W, 3) the image divided by the fine albedo (fine_albedo) at each pixel's UV on the
    expression's coarse head (``view``); unchanged where it is not known."""
    T = fine.shape[0]
    mx = (view.uv[..., 0] * T - 0.5).astype(np.float32)
    my = (view.uv[..., 1] * T - 0.5).astype(np.float32)
    f = cv2.remap(fine, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                  borderValue=(1.0, 1.0, 1.0))
    k = cv2.remap(known.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0.999
    use = view.mask & k
    return np.where(use[..., None], image / np.maximum(f, 1e-3), image).astype(np.float32)
