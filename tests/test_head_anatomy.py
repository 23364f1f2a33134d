"""The head beyond the face: a skull that is not an ellipsoid, ears, a neck down to the
shoulders' start, and the face's proportions from the identity seed (anatomy.py, identity.py).

Measured on the surface functions (dense canonical samples, mm) and on tiny meshes."""

from dataclasses import replace

import head_common  # noqa: F401  (test cache location)
import numpy as np
import pytest
from head_common import tiny_head

from synthetic_capture.head import MARKER_IDS, anatomy, coords
from synthetic_capture.head.identity import average_identity, sample_identity
from synthetic_capture.head.markers import landmarks

R0 = coords.R0
IDS = list(MARKER_IDS)


def _grid(x0, x1, y0, y1, step):
    X, Y = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return X.ravel(), Y.ravel()


def _surface(x, y, ident):
    """World positions (N, 3) mm of canonical (x, y) on the neutral head of ``ident``."""
    return anatomy.neutral_positions(x, y, ident) * anatomy.world_scale(ident)


def _markers(ident):
    lm = landmarks()
    return _surface(lm[:, 0], lm[:, 1], ident)


def _radius(x, y, ident):
    return anatomy.bone_radius(x, y, ident) + anatomy.soft_thickness(x, y, ident)


# --- the skull ---------------------------------------------------------------------------------

def test_cranial_vault_is_not_an_ellipsoid():
    ident = average_identity()
    x, y = _grid(-np.pi * R0, np.pi * R0, 0.0, R0 * np.pi / 2, 1.0)
    vault = ~((np.abs(x) <= 150) & (y <= 88)) & (anatomy.ear_rho(x, y) >= anatomy.EAR_REACH)
    P = _surface(x[vault], y[vault], ident)
    # the best axis-aligned ellipsoid (any centre): a x^2 + b y^2 + c z^2 + d x + e y + f z = 1
    coef = np.linalg.lstsq(np.c_[P ** 2, P], np.ones(len(P)), rcond=None)[0]
    d = P / np.linalg.norm(P, axis=1, keepdims=True)
    A, B = (coef[:3] * d ** 2).sum(1), (coef[3:] * d).sum(1)
    misfit = np.linalg.norm(P, axis=1) - (-B + np.sqrt(B * B + 4 * A)) / (2 * A)
    assert np.sqrt(np.mean(misfit ** 2)) > 0.8 and np.abs(misfit).max() > 3.0


def test_skull_profile_forehead_crown_occiput_and_back_view():
    ident = average_identity()
    back_x = np.pi * R0 - 1e-6
    # the forehead recedes above the brows: its midline runs back 15-40 deg from the vertical
    F = _surface(np.zeros(800), np.linspace(0.0, 130.0, 800), ident)
    z40, z70 = np.interp([40.0, 70.0], F[:, 1], F[:, 2])
    assert 15 < np.degrees(np.arctan2(z40 - z70, 30.0)) < 40, (z40, z70)
    # the top of the head (the crown) is behind the ear line, the occiput's most posterior
    # point above it, and under the occiput the skull turns in to the nape
    t = np.linspace(60.0, np.pi * R0 - 60.0, 2000)
    front = t < R0 * np.pi / 2
    over = _surface(np.where(front, 0.0, back_x), np.where(front, t, np.pi * R0 - t), ident)
    top = over[np.argmax(over[:, 1])]
    assert -30 < top[2] < -3, top
    B = _surface(np.full(800, back_x), np.linspace(-50.0, 120.0, 800), ident)
    k = np.argmin(B[:, 2])
    assert 5 < B[k, 1] < 45, B[k]
    below = B[(B[:, 1] < B[k, 1] - 40) & (B[:, 1] > B[k, 1] - 60)]
    assert below[:, 2].max() - B[k, 2] > 12
    # from behind: the upper sides are broad (parietal eminences), not an egg's
    x, y = _grid(-np.pi * R0, np.pi * R0, -60.0, R0 * np.pi / 2, 0.5)
    keep = anatomy.ear_rho(x, y) >= anatomy.EAR_REACH
    P = _surface(x[keep], y[keep], ident)
    half = {h: np.abs(P[np.abs(P[:, 1] - h) < 1.0, 0]).max() for h in (20.0, 60.0, 80.0)}
    assert half[60.0] > 0.9 * half[20.0] and half[80.0] > 0.78 * half[20.0], half


def test_forehead_slope_and_occiput_come_from_the_identity():
    base = average_identity()
    upper = (np.zeros(1), np.array([80.0]))
    lower = (np.zeros(1), np.array([25.0]))
    back = (np.full(1, np.pi * R0 - 1e-6), np.array([15.0]))
    steep, flat = replace(base, forehead_slope=1.4), replace(base, forehead_slope=0.6)
    assert _radius(*upper, flat)[0] - _radius(*upper, steep)[0] > 3.0
    assert abs(_radius(*lower, flat)[0] - _radius(*lower, steep)[0]) < 1.0
    bulge = _radius(*back, replace(base, occiput=1.3)) - _radius(*back, replace(base, occiput=0.7))
    assert bulge[0] > 3.5


# --- the ears ----------------------------------------------------------------------------------

def test_ears_stand_behind_the_jaw_between_the_brow_and_the_nose_base():
    for seed in (0, 1):
        ident = sample_identity(seed)
        x, y = _grid(120.0, 260.0, -90.0, 80.0, 0.5)
        relief = anatomy._ear(x, y, ident)
        P = _surface(x, y, ident)
        ear = P[relief > 2.0]
        M = _markers(ident)
        assert abs(ear[:, 1].max() - M[IDS.index("brow_outer_l"), 1]) < 12, ear[:, 1].max()
        assert abs(ear[:, 1].min() - M[IDS.index("nose_wing_l"), 1]) < 14, ear[:, 1].min()
        assert ear[:, 2].max() < M[IDS.index("jaw_l"), 2] - 30                # behind the jaw
        assert 50 < np.ptp(ear[:, 1]) < 75 and 25 < np.ptp(ear[:, 2]) < 50     # ear-sized
    # one on each side: the average head is the mirror image of itself there
    right = _radius(-x, y, average_identity()) - _radius(x, y, average_identity())
    assert np.abs(right).max() < 1e-6
    # and nothing of them reaches the face region
    x, y = _grid(-150.0, 150.0, -100.0, 88.0, 0.5)
    assert not np.any(anatomy._ear(np.abs(x), y, replace(average_identity(), ear_size=1.15)))


def test_ear_relief_has_a_helix_rim_a_concha_and_a_lobe():
    ident = average_identity()
    u = np.linspace(-25.0, 25.0, 1001)

    def profile(v):
        """Relief along the ear's cross axis u (mm, + backwards) at height v (mm, + up)."""
        c, s = np.cos(anatomy.EAR_TILT), np.sin(anatomy.EAR_TILT)
        a, b = u * c + v * s, -u * s + v * c
        return anatomy._ear(anatomy.EAR_CENTRE[0] + a / anatomy.EAR_MM,
                            anatomy.EAR_CENTRE[1] + b / anatomy.EAR_MM, ident)
    mid = profile(-5.0)                                  # through the concha
    rim, bowl = mid[u > 5].max(), mid[np.abs(u + 4) < 6].min()
    assert rim > 10.0 and bowl < 0.0 and rim - bowl > 10.0        # a rim around a hollow
    assert u[np.argmax(mid)] > 8.0                                # the rim is at the back edge
    assert 5.0 < profile(-22.0).max() < rim                       # the lobe, lower than the rim
    # protrusion and size come from the identity
    big = replace(ident, ear_protrusion=1.3, ear_size=1.1)
    x, y = _grid(130.0, 250.0, -90.0, 80.0, 1.0)
    assert anatomy._ear(x, y, big).max() > 1.2 * anatomy._ear(x, y, ident).max()
    assert (anatomy._ear(x, y, big) > 1.0).sum() > 1.15 * (anatomy._ear(x, y, ident) > 1.0).sum()


def test_ears_do_not_fold():
    # a radial surface cannot overhang; the relief's walls stay clear of the rays' direction
    # (normal within 80 deg of the ray), and every triangle of the tiny mesh there faces out
    ident = sample_identity(1)
    X, Y = np.meshgrid(np.arange(150.0, 235.0, 0.2), np.arange(-75.0, 65.0, 0.2))
    P = _surface(X.ravel(), Y.ravel(), replace(ident, ear_protrusion=1.36)).reshape(*X.shape, 3)
    n = np.cross(np.gradient(P, axis=1), np.gradient(P, axis=0))
    cos = (n * P).sum(2) / np.linalg.norm(n, axis=2) / np.linalg.norm(P, axis=2)
    assert cos.min() > np.cos(np.radians(80.0)), np.degrees(np.arccos(cos.min()))
    h = tiny_head(1)
    mx = np.abs(coords.u_to_x(h.uv[:, 0]))
    f = h.faces[(mx[h.faces] > 140).all(axis=1)]
    V = h.neutral_vertices
    nf = np.cross(V[f[:, 1]] - V[f[:, 0]], V[f[:, 2]] - V[f[:, 0]])
    assert np.all(np.einsum("ij,ij->i", nf, V[f].mean(axis=1)) > 0)


# --- the neck ----------------------------------------------------------------------------------

def _neck_samples(ident, step=0.25):
    x, y = _grid(-np.pi * R0, np.pi * R0, R0 * coords.PHI_MIN, -100.0, step)
    return _surface(x, y, ident)


def test_neck_runs_100_to_120_mm_below_the_chin_to_the_open_rim():
    for seed in (0, 1):
        ident = sample_identity(seed)
        s = anatomy.world_scale(ident)
        chin = _surface(np.zeros(400), np.linspace(-100.0, -60.0, 400), ident)[:, 1].min()
        front = _surface(np.zeros(400), np.linspace(R0 * coords.PHI_MIN, -100.0, 400), ident)
        length = chin - front[:, 1].min()
        assert 100 < length / s[1] < 120, length
        # the open rim is a ring in the cut plane under the base (the skin 1.8 mm below it),
        # inside the column's edge: out of the cameras' sight
        h = tiny_head(seed)
        rim = h.neutral_vertices[h.uv[:, 1] == 0.0] / s
        cut = rim[:, 1] + anatomy.NECK_CUT_SLOPE * rim[:, 2] - anatomy.NECK_CUT_Y
        assert np.all((cut < 0.0) & (cut > -3.0)), cut
        assert np.hypot(rim[:, 0], rim[:, 2]).max() < 40


def test_neck_is_a_forward_leaning_column_of_plausible_girth():
    ident = average_identity()
    P = _neck_samples(ident)
    centre, width, depth = {}, {}, {}
    for h in (-130.0, -160.0, -185.0):
        band = P[(np.abs(P[:, 1] - h) < 0.6) & (P[:, 2] < 60)]
        centre[h] = 0.5 * (band[:, 2].max() + band[:, 2].min())
        width[h], depth[h] = np.ptp(band[:, 0]), np.ptp(band[:, 2])
        assert 100 < width[h] < 135 and 90 < depth[h] < 125, (h, width[h], depth[h])
    lean = np.degrees(np.arctan2(centre[-130.0] - centre[-185.0], 55.0))
    assert 2.0 < lean < 12.0, lean                     # the top of the column ahead of its base
    # thicker for a larger neck_girth, and the sections follow anatomy.neck_section
    Q = _neck_samples(replace(ident, neck_girth=1.1))
    assert np.ptp(Q[np.abs(Q[:, 1] + 160) < 0.6, 0]) > 1.07 * width[-160.0]
    _, ax, _ = anatomy.neck_section(np.array([-160.0]), 1.0)
    assert 0.0 < width[-160.0] - 2 * ax[0] < 2 * 1.8          # (plus the skin, 1.8 mm)


# --- smoothness --------------------------------------------------------------------------------

LINES = {
    "front midline: chin, throat, neck, cut": (lambda t: (0 * t, t), (R0 * coords.PHI_MIN + 0.5, -60.0)),
    "back midline: occiput, nape, cut": (lambda t: (0 * t + np.pi * R0 - 1e-6, t),
                                         (R0 * coords.PHI_MIN + 0.5, 60.0)),
    "side: jaw into the neck": (lambda t: (0 * t + 150.0, t), (R0 * coords.PHI_MIN + 0.5, 0.0)),
    "across the ear": (lambda t: (t, 0 * t - 7.0), (130.0, 250.0)),
    "along the ear": (lambda t: (0 * t + 190.0, t), (-80.0, 70.0)),
    "across the lobe": (lambda t: (t, 0 * t - 38.0), (130.0, 250.0)),
    "round the vault": (lambda t: (t, 0 * t + 60.0), (-np.pi * R0, np.pi * R0)),
}


@pytest.mark.parametrize("name", LINES)
def test_new_parts_are_smooth(name):
    # C1 along lines across the blends: a kink would make the largest second difference of
    # the radius shrink like the step, a smooth surface like its square
    ident = sample_identity(1)
    line, (a, b) = LINES[name]
    d2 = []
    for step in (0.04, 0.02):
        x, y = line(np.arange(a, b, step))
        r = _radius(x, y, ident)
        d2.append(np.abs(r[2:] - 2 * r[1:-1] + r[:-2]).max())
    assert d2[0] / d2[1] > 3.0, d2


def test_cranial_lobes_are_smooth_over_the_crown():
    # the vault's lobes live on the sphere of directions: no kink at the pole
    ident = sample_identity(1)
    d2 = []
    for step in (0.002, 0.001):
        a = np.arange(np.radians(30.0), np.radians(150.0), step)     # a great circle over the top
        r = anatomy._cranium(np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], 1), ident)
        d2.append(np.abs(r[2:] - 2 * r[1:-1] + r[:-2]).max())
    assert d2[0] / d2[1] > 3.0, d2


# --- the identity's proportions --------------------------------------------------------------

NEW = ("face_length", "forehead_slope", "occiput", "ear_size", "ear_protrusion", "neck_girth")
RANGES = {"face_length": (0.955, 1.045), "forehead_slope": (0.533, 1.613), "occiput": (0.64, 1.36),
          "ear_size": (0.885, 1.12), "ear_protrusion": (0.73, 1.27), "neck_girth": (0.877, 1.13)}


def test_proportions_are_neutral_on_average_bounded_and_vary_with_the_seed():
    avg = average_identity()
    assert all(getattr(avg, k) == 1.0 for k in NEW)
    ids = [sample_identity(s) for s in range(200)]
    for k in NEW:
        v = np.array([getattr(i, k) for i in ids])
        lo, hi = RANGES[k]
        assert lo - 1e-9 <= v.min() and v.max() <= hi + 1e-9, (k, v.min(), v.max())
        assert v.std() > 0.01 and np.mean((v == v.min()) | (v == v.max())) < 0.1, k
    male = np.array([i.masculinity > 0.5 for i in ids])
    for k in ("forehead_slope", "ear_size", "neck_girth"):
        v = np.array([getattr(i, k) for i in ids])
        assert v[male].mean() > v[~male].mean(), k
    # drawn after the parameters that were there before them: those are unchanged
    i0 = sample_identity(0)
    assert (i0.masculinity, i0.scale, i0.brow_darkness) == (0.2410885061964363, 0.9719601174449427,
                                                              0.8414254516786892)


def test_face_length_lowers_the_chin_and_leaves_the_eyes():
    short, long_ = (replace(average_identity(), face_length=f) for f in (0.955, 1.045))
    a, b = _markers(short), _markers(long_)
    chin = IDS.index("chin")
    assert a[chin, 1] - b[chin, 1] > 2.0                    # lower
    for k in ("eye_outer_l", "eye_inner_l", "brow_inner_l", "forehead_c", "nose_tip"):
        assert np.linalg.norm(a[IDS.index(k)] - b[IDS.index(k)]) < 0.5, k


def test_the_face_keeps_its_share_of_the_texture():
    # the neck's latitudes took texture from the crown, not from the face (0.793 of v before)
    v = coords.y_to_v(np.array([-100.0, 88.0]))
    u = coords.x_to_u(np.array([-150.0, 150.0]))
    assert v[1] - v[0] > 0.775 and u[1] - u[0] > 0.69
