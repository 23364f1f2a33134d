"""Thesis Ch. 4 end to end on synthetic prototypes whose answers are known."""

import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.formats.mesh_io import TriMesh
from facedetail.synthesis.blend_weights import BlendNotConverged, blend_weights_active_set
from facedetail.synthesis.regions import REGIONS
from facedetail.synthesis.synthesizer import PrototypeSet, Synthesizer
from synthetic_capture.head import MARKER_IDS  # noqa: E402  (the one list of ids)

# UV positions of the markers (u right = subject's right to left as seen, v up)
MARKER_UV = {
    "forehead_l": (0.65, 0.85), "forehead_c": (0.5, 0.88), "forehead_r": (0.35, 0.85),
    "glabella": (0.5, 0.72), "brow_inner_l": (0.58, 0.72), "brow_outer_l": (0.72, 0.72),
    "brow_inner_r": (0.42, 0.72), "brow_outer_r": (0.28, 0.72), "eye_outer_l": (0.72, 0.63),
    "eye_inner_l": (0.58, 0.63), "eye_inner_r": (0.42, 0.63), "eye_outer_r": (0.28, 0.63),
    "cheekbone_l": (0.72, 0.52), "cheekbone_r": (0.28, 0.52), "cheek_l": (0.68, 0.40),
    "cheek_r": (0.32, 0.40), "nose_tip": (0.5, 0.48), "nose_wing_l": (0.56, 0.45),
    "nose_wing_r": (0.44, 0.45), "mouth_corner_l": (0.6, 0.32), "mouth_corner_r": (0.4, 0.32),
    "lip_upper": (0.5, 0.35), "lip_lower": (0.5, 0.28), "chin": (0.5, 0.15),
    "jaw_l": (0.78, 0.25), "jaw_r": (0.22, 0.25)}
T = 64


def _generic():
    n = 41
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    verts = np.stack([(0.5 - uv[:, 0]) * 150, (uv[:, 1] - 0.5) * 200,
                      80 - 40 * ((uv[:, 0] - 0.5) ** 2 + (uv[:, 1] - 0.5) ** 2)], axis=1)
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a = i * n + j
            faces += [(a, a + 1, a + n + 1), (a, a + n + 1, a + n)]
    mv = [int(np.argmin(np.linalg.norm(uv - MARKER_UV[m], axis=1))) for m in MARKER_IDS]
    return TriMesh(verts, np.array(faces), uv), np.array(mv)


def _protos(m=5, seed=0):
    rng = np.random.default_rng(seed)
    generic, mv = _generic()
    base = generic.vertices[mv]
    markers = np.stack([base] + [base + rng.normal(0, 3.0, base.shape) for _ in range(m - 1)])
    ndm = np.stack([np.broadcast_to(rng.normal(0, 0.1, 3), (T, T, 3)) for _ in range(m)])
    ndm[0] = 0.0
    tex = np.stack([np.full((T, T, 3), 0.1 * (i + 1)) for i in range(m)])
    valid = np.ones((m, T, T), bool)
    names = ["neutral"] + [f"p{i}" for i in range(1, m)]
    return PrototypeSet(names, list(MARKER_IDS), markers, ndm.astype(np.float32),
                        tex.astype(np.float32), valid, generic, mv, markers[0])


def test_target_on_a_prototype_reproduces_it():
    protos = _protos()
    synth = Synthesizer(protos)
    for k in range(protos.markers.shape[0]):
        res = synth.synthesize(protos.markers[k])
        np.testing.assert_allclose(res.weights, np.eye(5)[np.full(len(REGIONS), k)], atol=1e-6)
        np.testing.assert_allclose(res.ndm_uv[res.valid_uv], np.broadcast_to(
            protos.ndm[k, 0, 0], (res.valid_uv.sum(), 3)), atol=1e-5)
        np.testing.assert_allclose(res.markers, protos.markers[k], atol=1e-6)
        # 4.3: the deformed generic head passes through the synthesised feature points
        np.testing.assert_allclose(res.vertices[protos.marker_vertices], protos.markers[k],
                                   atol=1e-6)
        assert res.clamping == []


def test_midpoint_blends_half_and_half():
    protos = _protos()
    synth = Synthesizer(protos)
    res = synth.synthesize(0.5 * (protos.markers[1] + protos.markers[3]))
    np.testing.assert_allclose(res.weights[:, [1, 3]], 0.5, atol=1e-6)
    want = 0.5 * (protos.ndm[1, 0, 0] + protos.ndm[3, 0, 0])
    np.testing.assert_allclose(res.ndm_uv[res.valid_uv].mean(axis=0), want, atol=1e-5)
    np.testing.assert_allclose(res.texture_uv[res.valid_uv].mean(axis=0), 0.3, atol=1e-5)


def test_edit_outside_the_range_is_clamped_and_reported():
    protos = _protos()
    synth = Synthesizer(protos)
    target = protos.markers[2].copy()
    target[16] += [0.0, 0.0, 40.0]  # the nose tip pulled 40 mm out: far beyond any prototype
    res = synth.synthesize(target)
    assert [c["marker"] for c in res.clamping] == ["nose_tip"]
    assert res.clamping[0]["distance_mm"] > 30
    res_free = synth.synthesize(target, clamp=False)
    assert res_free.clamping == []


def test_texture_blended_in_a_second_thread_gives_the_same_bits_also_after_a_fork():
    """map_threads=2 (the editor's) changes where the texture is blended, not its bits; and a
    forked child (the editor's server) makes its own thread instead of waiting on the parent's."""
    import multiprocessing as mp
    protos = _protos()
    target = 0.3 * protos.markers[1] + 0.7 * protos.markers[2]
    one = Synthesizer(protos).synthesize(target)
    two_synth = Synthesizer(protos, map_threads=2)
    two = two_synth.synthesize(target)
    for name in ("ndm_uv", "texture_uv", "valid_uv", "vertices", "weights"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
    ctx = mp.get_context("fork")
    a, b = ctx.Pipe()
    child = ctx.Process(target=lambda: b.send(two_synth.synthesize(target).texture_uv.tobytes()))
    child.start()
    assert a.poll(30), "the forked synthesis did not answer"
    assert a.recv() == one.texture_uv.tobytes()
    child.join(10)


def test_leave_one_out_subset_and_bad_target():
    protos = _protos()
    sub = protos.without(["p2"])
    assert sub.names == ["neutral", "p1", "p3", "p4"] and sub.ndm.shape[0] == 4
    with pytest.raises(InputError, match="markers"):
        Synthesizer(sub).synthesize(np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"synthesis\.solver"):
        Synthesizer(sub, solver="quadprog")


def _force_non_convergence(monkeypatch, module, name):
    """Every 4.1 QP of ``module`` gets max_iter = 1: a target that needs a mixture cannot be
    certified in one iteration."""
    real = getattr(module, name)

    def capped(*args, **kwargs):
        return real(*args, **{**kwargs, "max_iter": 1})

    monkeypatch.setattr(module, name, capped)


def test_converged_synthesis_has_no_degradations_and_active_set_is_unchanged():
    protos = _protos()
    target = 0.3 * protos.markers[1] + 0.7 * protos.markers[4]
    res = Synthesizer(protos).synthesize(target)
    assert res.converged and res.degradations == []
    # the project's solver through the synthesizer gives its own numbers bit for bit
    synth = Synthesizer(protos, solver="active_set")
    W = synth.synthesize(target).weights
    for r, idx in enumerate(synth.region_idx):
        G = protos.markers[:, idx, :].reshape(protos.markers.shape[0], -1).T
        np.testing.assert_array_equal(W[r], blend_weights_active_set(G, target[idx].ravel()).w)
    np.testing.assert_allclose(res.weights, W, atol=1e-9)  # DAQP (the default) agrees


def test_non_converged_region_is_recorded_or_raised(monkeypatch):
    from facedetail.synthesis import synthesizer as syn

    protos = _protos()
    target = 0.5 * (protos.markers[1] + protos.markers[3])
    _force_non_convergence(monkeypatch, syn, "blend_weights")
    res = Synthesizer(protos).synthesize(target)
    assert not res.converged
    assert {d["region"] for d in res.degradations} == set(REGIONS)
    for d in res.degradations:
        assert d["stage"] == "blend_weights" and d["solver"] == "active_set" and d["iterations"] >= 1
        assert "not certified" in d["message"]
    # the weights used are feasible
    np.testing.assert_allclose(res.weights.sum(axis=1), 1.0, atol=1e-12)
    assert (res.weights >= 0).all()
    with pytest.raises(BlendNotConverged, match="region"):
        Synthesizer(protos, strict=True).synthesize(target)
    with pytest.raises(BlendNotConverged):  # nowhere to record it: an error, not silence
        Synthesizer(protos).weights(target)


def test_non_converged_clamp_projection_is_recorded(monkeypatch):
    from facedetail.synthesis import editing

    protos = _protos()
    target = protos.markers[2].copy()
    target[16] += [0.0, 0.0, 40.0]  # far outside: the nose tip's hull projection runs
    _force_non_convergence(monkeypatch, editing, "simplex_qp")
    res = Synthesizer(protos).synthesize(target)
    clamp = [d for d in res.degradations if d["stage"] == "clamp"]
    assert [d["marker"] for d in clamp] == ["nose_tip"]
    assert res.clamping[0]["converged"] is False
