"""The per-view truth is tested, not trusted: analytic sphere heads, closed-form answers.

- normals against finite differences of the position layer, and against the sphere's own;
- z-depth against ray-sphere intersections through the exported camera's pixel centres;
- uv and albedo against the sphere's parameterisation and a bilinear texture lookup;
- region labels against the 3D distance to the marker centres; coverage against the area of
  the sphere's silhouette;
- (at 1024²) the true 3D markers projected with the exported calibration against the painted
  markers' centroids in the images, and a left/right triangulation (OpenCV) against the truth.
"""

import cv2
import numpy as np
import pytest

from facedetail.formats.mesh_io import vertex_normals
from synthetic_capture.rig.analytic import MARKER_BLUE, SKIN, SphereHead
from synthetic_capture.rig.config import load_config
from synthetic_capture.rig.render import render_expression
from synthetic_capture.rig.scene import MeshScene

VIEWS = ("left", "center", "right")


@pytest.fixture(scope="module")
def tiny_views():
    head = SphereHead(0, "tiny", segments=(128, 64))  # n_u, n_v used below
    cfg = load_config("tiny")  # 4 spp
    cams = cfg.cameras_cv()
    geom = head.geometry({"inner_brow_raiser": 1.0})
    n = vertex_normals(geom.detailed, head.faces)
    sc = MeshScene(cams, head.faces, head.uv, geom.detailed, n, head.albedo(), cfg.light,
                   ambient=0.02, spp=cfg.render.spp)
    out = dict(render_expression(sc, geom.detailed, n, None, VIEWS,
                                 {v: i for i, v in enumerate(VIEWS)}, head.labels))
    return head, cams, out


def _sphere_hits(cam, radius, pixels):
    """Ray-sphere (centre 0) intersections through ``pixels`` (N, 2): points (N, 3), hit (N,)."""
    d = cam.rays(pixels)
    c = cam.centre_mm
    b = d @ c
    disc = b ** 2 - (c @ c - radius ** 2)
    t = -b - np.sqrt(np.maximum(disc, 0))
    return c + t[:, None] * d, disc > 0


@pytest.mark.parametrize("view", VIEWS)
def test_normals_match_finite_differences_of_positions(tiny_views, view):
    _, _, out = tiny_views
    t = out[view].truth
    P, N = t["position"].astype(np.float64), t["normal"].astype(np.float64)
    hit = t["labels"] > 0
    fd = np.cross(P[1:-1, 2:] - P[1:-1, :-2], P[2:, 1:-1] - P[:-2, 1:-1])
    fd /= np.maximum(np.linalg.norm(fd, axis=-1, keepdims=True), 1e-30)
    core = (hit[1:-1, 1:-1] & hit[2:, 1:-1] & hit[:-2, 1:-1] & hit[1:-1, 2:] & hit[1:-1, :-2]
            & (t["coverage"][1:-1, 1:-1] == 1))
    # image x right, y down: (dP/dx) × (dP/dy) points away from the camera; flip it
    ang = np.degrees(np.arccos(np.clip(-(fd * N[1:-1, 1:-1]).sum(-1), -1, 1)))[core]
    assert core.sum() > 1000
    assert np.median(ang) < 1.0, f"median {np.median(ang):.3f}°"
    assert np.abs(np.linalg.norm(N[hit], axis=-1) - 1).max() < 1e-5


def test_normals_and_depth_match_the_sphere(tiny_views):
    head, cams, out = tiny_views
    cam = cams["center"]
    t = out["center"].truth
    hit = t["labels"] > 0
    rows, cols = np.nonzero(hit)
    X, ok = _sphere_hits(cam, head.radius, np.stack([cols, rows], 1).astype(np.float64))
    facing = -(cam.rays(np.stack([cols, rows], 1).astype(np.float64)) * (X / head.radius)).sum(1)
    sel = ok & (facing > 0.5) & (X[:, 1] < 0.2 * head.radius)  # below the wrinkled forehead
    depth_true = cam.depth(X[sel])
    err = np.abs(t["depth"][rows[sel], cols[sel]] - depth_true)
    # the mesh is an inscribed polyhedron: its quads sit up to R(1 − cos(Δφ/2) cos(Δλ/2)) inside
    # the sphere, which along a ray that meets the surface at cos = facing is that much / facing
    n_u, n_v = 128, 64
    sag = head.radius * (1 - np.cos(np.pi / n_u) * np.cos(np.pi / (2 * n_v)))
    bound = sag / facing[sel] * (cam.depth(X[sel]) / np.linalg.norm(X[sel] - cam.centre_mm, axis=1))
    assert sel.sum() > 1000 and np.all(err <= bound + 0.005), \
        f"depth error {err.max():.4f} mm, worst excess {np.max(err - bound):.4f} mm"
    # depth is z, not the ray distance: they differ off-axis by far more than the error
    dist = np.linalg.norm(t["position"][rows[sel], cols[sel]] - cam.centre_mm, axis=1)
    assert np.abs(dist - depth_true).max() > 1.0
    n_sphere = X[sel] / head.radius
    ang = np.degrees(np.arccos(np.clip((t["normal"][rows[sel], cols[sel]] * n_sphere).sum(1),
                                       -1, 1)))
    assert np.median(ang) < 0.5


def test_uv_albedo_and_labels(tiny_views):
    head, _, out = tiny_views
    t = out["left"].truth
    hit = t["labels"] > 0
    P = t["position"][hit].astype(np.float64)
    r = np.linalg.norm(P, axis=1)
    u = 0.5 + np.arctan2(P[:, 0], P[:, 2]) / (2 * np.pi)
    v = 0.5 + np.arcsin(P[:, 1] / r) / np.pi
    uv = t["uv"][hit]
    front = np.abs(P[:, 1]) < 0.7 * head.radius
    assert np.abs(uv[front, 0] - u[front]).max() < 2e-3
    assert np.abs(uv[front, 1] - v[front]).max() < 2e-3
    # albedo: a bilinear lookup (texel centres at (i + 0.5) / T, clamped) of the texture
    tex = head.albedo().astype(np.float64)
    T = tex.shape[0]
    x, y = uv[:, 0] * T - 0.5, uv[:, 1] * T - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    c = lambda a: np.clip(a, 0, T - 1)  # noqa: E731
    want = ((1 - fx) * (1 - fy) * tex[c(y0), c(x0)] + fx * (1 - fy) * tex[c(y0), c(x0 + 1)]
            + (1 - fx) * fy * tex[c(y0 + 1), c(x0)] + fx * fy * tex[c(y0 + 1), c(x0 + 1)])
    assert np.abs(t["albedo"][hit] - want).max() < 1e-4
    # labels: marker code where the surface point is within the marker radius of a centre
    centres = head.geometry({"inner_brow_raiser": 1.0}).detailed[head.marker_vertices]
    dist = np.linalg.norm(P[:, None] - centres[None], axis=2).min(1)
    lab = t["labels"][hit]
    rad = 0.5 * head.marker_diameter_mm
    texel_mm = 2 * np.pi * head.radius / T
    assert np.all(lab[dist < rad - texel_mm] == 5)
    assert np.all(lab[dist > rad + texel_mm] != 5)
    assert (lab == 5).sum() > 10
    assert np.all(t["labels"][~hit] == 0) and np.all(t["normal"][~hit] == 0)


def test_coverage_is_the_silhouette_area(tiny_views):
    head, cams, out = tiny_views
    cam = cams["right"]
    k = 8  # k × k sub-pixel rays per pixel
    o = (np.arange(k) + 0.5) / k - 0.5
    gx = (np.arange(cam.width)[:, None] + o).ravel()
    gy = (np.arange(cam.height)[:, None] + o).ravel()
    xx, yy = np.meshgrid(gx, gy)
    _, ok = _sphere_hits(cam, head.radius, np.stack([xx.ravel(), yy.ravel()], 1))
    area = ok.sum() / k ** 2
    got = out["right"].truth["coverage"].sum()
    assert abs(got / area - 1) < 0.005, f"coverage {got:.1f} px² vs silhouette {area:.1f} px²"
    cov = out["right"].truth["coverage"]
    assert ((cov > 0) & (cov < 1)).sum() > 50  # fractional at the edge, not a binary mask


def test_markers_project_onto_painted_centroids_and_triangulate():
    """At 1024²: painted markers' centroids vs the true 3D markers projected with the exported
    calibration (< 0.25 px), and their left/right triangulation vs the truth (< 0.1 mm)."""
    head = SphereHead(0, "tiny", segments=(512, 256), texture_size=2048)
    cfg = load_config("default")
    cams = {v: c for v, c in cfg.cameras_cv().items() if v != "center"}
    n = vertex_normals(head.neutral_vertices, head.faces)
    albedo = head.albedo(disable=("regional", "brow"))
    sc = MeshScene(cams, head.faces, head.uv, head.neutral_vertices, n, albedo, cfg.light,
                   spp=4)
    X = head.neutral_vertices[head.marker_vertices]
    mix = np.stack([SKIN, MARKER_BLUE - SKIN], 1)  # radiance = a·skin + b·(marker − skin)
    centroids = {}
    for view, cam in cams.items():
        rgb, _ = sc.render_rgb(view, seed=1)
        coef = np.linalg.lstsq(mix, rgb.reshape(-1, 3).T.astype(np.float64), rcond=None)[0]
        shade = coef[0].reshape(rgb.shape[:2])
        ink = np.where(shade > 1e-4, np.clip(coef[1].reshape(shade.shape) / np.maximum(
            shade, 1e-4), 0, 1), 0)  # marker fraction, independent of shading
        px = cam.project(X)
        radius = 0.5 * head.marker_diameter_mm * cam.K[0, 0] / cam.depth(X)
        got = []
        for (x, y), r in zip(px, radius):
            R = int(np.ceil(2 * r)) + 2
            xs, ys = np.arange(int(x) - R, int(x) + R + 1), np.arange(int(y) - R, int(y) + R + 1)
            w = ink[ys[:, None], xs[None, :]]
            got.append(((w * xs[None]).sum() / w.sum(), (w * ys[:, None]).sum() / w.sum()))
        centroids[view] = np.array(got)
        err = np.linalg.norm(centroids[view] - px, axis=1)
        assert err.max() < 0.25, f"{view}: marker centroid vs projection {err.max():.3f} px"
    Xh = cv2.triangulatePoints(cams["left"].P, cams["right"].P, centroids["left"].T,
                               centroids["right"].T)
    err_mm = np.linalg.norm((Xh[:3] / Xh[3]).T - X, axis=1)
    assert err_mm.max() < 0.1, f"triangulated markers {err_mm.max():.4f} mm from the truth"
