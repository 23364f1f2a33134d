"""Who the head is: a handful of named parameters drawn from the seed.

Even seeds give female-typical heads and odd seeds male-typical ones (masculinity drives size,
jaw, brow ridge, chin and nose), so seeds 0 and 1 are always two clearly different people, as the
retargeting experiment needs (thesis Fig. 26 moves a female's NDM onto a male model). Everything
else varies continuously with the seed: proportions, feature sizes, skin tone (melanin and blood
fractions of a two-layer skin model, see albedo.py) and age, which sets how readily the skin wrinkles.

The proportion parameters added with the skull, ears and neck (face_length .. neck_girth) are
drawn after all the others, so every earlier parameter of a seed is what it was before them.
Each is 1 at the average identity and bounded (jitter clips at 1.8 standard deviations):
  face_length     lower-face height: the chin lower (and a little forward)   0.955 .. 1.045
  forehead_slope  how far the upper forehead recedes (male-typical: more)   0.533 .. 1.613
  occiput         the bulge of the back of the skull                        0.64 .. 1.36
  ear_size        the ears' length and width (male-typical: larger)         0.885 .. 1.12
  ear_protrusion  how far the ears' rims stand off the head                 0.73 .. 1.27
  neck_girth      the neck's width and depth (male-typical: thicker)        0.877 .. 1.13
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np


@dataclass(frozen=True)
class Identity:
    """Identity parameters. Multipliers are 1 for the average head; fractions are in [0, 1]."""

    seed: int | None                # None for the average identity
    masculinity: float = 0.5        # 0 female-typical .. 1 male-typical
    scale: float = 1.0              # overall size
    width: float = 1.0              # x, y, z proportions on top of scale
    height: float = 1.0
    depth: float = 1.0
    nose_length: float = 1.0        # dorsum protrusion
    nose_width: float = 1.0
    brow_ridge: float = 1.0
    cheekbones: float = 1.0
    chin: float = 1.0
    jaw_width: float = 1.0
    lip_fullness: float = 1.0
    eye_prominence: float = 1.0
    cheek_fat: float = 1.0
    melanin: float = 0.06           # epidermal melanin volume fraction
    blood: float = 0.02             # dermal blood volume fraction
    oxygenation: float = 0.75       # blood oxygen saturation
    age: float = 0.5                # 0 young (shallow wrinkles) .. 1 old (deep, early wrinkles)
    iris_melanin: float = 0.6       # 0 blue .. 1 dark brown
    brow_darkness: float = 0.7      # eyebrow hair density
    face_length: float = 1.0        # lower-face height (jaw and chin)
    forehead_slope: float = 1.0     # recession of the upper forehead
    occiput: float = 1.0            # occipital bulge
    ear_size: float = 1.0
    ear_protrusion: float = 1.0     # how far the helix rim stands off the head
    neck_girth: float = 1.0
    shape_noise: tuple = field(default=())   # ((x, y, sx, sy, amplitude_mm), ...) canonical bumps

    def rng(self, component: int) -> np.random.Generator:
        """An independent generator for one component (blemishes, wrinkles...) of this identity."""
        return np.random.default_rng([0 if self.seed is None else self.seed + 1, component])

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["shape_noise"] = [list(map(float, b)) for b in self.shape_noise]
        return d


def average_identity() -> Identity:
    """The average head (the generic head the method deforms is built from it)."""
    return Identity(seed=None)


def sample_identity(seed: int) -> Identity:
    """Identity drawn from ``numpy.random.default_rng(seed)`` (same seed, same identity)."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    male = seed % 2 == 1
    m = rng.uniform(0.65, 0.95) if male else rng.uniform(0.05, 0.35)

    def jitter(s):
        return float(np.clip(1.0 + s * rng.standard_normal(), 1.0 - 1.8 * s, 1.0 + 1.8 * s))

    mel = float(np.exp(rng.uniform(np.log(0.015), np.log(0.30))))
    noise = tuple((float(rng.uniform(-70, 70)), float(rng.uniform(-85, 60)),
                   float(rng.uniform(12, 30)), float(rng.uniform(12, 30)),
                   float(rng.uniform(-1.6, 1.6))) for _ in range(6))
    base = average_identity()
    return replace(
        base, seed=int(seed), masculinity=float(m),
        scale=(0.955 + 0.08 * m) * jitter(0.015),
        width=jitter(0.018), height=jitter(0.018), depth=jitter(0.015),
        nose_length=(0.86 + 0.28 * m) * jitter(0.07), nose_width=(0.9 + 0.2 * m) * jitter(0.06),
        brow_ridge=(0.4 + 1.2 * m) * jitter(0.08), cheekbones=jitter(0.1),
        chin=(0.75 + 0.5 * m) * jitter(0.08), jaw_width=(0.93 + 0.14 * m) * jitter(0.03),
        lip_fullness=(1.15 - 0.3 * m) * jitter(0.08), eye_prominence=jitter(0.06),
        cheek_fat=(1.1 - 0.2 * m) * jitter(0.12),
        melanin=mel, blood=float(rng.uniform(0.012, 0.035)), oxygenation=float(rng.uniform(0.65, 0.85)),
        age=float(rng.uniform(0.2, 0.9)),
        iris_melanin=float(np.clip(rng.uniform(0.0, 1.0) + 2.0 * mel, 0.0, 1.0)),
        brow_darkness=float(rng.uniform(0.55, 0.9)),
        shape_noise=noise,
        # drawn last (keyword arguments are evaluated in order): earlier parameters unchanged
        face_length=jitter(0.025), forehead_slope=(0.7 + 0.6 * m) * jitter(0.15),
        occiput=jitter(0.2), ear_size=(0.96 + 0.08 * m) * jitter(0.045),
        ear_protrusion=jitter(0.15), neck_girth=(0.92 + 0.16 * m) * jitter(0.03))
