"""Blend weights for marker sequences (motion capture), with temporal coherence.

The thesis' future work adds details to motion-capture sequences. Solving 4.1 independently per
frame lets the weights jump between near-equivalent prototype mixtures from one frame to the
next (the problem is often rank deficient, and marker noise moves the optimum), which makes the
synthesised wrinkles flicker. :func:`sequence_weights` adds a causal coherence term::

    w_t = argmin ||g_t - G w||^2 + temporal ||w - w_{t-1}||^2,  sum w = 1, w >= 0

(``temporal`` in mm^2 per unit of weight change, since the fit term is in mm^2), each frame
warm-started from the previous one. :func:`weight_jitter` measures flicker as the mean norm of
the second difference ``||w_t - 2 w_{t-1} + w_{t-2}||``: zero for weights moving at constant
speed, so it penalises jitter, not smooth expression changes.

A frame whose QP did not converge is an error (:class:`BlendNotConverged`) unless the caller
passes a ``degradations`` list to record it in (then its feasible weights are used, and warm-
start the next frame).
"""

from __future__ import annotations

import numpy as np

from facedetail.errors import InputError
from facedetail.synthesis.blend_weights import BlendNotConverged, blend_weights


def sequence_weights(G, targets, *, temporal=0.0, reg=0.0, solver=None,
                     degradations: list | None = None) -> np.ndarray:
    """Per-frame 4.1 weights. G : (d, m) float64 prototype columns; targets : (T, d) float64, one
    feature vector G^N per frame; temporal : lambda >= 0 (0 = independent frames); solver: see
    :data:`facedetail.synthesis.blend_weights.SOLVERS` (default DAQP); degradations: a list that
    receives {frame, solver, iterations, objective, message} per frame that did not converge
    (without it such a frame raises :class:`BlendNotConverged`).
    -> (T, m) float64, each row on the simplex."""
    G = np.asarray(G, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64)
    if targets.ndim != 2 or G.ndim != 2 or targets.shape[1] != G.shape[0]:
        d = G.shape[0] if G.ndim == 2 else "d"
        raise InputError(None, "temporal.targets", f"expected (T, {d}) targets for G {G.shape}, got {targets.shape}")
    W = np.empty((targets.shape[0], G.shape[1]))
    w_prev = None
    for t, g in enumerate(targets):
        if w_prev is None or temporal == 0:
            r = blend_weights(G, g, reg=reg, w0=w_prev, solver=solver)
        else:  # the coherence term above
            r = blend_weights(G, g, reg=reg, temporal=temporal, w_prev=w_prev, solver=solver)
        if not r.converged:
            record = {"frame": t, "solver": r.solver, "iterations": r.iterations,
                      "objective": r.objective, "message": "the 4.1 QP did not converge; its "
                                                           "weights are feasible but not certified optimal"}
            if degradations is None:
                raise BlendNotConverged(f"frame {t}: {record['message']} ({r.solver}, "
                                        f"{r.iterations} iterations)")
            degradations.append(record)
        W[t] = w_prev = r.w
    return W


def weight_jitter(W) -> float:
    """Mean second-difference norm of a weight sequence. W : (T, m), T >= 3 -> float."""
    W = np.asarray(W, dtype=np.float64)
    if W.ndim != 2 or W.shape[0] < 3:
        raise InputError(None, "temporal.W", f"expected (T, m) with T >= 3 frames, got {W.shape}")
    return float(np.linalg.norm(W[2:] - 2.0 * W[1:-1] + W[:-2], axis=1).mean())


def fit_rms(G, targets, W) -> float:
    """RMS of the fit residual g_t - G w_t over frames and coordinates (mm for marker data)."""
    G = np.asarray(G, dtype=np.float64)
    residual = np.asarray(targets, dtype=np.float64) - np.asarray(W, dtype=np.float64) @ G.T
    return float(np.sqrt(np.mean(residual**2)))
