"""The skin albedo: a linear-RGB texture in UV space built from separately labelled layers.

Layers, in compositing order (albedo_layers[name] is each one's additive contribution, so the
texture is their sum; a painted layer's contribution is what it changes on top of the layers
below it, so switching off the top layers gives exactly the texture without them):
  base      one skin tone per identity (skin.py: melanin and blood fractions, colour-science)
  regional  gradual variation: redder cheeks, nose and lip surround, darker under the eyes, a
            little tan on the forehead, mottling, and a beard shadow on male-typical heads
  blemish   moles, freckles and acne spots (chromophore changes, label "blemish")
  scar      one pale, pinkish line (label "blemish")
  brow      eyebrows with a hair streak texture
  lip       the lips' vermilion and the inside of the mouth slit (teeth, tongue, shadow)
  eye       sclera, iris, pupil, lash line
  marker    the blue discs
"""

from __future__ import annotations

import numpy as np

from . import anatomy
from .fields import Bins, gauss1, smoothstep
from .identity import Identity
from .skin import SkinLUT, skin_rgb

LAYERS = ("base", "regional", "blemish", "scar", "brow", "lip", "eye", "marker")


class Canvas:
    """Texel coordinates of a (T, T) UV map: material (mx, my) and rest (qx, qy) canonical, flat."""

    def __init__(self, mx_cols: np.ndarray, my_rows: np.ndarray):
        T = len(mx_cols)
        self.T = T
        self.mx = np.broadcast_to(mx_cols[None, :], (T, T)).ravel().copy()
        self.my = np.broadcast_to(my_rows[:, None], (T, T)).ravel().copy()
        self.qx, self.qy = anatomy.rest_map(self.mx, self.my)
        self.bins = Bins(self.qx, self.qy, cell=6.0)


def _rgb(a) -> np.ndarray:
    return np.asarray(a, np.float64)


class _Stack:
    """Layers being painted: ``below`` is the composite so far, (N, 3) float32."""

    def __init__(self, n: int, base_rgb: np.ndarray):
        self.below = np.empty((n, 3), np.float32)
        self.below[:] = base_rgb
        self.layers = {"base": self.below.copy()}
        self.n = n

    def add(self, name: str, idx: np.ndarray, delta: np.ndarray) -> None:
        """An additive change on texels idx."""
        layer = np.zeros((self.n, 3), np.float32)
        layer[idx] = delta
        self.below[idx] += layer[idx]
        self.layers[name] = layer

    def paint(self, name: str, idx: np.ndarray, alpha: np.ndarray, colour: np.ndarray) -> None:
        """Cover texels idx with colour (.., 3) at coverage alpha (..,)."""
        self.add(name, idx, alpha[:, None] * (colour - self.below[idx]))


REGIONAL_STEP = 4        # the regional variation is smooth: painted on every 4th texel, upsampled
BEARD_FADE = (-104.0, -122.0)   # canonical y: the beard shadow fades out under the chin (the
                                # face region ends at -100; the neck continues below)


def _chromophore_fields(ident: Identity, b: Bins, rng: np.random.Generator):
    """Regional melanin and blood changes and the beard shadow at the points of b, flat."""
    n = b.x.size
    bl, ml = ident.blood, ident.melanin
    dmel, dblood = np.zeros(n), np.zeros(n)
    b.add_gauss(dblood, 0.7 * bl, 40.0, -26.0, 17.0, 13.0, mirrored=True)
    b.add_gauss(dblood, 0.6 * bl, 0.0, -19.0, 9.0, 13.0)
    b.add_gauss(dblood, 0.35 * bl, 0.0, -57.0, 28.0, 11.0)
    b.add_gauss(dmel, 0.12 * ml, 0.0, 60.0, 50.0, 20.0)
    b.add_gauss(dmel, 0.45 * ml, 42.0, -3.5, 13.0, 3.5, mirrored=True)
    for _ in range(10):
        x0, y0 = rng.uniform(-100, 100), rng.uniform(-95, 85)
        sx = rng.uniform(8, 25)
        b.add_gauss(dmel, rng.uniform(-0.12, 0.12) * ml, x0, y0, sx, sx * rng.uniform(0.7, 1.4))
        b.add_gauss(dblood, rng.uniform(-0.15, 0.15) * bl, x0, y0, sx, sx * rng.uniform(0.7, 1.4))
    beard = np.zeros(n)
    if ident.masculinity > 0.5:
        b.add(beard, (-125.0, 125.0, BEARD_FADE[1], -34.0), _beard_mask)
        beard *= 0.28 * (ident.masculinity - 0.5) * 2.0
    return dmel, dblood, beard


def paint_layers(ident: Identity, canvas: Canvas, marker_discs, coarse: Canvas | None = None) -> tuple[dict, dict]:
    """All albedo layers (name -> (T, T, 3) float32) and coverage masks (name -> (T*T,)) for
    the region labels. ``marker_discs`` is a list of (flat texel indices, coverage); ``coarse``
    a canvas REGIONAL_STEP times coarser for the smooth regional layer (None: paint it here)."""
    import cv2
    T = canvas.T
    n = T * T
    rng = ident.rng(21)
    lut = SkinLUT(ident.melanin, ident.blood, ident.oxygenation)
    st = _Stack(n, skin_rgb(ident.melanin, ident.blood, ident.oxygenation))
    masks = {}
    b = canvas.bins
    bl, ml = ident.blood, ident.melanin
    base_rgb = st.layers["base"][0].astype(np.float64)

    # regional: chromophore fields over the face and a beard shadow, smooth: on a coarse grid
    src = canvas if coarse is None else coarse
    dmel, dblood, beard = _chromophore_fields(ident, src.bins, rng)
    reg = lut(ml + dmel, bl + dblood) * (1.0 - beard[:, None] * np.array([1.0, 0.95, 0.7], np.float32))
    if coarse is not None:
        Tc = coarse.T
        up = lambda a: cv2.resize(a.reshape(Tc, Tc, -1).astype(np.float32), (T, T),
                                  interpolation=cv2.INTER_LINEAR).reshape(n, -1)
        reg, dmel, dblood = up(reg), up(dmel)[:, 0].astype(np.float64), up(dblood)[:, 0].astype(np.float64)
    st.add("regional", np.arange(n), reg - base_rgb)

    # blemishes: moles, acne, freckles (chromophore changes); then the scar
    spots_mel, spots_blood, spot_mask = np.zeros(n), np.zeros(n), np.zeros(n)
    avoid = _feature_boxes()
    n_freckles = int(rng.integers(0, 40) + 160 * max(0.0, 0.08 - ml) / 0.08 * rng.uniform(0, 1))
    for kind, count in (("mole", int(rng.integers(3, 9))), ("acne", int(rng.integers(2, 9))),
                        ("freckle", n_freckles)):
        for _ in range(count):
            x0, y0 = _skin_spot(rng, avoid, freckle=(kind == "freckle"))
            if kind == "mole":
                r, dm, db = rng.uniform(0.7, 1.8), rng.uniform(0.5, 1.2), 0.0
            elif kind == "acne":
                r, dm, db = rng.uniform(0.8, 1.8), 0.0, rng.uniform(2.0, 4.0) * bl
            else:
                r, dm, db = rng.uniform(0.35, 0.9), rng.uniform(0.06, 0.18), 0.0
            i = b.index(x0 - r, x0 + r, y0 - r, y0 + r)
            p = smoothstep(1.0, 0.6, np.hypot(b.x[i] - x0, b.y[i] - y0) / r)
            spots_mel[i] += dm * p
            spots_blood[i] += db * p
            spot_mask[i] = np.maximum(spot_mask[i], p)
    idx = np.flatnonzero(spot_mask > 0.0)
    m0, b0 = ml + dmel[idx], bl + dblood[idx]
    st.add("blemish", idx, lut(m0 + spots_mel[idx], b0 + spots_blood[idx]) - lut(m0, b0))

    scar = np.zeros(n)
    sx0, sy0 = _skin_spot(rng, avoid, freckle=False)
    ang, length, width = rng.uniform(0, np.pi), rng.uniform(12.0, 28.0), rng.uniform(1.6, 3.0)
    ca, sa, half = np.cos(ang), np.sin(ang), 0.5 * length

    def scar_fn(x, y):
        t = (x - sx0) * ca + (y - sy0) * sa
        d = -(x - sx0) * sa + (y - sy0) * ca
        return smoothstep(half, half - 3.0, np.abs(t)) * smoothstep(0.5 * width, 0.25 * width, np.abs(d))
    b.add(scar, (sx0 - half - 1, sx0 + half + 1, sy0 - half - 1, sy0 + half + 1), scar_fn)
    idx = np.flatnonzero(scar > 0.0)
    m0, b0, sc = ml + dmel[idx], bl + dblood[idx], scar[idx]
    st.add("scar", idx, lut(m0 * (1.0 - 0.6 * sc), b0 * (1.0 + 1.2 * sc)) - lut(m0, b0))
    masks["blemish"] = np.maximum(np.clip(spot_mask, 0.0, 1.0), scar)
    masks["scar"] = scar

    # eyebrows
    brow = np.zeros(n)
    for x0, x1 in ((12.0, 66.0), (-66.0, -12.0)):
        b.add(brow, (x0, x1, 8.0, 38.0), lambda x, y: _brow_mask(x, y, ident))
    idx = np.flatnonzero(brow > 0.0)
    st.paint("brow", idx, np.clip(ident.brow_darkness * brow[idx], 0.0, 1.0),
             np.broadcast_to(_hair_colour(ident), (len(idx), 3)))
    masks["brow"] = brow

    # lips (rest coordinates) and the inside of the mouth slit (material coordinates)
    lip = np.zeros(n)
    b.add(lip, anatomy.MOUTH_BOX, _vermilion)
    inside = np.zeros(n)
    i = b.index(*anatomy.MOUTH_BOX)
    inside[i] = smoothstep(-0.15, 0.15, anatomy.MOUTH.inside_depth(canvas.mx[i], canvas.my[i]))
    idx = np.flatnonzero((lip > 0.0) | (inside > 0.0))
    lip_col = lut(ml * 0.55, min(bl * 3.2, lut.b[-1])) * np.array([1.0, 0.82, 0.86])
    lam = anatomy.MOUTH.relative_height(canvas.mx[idx], canvas.my[idx])[:, None]
    mouth_col = np.where((lam > 0.06) & (lam < 0.34), _rgb([0.55, 0.5, 0.42]),
                         np.where(lam > 0.62, _rgb([0.22, 0.05, 0.05]), _rgb([0.05, 0.015, 0.015])))
    ins = inside[idx, None]
    st.paint("lip", idx, np.maximum(lip[idx], inside[idx]), lip_col * (1.0 - ins) + mouth_col * ins)
    masks["lip"] = np.maximum(lip, inside)

    # eyes (material coordinates: the fissure)
    eye = np.zeros(n)
    parts = []
    for side in (1.0, -1.0):
        x0, x1 = (anatomy.EYE_BOX[0], anatomy.EYE_BOX[1]) if side > 0 else (-anatomy.EYE_BOX[1], -anatomy.EYE_BOX[0])
        i = b.index(x0, x1, anatomy.EYE_BOX[2], anatomy.EYE_BOX[3])
        a, c = _eye_paint(canvas.mx[i], canvas.my[i], side, ident)
        k = a > 0.0
        eye[i[k]] = a[k]
        parts.append((i[k], a[k], c[k]))
    idx = np.concatenate([p[0] for p in parts])
    st.paint("eye", idx, np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts]))
    masks["eye"] = eye

    # markers
    mk = np.zeros(n)
    for i, cov in marker_discs:
        mk[i] = np.maximum(mk[i], cov)
    idx = np.flatnonzero(mk > 0.0)
    from .markers import MARKER_COLOUR_LINEAR
    st.paint("marker", idx, mk[idx], np.broadcast_to(MARKER_COLOUR_LINEAR, (len(idx), 3)))
    masks["marker"] = mk
    return {k: v.reshape(T, T, 3) for k, v in st.layers.items()}, masks


def _feature_boxes():
    """Canonical boxes where skin blemishes must not go (eyes, brows, lips, nostrils, markers)."""
    from .markers import landmarks
    boxes = [(12, 70, -6, 38), (-70, -12, -6, 38), (-36, 36, -70, -44), (-18, 18, -38, -26)]
    for x, y in landmarks():
        boxes.append((x - 5, x + 5, y - 5, y + 5))
    return boxes


def _skin_spot(rng, avoid, freckle: bool):
    """A random canonical point on facial skin away from the features."""
    for _ in range(200):
        if freckle:     # nose and cheeks
            x, y = rng.normal(0.0, 30.0), rng.normal(-20.0, 12.0)
        else:
            x, y = rng.uniform(-110, 110), rng.uniform(-92, 80)
        if abs(x) > 115 or not -95 < y < 85:
            continue
        if not any(x0 <= x <= x1 and y0 <= y <= y1 for x0, x1, y0, y1 in avoid):
            return float(x), float(y)
    return 90.0, 40.0


def _beard_mask(x, y) -> np.ndarray:
    """Where a beard shadow darkens male skin: upper lip, chin, jaw, lower cheeks, fading out
    under the chin (BEARD_FADE) before the throat."""
    ax = np.abs(x)
    upper_lip = gauss1(ax, 22.0) * smoothstep(-36.0, -42.0, y) * smoothstep(-60.0, -54.0, y)
    jaw = (smoothstep(-40.0, -62.0, y + 0.1 * ax) * smoothstep(125.0, 95.0, ax)
           * smoothstep(BEARD_FADE[1], BEARD_FADE[0], y))
    lips = np.exp(-0.5 * ((y + 57.0) / 5.0) ** 2) * smoothstep(34.0, 26.0, ax)
    return np.clip(upper_lip + jaw - 1.2 * lips, 0.0, 1.0)


def _brow_mask(x, y, ident: Identity) -> np.ndarray:
    """Eyebrow coverage: a band over the brow ridge, thick at the head, tapering at the tail,
    arched; streaked like hair."""
    ax = np.abs(x)
    t = np.clip((ax - 14.0) / 48.0, 0.0, 1.0)
    centre = 21.5 + 5.0 * np.sin(np.pi * np.clip(t * 1.15, 0, 1)) * 0.9 - 2.5 * t
    half = (4.6 - 2.8 * t) * (0.9 + 0.2 * ident.masculinity)
    band = smoothstep(half, 0.55 * half, np.abs(y - centre))
    ends = smoothstep(13.0, 17.0, ax) * smoothstep(64.0, 58.0, ax)
    phase = 0.0 if ident.seed is None else (ident.seed % 97) * 0.37
    along = ax + 0.55 * (y - centre) * (1.0 + t)          # hairs slant up and out
    streak = (0.55 + 0.2 * np.sin(1.9 * along + phase) ** 2 + 0.15 * np.sin(4.3 * along + 2.1 * phase) ** 2
              + 0.1 * np.sin(0.7 * along + 0.3 * y + phase) ** 2)
    return band * ends * streak


def _hair_colour(ident: Identity) -> np.ndarray:
    """Linear RGB of the eyebrow hair (darker for darker skin)."""
    d = np.clip(0.4 + 2.5 * ident.melanin, 0.0, 1.0)
    light = _rgb([0.16, 0.10, 0.06])
    dark = _rgb([0.018, 0.013, 0.011])
    return light * (1 - d) + dark * d


def _vermilion(x, y) -> np.ndarray:
    """Coverage of the lips' red part, rest coordinates (from the mouth line to each border)."""
    s, eta, hu, hl = anatomy.MOUTH.local(x, y)
    env = np.clip(1.0 - (x / 31.0) ** 2, 0.0, None)
    bow = 1.0 - 0.3 * gauss1(x, 2.5) + 0.22 * (gauss1(x - 6.0, 2.8) + gauss1(x + 6.0, 2.8))
    top = 7.2 * bow * env ** 0.6
    bottom = -8.5 * env ** 0.6
    return smoothstep(top + 0.4, top - 0.4, eta) * smoothstep(bottom - 0.6, bottom + 0.6, eta) * smoothstep(0.0, 0.08, env)


def _eye_paint(x, y, side: float, ident: Identity):
    """Eye coverage and colour at material (x, y) inside one eye's box."""
    op = anatomy.eye_opening(x, y)
    s, eta, hu, hl = anatomy.EYE.local(x, y)
    cx, cy = 37.5 * side, 4.7
    r = np.hypot(x - cx, y - cy)
    ang = np.arctan2(y - cy, x - cx)
    sclera = _rgb([0.72, 0.66, 0.6])
    caruncle = _rgb([0.5, 0.2, 0.18])
    inner = smoothstep(24.5, 22.0, np.abs(x))
    col = sclera * (1 - inner[:, None]) + caruncle * inner[:, None]
    blue, brown = _rgb([0.10, 0.19, 0.32]), _rgb([0.11, 0.05, 0.02])
    iris_c = blue * (1 - ident.iris_melanin) + brown * ident.iris_melanin
    fib = 0.75 + 0.25 * np.sin(ang * 37.0 + r) ** 2
    iris = smoothstep(7.3, 6.8, r)
    ring = smoothstep(5.8, 7.2, r) * iris
    pupil = smoothstep(2.5, 2.1, r)
    c_iris = iris_c * fib[:, None] * (1 - 0.5 * ring[:, None])
    col = col * (1 - iris[:, None]) + c_iris * iris[:, None]
    col = col * (1 - pupil[:, None]) + _rgb([0.008, 0.008, 0.008]) * pupil[:, None]
    # lash line just above the upper margin
    lash = gauss1(eta - hu - 0.5, 0.55) * smoothstep(0.95, 0.6, np.abs(s))
    a = np.clip(np.maximum(op, 0.9 * lash), 0.0, 1.0)
    col = np.where((lash > op)[:, None], _rgb([0.02, 0.015, 0.012]), col)
    return a, col
