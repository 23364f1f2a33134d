"""Relighting fidelity: the reconstruction re-rendered under lights the method never saw.

For an expression, the true detailed head (with the true albedo) is rendered from the center
camera under each unseen light; so is the method's coarse head (the RBF-deformed generic head)
shaded through a tangent-space normal map made from its NDM (normalise(n_coarse + NDM), thesis
Fig. 13), and the same coarse head without any map (``none``: what the details add, thesis
Fig. 1 in numbers). All use the truth's albedo, so the scores measure shape and detail only.
Scores are PSNR, the normalised MSE and SSIM on the linear image and CIEDE2000 on its colours,
like for like: inside the skin pixels that every compared render (each method's, ``none``'s,
the oracle's) covers, and on the wrinkle pixels among them, on one value scale per expression.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from facedetail.formats.capture_format import Capture
from facedetail.formats.exr import read_exr, write_exr
from facedetail.formats.mesh_io import TriMesh, vertex_normals
from facedetail.geometry.tangent_space import (
    encode_tangent_normals,
    world_to_tangent_normal_map,
)
from facedetail.synthesis.composition import HeadNormalsUV, detailed_normals_uv
from synthetic_capture.rig.relight import Relighter, projector
from synthetic_capture.truth_format import Truth
from validation.scoring.metrics_images import PSNR_CAP_DB, ciede2000_masked, psnr, ssim_masked

TARGET_MM = (0.0, 0.0, 80.0)   # where the unseen lights are aimed (the face's middle)
CROP_PX = 176        # side of the report's crops around the wrinkles, at full resolution (6 fit a row)


def unseen_lights(capture: Capture, n: int = 3) -> list[np.ndarray]:
    """``n`` projector positions the capture never used: the capture light swung about the
    head's vertical axis by ±35°, and one raised by 25°; all at the same distance, in front."""
    p = np.asarray(capture.light.position_mm, np.float64)
    out = []
    for yaw, pitch in [(35.0, 0.0), (-35.0, 0.0), (0.0, 25.0), (60.0, 10.0), (-60.0, 10.0)][:n]:
        a, b = np.radians(yaw), np.radians(pitch)
        Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        Rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
        out.append(Rx @ Ry @ p)
    return out


class RelightBench:
    """Renders truth and reconstructions from the center camera; scenes built once each."""

    def __init__(self, capture: Capture, truth: Truth, generic: TriMesh, *, spp: int = 8,
                 cache: str | Path | None = None):
        """``cache``: a folder where the truth's renders are kept, keyed by what makes them
        (see truth_render_key), so a run again on the same capture renders only the
        reconstructions."""
        self.capture, self.truth, self.generic = capture, truth, generic
        self.spp, self.cache = spp, None if cache is None else Path(cache)
        self._head_normals: dict[int, HeadNormalsUV] = {}    # UV size -> the layout rasterised
        self.albedo = truth.albedo()["albedo"]
        self.target = np.array(TARGET_MM)
        lt = capture.light
        self.light = projector(lt.position_mm, self.target, fov_deg=lt.fov_deg,
                               intensity=lt.intensity)
        # the scenes, built at their first render with one projector per light: the truth's
        # (only when a render is not cached) on the neutral's mesh, then moved, as every
        # expression; the reconstructions' on the generic head, through a normal map
        self._relighters: dict[str, Relighter] = {}
        self.skin = truth.doc.get("region_codes", {"skin": 1})["skin"]

    def _relighter(self, which: str, n_lights: int) -> Relighter:
        r = self._relighters.get(which)
        if r is None or r.n_lights != n_lights:
            mesh = self.truth.mesh(self.truth.neutral, "detailed") if which == "truth" \
                else self.generic
            r = self._relighters[which] = Relighter(
                self.capture.cameras["center"], mesh.vertices, mesh.faces, mesh.uv, self.albedo,
                self.light, ambient=self.capture.ambient, spp=self.spp,
                normal_map=which != "truth", lights=n_lights)
        return r

    def _render(self, r: Relighter, lights) -> tuple[list[np.ndarray], np.ndarray]:
        """Renders under each light (one pass), and the pixels fully covered by the surface."""
        for k, pos in enumerate(lights):
            r.set_light(pos, self.target, index=k)
        images, cov = r.render_all()
        return images, cov > 0.999

    def truth_images(self, expr: str, lights):
        """Renders of the true detailed head under each light, the skin pixels fully covered in
        all of them, and the truth's center view (ViewTruth) it read for them."""
        tv = self.truth.view(expr, "center")
        path = None if self.cache is None else self.cache / "relight_truth" / (
            truth_render_key(self.truth, self.capture, expr, lights, self.target, self.spp)
            + ".exr")
        if path is not None and path.is_file():
            got = read_exr(path)
            images = [got[f"light{k}"] for k in range(len(lights))]
            covered = got["covered"] > 0.5
        else:
            images, covered = self._render_truth(expr, lights)
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                write_exr(path, {**{f"light{k}": im for k, im in enumerate(images)},
                                 "covered": covered.astype(np.float32)})
        return images, tv.mask & (tv.labels == self.skin) & covered, tv

    def _render_truth(self, expr: str, lights) -> tuple[list[np.ndarray], np.ndarray]:
        r = self._relighter("truth", len(lights))
        r.set_mesh(self.truth.mesh(expr, "detailed").vertices)
        return self._render(r, lights)

    def head_normals(self, size: int) -> HeadNormalsUV:
        """The generic layout's vertex normals into UV at ``size``, rasterised once a size."""
        if size not in self._head_normals:
            self._head_normals[size] = HeadNormalsUV(self.generic, size)
        return self._head_normals[size]

    def recon_images(self, coarse: np.ndarray, ndm_uv: np.ndarray | None, valid: np.ndarray | None,
                     lights) -> tuple[list[np.ndarray], np.ndarray]:
        """Renders of the coarse head (V, 3) with the NDM (T, T, 3) as detail, or without, and
        the pixels it covers."""
        mesh = TriMesh(coarse, self.generic.faces, self.generic.uv)
        # the renderer shades with these normals; the map must be encoded in their frame (not in
        # the angle-weighted normals tangent_space assumes of a PLY without normals), or a map
        # that adds nothing would tilt every texel by the two normals' difference
        shading = vertex_normals(coarse, self.generic.faces)
        r = self._relighter("recon", len(lights))
        r.set_mesh(coarse, shading)
        if ndm_uv is None:
            flat = np.zeros((64, 64, 3), np.float32)
            flat[..., 2] = 1.0
            r.set_normal_map(encode_tangent_normals(flat, np.float32))
        else:
            n, nmask = detailed_normals_uv(coarse, self.generic, ndm_uv, valid,
                                           self.head_normals(ndm_uv.shape[0]))
            tangent = world_to_tangent_normal_map(n, mesh, nmask & valid, vertex_normals=shading)
            r.set_normal_map(encode_tangent_normals(tangent, np.float32))
        return self._render(r, lights)


def truth_render_key(truth: Truth, capture: Capture, expr: str, lights, target, spp: int) -> str:
    """What the truth's renders of ``expr`` under ``lights`` (aimed at ``target``, ``spp``
    samples) depend on, as a hex digest: the truth (its truth.json, which holds every dataset
    file's hash), the expression, the lights, the samples, the camera, the renderer's version
    and the source of the code that renders (this module and the whole rig package)."""
    import drjit
    import mitsuba

    from synthetic_capture import rig

    h = hashlib.sha256(Path(truth.file).read_bytes())
    cam, lt = capture.cameras["center"], capture.light
    for part in (expr, np.asarray(lights, np.float64), np.asarray(target, np.float64), spp,
                 cam.K, cam.R_w2c, cam.centre_mm, cam.width, cam.height, lt.fov_deg,
                 lt.intensity, capture.ambient, mitsuba.__version__, drjit.__version__):
        h.update(np.asarray(part).tobytes() if not isinstance(part, str) else part.encode())
    for source in [*sorted(Path(rig.__file__).parent.glob("*.py")), Path(__file__)]:
        h.update(source.read_bytes())
    return h.hexdigest()[:32]


def image_scores(est: list[np.ndarray], ref: list[np.ndarray], mask: np.ndarray,
                 peak: float | None = None, full: bool = True) -> dict:
    """Mean over lights of PSNR (dB) and the normalised MSE (MSE / peak²) inside ``mask``, and
    with ``full`` SSIM and CIEDE2000 (mean ΔE). ``peak``: the value scale (default the
    references' 99.5th percentile inside ``mask``; pass the one of a larger mask to score a
    subset of its pixels on the same scale)."""
    vmax = peak or peak_of(ref, mask)
    ps, nm, ss, de = [], [], [], []
    for e, r in zip(est, ref):
        ps.append(min(psnr(e, r, mask, data_range=vmax), PSNR_CAP_DB))
        nm.append(float(np.mean((e[mask] - r[mask]) ** 2)) / vmax ** 2)
        if full:
            ss.append(ssim_masked(e.mean(-1), r.mean(-1), mask, data_range=vmax))
            de.append(ciede2000_masked(np.clip(e / vmax, 0, 1), np.clip(r / vmax, 0, 1),
                                       mask)["mean"])
    out = {"psnr_db": float(np.mean(ps)), "nmse": float(np.mean(nm))}
    if full:
        out.update({"ssim": float(np.mean(ss)), "ciede2000": float(np.mean(de))})
    return out


def peak_of(ref: list[np.ndarray], mask: np.ndarray) -> float:
    """The value scale of a set of reference images: their 99.5th percentile inside ``mask``."""
    return max(float(np.percentile(r[mask], 99.5)) for r in ref) if mask.any() else 1.0


def wrinkle_box(wrinkle: np.ndarray, size: int = CROP_PX) -> tuple[slice, slice] | None:
    """A square window of ``size`` pixels (or the image, if smaller) around the wrinkle pixels
    of an (H, W) bool map, centred on their median position; None without wrinkles."""
    ys, xs = np.nonzero(wrinkle)
    if len(ys) == 0:
        return None
    H, W = wrinkle.shape
    h, w = min(size, H), min(size, W)
    cy, cx = int(np.median(ys)), int(np.median(xs))
    y0 = int(np.clip(cy - h // 2, 0, H - h))
    x0 = int(np.clip(cx - w // 2, 0, W - w))
    return slice(y0, y0 + h), slice(x0, x0 + w)
