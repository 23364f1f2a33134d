"""Builds small valid captures on disk for the format tests (no rendering: flat images)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from facedetail.formats.capture_format import (
    VIEWS,
    Capture,
    Light,
    MarkerLayout,
    frame_files,
    mark_complete,
    write_capture,
)
from facedetail.formats.exr import write_exr
from facedetail.formats.images import write_png
from facedetail.formats.mesh_io import TriMesh, write_ply
from facedetail.geometry.cameras import look_at

W, H = 32, 24


def make_capture(root: Path, expressions=("neutral", "smile")) -> Capture:
    root = Path(root)
    cams = {v: look_at([x, 0, 600], [0, 0, 0], fov_x_deg=25, width=W, height=H)
            for v, x in zip(VIEWS, (-200.0, 0.0, 200.0))}
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=90.0)
    uv = (sphere.vertices[:, :2] / 180.0 + 0.5)
    write_ply(root / "generic_head.ply", TriMesh(sphere.vertices, sphere.faces, uv))
    light = Light("projector", np.array([150.0, 200.0, 600.0]),
                  np.array([-150.0, -200.0, -600.0]) / np.linalg.norm([150, 200, 600]), 40.0, 1.0)
    markers = MarkerLayout(("a", "b", "c", "d", "e"), np.arange(5), np.array([0.02, 0.05, 0.6]), 3.5)
    cap = Capture(root, cams, light, 0.02, list(expressions), expressions[0], markers,
                  frame_files(expressions))
    rng = np.random.default_rng(0)
    for e in expressions:
        for v in VIEWS:
            img = rng.random((H, W, 3)).astype(np.float32)
            write_exr(cap.frame_path(e, v, "exr"), img)
            write_png(cap.frame_path(e, v, "png"), (img * 255).astype(np.uint8))
    write_capture(cap)
    mark_complete(root)
    return cap
