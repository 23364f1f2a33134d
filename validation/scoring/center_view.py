"""Scores in the center view, like for like: the recovered normals against the true ones, and
the detail-only relighting (those normals shaded at the true surface under unseen lights).

For each expression every compared reconstruction's center-view normals are read once, with
the truth's view, and scored on the skin pixels that *all* of them cover (and the ``none``
reference covers): validation.scoring.comparison. ``none`` here is the coarse head the method's
front end made (the RBF-deformed generic head, its interpolated normals in the center view): the
normals a method would have without any detail.

Detail-only relighting (validation.relighting.shading): the estimated normals and the true
normals are each shaded per pixel at the true surface points, with the true albedo, under the
same unseen lights, so that no geometry error and no render noise enters; PSNR and the normalised MSE
(MSE / peak², the error the ``detail captured`` share is computed from) on all compared skin
pixels and on the wrinkle pixels. An oracle reconstruction whose normals are the truth scores
an MSE of 0 here (it *is* the reference): its PSNR is capped at ``PSNR_CAP_DB``.
"""

from __future__ import annotations

import numpy as np

from facedetail.geometry.surface_maps import view_maps
from facedetail.geometry.vectors import unit
from validation.relighting.shading import ProjectorAt
from validation.scoring.comparison import NONE, common_valid, coverage, share
from validation.scoring.metrics_images import PSNR_CAP_DB
from validation.scoring.metrics_normals import angular_error_deg, angular_stats


class DetailLights:
    """The unseen lights of the detail-only relighting: projector positions (K, 3) mm aimed at
    ``target_mm``, with the capture light's intensity and the capture's ambient."""

    def __init__(self, positions_mm, target_mm, intensity: float, ambient: float):
        self.positions = [np.asarray(p, np.float64) for p in positions_mm]
        self.target = np.asarray(target_mm, np.float64)
        self.intensity, self.ambient = float(intensity), float(ambient)

    def at(self, points: np.ndarray) -> list[ProjectorAt]:
        """Each light at the surface points (N, 3) (validation.relighting.shading.ProjectorAt)."""
        return [ProjectorAt(points, p, self.target, self.intensity) for p in self.positions]

    def shade(self, lit: list[ProjectorAt], normals: np.ndarray, albedo: np.ndarray) -> list:
        """(N, 3) radiance under each light of ``lit`` (from ``at``)."""
        n = unit(np.asarray(normals, np.float64))
        return [light.radiance(n, albedo, self.ambient) for light in lit]


def _psnr_nmse(mse: list[float], peak: float) -> tuple[float, float]:
    """(mean PSNR dB over lights, mean normalised MSE) from each light's MSE."""
    nmse = [v / peak ** 2 for v in mse]
    psnr = [PSNR_CAP_DB if v <= 0 else min(PSNR_CAP_DB, -10.0 * np.log10(v)) for v in nmse]
    return float(np.mean(psnr)), float(np.mean(nmse))


class _Acc:
    """One column's per-expression results, pooled at the end."""

    def __init__(self):
        self.skin, self.wrinkle, self.cover = [], [], []
        self.est_sum, self.true_sum = np.zeros(3), np.zeros(3)
        self.per_expr: dict = {}
        self.relit: dict = {"skin": [], "wrinkle": []}

    def normals(self) -> dict:
        out = {"skin": {"angular_error_deg": angular_stats(np.concatenate(self.skin)),
                        # a systematic tilt (a rotated frame, a miscalibrated light): the
                        # angle between the mean recovered and the mean true normal
                        "bias_deg": float(angular_error_deg(self.est_sum, self.true_sum))},
               "wrinkle": {"angular_error_deg": angular_stats(np.concatenate(self.wrinkle))},
               "coverage": share(self.cover), "expression": self.per_expr}
        return out

    def relight(self) -> dict:
        out = {}
        for where, rows in self.relit.items():
            if rows:
                out[where] = {"psnr_db": float(np.mean([r[0] for r in rows])),
                              "nmse": float(np.mean([r[1] for r in rows]))}
        return out


def _coarse_view(layers: dict, coarse_from, e: str, cam) -> tuple[np.ndarray, np.ndarray]:
    """The coarse head in the center view: (normals (H, W, 3), mask (H, W)), from a layer an
    oracle reconstruction stored (validation.scoring.oracle) or rasterised from
    ``coarse_from``'s coarse mesh."""
    for lay in layers.values():
        if "coarse_normal" in lay:
            return lay["coarse_normal"], lay["coarse_valid"]
    c = coarse_from.coarse_mesh(e)
    vm = view_maps(c.vertices, c.faces, c.uv, cam)
    return vm.normal, vm.mask


def center_view_scores(scorer, recons: dict, lights: DetailLights | None = None,
                       coarse_from=None, image_from=None) -> dict:
    """The center-view scores of ``recons`` (method -> Reconstruction of this capture), like
    for like, in one pass over the expressions (each truth view and reconstruction layer read
    once): ``normals``; with ``lights``, ``relight_detail``; with ``image_from`` (the
    reconstruction whose markers drive the alignment), ``ndm_image`` and ``alignment``
    (validation.scoring.image_ndm). ``coarse_from``: the reconstruction whose coarse heads give the
    ``none`` column of the normals and of the relighting (every method of a run shares them);
    without it there is none. Returns {score: {column: metrics}}."""
    from validation.scoring.image_ndm import ImagePool, NeutralImage
    from validation.scoring.score import ordered_map

    truth, cam = scorer.truth, scorer.capture.cameras["center"]
    skin_code = scorer.codes["skin"]
    names = [e for e in dict.fromkeys(e for r in recons.values() for e in r.expressions)
             if all(e in r.expressions for r in recons.values())]
    neutral_image = NeutralImage(scorer, image_from) if image_from is not None else None

    def one(e):
        tv = truth.view(e, "center")
        skin = tv.mask & (tv.labels == skin_code)
        wrinkle = scorer._wrinkle_pixels(e, tv)
        layers = {m: r.layers(e, "center") for m, r in recons.items()}
        est = {m: (lay["normal"], lay["valid"]) for m, lay in layers.items()}
        if coarse_from is not None:
            est[NONE] = _coarse_view(layers, coarse_from, e, cam)
        common = common_valid([v for _, v in est.values()], skin)
        n_true = tv.normal[common]
        wr = wrinkle[common]
        out = {}
        relight = lights is not None and e != truth.neutral and common.any()
        if relight:
            lit = lights.at(tv.position[common])
            alb = tv.albedo[common]
            ref = lights.shade(lit, n_true, alb)
            peak = max(float(np.percentile(r, 99.5)) for r in ref)
        for m, (n, valid) in est.items():
            n_est = n[common]
            err = angular_error_deg(n_est, n_true)
            row = {"err": err, "wr": err[wr], "cover": coverage(valid, skin),
                   "sums": (n_est.astype(np.float64).sum(0), n_true.astype(np.float64).sum(0))}
            if relight:            # each pixel's squared error under each light, once
                d2 = [np.mean((i - r) ** 2, axis=1) for i, r in zip(lights.shade(lit, n_est, alb),
                                                                    ref)]
                row["relit"] = {"skin": _psnr_nmse([float(d.mean()) for d in d2], peak)}
                if wr.any():
                    row["relit"]["wrinkle"] = _psnr_nmse([float(d[wr].mean()) for d in d2], peak)
            out[m] = row
        image = None
        if neutral_image is not None and e != truth.neutral:
            image = neutral_image.rows(scorer, e, tv, layers)
        return out, image

    acc: dict = {}
    pool = ImagePool()
    for e, (rows, image) in zip(names, ordered_map(one, names)):
        for m, row in rows.items():
            a = acc.setdefault(m, _Acc())
            a.skin.append(row["err"])
            a.wrinkle.append(row["wr"])
            a.cover.append(row["cover"])
            a.est_sum += row["sums"][0]
            a.true_sum += row["sums"][1]
            if len(row["err"]):
                a.per_expr[e] = {"skin": {"angular_error_deg": {
                    "median": float(np.median(row["err"]))}}}
            for where, v in row.get("relit", {}).items():
                a.relit[where].append(v)
        if image is not None:
            pool.add(e, *image)
    out = {"normals": {m: a.normals() for m, a in acc.items()}}
    if lights is not None:
        out["relight_detail"] = {m: a.relight() for m, a in acc.items()}
    if neutral_image is not None:
        out["ndm_image"], out["alignment"] = pool.metrics()
    return out
