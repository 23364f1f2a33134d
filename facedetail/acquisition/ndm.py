"""Normal difference maps (thesis Sec. 3.3): ``NDM = NM_exp - NM_neu``.

Both normal maps must already be aligned (the same pixel is the same point of the face, e.g.
both in UV space); the caller does the alignment. The NDM is a raw 3-vector per pixel, never
renormalised (docs/design.md §3).
"""

from __future__ import annotations

import numpy as np

from facedetail.errors import InputError


def normal_difference_map(nm_exp, valid_exp, nm_neu, valid_neu):
    """NDM = NM_exp - NM_neu (Sec. 3.3).

    nm_exp, nm_neu : (H, W, 3) unit normal maps (same frame, aligned); valid_exp, valid_neu :
    (H, W) bool -> ndm : (H, W, 3) float32 raw difference (0 where not valid); valid : (H, W) bool,
    both valid and finite.
    """
    a, b = np.asarray(nm_exp), np.asarray(nm_neu)
    va, vb = np.asarray(valid_exp), np.asarray(valid_neu)
    if a.ndim != 3 or a.shape[2] != 3:
        raise InputError(None, "nm_exp", f"expected (H, W, 3), got {a.shape}")
    if b.shape != a.shape:
        raise InputError(None, "nm_neu", f"expected {a.shape} like nm_exp (align the maps "
                                         f"first), got {b.shape}")
    for name, v in (("valid_exp", va), ("valid_neu", vb)):
        if v.shape != a.shape[:2] or v.dtype != bool:
            raise InputError(None, name, f"expected {a.shape[:2]} bool, got {v.shape} {v.dtype}")
    a64, b64 = a.astype(np.float64), b.astype(np.float64)
    valid = va & vb & np.all(np.isfinite(a64), axis=2) & np.all(np.isfinite(b64), axis=2)
    ndm = np.where(valid[..., None], np.nan_to_num(a64) - np.nan_to_num(b64), 0.0)
    return ndm.astype(np.float32), valid
