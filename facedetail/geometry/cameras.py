"""Pinhole cameras in OpenCV convention (docs/design.md §3).

A camera maps world points X (mm) to pixels by ``x ~ K (R_w2c X + t_w2c_mm)``: camera x right,
y down, z forward. Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0),
so a continuous film coordinate ``f`` (pixel (0, 0) covering [0, 1)²) is ``f - 0.5``. The
conversion to Mitsuba's camera frame is the rig's (synthetic_capture.rig.camera_convert).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    """A calibrated pinhole camera.

    K : (3, 3) float64 pixels; R_w2c : (3, 3) float64 rotation; t_w2c_mm : (3,) float64;
    width, height : image size in pixels.
    """

    K: np.ndarray
    R_w2c: np.ndarray
    t_w2c_mm: np.ndarray
    width: int
    height: int

    @property
    def P(self) -> np.ndarray:
        """Projection matrix P = K [R | t], (3, 4) float64."""
        return self.K @ np.hstack([self.R_w2c, self.t_w2c_mm[:, None]])

    @property
    def centre_mm(self) -> np.ndarray:
        """Optical centre in world coordinates, (3,) float64: C = -Rᵀ t."""
        return -self.R_w2c.T @ self.t_w2c_mm

    @property
    def forward(self) -> np.ndarray:
        """Unit viewing direction (camera +z) in world coordinates, (3,)."""
        return self.R_w2c[2]

    def to_camera(self, points_mm: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> camera-frame points (N, 3)."""
        return np.asarray(points_mm, np.float64) @ self.R_w2c.T + self.t_w2c_mm

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """World points (N, 3) mm -> pixels (N, 2) float64 (OpenCV pixel centres)."""
        pc = self.to_camera(points_mm)
        uvw = pc @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def depth(self, points_mm: np.ndarray) -> np.ndarray:
        """z-depth (camera +z) of world points (N, 3) -> (N,) mm."""
        return self.to_camera(points_mm)[:, 2]

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit world-space ray directions through pixels (N, 2) -> (N, 3)."""
        pix = np.asarray(pixels, np.float64)
        d_cam = np.linalg.solve(self.K, np.hstack([pix, np.ones((len(pix), 1))]).T).T
        d = d_cam @ self.R_w2c  # R^T d for each row
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def backproject(self, pixels: np.ndarray, z_mm: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) at z-depths (N,) mm -> world points (N, 3) mm."""
        pix = np.asarray(pixels, np.float64)
        d_cam = np.linalg.solve(self.K, np.hstack([pix, np.ones((len(pix), 1))]).T).T
        pc = d_cam * (np.asarray(z_mm, np.float64) / d_cam[:, 2])[:, None]
        return (pc - self.t_w2c_mm) @ self.R_w2c

    def ray_grid(self) -> np.ndarray:
        """Unit world ray directions for every pixel centre, (H, W, 3) float64."""
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        d = self.rays(np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64))
        return d.reshape(self.height, self.width, 3)


def look_at(eye_mm, target_mm, up=(0.0, 1.0, 0.0), *, fov_x_deg: float, width: int,
            height: int) -> Camera:
    """A camera at ``eye_mm`` looking at ``target_mm`` with horizontal field of view ``fov_x_deg``
    and the principal point at the image centre (square pixels)."""
    eye = np.asarray(eye_mm, np.float64)
    z = np.asarray(target_mm, np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, np.float64))  # image right; y = z × x points down
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the up vector is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    f = 0.5 * width / np.tan(0.5 * np.radians(fov_x_deg))
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
    return Camera(K, R, -R @ eye, int(width), int(height))
