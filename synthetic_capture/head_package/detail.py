"""An imported head's geometric wrinkles: heights (mm) along the smooth normal.

``HarnessWrinkles``: the procedural wrinkle model (synthetic_capture.head.wrinkles) of one
identity, evaluated at rest canonical coordinates (mapping.py), driven by harness controls
that the expression's weights give through the package's drives (below). ``MapWrinkles``: the
package's displacement maps (T, T) mm in its UVs; an expression with its own map uses it, any
other the weighted sum of its blendshapes' maps. Either way vertices and texels sample one
function (the maps: bilinear at the vertices' UVs, the texels themselves).

Drives: a blendshape or full-mesh expression named like a harness control drives that control;
ARKIT_DRIVES maps the usual ARKit names; ``[drives]`` in head.toml sets or overrides any. The
controls of an expression are clip(sum_i w_i drive_i, 0, 1).
"""

from __future__ import annotations

import numpy as np

from ..head import wrinkles
from ..head.expressions import CONTROLS
from ..head.fields import Bins
from .texels import bilinear

_HALF = lambda c: {c: 0.5}
ARKIT_DRIVES = {
    "browInnerUp": {"inner_brow_raiser": 1.0},
    "browOuterUpLeft": _HALF("outer_brow_raiser"), "browOuterUpRight": _HALF("outer_brow_raiser"),
    "browDownLeft": _HALF("brow_lowerer"), "browDownRight": _HALF("brow_lowerer"),
    "cheekSquintLeft": _HALF("cheek_raiser"), "cheekSquintRight": _HALF("cheek_raiser"),
    "eyeSquintLeft": _HALF("lid_tightener"), "eyeSquintRight": _HALF("lid_tightener"),
    "eyeBlinkLeft": _HALF("eye_closure"), "eyeBlinkRight": _HALF("eye_closure"),
    "noseSneerLeft": _HALF("nose_wrinkler"), "noseSneerRight": _HALF("nose_wrinkler"),
    "mouthSmileLeft": _HALF("lip_corner_puller"), "mouthSmileRight": _HALF("lip_corner_puller"),
    "mouthFrownLeft": _HALF("lip_corner_depressor"),
    "mouthFrownRight": _HALF("lip_corner_depressor"),
    "mouthStretchLeft": _HALF("lip_stretcher"), "mouthStretchRight": _HALF("lip_stretcher"),
    "mouthPucker": {"lip_pucker": 1.0}, "jawOpen": {"jaw_drop": 1.0},
}


def default_drives(shapes, given: dict) -> dict:
    """shape -> {control: weight}: the package's, else a control of the same name, else the
    ARKit name's; shapes with none drive nothing."""
    out = {}
    for s in shapes:
        if s in given:
            out[s] = dict(given[s])
        elif s in CONTROLS:
            out[s] = {s: 1.0}
        elif s in ARKIT_DRIVES:
            out[s] = dict(ARKIT_DRIVES[s])
    return out


def drive_controls(weights: dict, drives: dict) -> dict:
    """Harness controls {control: activation in [0, 1]} of an expression's weights."""
    acc: dict = {}
    for s, w in weights.items():
        for c, k in drives.get(s, {}).items():
            acc[c] = acc.get(c, 0.0) + w * k
    return {c: float(np.clip(v, 0.0, 1.0)) for c, v in sorted(acc.items()) if v != 0.0}


class HarnessWrinkles:
    """The procedural wrinkles of ``identity`` at vertex and texel rest coordinates."""

    kind = "harness wrinkle model"

    def __init__(self, identity, vertex_q, canvas):
        self.lines = wrinkles.identity_lines(identity)
        self.qx, self.qy = vertex_q
        self.bins = Bins(self.qx, self.qy)
        self.canvas = canvas

    def vertices(self, weights: dict, controls: dict) -> np.ndarray:
        return wrinkles.height(self.lines, controls, self.qx, self.qy, bins=self.bins)

    def texels(self, weights: dict, controls: dict) -> np.ndarray:
        c = self.canvas
        return wrinkles.height(self.lines, controls, c.qx, c.qy, bins=c.bins).reshape(c.T, c.T)

    def regions(self) -> dict:
        c = self.canvas
        return {f.name: wrinkles.in_region(f, c.qx, c.qy).reshape(c.T, c.T)
                for f in wrinkles.FAMILIES}


class MapWrinkles:
    """Displacement maps: key (expression or shape) -> (T, T) float32 mm, row 0 at v = 0."""

    kind = "displacement maps"

    def __init__(self, maps: dict, own: dict, uv: np.ndarray, T: int):
        self.maps, self.own, self.uv, self.T = maps, own, uv, T   # own: expression -> weights
        self.lines = ()

    def map_of(self, weights: dict) -> np.ndarray:
        for e, w in self.own.items():
            if e in self.maps and w == weights:
                return self.maps[e]
        out = np.zeros((self.T, self.T), np.float64)
        for s, w in weights.items():
            if s in self.maps:
                out += w * self.maps[s]
        return out

    def vertices(self, weights: dict, controls: dict) -> np.ndarray:
        m = self.map_of(weights)
        return bilinear(m, self.uv) if np.any(m) else np.zeros(len(self.uv))

    def texels(self, weights: dict, controls: dict) -> np.ndarray:
        return np.asarray(self.map_of(weights), np.float64)

    def regions(self) -> dict:
        return {"displacement": np.any([m != 0 for m in self.maps.values()], axis=0)}
