"""Expression controls modelled on FACS action units, and the coarse skin motion they cause.

Each control (activation a in [0, 1]) moves the skin linearly in a: it slides skin over the bone
(compact C2 displacement fields in rest coordinates, so the soft tissue rides along), adds soft
bulges, narrows or closes the eye fissures, and (jaw drop) rotates the lower face about the jaw
joint, which opens the mouth slit. Wrinkles, the fine scale, are in wrinkles.py.

FACS numbers: inner brow raiser AU1, outer brow raiser AU2, brow lowerer AU4, cheek raiser AU6,
lid tightener AU7, nose wrinkler AU9, lip corner puller AU12, lip corner depressor AU15, lip
stretcher AU20, lip pucker AU18, jaw drop AU26/27, eye closure AU43.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import anatomy
from .coords import directions
from .fields import Bins, bump, smoothstep
from .identity import Identity

CONTROLS = ("inner_brow_raiser", "outer_brow_raiser", "brow_lowerer", "cheek_raiser",
            "lid_tightener", "nose_wrinkler", "lip_corner_puller", "lip_corner_depressor",
            "lip_stretcher", "lip_pucker", "jaw_drop", "eye_closure")
FACS = dict(zip(CONTROLS, ("AU1", "AU2", "AU4", "AU6", "AU7", "AU9", "AU12", "AU15", "AU20",
                           "AU18", "AU26", "AU43")))


@dataclass(frozen=True)
class Mover:
    """Skin slide: displacement (dx, dy) (canonical) at (x0, y0), fading to 0 at radii (sx, sy).
    Mirrored movers act on both sides with dx reversed on the right (x < 0)."""

    x0: float
    y0: float
    sx: float
    sy: float
    dx: float
    dy: float
    mirrored: bool = True


@dataclass(frozen=True)
class Bulge:
    """Soft bulge of ``amp`` mm at (x0, y0) with radii (sx, sy)."""

    x0: float
    y0: float
    sx: float
    sy: float
    amp: float
    mirrored: bool = True


@dataclass(frozen=True)
class ControlSpec:
    movers: tuple = ()
    bulges: tuple = ()
    eye_close_up: float = 0.0    # reduction of the upper fissure's opening at full activation
    eye_close_lo: float = 0.0
    jaw_deg: float = 0.0         # jaw rotation at full activation


SPECS = {
    "inner_brow_raiser": ControlSpec(movers=(Mover(14, 25, 22, 24, 0.0, 7.0),)),
    "outer_brow_raiser": ControlSpec(movers=(Mover(43, 22, 24, 22, 1.0, 6.0),)),
    "brow_lowerer": ControlSpec(movers=(Mover(20, 22, 24, 18, -3.5, -4.0),),
                                bulges=(Bulge(0, 19, 11, 10, 1.2, False), Bulge(20, 22, 16, 9, 0.9))),
    "cheek_raiser": ControlSpec(movers=(Mover(42, -13, 26, 22, 0.0, 4.5),),
                                bulges=(Bulge(42, -8, 17, 10, 2.0),), eye_close_lo=0.45),
    "lid_tightener": ControlSpec(bulges=(Bulge(44, -2, 13, 5, 0.8),),
                                 eye_close_up=0.25, eye_close_lo=0.6),
    "nose_wrinkler": ControlSpec(movers=(Mover(11, -20, 15, 22, 0.0, 3.5), Mover(9, 10, 11, 11, -1.0, -2.0),
                                         Mover(10, -43, 17, 11, 0.0, 2.0)),
                                 bulges=(Bulge(9, 2, 7, 8, 0.7),)),
    "lip_corner_puller": ControlSpec(movers=(Mover(28, -58, 27, 23, 7.0, 6.0),),
                                     bulges=(Bulge(38, -42, 18, 14, 2.5),)),
    "lip_corner_depressor": ControlSpec(movers=(Mover(28, -60, 21, 21, 1.0, -5.0),)),
    "lip_stretcher": ControlSpec(movers=(Mover(28, -58, 25, 19, 6.0, -1.0),),
                                 bulges=(Bulge(0, -58, 27, 9, -1.2, False),)),
    "lip_pucker": ControlSpec(movers=(Mover(17, -58, 24, 17, -6.0, 0.0),),
                              bulges=(Bulge(0, -58, 25, 15, 5.0, False),)),
    "jaw_drop": ControlSpec(jaw_deg=12.0),
    "eye_closure": ControlSpec(eye_close_up=0.95, eye_close_lo=0.3),
}

EYE_REACH_UP, EYE_REACH_LO = 22.0, 6.0
EYE_MIN_OPEN = 0.05
JAW_PIVOT = np.array([0.0, -12.0, 0.0])     # world mm (before scale); rotation about +X
MOUTH_CAVITY_MM = 14.0


def check_controls(controls: dict) -> dict[str, float]:
    """Validated copy of a controls dict (name in CONTROLS -> float in [0, 1])."""
    if not isinstance(controls, dict):
        raise ValueError(f"controls: expected a dict of control name -> activation, got {type(controls).__name__}")
    out = {}
    for k, v in controls.items():
        if k not in CONTROLS:
            raise ValueError(f"controls.{k}: unknown control; expected one of {', '.join(CONTROLS)}")
        v = float(v)
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"controls.{k}: activation {v} outside [0, 1]")
        out[k] = v
    return out


def _mirror(x0: float, mirrored: bool):
    return ((x0, 1.0), (-x0, -1.0)) if mirrored and x0 != 0.0 else ((x0, 1.0),)


def slides(b: Bins, controls: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skin slide (dx, dy) and soft bulge (mm) at the rest points of ``b``, each (N,)."""
    n = b.x.size
    dx, dy, bul = np.zeros(n), np.zeros(n), np.zeros(n)
    for name, a in controls.items():
        spec = SPECS[name]
        if a == 0.0:
            continue
        for mv in spec.movers:
            for cx, sgn in _mirror(mv.x0, mv.mirrored):
                i = b.index(cx - mv.sx, cx + mv.sx, mv.y0 - mv.sy, mv.y0 + mv.sy)
                if i.size:
                    w = a * bump(b.x[i], b.y[i], cx, mv.y0, mv.sx, mv.sy)
                    dx[i] += sgn * mv.dx * w
                    dy[i] += mv.dy * w
        for bg in spec.bulges:
            for cx, _ in _mirror(bg.x0, bg.mirrored):
                b.add(bul, (cx - bg.sx, cx + bg.sx, bg.y0 - bg.sy, bg.y0 + bg.sy),
                      lambda x, y, cx=cx, bg=bg: a * bg.amp * bump(x, y, cx, bg.y0, bg.sx, bg.sy))
    return dx, dy, bul


def eye_openings(controls: dict) -> tuple[float, float]:
    """Opening fractions (upper, lower) of the eye fissures."""
    up = 1.0 - sum(a * SPECS[k].eye_close_up for k, a in controls.items())
    lo = 1.0 - sum(a * SPECS[k].eye_close_lo for k, a in controls.items())
    return max(up, EYE_MIN_OPEN), max(lo, EYE_MIN_OPEN)


def jaw_angle(controls: dict) -> float:
    """Jaw rotation in radians."""
    return np.deg2rad(sum(a * SPECS[k].jaw_deg for k, a in controls.items()))


def jaw_weight(mx: np.ndarray, my: np.ndarray) -> np.ndarray:
    """How much of the jaw's rotation a skin point follows, from its material coordinates:
    0 on the upper lip and above, 1 on the lower lip and chin, across the mouth slit a smooth
    ramp (it opens as a lens), widening over the cheeks beyond the mouth corners, fading
    towards the ears and the neck."""
    s, eta, hu, hl = anatomy.MOUTH.local(mx, my)
    reach = hu + 22.0 * (mx / anatomy.MOUTH.x_out) ** 2
    w = smoothstep(reach, -reach, eta)
    return w * smoothstep(150.0, 115.0, np.abs(mx)) * smoothstep(-114.0, -98.0, my)


def mouth_cavity(mx: np.ndarray, my: np.ndarray, angle: float) -> np.ndarray:
    """Inward push (mm, <= 0) of the mouth slit's inside as the jaw opens (0 at rest)."""
    if angle == 0.0:
        return np.zeros_like(mx)
    s, eta, hu, hl = anatomy.MOUTH.local(mx, my)
    lam = np.clip((hu - eta) / np.maximum(hu + hl, 1e-9), 0.0, 1.0)
    inside = (eta < hu) & (eta > -hl)
    open_frac = min(angle / np.deg2rad(SPECS["jaw_drop"].jaw_deg), 1.0)
    depth = MOUTH_CAVITY_MM * open_frac * np.clip(1.0 - s * s, 0.0, None)
    return np.where(inside, -depth * np.sin(np.pi * lam) ** 2, 0.0)


def rotate_jaw(P: np.ndarray, w: np.ndarray, angle: float) -> np.ndarray:
    """Blend each point (N, 3) towards its jaw-rotated position by its weight w (N,)."""
    if angle == 0.0:
        return P
    c, s = np.cos(angle), np.sin(angle)
    rel = P - JAW_PIVOT
    rot = np.stack([rel[:, 0], rel[:, 1] * c - rel[:, 2] * s, rel[:, 1] * s + rel[:, 2] * c], axis=1)
    return P + w[:, None] * (rot - rel)


@dataclass
class Rest:
    """Per-point data that does not change with expression: material and rest coordinates,
    soft tissue, the neutral bone radius and neutral positions (all flat)."""

    mx: np.ndarray
    my: np.ndarray
    qx: np.ndarray
    qy: np.ndarray
    soft: np.ndarray
    bone: np.ndarray
    neutral: np.ndarray      # (N, 3) before world scale
    bins: Bins

    @classmethod
    def build(cls, mx: np.ndarray, my: np.ndarray, ident: Identity) -> "Rest":
        mx, my = np.asarray(mx, np.float64).ravel(), np.asarray(my, np.float64).ravel()
        qx, qy = anatomy.rest_map(mx, my)
        soft = anatomy.soft_thickness(qx, qy, ident)
        bone = anatomy.bone_radius(qx, qy, ident)
        neutral = directions(qx, qy) * (bone + soft)[:, None]
        return cls(mx, my, qx, qy, soft, bone, neutral, Bins(qx, qy))


def positions(rest: Rest, controls: dict, ident: Identity) -> np.ndarray:
    """Wrinkle-free positions (N, 3) mm before world scale for one expression."""
    controls = {k: v for k, v in controls.items() if v != 0.0}
    if not controls:
        return rest.neutral.copy()
    dx, dy, bul = slides(rest.bins, controls)
    up, lo = eye_openings(controls)
    if up < 1.0 or lo < 1.0:
        for x0, x1 in ((anatomy.EYE_BOX[0], anatomy.EYE_BOX[1]), (-anatomy.EYE_BOX[1], -anatomy.EYE_BOX[0])):
            i = rest.bins.index(x0, x1, anatomy.EYE_BOX[2] - 8.0, anatomy.EYE_BOX[3] + 10.0)
            if i.size:
                dy[i] += anatomy.EYE.squeeze(rest.qx[i], rest.qy[i], up, lo, EYE_REACH_UP, EYE_REACH_LO)
    angle = jaw_angle(controls)
    moved = np.flatnonzero((dx != 0.0) | (dy != 0.0) | (bul != 0.0))
    P = rest.neutral.copy()
    if moved.size:
        px, py = rest.qx[moved] + dx[moved], rest.qy[moved] + dy[moved]
        r = anatomy.bone_radius(px, py, ident) + rest.soft[moved] + bul[moved]
        P[moved] = directions(px, py) * r[:, None]
    if angle != 0.0:
        j = anatomy.MOUTH_BOX
        i = rest.bins.index(j[0], j[1], j[2], j[3])
        cav = mouth_cavity(rest.mx[i], rest.my[i], angle)
        k = cav != 0.0
        if np.any(k):
            ii = i[k]
            d = P[ii] / np.linalg.norm(P[ii], axis=1, keepdims=True)
            P[ii] += d * cav[k][:, None]
        w = jaw_weight(rest.mx, rest.my)
        sel = np.flatnonzero(w > 0.0)
        P[sel] = rotate_jaw(P[sel], w[sel], angle)
    return P
