"""A head generator for sweeps while the procedural head package is not there: the analytic
sphere of synthetic_capture.rig.analytic with 10 mm markers. Its default 4 mm markers cover
under 2 px at the tiny preset's 112 px and are not found; 10 mm ones are, so the whole pipeline
(capture, reconstruction, scoring) runs on it. Same API as the head package: make_head, PRESETS.
Workers import it by name (``heads="sweep_heads"``), so tests/ must be on their sys.path.
"""

from synthetic_capture.rig.analytic import PRESETS, REGION_CODES, SphereHead  # noqa: F401

MARKER_DIAMETER_MM = 10.0


def make_head(seed: int, resolution: str = "default") -> SphereHead:
    return SphereHead(seed, resolution, marker_diameter_mm=MARKER_DIAMETER_MM)
