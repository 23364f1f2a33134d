"""The detail-only relighting's shading model against its closed form and the renderer."""

import math

import numpy as np
import pytest

from facedetail.formats.capture_format import read_capture
from synthetic_capture.rig.projector import irradiance
from synthetic_capture.truth_format import read_truth
from validation.relighting.shading import lambert_projector


def test_lambert_projector_closed_form():
    """A point on the axis 500 mm away, its normal 60° off the light: E = I0 cos 60° / d²."""
    p = np.array([[0.0, 0.0, 0.0]])
    n = np.array([[np.sin(np.pi / 3), 0.0, np.cos(np.pi / 3)]])
    albedo = np.array([[0.5, 0.25, 1.0]])
    out = lambert_projector(p, n, albedo, [0.0, 0.0, 500.0], [0.0, 0.0, 0.0], 1.0e6, 0.02)
    e = 1.0e6 * 0.5 / 500.0 ** 2
    assert out == pytest.approx(albedo * (e / math.pi + 0.02), rel=1e-12)
    # off the axis the cos³ fall-off, and a normal facing away gets the ambient only
    p2 = np.array([[100.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    n2 = np.array([[-100.0, 0.0, 500.0], [0.0, 0.0, -1.0]])
    n2 = n2 / np.linalg.norm(n2, axis=1, keepdims=True)
    out2 = lambert_projector(p2, n2, np.ones((2, 3)), [0.0, 0.0, 500.0], [0.0, 0.0, 0.0],
                             1.0e6, 0.0)
    d2 = 100.0 ** 2 + 500.0 ** 2
    cos_e = 500.0 / math.sqrt(d2)
    assert out2[0] == pytest.approx(1.0e6 / (d2 * cos_e ** 3) / math.pi, rel=1e-12)
    assert (out2[1] == 0.0).all()


def test_shading_the_true_normals_reproduces_the_render(sphere_dataset):
    """The capture's own linear center frame of the analytic sphere is the truth's normals
    shaded by this model (Lambert, projector, ambient), within the render's noise."""
    cap, truth = read_capture(sphere_dataset), read_truth(sphere_dataset)
    e = cap.neutral
    tv = truth.view(e, "center")
    frame = cap.load_image(e, "center", "exr") / float(cap.extra["sensor"]["exposure"])
    m = tv.mask & (tv.coverage > 0.999)
    n = tv.normal[m] / np.linalg.norm(tv.normal[m], axis=1, keepdims=True)
    target = cap.light.position_mm + cap.light.direction * 100.0
    shaded = lambert_projector(tv.position[m], n, tv.albedo[m], cap.light.position_mm, target,
                               cap.light.intensity, cap.ambient)
    lit = shaded.mean(1) > 3 * cap.ambient * tv.albedo[m].mean(1)       # not in shadow
    rel = np.abs(frame[m][lit] - shaded[lit]).mean(1) / shaded[lit].mean(1)
    assert lit.sum() > 2000
    assert np.median(rel) < 0.02, np.median(rel)


def test_the_shading_follows_the_rigs_irradiance_law():
    """The same E as the rig's closed form (synthetic_capture.rig.projector.irradiance)."""
    rng = np.random.default_rng(3)
    p = rng.normal(0, 40, (50, 3))
    n = rng.normal(0, 1, (50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    light, target = np.array([120.0, 180.0, 680.0]), np.array([0.0, 0.0, 80.0])
    axis = (target - light) / np.linalg.norm(target - light)
    e = irradiance(p, n, light, axis, 1.0e6)
    out = lambert_projector(p, n, np.ones((50, 3)), light, target, 1.0e6, 0.0)
    assert out[:, 0] == pytest.approx(e / math.pi, rel=1e-12)
