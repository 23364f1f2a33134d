"""The regression helper on reports computed from noisy recovered normals at several seeds."""

import numpy as np
import pytest

from validation.report.regression import (
    assert_report_close,
    compare_metrics,
    compare_reports,
    direction,
    noise_tolerances,
    tolerance_for,
)
from validation.report.report_json import flatten
from validation.scoring.metrics_normals import angular_error_deg, angular_stats

T = 64
_YY, _XX = np.mgrid[-0.7:0.7:T * 1j, -0.7:0.7:T * 1j]
TRUTH = np.dstack([_XX, _YY, np.sqrt(1 - _XX ** 2 - _YY ** 2)])        # a sphere cap, unit normals
REGIONS = {"skin": _YY < 0.2, "lip": (_YY >= 0.2) & (np.abs(_XX) < 0.4),
           "cheek": (_YY >= 0.2) & (np.abs(_XX) >= 0.4)}


def recovered(seed: int, sigma: float = 0.03, rotation_deg: float = 0.0) -> np.ndarray:
    """Truth plus per-pixel noise (the renderer's noise, about 2° of error), optionally rotated
    about the x axis (a systematic error such as a slightly wrong light direction)."""
    rng = np.random.default_rng(seed)
    n = TRUTH + rng.normal(0.0, sigma, TRUTH.shape)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    c, s = np.cos(np.radians(rotation_deg)), np.sin(np.radians(rotation_deg))
    return n @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T


def report(normals: np.ndarray) -> dict:
    err = angular_error_deg(normals, TRUTH)
    return {"metrics": flatten({"normals": {r: {"angular_error_deg": angular_stats(err[m])}
                                            for r, m in REGIONS.items()}})}


def test_rotation_of_one_degree_is_caught_and_the_second_seed_passes():
    seed_a, seed_b = report(recovered(0)), report(recovered(1))
    tol = noise_tolerances(seed_a, seed_b, factor=3.0, floor=1e-6)
    assert set(tol) == set(seed_a["metrics"])
    assert_report_close(seed_b, seed_a, tol)
    rotated = report(recovered(1, rotation_deg=1.0))
    with pytest.raises(AssertionError, match=r"normals\.\w+\.angular_error_deg\.(mean|rms)") as exc:
        assert_report_close(rotated, seed_a, tol)
    # the rotation moves the mean error by several times the seed-to-seed spread
    shift = (rotated["metrics"]["normals.skin.angular_error_deg.mean"]
             - seed_b["metrics"]["normals.skin.angular_error_deg.mean"])
    spread = abs(seed_a["metrics"]["normals.skin.angular_error_deg.mean"]
                 - seed_b["metrics"]["normals.skin.angular_error_deg.mean"])
    assert shift > 3 * spread and shift > 0.1, (shift, spread)
    assert "differ from the reference" in str(exc.value)


def test_two_seed_tolerances_are_unreliable_and_more_seeds_with_floors_fix_it():
    """Finding: tolerances from one seed difference are too tight for an independent seed.

    Over 30 trials, an independent seed fails the two-seed tolerances (factor 3) most of the time:
    the ratio of two seed differences has heavy tails, and shares that sit at 1.0 for both seeds
    get a zero spread. The range over five seeds plus a floor on the shares fails rarely, and
    still catches a 1° rotation in most trials.
    """
    trials = 30
    reps = [report(recovered(s)) for s in range(6 * trials)]
    two = five = caught = 0
    for k in range(trials):
        base, other = reps[6 * k:6 * k + 5], reps[6 * k + 5]
        two += bool(compare_reports(other, base[0], noise_tolerances(*base[:2], factor=3.0))[0])
        tol5 = noise_tolerances(*base, factor=3.0, floor={"*.under_*": 0.01})
        five += bool(compare_reports(other, base[0], tol5)[0])
        rotated = report(recovered(10_000 + k, rotation_deg=1.0))
        caught += bool(compare_reports(rotated, base[0], tol5)[0])
    assert two > trials // 2, f"two-seed tolerances: {two}/{trials} false failures"
    assert five <= trials // 5, f"five seeds + floors: {five}/{trials} false failures"
    assert caught >= trials * 2 // 3, f"rotation caught in {caught}/{trials}"


def test_missing_names_fail_new_names_pass_and_patterns_apply_in_order():
    ref = {"metrics": {"a.x.median": 1.0, "a.y.median": 2.0, "b.count": 10.0}}
    new = {"metrics": {"a.x.median": 1.05, "a.y.median": 2.0, "b.count": 10.0, "c.new": 3.0}}
    tol = {"a.x.median": 0.1, "a.*": 0.0}
    assert tolerance_for("a.x.median", tol) == 0.1                   # exact name first
    assert tolerance_for("a.z.median", tol) == 0.0 and tolerance_for("b.count", tol) is None
    assert assert_report_close(new, ref, tol) == ["c.new"]           # names only grow
    with pytest.raises(AssertionError, match=r"a\.x\.median: 1\.05 vs reference 1"):
        assert_report_close(new, ref, {"a.*": 0.01})
    del new["metrics"]["b.count"]
    with pytest.raises(AssertionError, match="b.count: missing from the report"):
        assert_report_close(new, ref, tol)
    # flat maps work too, and the default relative tolerance applies to unmatched names
    assert_report_close({"v": 100.0 + 1e-5}, {"v": 100.0}, default_rel=1e-6)
    with pytest.raises(AssertionError, match="v: "):
        assert_report_close({"v": 100.001}, {"v": 100.0}, default_rel=1e-6)


def test_noise_tolerance_formula():
    a = {"m": 1.0, "n": 5.0, "s": 1.0, "only_a": 0.0}
    b = {"m": 1.2, "n": 5.0, "s": 1.0}
    tol = noise_tolerances(a, b, factor=3.0, floor={"s": 0.01}, rel_floor=1e-3)
    assert tol == pytest.approx({"m": 0.6, "n": 5e-3, "s": 0.01})
    assert noise_tolerances(a, b, {"m": 0.7, "n": 5.0, "s": 1.0})["m"] == pytest.approx(1.5)


def test_first_matching_direction_decides():
    assert direction("normals.thesis.skin.angular_error_deg.median") == "lower"
    assert direction("normals.thesis.skin.angular_error_deg.under_5") == "higher"
    assert direction("geometry.coarse_to_true_mm.mean") == "lower"
    assert direction("relight.thesis.ssim") == "higher"
    assert direction("markers.count") is None
    # the like-for-like scores' own figures (validation.scoring.comparison, headline)
    assert direction("relight_detail.coarse_guided.wrinkle.nmse") == "lower"
    assert direction("detail_captured.coarse_guided.ndm_uv.wrinkle") == "higher"
    assert direction("ndm_uv.coarse_guided.coverage") == "higher"
    assert direction("alignment.marker_beier_neely.moving.px.median") == "lower"
    assert direction("ndm_uv.none.compared_share") is None


def test_compare_metrics_judges_each_move_by_its_direction():
    ref = {"a.angular_error_deg.mean": 2.0, "a.angular_error_deg.under_5": 0.8, "b.psnr_db": 30.0,
           "c.count": 4.0, "d.gone_mm": 1.0, "e.nan_mm": 1.0, "f.same_mm": 5.0}
    new = {"a.angular_error_deg.mean": 2.5, "a.angular_error_deg.under_5": 0.9, "b.psnr_db": 29.0,
           "c.count": 5.0, "e.nan_mm": float("nan"), "f.same_mm": 5.0, "g.new": 1.0}
    c = compare_metrics(new, ref, {"f.*": 0.0})
    assert {m.name: m.verdict for m in c.moves} == {
        "a.angular_error_deg.mean": "worse", "a.angular_error_deg.under_5": "better",
        "b.psnr_db": "worse", "c.count": "changed", "e.nan_mm": "not finite"}
    assert [m.name for m in c.improvements] == ["a.angular_error_deg.under_5"]
    assert c.missing == {"d.gone_mm": 1.0} and c.new == ["g.new"] and c.compared == 6
    assert c.failed
    assert not compare_metrics({**new, "a.angular_error_deg.mean": 1.0, "b.psnr_db": 31.0,
                                "c.count": 4.0, "e.nan_mm": 1.0, "d.gone_mm": 1.0}, ref).failed
    # compare_reports fails on every move, improvements included, with the same rule
    failures, new_names = compare_reports(new, ref, {"f.*": 0.0})
    assert [f.split(":")[0] for f in failures] == sorted([m.name for m in c.moves] + ["d.gone_mm"])
    assert new_names == ["g.new"]
