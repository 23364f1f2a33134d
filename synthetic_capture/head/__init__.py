"""Procedural heads with exact ground truth, from code and a seed (nothing is downloaded).

    head = make_head(seed, resolution="default" | "tiny")
    g = head.geometry({"inner_brow_raiser": 1.0})    # detailed / smooth meshes, UV maps

See docs/design.md §4 and the module docstrings: coords (the shared UV layout), anatomy
(the neutral shape), expressions (FACS-like controls), wrinkles, skin and albedo, markers,
layout and mesh (vertex placement, scan density), presets.
"""

from facedetail.formats.capture_format import REGION_CODES

from .albedo import LAYERS as ALBEDO_LAYERS
from .expressions import CONTROLS, FACS
from .head import ExpressionGeometry, Head, make_head, template_labels
from .markers import MARKER_IDS
from .presets import PRESETS, Preset
from .wrinkles import FAMILY_NAMES as WRINKLE_FAMILIES

__all__ = ["make_head", "Head", "ExpressionGeometry", "PRESETS", "Preset", "CONTROLS", "FACS",
           "REGION_CODES", "MARKER_IDS", "template_labels", "ALBEDO_LAYERS", "WRINKLE_FAMILIES"]
