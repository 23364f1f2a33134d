"""One expression's views: the rendered radiance and the per-pixel truth of every camera.

Truth layers of a view (all (H, W[, C]) float32, sampled at the pixel centres from one AOV pass
at 1 spp, so index-like values are never averaged across an edge):

- ``normal``   world-space unit shading normal (the mesh's interpolated vertex normal,
               renormalised); 0 where no surface;
- ``position`` world position in mm; 0 where no surface;
- ``depth``    z-depth in mm along the camera's +z (not the ray distance); 0 where no surface;
- ``uv``       texture coordinates; ``albedo`` the linear albedo there;
- ``labels``   region code (head.labels at the nearest texel of ``uv``; 0 = background) as float;
- ``coverage`` the fraction of the RGB render's samples in the pixel that hit the head.
"""

from __future__ import annotations

import numpy as np

from facedetail.geometry.cameras import Camera

from .scene import MeshScene

TRUTH_LAYERS = ("normal", "position", "depth", "uv", "albedo", "labels", "coverage")


class ViewRender:
    """One rendered view. radiance : (H, W, 3) float32 linear; ``truth`` : name -> layer (see
    TRUTH_LAYERS), derived from the raw AOVs on first access (so that a writer thread, not the
    renderer, pays for it)."""

    def __init__(self, radiance, coverage, aov, camera: Camera, labels):
        self.radiance, self._coverage, self._aov = radiance, coverage, aov
        self._camera, self._labels = camera, labels
        self._truth = None

    @property
    def truth(self) -> dict[str, np.ndarray]:
        if self._truth is None:
            self._truth = truth_layers(self._aov, self._coverage, self._camera, self._labels)
            self._aov = None
        return self._truth


def label_lookup(labels: np.ndarray, uv: np.ndarray, hit: np.ndarray) -> np.ndarray:
    """Region codes at ``uv`` by nearest texel. labels : (T, T) uint8 (row 0 is v = 0);
    uv : (H, W, 2); hit : (H, W) bool. Returns (H, W) float32, 0 where not hit."""
    t_rows, t_cols = labels.shape
    col = np.clip(np.floor(uv[..., 0] * t_cols).astype(np.int64), 0, t_cols - 1)
    row = np.clip(np.floor(uv[..., 1] * t_rows).astype(np.int64), 0, t_rows - 1)
    return np.where(hit, labels[row, col], 0).astype(np.float32)


def truth_layers(aov: dict[str, np.ndarray], coverage: np.ndarray, camera: Camera,
                 labels: np.ndarray) -> dict[str, np.ndarray]:
    """Truth layers of one view from its AOV pass (see the module docstring)."""
    n = np.asarray(aov["normal"], np.float32)
    length = np.sqrt(np.einsum("hwc,hwc->hw", n, n))
    hit = length > 0.5
    at_hit = hit[..., None]

    def on_hit(a):                  # the layer where a ray hit, 0 elsewhere (one pass, no copy)
        return np.where(at_hit, np.asarray(a, np.float32), np.float32(0))
    normal = np.divide(n, length[..., None], out=np.zeros_like(n), where=at_hit)
    position, uv, albedo = on_hit(aov["position"]), on_hit(aov["uv"]), on_hit(aov["albedo"])
    depth = position.astype(np.float64) @ camera.R_w2c[2] + camera.t_w2c_mm[2]
    depth[~hit] = 0
    return {"normal": normal, "position": position, "depth": depth.astype(np.float32),
            "uv": uv, "albedo": albedo, "labels": label_lookup(labels, uv, hit),
            "coverage": np.asarray(coverage, np.float32)}


def render_expression(scene: MeshScene, vertices: np.ndarray, normals: np.ndarray,
                      shading_normals: np.ndarray | None, views, seeds: dict[str, int],
                      labels: np.ndarray):
    """Render ``views`` of one expression; yields (view, ViewRender) as each view is done.

    vertices, normals : (V, 3) the surface and its true unit normals; shading_normals : the
    normals the RGB render shades with (``soft`` model) or None for the true ones; seeds : view
    -> Mitsuba sampler seed; labels : (T, T) uint8 region texture.
    """
    views = list(views)
    scene.set_geometry(vertices, normals if shading_normals is None else shading_normals)
    rgb = {}
    for view in views:
        rgb[view] = scene.render_rgb(view, seeds[view])
        if shading_normals is None:  # no normals to swap: finish this view now
            yield view, _finish(scene, view, rgb.pop(view), labels)
    if shading_normals is not None:
        scene.set_normals(normals)
        for view in views:
            yield view, _finish(scene, view, rgb.pop(view), labels)


def _finish(scene: MeshScene, view: str, rgb, labels) -> ViewRender:
    radiance, coverage = rgb
    return ViewRender(radiance, coverage, scene.render_aov(view), scene.cameras[view], labels)
