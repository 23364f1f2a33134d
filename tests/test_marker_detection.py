import numpy as np
import pytest

from facedetail.acquisition.marker_detection import Detections, detect_markers, identify_markers
from facedetail.errors import InputError

BLUE = np.array([0.04, 0.09, 0.55])
SKIN = np.array([0.62, 0.42, 0.33])


def _disc_coverage(H, W, centres, radius, ss=12):
    """Fraction of each pixel covered by any disc, by ss x ss supersampling, (H, W)."""
    o = (np.arange(ss) + 0.5) / ss - 0.5
    y = (np.arange(H)[:, None] + o[None, :]).reshape(-1)
    x = (np.arange(W)[:, None] + o[None, :]).reshape(-1)
    cov = np.zeros((H * ss, W * ss), bool)
    for cx, cy in centres:
        cov |= (x[None, :] - cx) ** 2 + (y[:, None] - cy) ** 2 <= radius ** 2
    return cov.reshape(H, ss, W, ss).mean(axis=(1, 3))


def _image(centres, *, radius=4.0, H=96, W=128, noise=0.002, seed=0):
    """Marker discs painted on skin, shaded by a strong smooth gradient, linear RGB (H, W, 3)."""
    rng = np.random.default_rng(seed)
    cov = _disc_coverage(H, W, centres, radius)[..., None]
    yy, xx = np.mgrid[0:H, 0:W]
    # A non-uniform skin albedo.
    skin = SKIN * (1 + 0.08 * np.sin(xx / 9.0) * np.cos(yy / 13.0))[..., None]
    albedo = cov * BLUE + (1 - cov) * skin
    shading = (0.25 + 0.75 * (xx / W) * (0.6 + 0.4 * yy / H))[..., None]
    img = albedo * shading + rng.normal(0, noise, (H, W, 3))
    return np.clip(img, 0, None).astype(np.float32)


CENTRES = np.array([[20.3, 17.8], [60.71, 30.25], [100.5, 70.4], [35.1, 70.93], [110.2, 20.6]])


def test_subpixel_centroids_of_shaded_discs():
    det = detect_markers(_image(CENTRES), BLUE)
    assert len(det.centroids) == len(CENTRES)
    ident = identify_markers(det, CENTRES + 1.5, max_distance_px=6)
    assert ident.found.all() and ident.status == ("ok",) * len(CENTRES)
    err = np.linalg.norm(ident.pixels - CENTRES, axis=1)
    assert err.max() < 0.1, f"centroid errors {np.round(err, 4)} px (8-px discs)"
    # The weights measure the painted area: pi r^2 = 50.3 px.
    assert np.allclose(det.areas, np.pi * 16, rtol=0.08), det.areas


def test_area_limits_and_mask():
    img = _image(CENTRES[:2])
    assert len(detect_markers(img, BLUE, min_area_px=60).centroids) == 0
    assert len(detect_markers(img, BLUE, max_area_px=40).centroids) == 0
    mask = np.zeros(img.shape[:2], bool)
    mask[:, :40] = True
    det = detect_markers(img, BLUE, mask=mask)
    assert len(det.centroids) == 1 and np.linalg.norm(det.centroids[0] - CENTRES[0]) < 0.1


def test_skin_alone_gives_no_detection():
    assert len(detect_markers(_image(np.zeros((0, 2))), BLUE).centroids) == 0


def test_missing_marker_is_reported_not_guessed():
    det = detect_markers(_image(CENTRES[:4]), BLUE)
    pred = CENTRES + 1.0
    ident = identify_markers(det, pred, max_distance_px=5)
    assert ident.status[4] == "missing" and not ident.found[4]
    assert np.isnan(ident.pixels[4]).all() and ident.detection[4] == -1
    assert ident.found[:4].all()


def test_two_equally_close_detections_are_ambiguous():
    # Two discs 10 px apart and a prediction halfway between them.
    centres = np.array([[40.0, 40.0], [50.0, 40.0], [90.0, 60.0]])
    det = detect_markers(_image(centres), BLUE)
    assert len(det.centroids) == 3
    ident = identify_markers(det, np.array([[45.2, 40.0], [90.5, 60.0]]), max_distance_px=8)
    assert ident.status == ("ambiguous", "ok")
    assert list(ident.found) == [False, True] and np.isnan(ident.pixels[0]).all()


def test_nearby_markers_each_claim_their_own():
    # Two predictions near two detections: the global assignment is unique even though the
    # second prediction is closer to the first detection than the margin.
    det = Detections(np.array([[10.0, 10.0], [16.0, 10.0]]), np.ones(2))
    ident = identify_markers(det, np.array([[10.5, 10.0], [14.0, 10.0]]), max_distance_px=8)
    assert ident.status == ("ok", "ok") and list(ident.detection) == [0, 1]


def test_a_spare_detection_between_two_markers_makes_it_ambiguous():
    det = Detections(np.array([[10.0, 10.0], [30.0, 10.0], [31.0, 10.0]]), np.ones(3))
    ident = identify_markers(det, np.array([[10.0, 10.0], [30.5, 10.0]]), max_distance_px=8)
    assert ident.status == ("ok", "ambiguous")


@pytest.mark.parametrize("image, match", [
    (np.zeros((10, 10)), r"\(H, W, 3\)"),
    (np.full((10, 10, 3), np.nan, np.float32), "NaN"),
    (np.zeros((10, 10, 3), np.float32), "black"),
])
def test_bad_images(image, match):
    with pytest.raises(InputError, match=match):
        detect_markers(image, BLUE)


def test_bad_colour_and_predictions():
    img = _image(CENTRES[:1])
    with pytest.raises(InputError, match="colour_linear"):
        detect_markers(img, [0, 0, 0])
    with pytest.raises(InputError, match="predicted_px"):
        identify_markers(detect_markers(img, BLUE), np.zeros((3, 3)), max_distance_px=5)
