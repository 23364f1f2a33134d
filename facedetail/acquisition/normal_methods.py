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
  groove the coarse surface lacks keeps its contrast for the shading instead of the albedo;
- "coarse_guided_depth": "coarse_guided_reshade" with the dense stereo's own depths as a weak
  data term on the detail height (``depth=``, ``depth_weight``), which lets the albedo x light
  scale come from a wider low-pass and the detail be smoothed less (DEPTH_PARAMETERS). It needs
  ``depth`` (normals_guided.depth_detail_px), so it runs on the stereo coarse stage alone
  (DEPTH_NORMALS; without ``depth`` it is "coarse_guided_reshade" with those parameters).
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

#: "coarse_guided_depth"'s parameters beside the defaults of recover_normals_guided (albedo
#: sigma 8 px, smoothness 0.003). Chosen on 5 of the default preset's speckle expressions
#: (inner_brow_raiser, brow_lowerer, nose_wrinkler, lip_corner_puller, outer_brow_raiser; UV NDM
#: wrinkle median, stereo heads): reshade alone 4.842°, with the depth term at weight 1e-3
#: 4.623°, and the wider low-pass and lighter smoothing 4.276°; the same two without the depth
#: term 4.776° and 4.688° (each alone), and weights 3e-3 and 1e-2 worse (the stereo flattens the
#: relief below ~5 px: its regression on the truth's is 0.04-0.2 there). On the 28 other
#: expressions of that capture (the full run's reconstructions, texels both share): 3.970° ->
#: 3.799° against 6.692° for none.
#: The screening length follows the low-pass (recover_normals_guided's screen_px default): 16 px.
DEPTH_PARAMETERS = {"albedo_sigma_px": 16.0, "smoothness": 0.001, "depth_weight": 1e-3}
NORMAL_METHODS["coarse_guided_depth"] = partial(recover_normals_guided, solver="sfs", reshade=1,
                                                **DEPTH_PARAMETERS)
#: the normal methods that take the dense stereo's depths (``depth=``)
DEPTH_NORMALS = ("coarse_guided_depth",)
#: what a DEPTH_NORMALS method runs instead where the stereo matched the ordinary frames: their
#: depths are too noisy for it. Default preset, plain frames, stereo head (center view), 10
#: wrinkled expressions, UV NDM wrinkle median: coarse_guided_depth 9.63° against 6.31° for
#: coarse_guided_reshade and 8.25° for none.
DEPTH_FALLBACK = "coarse_guided_reshade"


def depth_fallback(name: str, stereo_frames: str | None) -> str | None:
    """Why the normal method ``name`` runs as DEPTH_FALLBACK on a coarse stage whose stereo
    matched ``stereo_frames`` ("speckle", "plain"; None: no stereo), or None if it runs as
    itself (a recorded degradation, reconstruction.json)."""
    if name in DEPTH_NORMALS and stereo_frames != "speckle":
        return (f"normals: {name} needs the stereo of the speckle frames (these are "
                f"{stereo_frames or 'not stereo'}); ran {DEPTH_FALLBACK}")
    return None
