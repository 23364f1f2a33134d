"""Maps of a mesh's surface: into a camera's image, and into the shared UV space.

UV maps have row 0 at v = 0 (Mitsuba's bitmap convention, docs/design.md §7): texel (i, j) has its
centre at u = (j + 0.5) / T, v = (i + 0.5) / T. All heads share one UV layout, so a UV map of the
method's deformed generic head lines up texel by texel with the truth's.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from facedetail.formats.mesh_io import vertex_normals
from facedetail.geometry.cameras import Camera
from facedetail.geometry.raster import interpolate, rasterize, uv_to_pixels
from facedetail.geometry.vectors import unit


@dataclass
class ViewMaps:
    """A mesh seen by a camera. position (H, W, 3) float64 mm world, normal (H, W, 3) float64
    world unit (interpolated vertex normals), uv (H, W, 2), depth (H, W) z mm, mask (H, W) bool."""

    position: np.ndarray
    normal: np.ndarray
    uv: np.ndarray
    depth: np.ndarray
    mask: np.ndarray


def view_maps(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, cam: Camera) -> ViewMaps:
    """Rasterise a mesh (V, 3) mm with UVs (V, 2) into ``cam``: per-pixel surface attributes."""
    face_id, bary = rasterize(cam.project(vertices), cam.depth(vertices), faces, cam.width,
                              cam.height, perspective=True)
    attrs = np.hstack([vertices, vertex_normals(vertices, faces), uv])
    img, mask = interpolate(face_id, bary, faces, attrs)
    img = np.asarray(img, np.float64)
    n = img[..., 3:6]
    n = unit(n)
    pos = img[..., :3]
    depth = np.where(mask, (pos @ cam.R_w2c[2]) + cam.t_w2c_mm[2], 0.0)
    return ViewMaps(pos, n, img[..., 6:8], depth, mask)


def uv_texel_grid(uv: np.ndarray, faces: np.ndarray, size: int):
    """Rasterise the UV layout itself: (face_id (T, T) int32, bary (T, T, 3)) of every texel."""
    return rasterize(uv_to_pixels(uv, size), np.zeros(len(uv)), faces, size, size)


def uv_attribute(attr: np.ndarray, faces: np.ndarray, grid) -> tuple[np.ndarray, np.ndarray]:
    """A per-vertex attribute (V, C) (positions, normals, ...) at every texel of the UV grid:
    ((T, T, C) float64, mask (T, T) bool)."""
    face_id, bary = grid
    out, mask = interpolate(face_id, bary, faces, np.asarray(attr, np.float64))
    return np.asarray(out, np.float64), mask


def sample_view_into_uv(image: np.ndarray, valid: np.ndarray, cam: Camera, view: ViewMaps,
                        texel_pos: np.ndarray, texel_mask: np.ndarray, *,
                        depth_tolerance_mm: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Resample a per-pixel layer of ``cam``'s image into UV space through the mesh.

    image : (H, W, C) float32; valid : (H, W) bool; texel_pos : (T, T, 3) positions of the texels
    on the same mesh that ``view`` rasterised. A texel is valid where it is visible (its depth
    matches the z-buffer) and every pixel the bilinear lookup touches is valid.
    Returns ((T, T, C) float32, (T, T) bool).
    """
    T = texel_pos.shape[0]
    flat = texel_pos.reshape(-1, 3)
    pix = cam.project(flat).astype(np.float32)
    z = cam.depth(flat)
    mx = pix[:, 0].reshape(T, T)
    my = pix[:, 1].reshape(T, T)
    out = cv2.remap(np.ascontiguousarray(image, np.float32), mx, my, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if out.ndim == 2:
        out = out[..., None]
    ok = cv2.remap(valid.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                   borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0.999
    zbuf = cv2.remap(view.depth.astype(np.float32), mx, my, cv2.INTER_NEAREST,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    visible = np.abs(zbuf - z.reshape(T, T)) < depth_tolerance_mm
    return out.astype(np.float32), texel_mask & ok & visible
