"""Region labels in UV space (facedetail's REGION_CODES): what each texel of the skin is."""

from __future__ import annotations

import numpy as np

from facedetail.formats.capture_format import REGION_CODES

# later entries win where regions overlap
_ORDER = (("blemish", 0.5), ("brow", 0.3), ("lip", 0.5), ("eye", 0.5), ("marker", 0.5))


def label_map(masks: dict, T: int, covered: np.ndarray | None = None) -> np.ndarray:
    """(T, T) uint8 labels from albedo coverage masks (name -> (T*T,) in [0, 1]): skin where
    nothing else is, background outside the UV layout (``covered`` False)."""
    lab = np.full(T * T, REGION_CODES["skin"], np.uint8)
    for name, thr in _ORDER:
        m = masks.get(name)
        if m is not None:
            lab[np.asarray(m).ravel() > thr] = REGION_CODES[name]
    lab = lab.reshape(T, T)
    if covered is not None:
        lab[~covered] = REGION_CODES["background"]
    return lab
