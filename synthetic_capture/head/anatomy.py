"""The neutral head: a radial surface r(x, y) around the head centre, sculpted from smooth parts.

Two layers, because skin slides over bone when the face moves (expressions.py):
- ``bone_radius(x, y)``: skull, jaw, nose and ear cartilage, eyeballs and the neck, evaluated
  where a skin point *is* (it does not move with the skin);
- ``soft_thickness(x, y)``: soft tissue carried by the skin (lids, lips, cheek pads, brows,
  nose wings), evaluated at the skin point's *rest* coordinates, so it travels with it.
The eye fissures are holes in the soft layer that show the eyeball; the mouth slit is a lens of
skin squeezed shut at rest (``rest_map``) that opens when the jaw drops.

Beyond the face: the cranial vault is an ellipsoid reshaped by smooth lobes on the sphere of
directions (a receding upper forehead, flat temples, parietal eminences, a crown, an occipital
bulge; ``_cranium``); the ears are radial reliefs behind the jaw (helix rim, scapha, antihelix,
concha, tragus, lobe; ``_ear``), single-valued as the whole surface is, so the back of the rim
slopes down to the skull instead of overhanging; the neck is a leaning elliptic cone from under
the skull to a cut plane at the shoulders' start (``_neck``), where the surface turns under and
ends at the open rim (coords.PHI_MIN) inside the cut.

Positions here are before the identity's overall size (world_scale). Canonical coordinates as in
coords.py; radii in mm. Inputs are flat float64 arrays of equal length.
"""

from __future__ import annotations

import numpy as np

from .apertures import Lens
from .coords import R0, directions
from .fields import Bins, gauss, gauss1, smax, smin, smoothstep, window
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


# --- the neck (world mm before world_scale) ---------------------------------------------------
NECK_REF_Y = -80.0              # the height where the column's section is given
NECK_FRONT = (44.0, 0.03)       # z of its front line there, and how far it moves back per mm down
NECK_BACK = (-54.0, 0.15)       # the same for its back line (both back: the column leans forward)
NECK_HALF_WIDTH = (46.0, 0.12)  # its half-width (x) there, and its growth per mm down
NECK_CUT_Y = -205.0             # the cut plane y + NECK_CUT_SLOPE * z = NECK_CUT_Y: the neck's
NECK_CUT_SLOPE = 0.25           # base, lower in front (the sternum) than behind (the nape)
NECK_EDGE = 12.0                # mm, the rounding of the edge where the column meets the cut
NECK_BLEND = (12.0, 28.0)       # mm, the blend of the column into the jaw and skull: at the sides
                                # and back, and in front (a soft angle under the chin)
NECK_FROM_Y = (-40.0, -56.0)    # canonical y over which the neck comes in (rays pointing down;
                                # there the column is deeper inside the head than the blend)
NECK_REACH = 400.0              # mm: rays that stay inside the column this far miss its wall
MISS = 2000.0                   # mm, the distance returned for a ray that misses a part
_BISECTIONS = 32                # NECK_REACH / 2^32: the wall is found to 1e-7 mm


def neck_section(y: np.ndarray, girth: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The neck column's elliptic section at heights y (N,) mm: centre z, half-width (x) and
    half-depth (z), each (N,). The front and back lines and the width are linear in the height:
    the throat runs down and a little back to the sternum, the nape down and further back to the
    shoulders, so the column leans forward (about 5 deg) and widens towards its base. ``girth``
    scales the section about its centre."""
    down = NECK_REF_Y - np.asarray(y, np.float64)
    front = NECK_FRONT[0] - NECK_FRONT[1] * down
    back = NECK_BACK[0] - NECK_BACK[1] * down
    centre = 0.5 * (front + back)
    return centre, girth * (NECK_HALF_WIDTH[0] + NECK_HALF_WIDTH[1] * down), girth * 0.5 * (front - back)


def _neck_wall(d: np.ndarray, girth: float) -> np.ndarray:
    """Distance along rays d (N, 3) to where they leave the neck column (its wall), found by
    bisection on [0, NECK_REACH] (the origin is inside the column and a ray leaves it once: the
    wall spreads more slowly than the rays below the head); MISS for rays that do not leave it."""
    def outside(t):
        zc, ax, az = neck_section(t * d[:, 1], girth)
        return (t * d[:, 0] / ax) ** 2 + ((t * d[:, 2] - zc) / az) ** 2 > 1.0
    lo, hi = np.zeros(len(d)), np.full(len(d), NECK_REACH)
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        out = outside(mid)
        hi = np.where(out, mid, hi)
        lo = np.where(out, lo, mid)
    return np.where(outside(np.full(len(d), NECK_REACH)), 0.5 * (lo + hi), MISS)


def _neck_cut(d: np.ndarray) -> np.ndarray:
    """Distance along rays d (N, 3) to the cut plane under the neck; MISS for rays not towards it."""
    den = d[:, 1] + NECK_CUT_SLOPE * d[:, 2]
    safe = np.where(den < -1e-6, den, -1.0)
    return np.where(den < -1e-6, np.minimum(NECK_CUT_Y / safe, MISS), MISS)


def _neck_blend(x: np.ndarray) -> np.ndarray:
    """Width (mm) of the blend of the neck into the head along rays of canonical x (N,): the
    front value within 37 deg of the front, the side value beyond 72 deg."""
    front = smoothstep(0.3, 0.8, np.cos(np.asarray(x) / R0))
    return NECK_BLEND[0] + (NECK_BLEND[1] - NECK_BLEND[0]) * front


def _neck_mask(y: np.ndarray) -> np.ndarray:
    """How far (mm) the neck is pushed inside the head along rays of canonical latitude y (N,):
    400 for rays that do not point down, 0 below NECK_FROM_Y[1]."""
    return 400.0 * (1.0 - smoothstep(NECK_FROM_Y[0], NECK_FROM_Y[1], y))


def _neck(d: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Radius (mm) of the neck along rays d (N, 3) of canonical latitude y (N,): the column,
    rounded into its cut plane; far inside the head (_neck_mask) for rays that do not point down."""
    return smin(_neck_wall(d, ident.neck_girth), _neck_cut(d), NECK_EDGE) - _neck_mask(y)


def _neck_bound(d: np.ndarray, girth: float, refinements: int = 2) -> np.ndarray:
    """An upper bound (N,) of the neck's radius along rays d (N, 3), cheap where the bisection is
    not: where the rays leave the box (in x and z) that holds the column's section at every
    height from 0 down to NECK_CUT_Y - 50 (below it the cut plane is nearer); then, as often as
    ``refinements``, the box of the sections between 0 and the height where the ray left the
    last box (the section's lines are linear in the height: a box holds the sections between
    two heights if it holds those two; the ray leaves the column within the box)."""
    dx, dy, dz = np.abs(d[:, 0]), d[:, 1], d[:, 2]
    low = np.full(len(d), NECK_CUT_Y - 50.0)
    t = np.full(len(d), MISS)
    for _ in range(refinements + 1):
        zc0, ax0, az0 = neck_section(np.zeros(1), girth)
        zc1, ax1, az1 = neck_section(low, girth)
        x_max = np.maximum(ax0, ax1)
        z_max, z_min = np.maximum(zc0 + az0, zc1 + az1), np.minimum(zc0 - az0, zc1 - az1)
        tx = x_max / np.maximum(dx, 1e-12)
        tz = np.where(dz > 1e-12, z_max / np.maximum(dz, 1e-12),
                      np.where(dz < -1e-12, z_min / np.minimum(dz, -1e-12), MISS))
        t = np.minimum(t, np.minimum(tx, tz))
        low = np.maximum(t * dy, NECK_CUT_Y - 50.0)
    return t


# --- the cranial vault: lobes on the sphere of directions (smooth everywhere, poles included) ---
# (direction, angular width in rad, amplitude as a fraction of the radius, identity factor)
LOBE_POWER = 4                  # the lobes' profile (see _cranium; the code squares twice)
CRANIUM_LOBES = (
    ((0.0, 0.75, 0.66), 0.30, -0.05, "forehead_slope"),    # the upper forehead recedes
    ((0.92, 0.30, 0.25), 0.30, -0.04, None),               # flat temples (mirrored)
    ((0.85, 0.45, -0.28), 0.38, 0.08, None),               # parietal eminences (mirrored)
    ((0.62, 0.78, -0.12), 0.35, 0.05, None),               # the vault's upper sides (mirrored)
    ((0.0, 0.95, -0.30), 0.35, 0.03, None),                # the crown, a little behind the top
    ((0.0, 0.25, -0.97), 0.36, 0.07, "occiput"),           # the occipital bulge
    ((0.0, -0.50, -0.87), 0.30, -0.05, None),              # under it the skull base turns in
)


def _cranium_lobes(ident: Identity) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vault's lobes, mirrored ones twice: unit axes (L, 3), widths (L,) rad, amplitudes (L,)."""
    axes, widths, amps = [], [], []
    for axis, width, amp, factor in CRANIUM_LOBES:
        a = amp * (1.0 if factor is None else getattr(ident, factor))
        for sx in ((1.0, -1.0) if axis[0] != 0.0 else (1.0,)):
            axes.append((sx * axis[0], axis[1], axis[2]))
            widths.append(width)
            amps.append(a)
    axes = np.array(axes, np.float64)
    return axes / np.linalg.norm(axes, axis=1, keepdims=True), np.array(widths), np.array(amps)


def _cranium(d: np.ndarray, ident: Identity) -> np.ndarray:
    """Radius (mm) of the cranial vault along rays d (N, 3): an ellipsoid times 1 + the sum of its
    lobes, amp * (1 - (1 - cos(angle to the axis)) / (LOBE_POWER width^2))^LOBE_POWER where
    positive: 1 on the axis, about a Gaussian of the angle with standard deviation ``width``
    near it, 0 beyond (with its first three derivatives): smooth on the whole sphere."""
    base = _ray_ellipsoid(d, (0.0, 8.0, -4.0), (75.0, 100.0, 94.0))
    f = np.ones(len(d))
    for (ax, ay, az), width, amp in zip(*_cranium_lobes(ident)):   # elementwise: no BLAS threads
        t = np.maximum(1.0 - (1.0 - (d[:, 0] * ax + d[:, 1] * ay + d[:, 2] * az))
                       / (LOBE_POWER * width * width), 0.0)
        t *= t
        f += amp * (t * t)
    return base * f


def bone_radius(x: np.ndarray, y: np.ndarray, ident: Identity) -> np.ndarray:
    """Radius (mm) of the underlying shape along the rays of canonical (x, y), flat (N,)."""
    d = directions(x, y)
    m = ident.masculinity
    jw = ident.jaw_width
    fl = ident.face_length
    sq = 0.93 + 0.14 * m                      # a squarer, wider lower face on male-typical heads
    cranium = _cranium(d, ident)
    face = _ray_ellipsoid(d, (0.0, -34.0 - 14.0 * (fl - 1.0), 8.0),
                          (66.0 * jw, (68.0 + 3.0 * m) * fl, 84.0))
    jaw = _ray_ellipsoid(d, (0.0, -66.0 - 3.0 * m - 40.0 * (fl - 1.0), 18.0),
                         (53.0 * jw * sq, 47.0 * fl, 68.0))
    r = smax(smax(cranium, face, 26.0), jaw, 14.0)
    # the neck, for rays down, where it can come within the blend of the head (elsewhere smax
    # would leave the head exactly as it is)
    low = np.flatnonzero(y < NECK_FROM_Y[0])
    if low.size:
        k = _neck_blend(x[low])
        near = _neck_bound(d[low], ident.neck_girth) - _neck_mask(y[low]) > r[low] - k
        low, k = low[near], k[near]
        r[low] = smax(r[low], _neck(d[low], y[low], ident), k)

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
    # the ears (cartilage: they do not slide with the skin)
    for side in (1.0, -1.0):
        b.add(r, ear_box(side), lambda x, y, side=side: _ear(side * x, y, ident))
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


# --- the ears (canonical centre; mm in the ear's own frame, before world_scale) ---------------
EAR_CENTRE = (185.0, -7.0)      # canonical (x, y) of the left ear's centre (mirrored at -x)
EAR_MM = 0.77                   # mm per canonical unit on the side of the head (radius ~77 mm)
EAR_TILT = np.deg2rad(15.0)     # the ear's long axis leans back at the top
EAR_HALF_LENGTH = 27.0          # mm, centre to the top of the helix / the bottom of the lobe
EAR_HALF_WIDTH = (10.0, 17.0)   # mm, at the lobe and over the upper ear
EAR_REACH = 1.45                # the relief is 0 beyond this normalised distance from the centre
EAR_MAX_SIZE = 1.15             # the ear_size the box around an ear allows for


def _ear_frame(x, y, size: float):
    """Ear coordinates of canonical (x, y) for the left ear (x > 0): across u (mm, + backwards),
    along v (mm, + up), the normalised distance rho from the centre (1 on the outline) and the
    normalised p = u / half-width, q = v / half-length, each (N,)."""
    a = (np.asarray(x) - EAR_CENTRE[0]) * EAR_MM / size
    b = (np.asarray(y) - EAR_CENTRE[1]) * EAR_MM / size
    c, s = np.cos(EAR_TILT), np.sin(EAR_TILT)
    u, v = a * c - b * s, a * s + b * c
    q = v / EAR_HALF_LENGTH
    w = EAR_HALF_WIDTH[0] + (EAR_HALF_WIDTH[1] - EAR_HALF_WIDTH[0]) * smoothstep(-0.9, 0.1, q)
    p = u / w
    return u, v, np.sqrt(p * p + q * q), p, q


def ear_rho(x, y, size: float = 1.0) -> np.ndarray:
    """Normalised distance (N,) of canonical (x, y) from the nearer ear's centre for an ear_size
    (1 on the outline; the relief is 0 beyond EAR_REACH)."""
    return _ear_frame(np.abs(np.asarray(x, np.float64)), y, size)[2]


def ear_box(side: float) -> tuple[float, float, float, float]:
    """Canonical box (x0, x1, y0, y1) outside which an ear's relief is 0 (side +1: left, -1: right)."""
    half_u = EAR_REACH * EAR_HALF_WIDTH[1] * EAR_MAX_SIZE / EAR_MM
    half_v = EAR_REACH * EAR_HALF_LENGTH * EAR_MAX_SIZE / EAR_MM
    c, s = np.cos(EAR_TILT), np.sin(EAR_TILT)
    hx, hy = half_u * c + half_v * s, half_u * s + half_v * c
    x0, x1 = EAR_CENTRE[0] - hx, EAR_CENTRE[0] + hx
    if side < 0:
        x0, x1 = -x1, -x0
    return (float(x0), float(x1), float(EAR_CENTRE[1] - hy), float(EAR_CENTRE[1] + hy))


def _ear(x, y, ident: Identity) -> np.ndarray:
    """Relief (mm, added to the radius) of the left ear at canonical (x, y) (the right ear is the
    same at -x): the pinna stands off the head more and more towards its back edge, where the
    helix rim runs over the top and down the back into the lobe; inside it the scapha groove
    and the antihelix ridge; in front the concha hollow with the ear canal's dimple, the tragus
    before it and the antitragus below it. A single-valued bump: behind the rim the surface
    slopes back down to the skull (a radial surface cannot overhang). 0 beyond EAR_REACH."""
    u, v, rho, p, q = _ear_frame(x, y, ident.ear_size)
    back = smoothstep(0.0, 0.9, p)
    out = smoothstep(1.12 + (EAR_REACH - 1.12) * back, 0.95, rho)   # extent; slope off the back
    inner = smoothstep(1.2, 1.0, rho)
    # the helix runs from the front of the top over it and down the back, fading into the lobe
    helix = smoothstep(-0.7, -0.45, q) * (1.0 - (1.0 - smoothstep(-0.15, 0.25, q))
                                          * (1.0 - smoothstep(-0.45, -0.05, p)))
    stand = 12.0 * smoothstep(-1.1, 0.9, p) * out          # the pinna stands off towards the back
    rim = (3.0 * gauss1(rho - 0.88, 0.06) - 2.2 * gauss1(rho - 0.72, 0.06)) * helix * out
    antihelix = 2.0 * gauss1(rho - 0.56, 0.07) * smoothstep(-0.55, -0.2, q) * smoothstep(-0.7, -0.1, p)
    concha = -7.0 * gauss(u, v, -3.0, -5.0, 6.5, 8.0) - 2.5 * gauss(u, v, -8.5, -4.0, 2.6, 2.6)
    tragus = 3.5 * gauss(u, v, -13.0, -5.0, 2.4, 3.6) + 1.8 * gauss(u, v, -3.5, -15.5, 3.2, 2.6)
    lobe = 3.0 * gauss(u, v, -1.0, -24.0, 5.5, 4.5)
    return ident.ear_protrusion * (stand + rim) + (antihelix + concha + tragus + lobe) * inner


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
