"""World-space UV normal maps -> the tangent-space texels of Mitsuba's ``normalmap`` BSDF.

The ``normalmap`` BSDF reads a texel (x, y, z) = 2 · value − 1 in the mesh's shading frame
(DESIGN.md §7): n the interpolated vertex normal, s the UV tangent dp/du made orthogonal to n,
t = n × s. For a triangle with edges dp1 = p1 − p0, dp2 = p2 − p0 and UV edges duv1, duv2:

    dp/du = (duv2.v · dp1 − duv1.v · dp2) / (duv1.u · duv2.v − duv1.v · duv2.u)

so a world normal w becomes (w·s, w·t, w·n), stored as (· + 1) / 2.
"""

from __future__ import annotations

import numpy as np

from facedetail.formats.mesh_io import TriMesh
from facedetail.geometry.tangent_space import encode_tangent_normals, world_to_tangent_normal_map

FLAT = np.array([0.5, 0.5, 1.0], np.float32)


def world_to_tangent(world_normals: np.ndarray, mask: np.ndarray, vertices: np.ndarray,
                     faces: np.ndarray, uv: np.ndarray, normals: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Encode a world-space UV normal map for ``normalmap`` on this mesh.

    world_normals : (T, T, 3) unit world normals in UV space (row 0 is v = 0); mask : (T, T)
    bool, texels that hold a normal; vertices (V, 3), faces (F, 3), uv (V, 2), normals (V, 3):
    the mesh the map will be rendered on (its vertex normals as given to the renderer).
    Returns the encoded map (T, T, 3) float32 in [0, 1] (flat (0.5, 0.5, 1) where invalid) and
    the valid mask (T, T) bool. The frame change is the method's own
    (facedetail.geometry.tangent_space), so truth and reconstruction encode maps the same way.
    """
    size = world_normals.shape[0]
    if world_normals.shape != (size, size, 3) or mask.shape != (size, size):
        raise ValueError(f"world_to_tangent: expected a square (T, T, 3) map and (T, T) mask, "
                         f"got {world_normals.shape} and {mask.shape}")
    mesh = TriMesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64),
                   np.asarray(uv, np.float64))
    local, valid = world_to_tangent_normal_map(world_normals, mesh, np.asarray(mask, bool),
                                               vertex_normals=np.asarray(normals, np.float64),
                                               return_mask=True)
    local = local / np.maximum(np.linalg.norm(local, axis=-1, keepdims=True), 1e-12)
    enc = np.where(valid[..., None], encode_tangent_normals(local, np.float32), FLAT)
    return enc.astype(np.float32), valid
