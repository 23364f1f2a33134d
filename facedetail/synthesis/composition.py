"""How a map of normal differences goes back on a head: the detailed normals of thesis Fig. 13.

A detailed expression is its coarse head's normals plus a detail map, renormalised
(:func:`detailed_normals_uv`). Which map is added is the *composition*, one of
:data:`COMPOSITIONS`:

- ``thesis`` (the baseline, Fig. 13): the NDM as recovered, ``N_exp − N_neu`` of the recovered
  normal maps (3.3). That difference holds the expression's coarse change of shape as well as its
  wrinkles, and the expression's own coarse head has that change already: added to it, the
  change counts twice, the more so the closer the coarse stage follows the face.
- ``detail_once``: the NDM less the head's own change of normal,
  ``D = NDM(e) − (n_head(e) − n_head(neutral))`` (:func:`detail_once`). On a captured
  expression's own head this is ``normalise(n_head(neutral) + NDM(e))``: the coarse change
  counted once. A synthesis blends the prototypes' ``D`` as the thesis blends their NDMs, so the
  blended detail carries no coarse change that the synthesised head does not make itself.
- ``departure``: each expression's recovered normal map less its own coarse head's normals,
  ``R = N(e) − n_head(e)`` (:func:`departure`), where its NDM is valid. On a captured
  expression's own head this is the recovered normal map ``N(e)`` itself. It is ``detail_once``
  plus the neutral's own departure from its head, ``N(neutral) − n_head(neutral)``: what the
  neutral's head lacks (its fine detail, and its shading solve's error) is added to every
  expression, where the NDM's compositions add nothing.

Each is a map added to the head's normals, so every consumer (synthesis, the editor, the
relighting) adds it in the same way; only the prototypes' maps differ (:func:`detail_maps`).
"""

from __future__ import annotations

import numpy as np

from facedetail.errors import InputError
from facedetail.formats.mesh_io import TriMesh, vertex_normals
from facedetail.geometry.surface_maps import uv_attribute, uv_texel_grid

THESIS = "thesis"
DETAIL_ONCE = "detail_once"
DEPARTURE = "departure"
COMPOSITIONS = (THESIS, DETAIL_ONCE, DEPARTURE)


def check_composition(name: str, field: str = "composition") -> str:
    """``name`` if it is one of :data:`COMPOSITIONS`, else an InputError naming ``field``."""
    if name not in COMPOSITIONS:
        raise InputError(None, field, f"expected one of {', '.join(COMPOSITIONS)}, got {name!r}")
    return name


class HeadNormalsUV:
    """The vertex normals of heads in the generic layout, interpolated into UV at size T; the
    texel grid rasterised once. ``__call__(vertices (V, 3))`` -> ((T, T, 3) float64, (T, T)
    bool)."""

    def __init__(self, generic: TriMesh, size: int):
        self.faces = generic.faces
        self.grid = uv_texel_grid(generic.uv, generic.faces, size)

    def __call__(self, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return uv_attribute(vertex_normals(vertices, self.faces), self.faces, self.grid)


def detail_once(ndm: np.ndarray, valid: np.ndarray, head_uv: np.ndarray,
                neutral_head_uv: np.ndarray) -> np.ndarray:
    """``D = NDM − (n_head(e) − n_head(neutral))`` where the NDM is valid, 0 elsewhere.

    ndm (T, T, 3); valid (T, T) bool; head_uv, neutral_head_uv (T, T, 3): the expression's and
    the neutral's coarse-head normals in UV (:class:`HeadNormalsUV`). Returns (T, T, 3) float32.
    """
    d = ndm - (head_uv - neutral_head_uv)
    return np.where(valid[..., None], d, 0.0).astype(np.float32)


def departure(normal: np.ndarray, valid: np.ndarray, head_uv: np.ndarray) -> np.ndarray:
    """``R = N − n_head`` where ``valid``, 0 elsewhere: normal (T, T, 3) the recovered normal map
    in UV, valid (T, T) bool (the NDM's texels), head_uv (T, T, 3) the coarse head's normals
    (:class:`HeadNormalsUV`). Returns (T, T, 3) float32."""
    return np.where(valid[..., None], normal - head_uv, 0.0).astype(np.float32)


def detailed_normals_uv(vertices: np.ndarray, generic: TriMesh, ndm_uv: np.ndarray,
                        valid: np.ndarray, raster: HeadNormalsUV | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The detailed normals of a head in UV space: normalise(n_model + map) (thesis Fig. 13),
    the map that of one of :data:`COMPOSITIONS` (an NDM for ``thesis``).

    vertices (V, 3) of the head (generic layout); ndm_uv (T, T, 3); raster: the generic layout's
    rasteriser at T when the caller keeps one. Returns ((T,T,3), (T,T) bool).
    """
    n, mask = (raster or HeadNormalsUV(generic, ndm_uv.shape[0]))(vertices)
    n = n + np.where(valid[..., None], ndm_uv, 0.0)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return n.astype(np.float32), mask


def detail_maps(composition: str, uv_layers: dict, head: np.ndarray, neutral_head: np.ndarray,
                head_uv: HeadNormalsUV) -> np.ndarray:
    """One expression's detail map under ``composition``: uv_layers its reconstruction's UV
    layers (ndm, ndm_valid, normal), head and neutral_head (V, 3) its and the neutral's coarse
    heads, head_uv their normals' rasteriser at the maps' size. Returns (T, T, 3) float32."""
    check_composition(composition)
    ndm, valid = uv_layers["ndm"], uv_layers["ndm_valid"]
    if composition == THESIS:
        return np.where(valid[..., None], ndm, 0.0).astype(np.float32)
    n_head = head_uv(head)[0]
    if composition == DETAIL_ONCE:
        return detail_once(ndm, valid, n_head, head_uv(neutral_head)[0])
    return departure(uv_layers["normal"], valid, n_head)
