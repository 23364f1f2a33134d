"""Normal-recovery methods by name, with one signature, so the harness can score them side by side.

Every entry is ``fn(image, light_dir, mask, coarse_normals) -> (normals, valid)``:
image : (H, W, 3) float32 linear RGB; light_dir : (3,) or (H, W, 3) unit, towards the light,
camera frame; mask : (H, W) bool; coarse_normals : (H, W, 3) camera-frame unit normals of the
coarse geometry (ignored by "thesis") -> normals : (H, W, 3) float32, valid : (H, W) bool.

- "thesis": Sec. 3.2, Eq. (1)-(2), exactly as written (the baseline);
- "coarse_guided": the coarse geometry gives the low frequencies and the side, an integrable
  height-field detail is fitted to the shading
  (:func:`facedetail.acquisition.normals_guided.recover_normals_guided`);
- "coarse_guided_cone": the same shading, resolved per pixel on the cone n·L = c;
- "coarse_guided_reshade": "coarse_guided", then the albedo x light scale estimated again from
  the recovered normals' shading and the detail solved once more (``reshade=1``), so that a
  groove the coarse surface lacks keeps its contrast for the shading instead of the albedo.
"""

from __future__ import annotations

from functools import partial

from facedetail.acquisition.normals_guided import recover_normals_guided
from facedetail.acquisition.normals_thesis import recover_normals_thesis


def _thesis(image, light_dir, mask, coarse_normals=None):
    return recover_normals_thesis(image, light_dir, mask)


NORMAL_METHODS = {
    "thesis": _thesis,
    "coarse_guided": partial(recover_normals_guided, solver="sfs"),
    "coarse_guided_cone": partial(recover_normals_guided, solver="cone"),
    "coarse_guided_reshade": partial(recover_normals_guided, solver="sfs", reshade=1),
}
