"""The neutral head: a radial surface r(x, y) around the head centre, sculpted from smooth parts.

Two layers, because skin slides over bone when the face moves (expressions.py):
- ``bone_radius(x, y)``: skull, jaw, nose cartilage and eyeballs, evaluated where a skin point
  *is* (it does not move with the skin);
- ``soft_thickness(x, y)``: soft tissue carried by the skin (lids, lips, cheek pads, brows,
  nose wings), evaluated at the skin point's *rest* coordinates, so it travels with it.
The eye fissures are holes in the soft layer that show the eyeball; the mouth slit is a lens of
skin squeezed shut at rest (``rest_map``) that opens when the jaw drops.

Positions here are before the identity's overall size (world_scale). Canonical coordinates as in
coords.py; radii in mm. Inputs are flat float64 arrays of equal length.
"""

from __future__ import annotations

import numpy as np

from .apertures import Lens
from .coords import directions
from .fields import Bins, gauss, gauss1, smax, smoothstep, window
from .identity import Identity

# --- apertures (canonical) ------------------------------------------------------------------
EYE = Lens(x_in=22.0, y_in=3.6, x_out=62.0, y_out=6.6, h_up=9.4, h_lo=4.2,
           skew_up=-0.2, skew_lo=0.25, bow=0.0, mirrored=True, power=1.25)
MOUTH = Lens(x_in=-27.0, y_in=-57.5, x_out=27.0, y_out=-57.5, h_up=3.0, h_lo=3.0, bow=2.2,
             power=2.0)
MOUTH_REST_OPEN = 0.04          # the sealed slit keeps 4 % of its material height
MOUTH_REACH = 14.0              # how far the lips follow the slit's squeeze (canonical)
EYE_BOX = (14.0, 70.0, -14.0, 32.0)             # canonical box around one eye (x > 0)
MOUTH_BOX = (-40.0, 40.0, -80.0, -36.0)             # the mouth slit and what moves with it
LIPS_BOX = (-60.0, 60.0, -100.0, -15.0)             # where the lips' soft tissue reaches
EYEBALL_RADIUS = 12.0
EYE_CENTRE = np.array([31.5, 4.0, 66.0])   # world mm, left eye (mirror for the right)


def world_scale(ident: Identity) -> np.ndarray:
    """(3,) per-axis size factors of an identity, applied to positions last."""
    return ident.scale * np.array([ident.width, ident.height, ident.depth])


def _ray_ellipsoid(d: np.ndarray, c, a) -> np.ndarray:
    """Distance from the origin along unit rays d (N, 3) to where they leave an ellipsoid."""
    da = d / np.asarray(a, np.float64)
    ca = np.asarray(c, np.float64) / np.asarray(a, np.float64)
    A = np.einsum("ij,ij->i", da, da)
    B = da @ ca
    C = float(ca @ ca) - 1.0
    return (B + np.sqrt(np.maximum(B * B - A * C, 0.0))) / A


def _ray_sphere(d: np.ndarray, c: np.ndarray, radius: float, soft: float = 4.0) -> np.ndarray:
    """Exit distance of rays d (N, 3) from a sphere (centre c (3,)), made smooth at the rim: the
    square root of the discriminant is taken of its softplus (width ``soft`` mm^2), so it is exact
    over the sphere's middle, has no vertical tangent at the rim, and sinks far below the rim
    (minus twice the root of the negative discriminant) for rays that miss."""
    b = d @ c
    disc = b * b - (float(c @ c) - radius * radius)
    hit = np.sqrt(soft * np.logaddexp(0.0, disc / soft))
    miss = np.sqrt(soft * np.logaddexp(0.0, -disc / soft))
    return b + hit - 2.0 * miss


def _neck(d: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance along downward rays to an elliptic cylinder (the neck), semi-axes 50 x 46 around
    z = -14; far inside the head (-400) for rays that do not point down (canonical y > -30)."""
    h = np.hypot(d[:, 0], d[:, 2])
    ok = h > 1e-9
    hx = np.where(ok, d[:, 0] / np.where(ok, h, 1.0), 0.0)
    hz = np.where(ok, d[:, 2] / np.where(ok, h, 1.0), 1.0)
    a2 = (hx / 50.0) ** 2 + (hz / 46.0) ** 2
    b = 14.0 * hz / 46.0 ** 2
    c0 = (14.0 / 46.0) ** 2 - 1.0
    rho = (-b + np.sqrt(b * b - a2 * c0)) / a2            # horizontal distance to the wall
    return rho / np.maximum(h, 0.3) - 400.0 * (1.0 - smoothstep(-30.0, -52.0, y))


def bone_radius(x: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Radius (mm) of the underlying shape along the rays of canonical (x, y), flat (N,)."""
    d = directions(x, y)
    m = ident.masculinity
    jw = ident.jaw_width
    sq = 0.93 + 0.14 * m                      # a squarer, wider lower face on male-typical heads
    cranium = _ray_ellipsoid(d, (0.0, 8.0, -8.0), (75.0, 100.0, 98.0))
    face = _ray_ellipsoid(d, (0.0, -34.0, 8.0), (66.0 * jw, 68.0 + 3.0 * m, 84.0))
    jaw = _ray_ellipsoid(d, (0.0, -66.0 - 3.0 * m, 18.0), (53.0 * jw * sq, 47.0, 68.0))
    r = smax(smax(cranium, face, 26.0), jaw, 14.0)
    neck = _neck(d, y)
    r = smax(r, neck, 12.0)

    b = Bins(x, y)
    # forehead, temples, brow ridge, glabella
    b.add_gauss(r, 5.5 - 3.0 * m, 0.0, 52.0, 42.0, 20.0)
    b.add_gauss(r, -4.0, 72.0, 28.0, 13.0, 15.0, mirrored=True)
    ridge = 1.5 + 4.5 * ident.brow_ridge
    b.add(r, (-66.0, 66.0, -10.0, 65.0),
          lambda x, y: ridge * gauss1(y - (27.0 - 0.0016 * x * x), 5.5) * window(x, 66.0, 30.0))
    b.add_gauss(r, 1.0 + 2.0 * m, 0.0, 20.0, 9.0, 7.0)
    # eye sockets, cheekbones, chin, jaw angles
    b.add_gauss(r, -13.0, 44.0, 7.0, 16.0, 10.5, mirrored=True)
    b.add_gauss(r, 5.0 * ident.cheekbones, 54.0, -15.0, 17.0, 11.0, mirrored=True)
    b.add_gauss(r, 2.0 * ident.cheekbones, 82.0, -12.0, 18.0, 8.0, mirrored=True)
    b.add_gauss(r, 10.0 * ident.chin, 0.0, -86.0, 15.0 + 5.0 * m, 10.0)
    b.add_gauss(r, 1.0 + 6.0 * m, 128.0, -95.0, 20.0, 11.0, mirrored=True)
    # nose dorsum (bone and cartilage): a midline profile with a widening cross-section
    b.add(r, (-70.0, 70.0, -42.0, 50.0), lambda x, y: _dorsum(x, y, ident))
    # individual variation
    for (bx, by, bsx, bsy, amp) in ident.shape_noise:
        b.add_gauss(r, amp, bx, by, bsx, bsy)
    # eyeballs with a corneal bulge, set into the sockets
    push = 1.0 + 0.04 * (ident.eye_prominence - 1.0)
    for side in (1.0, -1.0):
        c = EYE_CENTRE * np.array([side, 1.0, 1.0]) * push
        box = (EYE_BOX[0], EYE_BOX[1]) if side > 0 else (-EYE_BOX[1], -EYE_BOX[0])
        i = b.index(box[0], box[1], EYE_BOX[2], EYE_BOX[3])
        if i.size:
            di = d[i]
            eye = smax(_ray_sphere(di, c, EYEBALL_RADIUS),
                       _ray_sphere(di, c + np.array([0.0, 0.0, 6.3]), 7.8), 1.5)
            r[i] = smax(r[i], eye, 5.0)
    return r


def _dorsum(x, y, ident: Identity) -> np.ndarray:
    yn, yt, ys = 12.0, -19.0, -35.0
    t = (yn - y) / (yn - yt)
    t = 0.5 * (t + np.sqrt(t * t + 0.0004))           # a smooth ramp that starts at the nasion
    rise = 19.5 * ident.nose_length * t ** 1.2 * smoothstep(yn + 12.0, yn, y)
    drop = 1.0 - smoothstep(yt + 2.0, ys + 0.5, y)
    width = (7.0 + 6.5 * np.clip((yn - y) / (yn - ys), 0.0, 1.0) ** 1.5) * ident.nose_width
    root = -2.5 * gauss1(y - (yn + 2.0), 5.0) * gauss1(x, 10.0)
    return rise * drop * np.exp(-1.3 * (x / width) ** 2) + root


def eye_opening(x, y) -> np.ndarray:
    """1 inside the eye fissures (bare eyeball), 0 under the lids, a 0.9-unit ramp between;
    towards the corners, where the fissure is thin, it fades (the lids meet in a shallow fold)."""
    s, eta, hu, hl = EYE.local(x, y)
    return smoothstep(0.0, 0.9, np.minimum(hu - eta, eta + hl)) * smoothstep(0.5, 3.0, hu + hl)


def _skew_gauss(t, s_neg: float, s_pos: float) -> np.ndarray:
    """Gaussian of t with width s_neg for t < 0 and s_pos for t >= 0 (peak 1 at t = 0)."""
    return np.exp(-0.5 * (t / np.where(t < 0.0, s_neg, s_pos)) ** 2)


def nasolabial(x, y) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal distance (canonical) to the nasolabial line, which runs from beside the nose
    wing down past the mouth corner (positive laterally), and the position along it (0 at the
    wing, 1 below the mouth corner)."""
    t = (-26.0 - np.asarray(y)) / 44.0
    line = 19.5 + 15.0 * t + 4.0 * t * t
    return np.abs(x) - line, t


def _eye_soft(x, y) -> np.ndarray:
    s, eta, hu, hl = EYE.local(x, y)
    band = window(s, 1.15, 0.5)
    return (-1.8 * eye_opening(x, y) - 0.7 * gauss1(eta - (hu + 4.5), 1.8) * band
            + 0.5 * gauss1(eta + hl + 1.8, 1.4) * band)


def _nose_soft(x, y, ident: Identity) -> np.ndarray:
    nw = ident.nose_width
    out = 3.2 * gauss(x, y, 0.0, -20.0, 7.5 * nw, 5.5)
    out += 3.6 * (gauss(x, y, 11.0 * nw, -29.5, 5.5, 4.8) + gauss(x, y, -11.0 * nw, -29.5, 5.5, 4.8))
    ring = np.sqrt(((np.abs(x) - 11.0 * nw) / 7.2) ** 2 + ((y + 29.5) / 6.4) ** 2)
    out -= 1.0 * gauss1(ring - 1.0, 0.18) * smoothstep(-22.0, -26.0, y) * smoothstep(0.0, 6.0, np.abs(x))
    out -= 2.5 * (gauss(x, y, 5.5, -33.8, 2.6, 1.3) + gauss(x, y, -5.5, -33.8, 2.6, 1.3))
    return out


def _lips_soft(x, y, ident: Identity) -> np.ndarray:
    """Lips relative to the mouth line: the upper lip slopes up to the nose, the lower lip is
    fuller, both thin out towards the corners; philtrum columns and corner dimples."""
    s, eta, hu, hl = MOUTH.local(x, y)
    full = ident.lip_fullness
    env = np.clip(1.0 - (x / 32.0) ** 2, 0.0, None)
    bow = 1.0 - 0.3 * gauss1(x, 2.5) + 0.22 * (gauss1(x - 6.0, 2.8) + gauss1(x + 6.0, 2.8))
    out = 4.6 * full * _skew_gauss(eta - 3.6 * bow, 2.4, 6.0) * env ** 1.4
    out += 5.0 * full * _skew_gauss(eta + 4.8, 4.2, 2.8) * env ** 1.6
    out += 0.45 * gauss1(eta - 7.2 * bow, 0.6) * env ** 2
    out -= 1.5 * gauss1(eta, 0.8) * env ** 1.2
    out += 0.6 * (gauss1(x - 5.0, 1.7) + gauss1(x + 5.0, 1.7)) * gauss1(y + 41.0, 4.0)
    out -= 0.8 * (gauss(x, y, 30.0, -59.0, 4.5, 5.0) + gauss(x, y, -30.0, -59.0, 4.5, 5.0))
    return out


def soft_thickness(x: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Soft tissue (mm) over the bone at rest coordinates (x, y), flat (N,)."""
    m = ident.masculinity
    soft = np.full(x.shape, 1.8)
    b = Bins(x, y)
    for sx0, sx1 in ((EYE_BOX[0], EYE_BOX[1]), (-EYE_BOX[1], -EYE_BOX[0])):
        b.add(soft, (sx0, sx1, EYE_BOX[2], EYE_BOX[3]), _eye_soft)
    b.add_gauss(soft, 2.2, 44.0, -6.5, 13.0, 4.0, mirrored=True)        # lower lid fill
    b.add(soft, (-62.0, 62.0, 0.0, 42.0),                                 # eyebrows
          lambda x, y: 1.2 * gauss1(y - (21.0 - 0.0012 * x * x), 4.0) * window(x, 62.0, 30.0))
    b.add_gauss(soft, 3.5 * ident.cheek_fat, 40.0, -34.0, 15.0, 13.0, mirrored=True)
    b.add_gauss(soft, 2.5 * ident.cheek_fat, 68.0, -40.0, 18.0, 16.0, mirrored=True)
    b.add(soft, (-50.0, 50.0, -60.0, 10.0), lambda x, y: _nose_soft(x, y, ident))

    def groove(x, y):
        nl, along = nasolabial(x, y)
        return -0.8 * gauss1(nl, 3.2) * smoothstep(-0.05, 0.3, along) * smoothstep(1.1, 0.65, along)
    b.add(soft, (-70.0, 70.0, -80.0, -20.0), groove)
    b.add(soft, LIPS_BOX, lambda x, y: _lips_soft(x, y, ident))
    b.add_gauss(soft, 2.5, 0.0, -84.0, 11.0, 7.5)                        # chin pad
    b.add_gauss(soft, -2.4, 0.0, -72.0, 12.0, 3.2)                       # mentolabial groove
    b.add_gauss(soft, 1.5 * m, 95.0, -80.0, 20.0, 14.0, mirrored=True)
    return soft


def rest_map(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Material (UV) canonical coordinates -> rest coordinates: the mouth slit squeezed shut."""
    qy = np.array(y, np.float64, copy=True)
    reach = MOUTH.h_up + MOUTH_REACH
    sel = np.flatnonzero((np.abs(x) < MOUTH.x_out) & (np.abs(y - MOUTH.y_in) < reach + 4.0))
    if sel.size:
        xs, ys = x[sel], y[sel]
        qy[sel] += MOUTH.squeeze(xs, ys, MOUTH_REST_OPEN, MOUTH_REST_OPEN, MOUTH_REACH, MOUTH_REACH)
    return np.asarray(x, np.float64), qy


def neutral_positions(x: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Neutral positions (N, 3) mm before world_scale, for material canonical (x, y) (N,)."""
    qx, qy = rest_map(x, y)
    r = bone_radius(qx, qy, ident) + soft_thickness(qx, qy, ident)
    return directions(qx, qy) * r[:, None]
