"""Where the mesh's vertices go: a scan-dense face from the surface's own metric.

The UV layout (coords.py) is fixed; a *resolution* chooses vertex positions in it so that every
edge over the face (forehead to chin, ear to ear; not the inside of the mouth) stays under the
resolution's target in every reference pose (the neutral, every prototype of the default preset
and a few combinations that stretch the skin most), for the average head enlarged to the largest
identity size (SIZE_MARGIN):

1. the metric of the surface in UV (its envelope over the poses) is sampled on a grid (denser
   in v down the neck, where the texture is sparse and the surface steep);
2. the UV square is cut into vertical bands (the back, across the seam; the ears, in two; the
   sides; cheeks and eyes; the middle of the face), each with its own rows of constant v,
   spaced for the band's largest need and counted from a fixed latitude under the jaw (so the
   neck does not move the face's rows), and each block of rows with its own columns, offset by
   half a step on alternate rows (a triangular lattice; the strips between blocks, where rows
   do not interleave, are half as tall); bands are stitched along their shared lines, and
   share their rows over the crown;
3. every edge still too long, measured between the true 3D positions of its end points in every
   reference pose, is split (mesh.refine) until none is.

Outside the face the targets are coarse (edge_other; the neck's edge_neck, the ears' edge_ear
where a resolution sets them): the neck, the back and the crown cost few vertices.

The result depends only on the resolution, never on the identity: every head of a resolution has
the same vertices in UV and the same faces. It is cached on disk (cache.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.ndimage import maximum_filter1d

from . import anatomy, coords
from .anatomy import MOUTH
from .cache import load_or_build
from .expressions import Rest, positions
from .fields import smoothstep
from .identity import average_identity
from .mesh import UVMesh, refine, rows_differ, zip_rows

FACE_X = 150.0                 # canonical half-width of the face region (ear to ear, ~86 deg)
FACE_Y = (-100.0, 88.0)        # chin (under the jaw line) to the hairline
SIZE_MARGIN = 1.1              # the largest identity size the layout must serve
CROWN_V = float(coords.phi_to_v(np.deg2rad(81.0)))   # above this (the crown) edges stay as they are
MOUTH_SLACK = 3.0              # edge target factor inside the mouth slit
NECK_RAMP = 12.0               # canonical units over which the target grows below the face
                               # (the rays graze the neck there: a unit is several mm)
EAR_RAMP = 0.25                # the ear target gives way to edge_other over this much of rho
NECK_SAMPLING = (-60.0, 12.0)  # the metric is sampled 12 times denser in v below -60 deg latitude
ROW_ANCHOR = -64.0             # deg: the latitude rows are counted from (where the rim was)


# the modules whose code decides the layout (the on-disk cache key): the shape and its motion
LAYOUT_SOURCES = ("anatomy", "apertures", "cache", "coords", "expressions", "fields", "identity",
                  "layout", "mesh", "presets")


def _reference_poses() -> tuple:
    """The neutral, every prototype of the default preset, and combinations that stretch the
    skin most: the layout keeps edges short in all of them."""
    from .presets import PRESETS
    poses = [dict(c) for c in PRESETS["default"].expressions.values()]
    poses += [{"inner_brow_raiser": 1.0, "outer_brow_raiser": 1.0, "eye_closure": 1.0},
              {"jaw_drop": 1.0, "lip_corner_puller": 1.0, "cheek_raiser": 1.0},
              {"jaw_drop": 1.0, "lip_stretcher": 1.0},
              {"jaw_drop": 1.0, "lip_corner_depressor": 1.0, "brow_lowerer": 1.0}]
    out = []
    for p in poses:
        if p not in out:
            out.append(p)
    return tuple(out)


REFERENCE_POSES = _reference_poses()


@dataclass(frozen=True)
class Resolution:
    name: str
    edge_face: float           # mm, longest edge over the face
    edge_other: float          # mm, elsewhere (back of the head, crown, neck)
    texture_size: int          # side of UV maps
    samples: int               # metric sampling grid (samples x samples in UV, more in the neck)
    edge_ear: float = 0.0      # mm, over the ears (the procedural layout only; 0: edge_other)
    edge_neck: float = 0.0     # mm, down the neck (0: edge_other)
    side_ramp: float = 30.0    # canonical units over which the target grows from edge_face to
                               # edge_other beside and above the face (below: NECK_RAMP)
    block: int = 8             # rows per block sharing a column distribution
    row_fraction: float = 0.78  # row spacing as a fraction of the edge target


RESOLUTIONS = {
    # 0.48 leaves 4 % for identities whose shape is steeper than the average head's somewhere
    "default": Resolution("default", edge_face=0.48, edge_other=4.0, texture_size=2048, samples=1024,
                          edge_ear=1.4),
    # tiny (tests) and generic (the method's template): the neck, out of the tiny cameras' view
    # and far from the markers, coarser; tiny's face gives way to the back sooner
    "tiny": Resolution("tiny", edge_face=3.5, edge_other=10.0, texture_size=256, samples=320,
                       edge_neck=40.0, side_ramp=12.0),
    "generic": Resolution("generic", edge_face=5.5, edge_other=16.0, texture_size=256, samples=256,
                          edge_neck=32.0),
}


def face_mask(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """True where canonical (x, y) is in the face region that the edge target covers."""
    return (np.abs(x) <= FACE_X) & (y >= FACE_Y[0]) & (y <= FACE_Y[1])


def edge_target(res: Resolution, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Target edge length (mm) at material canonical (x, y), the rule every head of a resolution
    meets (imported ones too): the face value inside the face region, growing to edge_other over
    res.side_ramp canonical units beside it and above it but over NECK_RAMP below it (a
    canonical unit under the jaw is several mm of neck), then over another NECK_RAMP to
    res.edge_neck (where set) down the neck; inside the mouth slit (not skin: the mouth's
    inside, seen only when the jaw drops) MOUTH_SLACK times more."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    side = np.maximum(np.abs(x) - FACE_X, y - FACE_Y[1]) / res.side_ramp
    below = (FACE_Y[0] - y) / NECK_RAMP
    out = np.clip(np.maximum.reduce([side, below, np.zeros_like(x)]), 0.0, 1.0)
    other = res.edge_other
    if res.edge_neck > 0.0:
        other = other + (res.edge_neck - other) * smoothstep(1.0, 2.0, below)
    h = res.edge_face + (other - res.edge_face) * smoothstep(0.0, 1.0, out)
    slit = smoothstep(0.0, 0.8, MOUTH.inside_depth(x, y))
    return h * (1.0 + (MOUTH_SLACK - 1.0) * slit)


def layout_target(res: Resolution, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Target edge length (mm) of the procedural layout at material canonical (x, y):
    edge_target, and at most res.edge_ear (where set) over the procedural head's ears
    (anatomy.ear_rho, for the largest ear_size), giving way to edge_other over EAR_RAMP."""
    h = edge_target(res, x, y)
    if res.edge_ear > 0.0:
        ear = smoothstep(anatomy.EAR_REACH + EAR_RAMP, anatomy.EAR_REACH,
                         anatomy.ear_rho(x, y, anatomy.EAR_MAX_SIZE))
        h = np.minimum(h, res.edge_other + (res.edge_ear - res.edge_other) * ear)
    return h


def _v_samples(n: int) -> np.ndarray:
    """Samples of v from 0 to 1, (n_v,) with n_v >= n: spaced 1 / (n - 1) and NECK_SAMPLING[1]
    times closer below the latitude NECK_SAMPLING[0] (there the texture is sparse and the
    surface steep: rows of v are several mm apart on the neck)."""
    v = np.linspace(0.0, 1.0, 40001)
    w = np.where(coords.v_to_phi(v) < np.deg2rad(NECK_SAMPLING[0]), NECK_SAMPLING[1], 1.0)
    S = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(v))])
    m = int(np.ceil((n - 1) * S[-1])) + 1
    return np.interp(np.linspace(0.0, S[-1], m), S, v)


def _max_step(a, b, c) -> np.ndarray:
    """Largest t >= 0 with a t^2 + b t + c <= 0 (a > 0, b >= 0); 0 where c >= 0."""
    disc = np.maximum(b * b - 4.0 * a * c, 0.0)
    t = (-b + np.sqrt(disc)) / (2.0 * np.maximum(a, 1e-300))
    return np.where(c < 0.0, t, 0.0)


@lru_cache(maxsize=None)
def metric_envelope(name: str):
    """Sampled UV grid (us (n_u,), vs (n_v,): uniform, denser in v in the neck) and, on it, the
    edge target h and the envelope over the reference poses of the surface metric (G_uu, G_vv,
    |G_uv|), each (n_v, n_u), for the average head enlarged by SIZE_MARGIN: an edge (du, dv) is
    at most sqrt(du^2 Guu + 2|du dv| Guv + dv^2 Gvv) mm."""
    res = RESOLUTIONS[name]
    us, vs = np.linspace(0.0, 1.0, res.samples), _v_samples(res.samples)
    X, Y = np.meshgrid(coords.u_to_x(us), coords.v_to_y(vs))
    h = layout_target(res, X, Y)
    ident = average_identity()
    rest = Rest.build(X, Y, ident)
    shape = X.shape
    guu = np.zeros(shape); gvv = np.zeros(shape); guv = np.zeros(shape)
    neutral = rest.neutral.reshape(*shape, 3)
    for pose in REFERENCE_POSES:
        P = positions(rest, pose, ident).reshape(*shape, 3)
        if pose:               # only where the pose moved anything (and a sample around it)
            moved = np.any(P != neutral, axis=2)
            if not np.any(moved):
                continue
            r = np.flatnonzero(moved.any(1)); c = np.flatnonzero(moved.any(0))
            r0, r1 = max(r[0] - 2, 0), min(r[-1] + 3, shape[0])
            c0, c1 = max(c[0] - 2, 0), min(c[-1] + 3, shape[1])
        else:
            r0, r1, c0, c1 = 0, shape[0], 0, shape[1]
        Q = P[r0:r1, c0:c1] * SIZE_MARGIN
        Pu = np.gradient(Q, us[c0:c1], axis=1)
        Pv = np.gradient(Q, vs[r0:r1], axis=0)
        box = (slice(r0, r1), slice(c0, c1))
        guu[box] = np.maximum(guu[box], np.einsum("ijk,ijk->ij", Pu, Pu))
        gvv[box] = np.maximum(gvv[box], np.einsum("ijk,ijk->ij", Pv, Pv))
        guv[box] = np.maximum(guv[box], np.abs(np.einsum("ijk,ijk->ij", Pu, Pv)))
    # neighbouring samples count too (features narrower than the sampling)
    for g in (guu, gvv, guv):
        g[:] = maximum_filter1d(maximum_filter1d(g, 5, axis=0), 5, axis=1)
    return us, vs, h, guu, gvv, guv


# canonical band boundaries: the back, across the seam; the ears and the sides; the cheeks and
# eyes; the middle of the face
BAND_X = (-230.0, -175.0, -150.0, -95.0, -58.0, -26.0, 26.0, 58.0, 95.0, 150.0, 175.0, 230.0)


@lru_cache(maxsize=None)
def build_layout(name: str) -> UVMesh:
    """The mesh of a resolution in UV space (cached per process, and on disk: cache.py)."""
    a = load_or_build(f"layout-{name}", lambda: _build_layout(name), LAYOUT_SOURCES)
    return UVMesh(a["uv"], a["faces"].astype(np.int64), a["weld"].astype(np.int64))


def _build_layout(name: str) -> dict:
    """Compute the mesh of a resolution: uv (V, 2), faces (F, 3), weld (V,).

    The UV square is cut into vertical bands (the back, one band across the seam; the ears; the
    sides; the cheeks and eyes; the middle of the face); each band has its own rows, each block
    of rows its own columns, sized so that every edge stays under the target in every reference
    pose. The bands are stitched along their shared boundary lines; refine() splits anything
    left too long.
    """
    res = RESOLUTIONS[name]
    us, vs, h, guu, gvv, guv = metric_envelope(name)
    bounds = np.concatenate([[0.0], coords.x_to_u(np.array(BAND_X)), [1.0]])
    bands = [[(bounds[-2], 1.0), (0.0, bounds[1])]] + [[(a, b)] for a, b in zip(bounds[1:-2], bounds[2:-1])]
    builder = _Stitcher(len(bounds))
    need = np.sqrt(gvv) / (res.row_fraction * h)
    sels = []
    for pieces in bands:
        sel = np.zeros(len(us), bool)
        for a, b in pieces:
            sel |= (us >= a) & (us <= b)
        sels.append(sel)
    rows, firsts = zip(*[_rows(res, vs, need[:, sel]) for sel in sels])
    for pieces, row_v, first in zip(bands, _shared_crown_rows(list(rows)), firsts):
        dens_u = _column_density(res, us, vs, h, guu, gvv, guv, row_v)
        for a, b in pieces:
            builder.add_band(a, b, row_v, _band_columns(res, us, vs, dens_u, row_v, a, b, first),
                             int(np.argmin(np.abs(bounds - a))), int(np.argmin(np.abs(bounds - b))))
    uv, faces = builder.mesh()
    exact = _ExactLengths(res)
    uv, faces = refine(uv, faces, exact.too_long, exact.shorter_diagonal)
    m = UVMesh.build(uv, faces)
    return {"uv": m.uv, "faces": m.faces.astype(np.int32), "weld": m.weld.astype(np.int32)}


def _shared_crown_rows(rows: list[np.ndarray]) -> list[np.ndarray]:
    """Every band's rows with those above CROWN_V replaced by one set for all bands (the band's
    with the most there). At the crown a band line's extra rows would be fanned from the pole,
    whose copies are one point: triangles standing edge-on to the surface."""
    cap = max((r[r > CROWN_V] for r in rows), key=len)
    return [np.concatenate([r[r <= CROWN_V], cap]) for r in rows]


class _ExactLengths:
    """Edge lengths from the surface itself: the largest over the reference poses of the 3D
    distance between an edge's end points, on the average head enlarged by SIZE_MARGIN.
    Positions are computed once per vertex and cached as the mesh grows; a pose is looked at
    only for the edges it moves."""

    def __init__(self, res: Resolution):
        self.res = res
        self.ident = average_identity()
        self.neutral = np.zeros((0, 3))
        self.poses = [(np.zeros(0, np.int64), np.zeros((0, 3))) for _ in REFERENCE_POSES[1:]]
        self.slot = [np.zeros(0, np.int64) for _ in REFERENCE_POSES[1:]]   # vertex -> row or -1

    def _update(self, uv: np.ndarray) -> None:
        n0 = len(self.neutral)
        if len(uv) == n0:
            return
        new = uv[n0:]
        rest = Rest.build(coords.u_to_x(new[:, 0]), coords.v_to_y(new[:, 1]), self.ident)
        self.neutral = np.concatenate([self.neutral, rest.neutral * SIZE_MARGIN])
        for k, pose in enumerate(REFERENCE_POSES[1:]):
            P = positions(rest, pose, self.ident) * SIZE_MARGIN
            moved = np.flatnonzero(rows_differ(P, self.neutral[n0:]))
            idx, pos = self.poses[k]
            slot = np.concatenate([self.slot[k], np.full(len(new), -1, np.int64)])
            slot[n0 + moved] = len(idx) + np.arange(len(moved))
            self.poses[k] = (np.concatenate([idx, n0 + moved]), np.concatenate([pos, P[moved]]))
            self.slot[k] = slot

    def length2(self, uv, a, b) -> np.ndarray:
        self._update(uv)
        d = self.neutral[a] - self.neutral[b]
        out = np.einsum("ij,ij->i", d, d)
        for k in range(len(self.poses)):
            sa, sb = self.slot[k][a], self.slot[k][b]
            e = np.flatnonzero((sa >= 0) | (sb >= 0))
            if e.size == 0:
                continue
            pos = self.poses[k][1]
            pa = np.where((sa[e] >= 0)[:, None], pos[np.maximum(sa[e], 0)], self.neutral[a[e]])
            pb = np.where((sb[e] >= 0)[:, None], pos[np.maximum(sb[e], 0)], self.neutral[b[e]])
            d = pa - pb
            out[e] = np.maximum(out[e], np.einsum("ij,ij->i", d, d))
        return out

    def too_long(self, uv, a, b) -> np.ndarray:
        """Longer than the target at its midpoint or, where the target ramps, at either end
        (the rule an imported copy of the mesh is held to: synthetic_capture.head_package)."""
        mid = 0.5 * (uv[a] + uv[b])
        h = np.minimum.reduce([self._target(mid), self._target(uv[a]), self._target(uv[b])])
        crown = np.minimum(uv[a, 1], uv[b, 1]) > CROWN_V      # the pole: coarse, never refined
        return (self.length2(uv, a, b) > h * h) & ~crown

    def _target(self, uv: np.ndarray) -> np.ndarray:
        return layout_target(self.res, coords.u_to_x(uv[:, 0]), coords.v_to_y(uv[:, 1]))

    def shorter_diagonal(self, uv, p, q, r, s) -> np.ndarray:
        return self.length2(uv, q, s) < self.length2(uv, p, r)


def _rows(res: Resolution, vs: np.ndarray, need: np.ndarray) -> tuple[np.ndarray, int]:
    """Row positions in v for a band (n_rows,) and the index of the first row of its first full
    block: rows per unit v follow the band's largest need (need (n_v, n_u_band), rows per unit
    v at each sample); blocks of res.block rows, half steps between blocks. The rows are counted
    from the latitude ROW_ANCHOR (up and down), not from the rim, so what is below the jaw
    does not move the rows of the face."""
    dens_v = maximum_filter1d(np.max(need, axis=1), 3)
    S = np.concatenate([[0.0], np.cumsum(0.5 * (dens_v[1:] + dens_v[:-1]) * np.diff(vs))])
    v_anchor = float(coords.phi_to_v(np.deg2rad(ROW_ANCHOR)))
    anchor = float(np.interp(v_anchor, vs, S))
    up, s, k = [], anchor, 0                 # row k: the strip below it is half if k % block == 0
    while True:
        k += 1
        s += 0.5 if k % res.block == 0 else 1.0
        if s > S[-1] - 0.4:
            break
        up.append(s)
    down, s, k = [], anchor, 0
    while True:
        s -= 0.5 if k % res.block == 0 else 1.0
        k -= 1
        if s < 0.4:
            break
        down.append(s)
    steps = [0.0] + down[::-1] + [anchor] + up + [S[-1]]
    row_v = np.interp(steps, S, vs)
    row_v[0], row_v[-1] = 0.0, 1.0
    row_v[len(down) + 1] = v_anchor          # exactly: every band has this row, the lines share it
    return row_v, (len(down) + 1) % res.block


def _column_density(res, us, vs, h, guu, gvv, guv, row_v) -> np.ndarray:
    """Columns per unit u needed at each sample (n_v, n_u) given the rows: every edge of the
    lattice (horizontal, slanted) and of the half-height strips between blocks short enough.
    Where the rows leave a slanted edge almost no room (a steep, sheared metric, as down the
    neck) the step is kept at half the horizontal one and refine() splits what is left too long,
    instead of a near-zero step filling the block's rows with columns."""
    dv_local = np.interp(vs, 0.5 * (row_v[1:] + row_v[:-1]), np.diff(row_v))[:, None]
    hh = h * h
    step_h = _max_step(guu, 0.0, -hh)
    step_l = _max_step(guu / 4.0, dv_local * guv, dv_local ** 2 * gvv - hh)
    dvb = 0.5 * dv_local
    step_b = _max_step(guu, 2.0 * dvb * guv, dvb ** 2 * gvv - hh)
    feasible = (step_l > 0.0) & (step_b > 0.0)
    step = np.where(feasible, np.maximum(np.minimum.reduce([step_h, step_l, step_b]), 0.5 * step_h),
                    0.5 * step_h)
    return 1.0 / np.maximum(step, 1e-5)


def _band_columns(res, us, vs, dens_u, row_v, a: float, b: float, first: int = 0) -> list[np.ndarray]:
    """u positions of every row of a band piece [a, b], both ends included; its blocks of rows
    start at row ``first`` (and below it, at row 0)."""
    sel = (us >= a) & (us <= b)
    ub = np.concatenate([[a], us[sel], [b]])
    rows_u = []
    nrows = len(row_v)
    starts = sorted({0, *range(first, nrows, res.block)}) + [nrows]
    for k0, k1 in zip(starts[:-1], starts[1:]):
        lo, hi = row_v[max(k0 - 1, 0)], row_v[min(k1, nrows - 1)]
        vsel = (vs >= lo) & (vs <= hi)
        if not np.any(vsel):
            vsel = np.abs(vs - 0.5 * (lo + hi)) == np.min(np.abs(vs - 0.5 * (lo + hi)))
        d = maximum_filter1d(np.max(dens_u[vsel][:, sel], axis=0), 3)
        d = np.concatenate([[d[0]], d, [d[-1]]])
        F = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(ub))])
        cols = max(int(np.ceil(F[-1])), 1)
        for k in range(k0, k1):
            if k == nrows - 1:
                rows_u.append(np.array([a, b]))
                continue
            if (k - k0) % 2 == 0:
                t = np.arange(cols + 1) / cols
            else:
                t = np.concatenate([[0.0], (np.arange(cols) + 0.5) / cols, [1.0]])
            u = np.interp(t * F[-1], F, ub)
            u[0], u[-1] = a, b
            rows_u.append(u)
    return rows_u


class _Stitcher:
    """Collects band pieces (rows of u between two boundary lines) and stitches the pieces that
    share a boundary line: the line's vertices are the union of both sides' row ends, and each
    strip's end triangle is fanned over the line vertices that fall inside it."""

    def __init__(self, n_lines: int):
        self.pieces = []             # (line_a, line_b, row_v, rows_u)
        self.n_lines = n_lines

    def add_band(self, a, b, row_v, rows_u, line_a: int, line_b: int):
        self.pieces.append((line_a, line_b, np.asarray(row_v), rows_u))

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        # vertices on each boundary line: the union of the v of rows that end there
        line_v = [set() for _ in range(self.n_lines)]
        for la, lb, row_v, _ in self.pieces:
            line_v[la].update(row_v.tolist())
            line_v[lb].update(row_v.tolist())
        line_v = [np.array(sorted(s)) for s in line_v]
        line_u = [None] * self.n_lines
        for la, lb, row_v, rows_u in self.pieces:
            line_u[la] = rows_u[0][0]
            line_u[lb] = rows_u[0][-1]
        uv = []
        line_ids = []
        n = 0
        for k in range(self.n_lines):
            vv = line_v[k]
            if len(vv) == 0:
                line_ids.append(np.zeros(0, np.int64))
                continue
            uv.append(np.stack([np.full(len(vv), line_u[k]), vv], 1))
            line_ids.append(np.arange(n, n + len(vv)))
            n += len(vv)
        faces = []
        for la, lb, row_v, rows_u in self.pieces:
            ids = []
            for r, v in zip(rows_u, row_v):
                inner = r[1:-1]
                uv.append(np.stack([inner, np.full(len(inner), v)], 1))
                left = line_ids[la][np.searchsorted(line_v[la], v)]
                right = line_ids[lb][np.searchsorted(line_v[lb], v)]
                ids.append(np.concatenate([[left], np.arange(n, n + len(inner)), [right]]))
                n += len(inner)
            for k in range(len(rows_u) - 1):
                f = zip_rows(ids[k], rows_u[k], ids[k + 1], rows_u[k + 1])
                f = self._fan(f, ids[k][-1], ids[k + 1][-1], line_ids[lb], line_v[lb],
                              row_v[k], row_v[k + 1], last=True)
                f = self._fan(f, ids[k][0], ids[k + 1][0], line_ids[la], line_v[la],
                              row_v[k], row_v[k + 1], last=False)
                faces.append(f)
        return np.concatenate(uv), np.concatenate(faces)

    @staticmethod
    def _fan(f, lo_id, hi_id, ids, vv, v0, v1, last: bool):
        """Replace the strip's end face (the one holding both line vertices lo_id, hi_id) by a
        fan over the line vertices strictly between v0 and v1."""
        i0, i1 = np.searchsorted(vv, v0), np.searchsorted(vv, v1)
        if i1 - i0 <= 1:
            return f
        chain = ids[i0:i1 + 1]
        k = len(f) - 1 if last else 0
        tri = f[k]
        o = [x for x in tri if x != lo_id and x != hi_id][0]
        if last:
            fan = np.stack([np.full(len(chain) - 1, o), chain[:-1], chain[1:]], 1)
        else:
            fan = np.stack([np.full(len(chain) - 1, o), chain[1:], chain[:-1]], 1)
        return np.concatenate([np.delete(f, k, axis=0), fan])
