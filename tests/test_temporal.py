"""Temporal coherence of blend weights on marker sequences (thesis future work: mocap)."""

import numpy as np
import pytest

from facedetail.errors import InputError
from facedetail.synthesis.blend_weights import BlendNotConverged, blend_weights_active_set
from facedetail.synthesis.temporal import fit_rms, sequence_weights, weight_jitter


def _smooth_sequence(rng, m=20, markers=8, frames=120):
    """Prototypes near a rest face (mm) and a smooth trajectory of true weights on the simplex."""
    d = 3 * markers
    G = rng.uniform(-80, 80, d)[:, None] + rng.normal(scale=4.0, size=(d, m))
    t = np.linspace(0.0, 1.0, frames)
    freq, phase = rng.uniform(0.3, 1.2, m), rng.uniform(0.0, 1.0, m)
    logits = 2.0 * np.sin(2 * np.pi * (freq[None] * t[:, None] + phase[None]))
    W_true = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    return G, W_true


def test_temporal_term_removes_jitter_at_a_small_fit_cost():
    rng = np.random.default_rng(0)
    G, W_true = _smooth_sequence(rng)
    clean = W_true @ G.T
    noisy = clean + rng.normal(scale=0.3, size=clean.shape)  # 0.3 mm marker noise
    free = sequence_weights(G, noisy, temporal=0.0)
    coherent = sequence_weights(G, noisy, temporal=300.0)
    j_free, j_coh = weight_jitter(free), weight_jitter(coherent)
    e_free, e_coh = fit_rms(G, noisy, free), fit_rms(G, noisy, coherent)
    # measured: jitter 0.201 -> 0.055; fit to the noisy markers 0.182 -> 0.236 mm (noise 0.30 mm);
    # fit to the clean trajectory 0.224 -> 0.157 mm (the independent fit chases the noise)
    assert j_coh < j_free / 3.0, (j_free, j_coh)
    assert e_coh < 1.4 * e_free and e_coh < 0.3, (e_free, e_coh)
    assert fit_rms(G, clean, coherent) < fit_rms(G, clean, free)
    assert weight_jitter(W_true) < 0.01


def test_frames_without_temporal_term_are_independent_solves():
    rng = np.random.default_rng(1)
    G, W_true = _smooth_sequence(rng, frames=5)
    targets = W_true @ G.T + rng.normal(scale=0.5, size=(5, G.shape[0]))
    W = sequence_weights(G, targets)
    for t in range(5):
        single = blend_weights_active_set(G, targets[t])
        assert np.sum((targets[t] - G @ W[t]) ** 2) == pytest.approx(single.objective, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)


def test_weight_jitter_is_the_mean_second_difference():
    W = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0], [1.0, 0.0]])  # steady, steady, then a jump
    # second differences: (0, 0) and (1.5, -1.5) -> mean norm = 1.5 * sqrt(2) / 2
    assert weight_jitter(W) == pytest.approx(1.5 * np.sqrt(2) / 2)
    assert weight_jitter(W[:3]) == 0.0  # constant speed is not jitter
    with pytest.raises(InputError, match=r"temporal\.W"):
        weight_jitter(W[:2])
    with pytest.raises(InputError, match=r"temporal\.targets"):
        sequence_weights(np.zeros((6, 3)), np.zeros((4, 5)))


def test_solvers_agree_and_non_converged_frames_are_raised_or_recorded(monkeypatch):
    from facedetail.synthesis import temporal as temporal_mod

    rng = np.random.default_rng(2)
    G, W_true = _smooth_sequence(rng, frames=6)
    targets = W_true @ G.T + rng.normal(scale=0.5, size=(6, G.shape[0]))
    for lam in (0.0, 300.0):
        ours = sequence_weights(G, targets, temporal=lam, solver="active_set")
        lib = sequence_weights(G, targets, temporal=lam)  # the default: DAQP
        np.testing.assert_allclose(lib, ours, atol=1e-7)
    real = temporal_mod.blend_weights
    monkeypatch.setattr(temporal_mod, "blend_weights",
                        lambda *a, **k: real(*a, **{**k, "max_iter": 1}))
    with pytest.raises(BlendNotConverged, match="frame 0"):
        sequence_weights(G, targets, temporal=300.0)
    found = []
    W = sequence_weights(G, targets, temporal=300.0, degradations=found)
    assert [d["frame"] for d in found] == list(range(6))
    assert all(d["iterations"] >= 1 and "not certified" in d["message"] for d in found)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)  # feasible weights were used
    assert (W >= 0).all()
