"""HeadPackage: a loaded head package, usable wherever the capture takes a head generator.

It has what synthetic_capture.capture.head_generator requires of a module (``make_head``,
``PRESETS``) and what the capture uses when present (``template_labels``, ``REGION_CODES``),
plus ``package_fingerprint()`` (the resume check) and ``description()`` (capture.json's
``extra.head``). PRESETS has "default" and "tiny" (the head's resolution); both render the
package's expressions (neutral first) and held-out ones; one identity (the subject), so the
run's retargeting score, which needs a second identity's true expressions, is not computed.
"""

from __future__ import annotations

import hashlib
from functools import cached_property
from pathlib import Path

import numpy as np

from facedetail.formats.capture_format import REGION_CODES

from ..head import head as procedural
from ..head.albedo import Canvas
from ..head.identity import average_identity
from ..head.layout import face_mask
from ..head.presets import Preset
from . import mapping, painting
from .detail import default_drives
from .generic import generic_head
from .imported import ImportedHead, marker_transfer
from .load import load
from .spec import read_spec
from .texels import fill_uncovered, texel_lookup

RESOLUTIONS = ("default", "tiny")


class HeadPackage:
    """A head package folder (or its head.toml), read and checked on construction (every
    InputError before anything is written)."""

    __name__ = "synthetic_capture.head_package"

    def __init__(self, path):
        self.spec = read_spec(path)
        self.loaded = load(self.spec)
        self.path = self.spec.root
        self.REGION_CODES = dict(REGION_CODES)
        self.drives = default_drives(self.spec.shapes, self.spec.drives)
        lo = self.loaded
        self._map = None
        if self.spec.uv_layout == "own":
            names = list(lo.landmarks)
            self._map = mapping.LandmarkMap(names, np.array([lo.landmarks[k] for k in names]))
        exprs = {"neutral": {}, **self.spec.expressions}
        self.PRESETS = {r: Preset(r, "neutral", exprs, dict(self.spec.held_out), (0,))
                        for r in RESOLUTIONS}
        self._heads: dict = {}

    # --- the module interface --------------------------------------------------------------
    def make_head(self, seed: int = 0, resolution: str = "default") -> ImportedHead:
        from facedetail.errors import InputError
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError(None, "seed", f"expected a non-negative integer, got {seed!r}")
        if resolution not in RESOLUTIONS:
            raise InputError(None, "resolution", f"expected one of {', '.join(RESOLUTIONS)}, "
                                                 f"got {resolution!r}")
        key = (int(seed) if self.spec.identity_seed is None else -1, resolution)
        if key not in self._heads:
            self._heads = {key: ImportedHead(self, int(seed), resolution)}   # keep one
        return self._heads[key]

    def all_weights(self) -> dict:
        """Every expression the package renders (prototypes, then held-out): name -> weights."""
        return {**self.spec.expressions, **self.spec.held_out}

    def template_labels(self, T: int = 512) -> np.ndarray:
        """(T, T) uint8: the generic head's brows, lips and eyes in the package's UVs (the
        average identity's, placed like every harness layer), as the procedural
        template_labels."""
        if self._map is None:
            return procedural.template_labels(T)
        lo = self.loaded
        tex = texel_lookup(lo.mesh.uv, lo.mesh.faces, T)
        canvas = self.canvas(T, lo.mesh.uv, lo.mesh.faces, lo.neutral, tex)
        _, masks = painting.painted(average_identity(), canvas, [], None)
        return painting.labels_of(masks, T, tex[2], keep=painting.TEMPLATE_REGIONS)

    # --- where the harness's layers go (mapping.py) -----------------------------------------
    def material(self, uv: np.ndarray, P: np.ndarray):
        """Material canonical (mx, my) of surface points given by their UVs (N, 2) and their
        neutral positions (N, 3) mm."""
        if self._map is None:
            return mapping.uv_to_material(np.asarray(uv, np.float64))
        return self._map(P)

    def canvas(self, T: int, uv, faces, neutral, tex) -> Canvas:
        """The painting canvas of a (T, T) map: the harness layout's, or each texel's mapped
        coordinates (uncovered texels take their nearest covered texel's)."""
        if self._map is None:
            return painting.harness_canvas(T)
        tv, bary, covered = tex
        P = sum(neutral[tv[:, k]] * bary[:, k:k + 1].astype(np.float64) for k in range(3))
        mx, my = np.zeros(T * T), np.zeros(T * T)
        mx[covered], my[covered] = self._map(P[covered])
        m = fill_uncovered(np.stack([mx, my], 1), covered, T)
        return painting.PointCanvas(m[:, 0], m[:, 1], T)

    def coarse_canvas(self, T: int, uv, faces, neutral) -> Canvas:
        from ..head.albedo import REGIONAL_STEP
        if self._map is None:
            return painting.harness_coarse_canvas(T)
        Tc = T // REGIONAL_STEP
        return self.canvas(Tc, uv, faces, neutral, texel_lookup(uv, faces, Tc))

    # --- markers and the generic head --------------------------------------------------------
    def marker_vertices(self) -> np.ndarray:
        """(M,) coarse vertex of each standard marker: the package's marker, else its landmark
        of the same id, else the face vertex nearest the standard position (mapping.py)."""
        lo = self.loaded
        V0 = len(lo.mesh.uv)
        mx, my = self.material(lo.mesh.uv, lo.neutral)
        moved = marker_transfer((mx, my), face_mask(mx, my))
        out = moved.copy()
        for k, mid in enumerate(procedural.MARKER_IDS):
            if mid in lo.markers:
                out[k] = lo.markers[mid]
            elif mid in self._landmark_vertices:
                out[k] = self._landmark_vertices[mid]
        assert out.max() < V0
        return out

    @cached_property
    def _landmark_vertices(self) -> dict:
        from .load import _point
        return {k: _point(self.spec, self.loaded.raw, v, f"landmarks.{k}")[0]
                for k, v in self.spec.landmarks.items()}

    @cached_property
    def generic(self):
        """(TriMesh, how it was made) of the generic head (generic.py)."""
        lo = self.loaded
        return generic_head(lo.neutral, lo.identities, lo.mesh.faces, lo.mesh.uv, lo.mesh.weld,
                            self._landmark_vertices)

    # --- what the capture records -------------------------------------------------------------
    def package_fingerprint(self) -> dict:
        """sha256 of head.toml and every file it names (a resume must see the same package)."""
        s = self.spec
        files = [s.toml, s.neutral, *s.shapes.values(), *s.identities.values(),
                 *s.displacement.values(), *([s.albedo] if s.albedo else [])]
        return {"path": str(s.root),
                "files": {str(Path(f).relative_to(s.root)) if Path(f).is_relative_to(s.root)
                          else str(f): hashlib.sha256(Path(f).read_bytes()).hexdigest()
                          for f in dict.fromkeys(files)}}

    def description(self) -> dict:
        s, lo = self.spec, self.loaded
        given = sorted(lo.markers)
        lm = sorted(set(s.landmarks) - set(given))
        return {
            "source": "head package", "name": s.name, "path": str(s.root),
            "units": s.units, "align": s.align, "frame": lo.frame.as_dict(),
            "uv_layout": s.uv_layout,
            "placement": ("the harness UV layout (exact)" if self._map is None else
                          "landmarks: ray projection + thin-plate spline on "
                          f"{len(s.landmarks)} landmarks"),
            "albedo": "package texture" if s.albedo else "harness layers",
            "markers": {"given": given, "from_landmarks": lm,
                        "transferred": sorted(set(procedural.MARKER_IDS) - set(given) - set(lm))},
            "expressions": {k: ("mesh" if not s.shape_fields.get(k, "blendshapes.")
                                .startswith("blendshapes.") else "blendshapes")
                            for k in self.all_weights()},
            "blendshapes": [k for k, f in s.shape_fields.items() if f.startswith("blendshapes.")],
            "drives": self.drives,
            "generic_head": self.generic[1],
        }


def load_package(path) -> HeadPackage:
    """Read and check a head package (a folder with head.toml, or the file itself)."""
    return HeadPackage(path)
