"""Expression wrinkles: furrows in the skin, a displacement of the mesh along its smooth normal.

Each *family* is a set of furrow lines in rest coordinates (so they ride with the skin) inside a
compact region, drawn per identity from its seed: horizontal forehead furrows (brow raisers:
the inner raiser deepens the middle, the outer one the sides), vertical glabellar lines (brow
lowerer), crow's feet (cheek raiser, and the smile's lip corner puller), nasolabial folds (lip
corner puller), bunny lines on the nose (nose wrinkler) and lip lines (pucker).

A furrow's cross-section is a Ricker profile -D (1 - t^2) exp(-t^2 / 2), t = d / sigma: a groove
of depth D with the skin bunched up beside it, zero on average. Its width (FWHM 1.28 sigma) and
depth are in mm and grow with age; the depth grows with the family's drive as a smoothstep from
an onset (nothing below it, earlier for older skin) to saturation near full activation.
height(x, y) is exactly zero outside a family's region, and when no driving control is active.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .fields import Bins, smoothstep, window
from .identity import Identity


@dataclass(frozen=True)
class Family:
    name: str
    drivers: tuple                 # ((control, weight), ...)
    box: tuple                     # (x0, x1, y0, y1) rest canonical, left side if mirrored
    mirrored: bool
    width_mm: float                # FWHM at age 1
    depth_mm: float                # at full drive, age 1
    onset: float                   # drive below which nothing forms (age 0.5)
    saturation: float = 0.95
    component: int = 0             # identity rng component for this family's lines


FAMILIES = (
    Family("forehead", (("inner_brow_raiser", 1.0), ("outer_brow_raiser", 1.0)),
           (-62.0, 62.0, 34.0, 84.0), False, 2.4, 0.95, 0.25, component=11),
    Family("glabella", (("brow_lowerer", 1.0),), (-16.0, 16.0, 6.0, 36.0), False, 1.7, 0.7, 0.3,
           component=12),
    Family("crows_feet", (("cheek_raiser", 0.85), ("lip_corner_puller", 0.55)),
           (58.0, 90.0, -14.0, 24.0), True, 0.95, 0.35, 0.3, component=13),
    Family("nasolabial", (("lip_corner_puller", 1.0), ("cheek_raiser", 0.3)),
           (14.0, 50.0, -76.0, -22.0), True, 2.7, 1.0, 0.2, component=14),
    Family("bunny", (("nose_wrinkler", 1.0),), (2.0, 20.0, -6.0, 16.0), True, 1.1, 0.35, 0.3,
           component=15),
    Family("lip_lines", (("lip_pucker", 1.0),), (-30.0, 30.0, -72.0, -42.0), False, 0.85, 0.16, 0.35,
           component=16),
)
FAMILY_NAMES = tuple(f.name for f in FAMILIES)
FOREHEAD_SPLIT = 24.0      # canonical |x| where the inner raiser's furrows give way to the outer's
RICKER_FWHM = 1.2818       # FWHM of -(1 - t^2) exp(-t^2/2) in units of sigma


def age_factors(ident: Identity) -> tuple[float, float, float]:
    """(depth, width, onset) multipliers of an identity's age."""
    a = ident.age
    return 0.3 + 0.7 * a, 0.85 + 0.3 * a, 1.25 - 0.5 * a


def activation_curve(drive, onset: float, saturation: float) -> np.ndarray:
    """Depth fraction for a drive in [0, 1]: 0 below onset, smoothstep to 1 at saturation."""
    return smoothstep(onset, saturation, drive)


def family_boxes(f: Family) -> list[tuple]:
    """The family's region boxes (rest canonical), both sides for a mirrored family."""
    x0, x1, y0, y1 = f.box
    return [(x0, x1, y0, y1), (-x1, -x0, y0, y1)] if f.mirrored else [(x0, x1, y0, y1)]


def in_region(f: Family, x, y) -> np.ndarray:
    """True inside the family's region (where its height may be non-zero)."""
    out = np.zeros(np.shape(x), bool)
    for x0, x1, y0, y1 in family_boxes(f):
        out |= (x > x0) & (x < x1) & (y > y0) & (y < y1)
    return out


def _ricker(d, sigma) -> np.ndarray:
    t2 = (d / sigma) ** 2
    return -(1.0 - t2) * np.exp(-0.5 * t2)


def _box_window(x, y, box, soft: float) -> np.ndarray:
    """Compact C1 window: 1 inside the box shrunk by soft, 0 on and outside its edges."""
    x0, x1, y0, y1 = box
    cx, cy, hx, hy = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0), 0.5 * (y1 - y0)
    return window(x - cx, hx, soft) * window(y - cy, hy, soft)


@dataclass(frozen=True)
class Lines:
    """One identity's furrow lines of one family (parameters per line, family specific)."""

    family: Family
    params: np.ndarray              # (K, P)
    sigma: float                    # canonical units
    depth: float                    # mm at full drive
    onset: float
    mm_per_unit: float


@lru_cache(maxsize=None)
def _mm_per_unit(name: str) -> float:
    """mm per canonical rest-coordinate unit at a family's centre on the average neutral head."""
    from .anatomy import bone_radius, soft_thickness
    from .coords import directions
    from .identity import average_identity
    f = next(f for f in FAMILIES if f.name == name)
    x0, x1, y0, y1 = f.box
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    x = np.array([cx - 0.5, cx + 0.5, cx, cx])
    y = np.array([cy, cy, cy - 0.5, cy + 0.5])
    ident = average_identity()
    P = directions(x, y) * (bone_radius(x, y, ident) + soft_thickness(x, y, ident))[:, None]
    return float(0.5 * (np.linalg.norm(P[1] - P[0]) + np.linalg.norm(P[3] - P[2])))


def identity_lines(ident: Identity) -> tuple[Lines, ...]:
    """The furrow lines of every family for an identity (same seed, same lines)."""
    dmul, wmul, omul = age_factors(ident)
    out = []
    for f in FAMILIES:
        rng = ident.rng(f.component)
        mm = _mm_per_unit(f.name)
        sigma = f.width_mm * wmul / RICKER_FWHM / mm
        out.append(Lines(f, _draw(f.name, rng), sigma, f.depth_mm * dmul,
                         float(np.clip(f.onset * omul, 0.05, 0.8)), mm))
    return tuple(out)


def _spread(rng: np.random.Generator, lo: float, hi: float, k: int, gap: float) -> np.ndarray:
    """k sorted random values in [lo, hi] at least ``gap`` apart (furrows that do not merge)."""
    free = max(hi - lo - gap * (k - 1), 0.0)
    cuts = np.sort(rng.uniform(0.0, free, k))
    return lo + cuts + gap * np.arange(k)


def _draw(name: str, rng: np.random.Generator) -> np.ndarray:
    """Random line parameters for a family."""
    if name == "forehead":      # y0, curvature, half length, wave amp, wave freq, phase, gap x
        k = int(rng.integers(3, 6))
        ys = 42.0 + np.cumsum(rng.uniform(8.0, 11.5, k)) - 8.0
        return np.stack([ys, rng.uniform(0.0015, 0.004, k), rng.uniform(38.0, 56.0, k),
                         rng.uniform(0.4, 1.2, k), rng.uniform(0.05, 0.12, k),
                         rng.uniform(0, 2 * np.pi, k), rng.uniform(-30.0, 30.0, k)], 1)
    if name == "glabella":      # x0 (side sign included), lean, y0, y1
        k = int(rng.integers(2, 4))
        xs = np.where(np.arange(k) % 2 == 0, 1.0, -1.0) * np.array([rng.uniform(3.5, 7.5), rng.uniform(3.5, 7.5), 0.0])[:k]
        if k == 3:                       # a second line on one side, clear of the first
            xs[2] = xs[0] + np.sign(xs[0]) * rng.uniform(2.8, 4.0)
        xs = np.sort(xs)
        return np.stack([xs, rng.uniform(-0.08, 0.08, k) + 0.1 * np.sign(xs),
                         rng.uniform(10.0, 14.0, k), rng.uniform(26.0, 32.0, k)], 1)
    if name == "crows_feet":    # angle (rad from outward horizontal), r0, r1
        k = int(rng.integers(3, 6))
        ang = _spread(rng, -0.75, 0.6, k, 0.26)
        return np.stack([ang, rng.uniform(4.0, 7.0, k), rng.uniform(14.0, 22.0, k)], 1)
    if name == "nasolabial":    # offset from the anatomical line, extent along it
        return np.array([[rng.uniform(1.0, 3.0), rng.uniform(0.9, 1.1)]])
    if name == "bunny":         # x at y = 5, slope dx/dy, y0, y1
        k = int(rng.integers(2, 4))
        return np.stack([_spread(rng, 5.5, 12.5, k, 2.6), rng.uniform(-0.9, -0.5, k),
                         rng.uniform(-2.0, 1.0, k), rng.uniform(9.0, 13.0, k)], 1)
    if name == "lip_lines":     # x at the mouth line, lean, length up, length down
        k = int(rng.integers(9, 14))
        xs = _spread(rng, -21.0, 21.0, k, 2.6)
        return np.stack([xs, rng.uniform(-0.12, 0.12, k), rng.uniform(5.0, 11.0, k),
                         rng.uniform(3.0, 8.0, k)], 1)
    raise ValueError(name)


def family_drive(f: Family, controls: dict) -> float:
    """The family's combined drive from the controls, clipped to [0, 1]."""
    return float(np.clip(sum(w * controls.get(c, 0.0) for c, w in f.drivers), 0.0, 1.0))


def _forehead(L: Lines, x, y, controls) -> np.ndarray:
    inner = activation_curve(controls.get("inner_brow_raiser", 0.0), L.onset, L.family.saturation)
    outer = activation_curve(controls.get("outer_brow_raiser", 0.0), L.onset, L.family.saturation)
    side = smoothstep(FOREHEAD_SPLIT - 12.0, FOREHEAD_SPLIT + 12.0, np.abs(x))
    amount = inner * (1.0 - side) + outer * side
    h = np.zeros_like(x)
    for y0, curv, half, wa, wf, ph, gap in L.params:
        line = y0 + curv * x * x + wa * np.sin(wf * x + ph)
        along = window(x, half, 12.0) * (1.0 - 0.85 * np.exp(-0.5 * ((x - gap) / 3.0) ** 2))
        h += along * _ricker(y - line, L.sigma)
    return amount * h


def _glabella(L: Lines, x, y, controls) -> np.ndarray:
    h = np.zeros_like(x)
    for x0, lean, y0, y1 in L.params:
        line = x0 + lean * (y - 0.5 * (y0 + y1))
        along = window(y - 0.5 * (y0 + y1), 0.5 * (y1 - y0), 4.0)
        h += along * _ricker(x - line, L.sigma)
    return h


def _crows_feet(L: Lines, x, y, controls) -> np.ndarray:
    cx, cy = 64.0, 7.0
    dx, dy = np.abs(x) - cx, y - cy
    r = np.hypot(dx, dy)
    th = np.arctan2(dy, dx)
    h = np.zeros_like(x)
    for ang, r0, r1 in L.params:
        along = window(r - 0.5 * (r0 + r1), 0.5 * (r1 - r0), 3.0)
        h += along * _ricker(r * np.sin(th - ang), L.sigma)
    return h


def _nasolabial(L: Lines, x, y, controls) -> np.ndarray:
    from .anatomy import nasolabial
    (off, ext), = L.params
    d, t = nasolabial(x, y)
    along = smoothstep(-0.05, 0.2, t) * smoothstep(ext, 0.7 * ext, t)
    return along * _ricker(d - off, L.sigma)


def _bunny(L: Lines, x, y, controls) -> np.ndarray:
    ax = np.abs(x)
    h = np.zeros_like(x)
    for x5, slope, y0, y1 in L.params:
        line = x5 + slope * (y - 5.0)
        along = window(y - 0.5 * (y0 + y1), 0.5 * (y1 - y0), 2.5)
        h += along * _ricker((ax - line) / np.sqrt(1.0 + slope * slope), L.sigma)
    return h


def _lip_lines(L: Lines, x, y, controls) -> np.ndarray:
    from .anatomy import MOUTH
    s, eta, hu, hl = MOUTH.local(x, y)
    h = np.zeros_like(x)
    for x0, lean, up, down in L.params:
        line = x0 + lean * eta
        along = np.where(eta >= 0.0, window(eta - 0.5 * up, 0.5 * up, 2.0),
                         window(eta + 0.5 * down, 0.5 * down, 2.0))
        h += along * _ricker(x - line, L.sigma)
    return h


_SHAPES = {"forehead": _forehead, "glabella": _glabella, "crows_feet": _crows_feet,
           "nasolabial": _nasolabial, "bunny": _bunny, "lip_lines": _lip_lines}


def height(lines: tuple[Lines, ...], controls: dict, x: np.ndarray, y: np.ndarray,
           bins: Bins | None = None, families: tuple[str, ...] | None = None) -> np.ndarray:
    """Wrinkle height (mm, negative = furrow) at rest coordinates (x, y) (flat (N,)) for one
    expression; only the named families if given. Zero outside the families' regions."""
    out = np.zeros(x.shape)
    b = Bins(x, y) if bins is None else bins
    for L in lines:
        f = L.family
        if families is not None and f.name not in families:
            continue
        drive = family_drive(f, controls)
        depth = L.depth * float(activation_curve(drive, L.onset, f.saturation))
        if f.name == "forehead":
            depth = L.depth if (controls.get("inner_brow_raiser", 0.0) > 0.0 or
                                controls.get("outer_brow_raiser", 0.0) > 0.0) else 0.0
        if depth == 0.0:
            continue
        for box in family_boxes(f):
            i = b.index(*box)
            if i.size == 0:
                continue
            xi, yi = b.x[i], b.y[i]
            w = _box_window(xi, yi, box, 3.0)
            k = w > 0.0
            if not np.any(k):
                continue
            ii = i[k]
            out[ii] += depth * w[k] * _SHAPES[f.name](L, xi[k], yi[k], controls)
    return out
