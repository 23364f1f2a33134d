"""Dense alignment: optical flow on a skin-like texture warped by a known field."""

import cv2
import numpy as np

from facedetail.acquisition.dense_alignment import texture_flow, warp_by_flow

T = 256


def skin_texture(rng) -> np.ndarray:
    """(T, T, 3) linear: a base tone, broad shading and freckle-like dark blobs of 1-3 texels."""
    j, i = np.meshgrid(np.arange(T), np.arange(T))
    shading = 0.6 + 0.3 * np.cos(i / T * np.pi) * np.cos((j - T / 2) / T * 2)
    spots = np.zeros((T, T), np.float32)
    for y, x, r in zip(rng.integers(0, T, 900), rng.integers(0, T, 900), rng.uniform(1, 3, 900)):
        cv2.circle(spots, (int(x), int(y)), int(round(r)), float(rng.uniform(0.1, 0.3)), -1)
    spots = cv2.GaussianBlur(spots, (0, 0), 0.8)
    albedo = np.array([0.6, 0.45, 0.38]) * (1 - spots[..., None])
    return (albedo * shading[..., None]).astype(np.float32)


def known_field():
    """(T, T, 2) smooth displacement up to 2.5 texels: where the neutral's texel (i, j) is seen in
    the expression's map."""
    j, i = np.meshgrid(np.arange(T, dtype=np.float32), np.arange(T, dtype=np.float32))
    dx = 2.5 * np.sin(2 * np.pi * i / T) * np.cos(np.pi * j / T)
    dy = 1.5 * np.cos(2 * np.pi * j / T)
    return np.stack([dx, dy], -1).astype(np.float32)


def test_flow_recovers_a_known_warp_to_a_fraction_of_a_texel():
    rng = np.random.default_rng(3)
    neutral = skin_texture(rng)
    field = known_field()
    # the expression's map: its texel (j + dx, i + dy) shows the neutral's (i, j), so sampling
    # the neutral at the inverse warp builds it (the field is smooth: the inverse is -field at
    # the moved point, solved by fixed-point iteration)
    j, i = np.meshgrid(np.arange(T, dtype=np.float32), np.arange(T, dtype=np.float32))
    inv = -field.copy()
    for _ in range(10):
        inv = -cv2.remap(field, j + inv[..., 0], i + inv[..., 1], cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    # brighter light on the expression: the flow must not care
    expr = 1.3 * cv2.remap(neutral, j + inv[..., 0], i + inv[..., 1], cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
    valid = np.ones((T, T), bool)
    flow = texture_flow(neutral, valid, expr, valid)
    inner = (slice(16, -16), slice(16, -16))
    epe = np.linalg.norm(flow - field, axis=-1)[inner]
    before = np.linalg.norm(field, axis=-1)[inner]
    assert before.mean() > 1.0
    assert np.median(epe) < 0.25 and epe.mean() < 0.4
    # and the warp by that flow brings the expression's map back onto the neutral's
    back, ok = warp_by_flow(expr / 1.3, valid, flow)
    err_after = np.abs(back - neutral)[inner][ok[inner]].mean()
    err_before = np.abs(expr / 1.3 - neutral)[inner].mean()
    assert err_after < 0.4 * err_before


def test_flow_is_zero_where_either_map_is_invalid():
    rng = np.random.default_rng(4)
    tex = skin_texture(rng)
    valid = np.ones((T, T), bool)
    holes = valid.copy()
    holes[:, : T // 3] = False
    flow = texture_flow(tex, valid, np.roll(tex, 2, axis=1), holes)
    assert np.all(flow[:, : T // 3] == 0)
    assert np.median(flow[40:-40, T // 2:-40, 0]) > 1.5     # the 2-texel shift elsewhere
