"""Stereo marker identification: ids kept under shuffling, motion, clutter and missing markers."""

import numpy as np

from facedetail.acquisition.marker_detection import Detections
from facedetail.acquisition.marker_tracking import identify_stereo
from facedetail.geometry.cameras import look_at

CAM_L = look_at([-210.0, 0, 560], [0, 0, 60], fov_x_deg=28, width=1024, height=1024)
CAM_R = look_at([210.0, 0, 560], [0, 0, 60], fov_x_deg=28, width=1024, height=1024)


def _layout(seed=0):
    """26 points on a face-sized patch, at least 15 mm apart."""
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < 26:
        p = np.array([rng.uniform(-60, 60), rng.uniform(-70, 60), 0.0])
        if all(np.linalg.norm(p - q) > 15 for q in pts):
            pts.append(p)
    pts = np.array(pts)
    pts[:, 2] = 90 - 0.004 * (pts[:, 0] ** 2 + pts[:, 1] ** 2)
    return pts


def _detections(points, cam, rng, drop=()):
    keep = [i for i in range(len(points)) if i not in drop]
    px = cam.project(points[keep]) + rng.normal(0, 0.05, (len(keep), 2))
    order = rng.permutation(len(keep))
    return Detections(px[order], np.full(len(keep), 30.0))


def test_neutral_identified_from_a_misplaced_generic_prior():
    rng = np.random.default_rng(1)
    true = _layout()
    # the generic head: the layout scaled, shifted and slightly rotated, plus per-marker error
    c, s = np.cos(0.05), np.sin(0.05)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    prior = 1.06 * true @ R.T + [4.0, -6.0, 3.0] + rng.normal(0, 1.5, true.shape)
    sm = identify_stereo(_detections(true, CAM_L, rng), _detections(true, CAM_R, rng), CAM_L, CAM_R,
                         prior, align=True)
    assert sm.found.all(), sm.status
    assert np.abs(sm.positions_mm - true).max() < 0.2


def test_expression_tracked_with_large_smooth_motion_and_a_missing_marker():
    rng = np.random.default_rng(2)
    neutral = _layout()
    # a jaw drop: points below y = -20 move down by up to 18 mm, smoothly
    moved = neutral.copy()
    moved[:, 1] -= 18 * np.clip((-20 - neutral[:, 1]) / 50, 0, 1)
    drop = (3,)
    sm = identify_stereo(_detections(moved, CAM_L, rng, drop), _detections(moved, CAM_R, rng, drop),
                         CAM_L, CAM_R, neutral, align=False)
    assert sm.status[3] == "missing" and not sm.found[3]
    others = np.delete(np.arange(26), 3)
    assert sm.found[others].all(), [s for s in sm.status]
    assert np.abs(sm.positions_mm[others] - moved[others]).max() < 0.2


def test_clutter_does_not_steal_ids():
    rng = np.random.default_rng(3)
    true = _layout()
    clutter = np.array([[200.0, 200.0, 0.0], [-150.0, 120.0, 10.0]])  # off-face blue things
    both = np.vstack([true, clutter])
    sm = identify_stereo(_detections(both, CAM_L, rng), _detections(both, CAM_R, rng), CAM_L, CAM_R,
                         true + 1.0, align=True)
    assert sm.found.all()
    assert np.abs(sm.positions_mm - true).max() < 0.2


def test_two_candidates_equally_close_is_ambiguous_not_guessed():
    rng = np.random.default_rng(4)
    true = _layout()
    extra = true[5] + [3.0, 0.0, 0.0]  # a second blob 3 mm from marker 5
    both = np.vstack([true, extra[None]])
    prior = true.copy()
    prior[5] += [1.5, 0.0, 0.0]  # the prior sits midway between the two
    sm = identify_stereo(_detections(both, CAM_L, rng), _detections(both, CAM_R, rng), CAM_L, CAM_R,
                         prior, align=False, rounds=0)
    assert sm.status[5] == "ambiguous" and not sm.found[5]


def _jaw_drop(neutral, amplitude_mm):
    """Points below y = -20 moved down by up to ``amplitude_mm``, smoothly (a dropped jaw)."""
    moved = neutral.copy()
    moved[:, 1] -= amplitude_mm * np.clip((-20 - neutral[:, 1]) / 50, 0, 1)
    return moved


def test_markers_that_moved_past_their_neighbours_priors_are_grown_back(monkeypatch):
    """A 28 mm jaw drop: the lowest markers' candidates lie nearer other markers' priors, so the
    assignment leaves them out (without ``grow``: missing); grown from their found neighbours'
    motion, one at a time, every one is found where it is."""
    import facedetail.acquisition.marker_tracking as mt

    rng = np.random.default_rng(2)
    neutral = _layout()
    moved = _jaw_drop(neutral, 28.0)
    det = _detections(moved, CAM_L, rng), _detections(moved, CAM_R, rng)
    sm = identify_stereo(*det, CAM_L, CAM_R, neutral, align=False)
    assert sm.found.all(), sm.status
    assert np.abs(sm.positions_mm - moved).max() < 0.2
    monkeypatch.setattr(mt, "grow", lambda prior, result, *a, **k: result)
    before = identify_stereo(*det, CAM_L, CAM_R, neutral, align=False)
    assert before.found.sum() <= 24                   # what the assignment alone finds


def test_one_marker_seen_as_two_blobs_in_a_view_is_found_not_ambiguous():
    """Marker 5 split into two blobs 0.4 px apart in the right view: two candidates at one point
    (0.2 mm apart), which the assignment calls ambiguous; ``grow`` takes them as one."""
    rng = np.random.default_rng(5)
    true = _layout()
    left = _detections(true, CAM_L, rng)
    right = _detections(true, CAM_R, rng)
    k = int(np.argmin(np.linalg.norm(right.centroids - CAM_R.project(true[5:6]), axis=1)))
    twin = right.centroids[k] + [0.4, 0.0]
    right = Detections(np.vstack([right.centroids, twin]), np.r_[right.areas, 30.0])
    sm = identify_stereo(left, right, CAM_L, CAM_R, true + 0.5, align=False, rounds=0)
    assert sm.found.all(), sm.status
    assert np.abs(sm.positions_mm - true).max() < 0.3
