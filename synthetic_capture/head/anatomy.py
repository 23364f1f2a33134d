"""The neutral head: a radial surface r(x, y) around the head centre, sculpted from smooth parts.

Two layers, because skin slides over bone when the face moves (expressions.py):
- ``bone_radius(x, y)``: skull, jaw, nose cartilage and eyeballs, evaluated where a skin point
  *is* (it does not move with the skin);
- ``soft_thickness(x, y)``: soft tissue carried by the skin (lids, lips, cheek pads, brows,
  nose wings), evaluated at the skin point's *rest* coordinates, so it travels with it.
The eye fissures are holes in the soft layer that show the eyeball; the mouth slit is a lens of
skin squeezed shut at rest (``rest_map``) that opens when the jaw drops.

All positions here are before the identity's overall scale (world.py applies it). Canonical
coordinates as in coords.py; mm.
"""

from __future__ import annotations

import numpy as np

from .apertures import Lens
from .coords import R0, directions
from .fields import gauss, gauss1, smax, smoothstep, window
from .identity import Identity

# --- apertures (canonical) ------------------------------------------------------------------
EYE = Lens(x_in=22.0, y_in=3.6, x_out=62.0, y_out=6.4, h_up=8.6, h_lo=3.9,
           skew_up=-0.18, skew_lo=0.22, bow=0.0, mirrored=True)
MOUTH = Lens(x_in=-29.0, y_in=-57.5, x_out=29.0, y_out=-57.5, h_up=3.0, h_lo=3.0, bow=2.2)
MOUTH_REST_OPEN = 0.04          # the sealed slit keeps 4 % of its material height
MOUTH_REACH = 14.0              # how far the lips follow the slit's squeeze (canonical)
EYEBALL_RADIUS = 12.0
EYE_CENTRE = np.array([31.5, 4.0, 66.0])   # world mm (mirror for the right eye)


def _ray_ellipsoid(d: np.ndarray, c, a) -> np.ndarray:
    """Distance from the origin along unit rays d (..., 3) to where they leave an ellipsoid."""
    c = np.asarray(c, np.float64)
    da = d / a
    ca = c / a
    A = np.sum(da * da, axis=-1)
    B = np.sum(da * ca, axis=-1)
    C = np.sum(ca * ca) - 1.0
    return (B + np.sqrt(np.maximum(B * B - A * C, 0.0))) / A


def _ray_sphere(d: np.ndarray, c, radius: float) -> np.ndarray:
    """Exit distance of rays from a sphere they hit; 0 where they miss it."""
    b = d @ np.asarray(c, np.float64)
    disc = b * b - (float(np.dot(c, c)) - radius * radius)
    return np.where(disc > 0.0, b + np.sqrt(np.maximum(disc, 0.0)), 0.0)


def _pair(f, x, y, x0, *args):
    """A left/right pair of features centred at +-x0."""
    return f(x, y, x0, *args) + f(x, y, -x0, *args)


def bone_radius(x: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Radius (mm) of the underlying shape along the ray of canonical (x, y). Shapes as x."""
    d = directions(x, y)
    m = ident.masculinity
    # skull and face masses, smoothly united
    cranium = _ray_ellipsoid(d, (0.0, 14.0, -8.0), np.array([72.0, 100.0, 97.0]))
    face = _ray_ellipsoid(d, (0.0, -36.0, 17.0), np.array([56.0 * ident.jaw_width, 66.0, 76.0]))
    jaw = _ray_ellipsoid(d, (0.0, -64.0, 24.0), np.array([49.0 * ident.jaw_width, 44.0, 64.0]))
    r = smax(smax(cranium, face, 14.0), jaw, 10.0)
    # neck (an elliptic cylinder under the jaw)
    h = np.hypot(d[..., 0], d[..., 2])
    hx, hz = d[..., 0] / np.maximum(h, 1e-9), d[..., 2] / np.maximum(h, 1e-9)
    a2 = (hx / 50.0) ** 2 + (hz / 46.0) ** 2
    b = -14.0 * hz / 46.0 ** 2
    c0 = (14.0 / 46.0) ** 2 - 1.0
    rho = (-b + np.sqrt(b * b - a2 * c0)) / a2            # horizontal distance to the neck wall
    neck = rho / np.maximum(h, 1e-6) - 400.0 * (1.0 - smoothstep(-30.0, -52.0, y))
    r = smax(r, neck, 12.0)

    ax = np.abs(x)
    # forehead, temples, brow ridge, glabella
    r = r + 4.0 * gauss(x, y, 0.0, 52.0, 42.0, 20.0)
    r = r - 4.0 * _pair(gauss, x, y, 72.0, 28.0, 13.0, 15.0)
    brow_line = 27.0 - 0.0016 * x * x
    r = r + (2.0 + 3.5 * ident.brow_ridge) * gauss1(y - brow_line, 5.5) * window(x, 66.0, 30.0)
    r = r + (1.0 + 1.5 * m) * gauss(x, y, 0.0, 20.0, 9.0, 7.0)
    # eye sockets and cheekbones
    r = r - 14.0 * _pair(gauss, x, y, 44.0, 5.0, 16.0, 11.0)
    r = r + 7.0 * ident.cheekbones * _pair(gauss, x, y, 54.0, -16.0, 16.0, 8.5)
    r = r + 3.0 * ident.cheekbones * _pair(gauss, x, y, 82.0, -12.0, 18.0, 6.0)
    # nose dorsum (cartilage and bone): a profile along the midline with a varying width
    yn, yt, ys = 12.0, -19.0, -35.0
    t = np.clip((yn - y) / (yn - yt), 0.0, None)
    rise = 21.0 * ident.nose_length * t ** 1.12
    drop = 1.0 - smoothstep(yt + 2.0, ys + 0.5, y)
    width = (6.0 + 5.5 * np.clip((yn - y) / (yn - ys), 0.0, 1.0)) * ident.nose_width
    sx = np.clip(1.0 - (x / width) ** 2, 0.0, None)
    root = -2.5 * gauss1(y - (yn + 2.0), 5.0) * np.exp(-0.5 * (x / 10.0) ** 2)
    r = r + rise * drop * sx * sx + root
    # chin and jaw angles
    r = r + 9.0 * ident.chin * gauss(x, y, 0.0, -84.0, 13.0 + 3.0 * m, 10.0)
    r = r + 4.0 * _pair(gauss, x, y, 130.0, -95.0, 18.0, 10.0)
    # individual variation
    for (bx, by, bsx, bsy, amp) in ident.shape_noise:
        r = r + amp * gauss(x, y, bx, by, bsx, bsy)
    # eyeballs (with a corneal bulge), set into the sockets
    ex = np.where(x >= 0.0, 1.0, -1.0)[..., None]
    ec = np.stack(np.broadcast_arrays(EYE_CENTRE[0] * ex[..., 0], EYE_CENTRE[1], EYE_CENTRE[2]), -1)
    push = 1.0 + 0.04 * (ident.eye_prominence - 1.0)
    eye = _ray_sphere_field(d, ec * push, EYEBALL_RADIUS)
    cornea = _ray_sphere_field(d, ec * push + np.array([0.0, 0.0, 6.3]), 7.8)
    r = smax(r, smax(eye, cornea, 1.5), 1.2)
    del ax
    return r


def _ray_sphere_field(d: np.ndarray, c: np.ndarray, radius: float) -> np.ndarray:
    """Exit distance of rays d (..., 3) from spheres with per-ray centres c (..., 3); 0 if missed."""
    b = np.sum(d * c, axis=-1)
    disc = b * b - (np.sum(c * c, axis=-1) - radius * radius)
    return np.where(disc > 0.0, b + np.sqrt(np.maximum(disc, 0.0)), 0.0)


def eye_opening(x, y) -> np.ndarray:
    """1 inside the eye fissures (bare eyeball), 0 under the lids, a 0.9-unit ramp between."""
    return smoothstep(0.0, 0.9, EYE.inside_depth(x, y))


def soft_thickness(x: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Soft tissue (mm) over the bone at rest coordinates (x, y). Shapes as x."""
    m = ident.masculinity
    soft = np.full(np.shape(x), 1.8)
    # lids: the fissure is a hole in the soft layer; a crease over the upper lid
    s, eta, hu, hl = EYE.local(x, y)
    soft = soft - 1.8 * eye_opening(x, y)
    lidband = window(s, 1.15, 0.5)
    soft = soft - 0.9 * gauss1(eta - (hu + 4.2), 1.3) * lidband
    soft = soft + 0.5 * gauss1(eta + hl + 1.8, 1.4) * lidband
    # eyebrows' soft bulge, cheek pads
    soft = soft + 1.2 * gauss1(y - (21.0 - 0.0012 * x * x), 4.0) * window(x, 62.0, 30.0)
    soft = soft + 3.5 * ident.cheek_fat * _pair(gauss, x, y, 40.0, -34.0, 15.0, 13.0)
    # nose tip and wings
    soft = soft + 3.2 * gauss(x, y, 0.0, -18.5, 5.5 * ident.nose_width, 4.5)
    wing = _pair(gauss, x, y, 12.5 * ident.nose_width, -30.5, 4.6, 4.0)
    soft = soft + 6.0 * wing
    ring = np.sqrt(((np.abs(x) - 12.5 * ident.nose_width) / 6.2) ** 2 + ((y + 30.5) / 5.6) ** 2)
    soft = soft - 1.4 * gauss1(ring - 1.0, 0.16) * smoothstep(-22.0, -26.0, y)
    soft = soft - 2.5 * _pair(gauss, x, y, 5.5, -33.8, 2.6, 1.3)
    # nasolabial groove (shallow at rest), cheeks beside it
    nl = _nasolabial_distance(x, y)
    soft = soft - 1.0 * gauss1(nl, 2.2) * smoothstep(-24.0, -30.0, y) * smoothstep(-80.0, -66.0, y)
    # lips, relative to the mouth line
    ms, meta, mhu, mhl = MOUTH.local(x, y)
    full = ident.lip_fullness
    lat = np.clip(1.0 - (x / 33.0) ** 2, 0.0, None) ** 0.5
    bow = 1.0 - 0.9 * np.exp(-0.5 * (x / 2.2) ** 2) + 0.35 * np.exp(-0.5 * ((np.abs(x) - 6.0) / 2.5) ** 2)
    upper = (2.6 * full) * gauss1(meta - 3.8 * bow, 2.3) * lat
    lower = (3.4 * full) * gauss1(meta + 5.0, 3.0) * lat
    border = 0.45 * gauss1(meta - (6.6 + 0.9 * bow), 0.55) * lat
    seal = -1.3 * gauss1(meta, 0.9) * lat
    soft = soft + upper + lower + border + seal
    phil = 0.6 * (gauss1(np.abs(x) - 5.0, 1.6)) * smoothstep(-48.0, -44.0, y) * smoothstep(-33.0, -37.0, y)
    soft = soft + phil
    # chin pad and the groove above it
    soft = soft + 2.0 * gauss(x, y, 0.0, -81.0, 12.0, 8.0)
    soft = soft - 1.6 * gauss(x, y, 0.0, -71.0, 11.0, 2.6)
    # masculine heads carry a little less soft tissue at the cheeks, more at the jaw
    soft = soft + 1.5 * m * _pair(gauss, x, y, 95.0, -80.0, 20.0, 14.0)
    return soft


def _nasolabial_distance(x, y) -> np.ndarray:
    """Signed horizontal distance (canonical) to the nasolabial line (from the nose wing down
    past the mouth corner), positive laterally."""
    ax = np.abs(x)
    t = np.clip((-26.0 - y) / 44.0, 0.0, 1.0)
    line = 19.0 + 15.0 * t + 4.0 * t * t
    return ax - line


def rest_map(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Material (UV) canonical coordinates -> rest coordinates: the mouth slit squeezed shut."""
    dy = MOUTH.squeeze(x, y, MOUTH_REST_OPEN, MOUTH_REST_OPEN, MOUTH_REACH, MOUTH_REACH)
    return np.asarray(x, np.float64), y + dy


def neutral_positions(x: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Neutral positions (..., 3) mm before identity scale, for material canonical (x, y)."""
    qx, qy = rest_map(x, y)
    r = bone_radius(qx, qy, ident) + soft_thickness(qx, qy, ident)
    return directions(qx, qy) * r[..., None]
