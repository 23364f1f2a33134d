"""The detail compositions (facedetail.synthesis.composition) on heads whose recovered normal maps
are known in closed form: a bowl-shaped neutral, expressions that bulge it, and recovered maps
that are each head's own normals tilted by a known detail field.

- ``departure`` on an expression's own head gives back its recovered normal map exactly;
- ``detail_once`` gives ``normalise(n_head(neutral) + NDM)``, and the thesis's composition counts
  the coarse change twice (farther from the recovered map than ``detail_once``);
- a synthesis at a prototype's markers, from prototypes made under a composition, puts that
  prototype's own detailed normals back on the synthesised head.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from test_synthesis import T, _generic

from facedetail.errors import InputError
from facedetail.formats.mesh_io import TriMesh
from facedetail.synthesis.composition import (
    COMPOSITIONS,
    DEPARTURE,
    DETAIL_ONCE,
    THESIS,
    HeadNormalsUV,
    check_composition,
    detail_maps,
    detailed_normals_uv,
)
from facedetail.synthesis.rbf import MeshDeformer
from facedetail.synthesis.synthesizer import PrototypeSet, Synthesizer
from synthetic_capture.head import MARKER_IDS


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


class _Recon:
    """A reconstruction's reading interface over known heads and recovered maps: expression
    k's coarse head is the RBF of the generic head to its markers (so a synthesis at those
    markers makes the same head), its recovered normals that head's normals tilted by a
    per-expression detail field."""

    def __init__(self, n_expr: int = 4, seed: int = 0, neutral_detail: float = 0.1):
        rng = np.random.default_rng(seed)
        self.generic, self.mv = _generic()
        base = self.generic.vertices[self.mv]
        deform = MeshDeformer(self.generic.vertices, base)
        self.expressions = ["neutral"] + [f"e{k}" for k in range(1, n_expr)]
        self.marker_ids = list(MARKER_IDS)
        self.root = "recon"
        self.doc = {"neutral": "neutral", "held_out": []}
        raster = HeadNormalsUV(self.generic, T)
        uu, vv = np.meshgrid((np.arange(T) + 0.5) / T, (np.arange(T) + 0.5) / T)
        self._markers, self._heads, self._normal = {}, {}, {}
        for k, e in enumerate(self.expressions):
            # the neutral at rest; each expression bulges the markers forward and sideways
            m = base if k == 0 else base + rng.normal(0, 2.0, base.shape) + [0, 0, 4.0 * k]
            self._markers[e] = m
            self._heads[e] = deform(m)
            n_head, mask = raster(self._heads[e])
            assert mask.all()
            # the neutral's recovered map is its head's (no detail of its own) unless asked
            amp = neutral_detail if k == 0 else 0.15
            detail = amp * np.stack([np.sin(2 * np.pi * (k + 1) * uu),
                                     np.cos(2 * np.pi * (k + 2) * vv), 0 * uu], axis=-1)
            self._normal[e] = _unit(n_head + detail).astype(np.float32)

    def markers(self, e):
        return self._markers[e], np.ones(len(self.mv), bool)

    def coarse_mesh(self, e):
        return TriMesh(self._heads[e], self.generic.faces, self.generic.uv)

    def layers(self, e, kind):
        ndm = self._normal[e] - self._normal["neutral"]          # 3.3: N_exp - N_neu
        return {"ndm": ndm, "ndm_valid": np.ones((T, T), bool), "normal": self._normal[e],
                "texture": np.full((T, T, 3), 0.5, np.float32)}


def test_departure_gives_back_the_recovered_map_and_detail_once_counts_the_change_once():
    rec = _Recon()
    plain = _Recon(neutral_detail=0.0)
    raster = HeadNormalsUV(rec.generic, T)
    neutral = rec.coarse_mesh("neutral").vertices
    n0 = raster(neutral)[0]
    for e in rec.expressions[1:]:
        head, uv = rec.coarse_mesh(e).vertices, rec.layers(e, "uv")
        got = {c: detailed_normals_uv(head, rec.generic,
                                      detail_maps(c, uv, head, neutral, raster),
                                      uv["ndm_valid"])[0] for c in COMPOSITIONS}
        np.testing.assert_allclose(got[DEPARTURE], uv["normal"], atol=2e-6)
        np.testing.assert_allclose(got[DETAIL_ONCE], _unit(n0 + uv["ndm"]), atol=2e-6)
        # a neutral without detail of its own: detail_once is the recovered map as well, and the
        # thesis's composition, which adds the head's change again, is degrees from it
        head, uv = plain.coarse_mesh(e).vertices, plain.layers(e, "uv")
        err = {c: np.median(_angle_deg(detailed_normals_uv(
            head, plain.generic,
            detail_maps(c, uv, head, plain.coarse_mesh("neutral").vertices, raster),
            uv["ndm_valid"])[0], uv["normal"])) for c in COMPOSITIONS}
        assert err[DETAIL_ONCE] < 1e-3 and err[DEPARTURE] < 1e-3 and err[THESIS] > 1.0, err


@pytest.mark.parametrize("composition", COMPOSITIONS)
def test_a_synthesis_at_a_prototypes_markers_puts_back_its_detailed_normals(composition):
    rec = _Recon()
    protos = PrototypeSet.from_reconstruction(rec, rec.generic, rec.mv, composition=composition)
    assert protos.composition == composition
    assert protos.without(["e1"]).composition == composition
    raster = HeadNormalsUV(rec.generic, T)
    n0 = raster(rec.coarse_mesh("neutral").vertices)[0]
    synth = Synthesizer(protos)
    for e in rec.expressions[1:]:
        res = synth.synthesize(rec.markers(e)[0])
        np.testing.assert_allclose(res.vertices, rec.coarse_mesh(e).vertices, atol=1e-6)
        normals = detailed_normals_uv(res.vertices, rec.generic, res.ndm_uv, res.valid_uv)[0]
        uv = rec.layers(e, "uv")
        want = {THESIS: _unit(raster(res.vertices)[0] + uv["ndm"]),
                DETAIL_ONCE: _unit(n0 + uv["ndm"]), DEPARTURE: uv["normal"]}[composition]
        np.testing.assert_allclose(normals[res.valid_uv], want[res.valid_uv], atol=1e-4)


def test_an_unknown_composition_is_one_clear_error_and_the_command_line_lists_them_all():
    from facedetail.commands.synthesize import COMPOSITION_CHOICES

    assert COMPOSITION_CHOICES == COMPOSITIONS
    with pytest.raises(InputError, match="composition.*expected one of thesis, detail_once"):
        check_composition("twice")
    rec = _Recon(n_expr=2)
    with pytest.raises(InputError, match="composition"):
        PrototypeSet.from_reconstruction(rec, rec.generic, rec.mv, composition="twice")
    with pytest.raises(InputError, match="composition"):
        detail_maps("twice", rec.layers("e1", "uv"), rec.coarse_mesh("e1").vertices,
                    rec.coarse_mesh("neutral").vertices, SimpleNamespace())
