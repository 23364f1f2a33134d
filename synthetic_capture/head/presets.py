"""Prototype sets: the expressions a capture records, and held-out ones for scoring synthesis.

``default`` is the thesis's size of prototype set (it used 15-25 prototypes): the neutral, every
control alone at full strength, five at half strength, and eight combinations that read as the
basic emotions. ``held_out`` are random combinations (seeded, so always the same) that the method
must synthesise from the prototypes. ``tiny`` is for tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .expressions import CONTROLS


@dataclass(frozen=True)
class Preset:
    resolution: str                             # head resolution for make_head
    neutral: str                                # the neutral expression's name
    expressions: dict                           # ordered name -> controls; neutral first
    held_out: dict                              # novel expressions, name -> controls
    identities: tuple                           # identity seeds: the subject and a second one


_COMBOS = {
    "surprise": {"inner_brow_raiser": 1.0, "outer_brow_raiser": 1.0, "jaw_drop": 0.6},
    "smile": {"lip_corner_puller": 1.0, "cheek_raiser": 0.8},
    "laugh": {"lip_corner_puller": 1.0, "cheek_raiser": 1.0, "jaw_drop": 0.5, "lid_tightener": 0.3},
    "anger": {"brow_lowerer": 1.0, "lid_tightener": 0.8, "lip_stretcher": 0.4},
    "disgust": {"nose_wrinkler": 1.0, "lip_corner_depressor": 0.6, "brow_lowerer": 0.4},
    "sadness": {"inner_brow_raiser": 0.8, "brow_lowerer": 0.4, "lip_corner_depressor": 0.9},
    "fear": {"inner_brow_raiser": 1.0, "outer_brow_raiser": 0.6, "brow_lowerer": 0.5,
             "lip_stretcher": 0.8, "jaw_drop": 0.3},
    "kiss": {"lip_pucker": 1.0, "eye_closure": 0.6},
}
_HALF = ("inner_brow_raiser", "outer_brow_raiser", "brow_lowerer", "lip_corner_puller", "jaw_drop")
HELD_OUT_SEED = 2006


def _held_out(n: int, seed: int) -> dict:
    """n random combinations of 2-4 controls at activations in [0.3, 0.9], rounded to 0.01."""
    rng = np.random.default_rng(seed)
    out = {}
    for k in range(n):
        names = rng.choice(len(CONTROLS), size=int(rng.integers(2, 5)), replace=False)
        ctr = {CONTROLS[i]: round(float(rng.uniform(0.3, 0.9)), 2) for i in sorted(names)}
        out[f"novel_{k:02d}"] = ctr
    return out


def _default() -> Preset:
    ex = {"neutral": {}}
    ex.update({c: {c: 1.0} for c in CONTROLS})
    ex.update({f"{c}_half": {c: 0.5} for c in _HALF})
    ex.update(_COMBOS)
    return Preset("default", "neutral", ex, _held_out(8, HELD_OUT_SEED), (0, 1))


def _tiny() -> Preset:
    ex = {"neutral": {}, "inner_brow_raiser": {"inner_brow_raiser": 1.0},
          "smile": dict(_COMBOS["smile"]), "anger": dict(_COMBOS["anger"])}
    return Preset("tiny", "neutral", ex, _held_out(2, HELD_OUT_SEED + 1), (0, 1))


PRESETS = {"default": _default(), "tiny": _tiny()}
