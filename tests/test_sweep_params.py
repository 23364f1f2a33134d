"""Sweep parameters: --vary parsing, grid and seeded samples, the study parameters' geometry in
closed form (checked on the validated rig config's cameras), and clear errors before anything
runs."""

import importlib
import json
import math

import numpy as np
import pytest

from facedetail.cli import main
from facedetail.errors import InputError
from synthetic_capture.rig.config import load_config, preset_dict
from validation.studies import sweep_params as sp
from validation.studies.sweep import SweepOptions, plan_sweep, run_sweep
from validation.studies.sweep_cluster import available_cores, local_sizing
from validation.studies.sweep_plan import (
    RESULT_VERSION,
    digest,
    pending_tasks,
    read_records,
    task_digest,
)

try:
    _h = importlib.import_module("synthetic_capture.head")
    HEADS = "synthetic_capture.head" if all(hasattr(_h, a) for a in ("make_head", "PRESETS")) \
        else "synthetic_capture.rig.analytic"
except ImportError:
    HEADS = "synthetic_capture.rig.analytic"  # the head package is still being written

TARGET = np.array([0.0, 0.0, 80.0])  # the presets' light and camera target


def _cfg(point, preset="tiny"):
    return load_config(preset, None, sp.point_overrides(point, preset))


def _angle(a, b) -> float:
    return math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


# -- geometry of the study parameters ----------------------------------------------------------

def test_spherical_round_trip_and_the_presets_light():
    light = np.asarray(preset_dict("default")["light"]["position_mm"]) - TARGET  # (120, 180, 600)
    e, a, d = sp.spherical(light)
    assert e == pytest.approx(math.degrees(math.atan2(180, math.hypot(120, 600))), abs=1e-12)
    assert a == pytest.approx(math.degrees(math.atan2(120, 600)), abs=1e-12)
    assert d == pytest.approx(math.sqrt(120 ** 2 + 180 ** 2 + 600 ** 2), abs=1e-9)
    np.testing.assert_allclose(sp.from_spherical(e, a, d), light, atol=1e-9)


@pytest.mark.parametrize("elev", [10.0, 30.0, 45.0])
def test_light_elevation_keeps_the_presets_azimuth_and_distance(elev):
    _, a0, d0 = sp.spherical(np.asarray(preset_dict("tiny")["light"]["position_mm"]) - TARGET)
    cfg = _cfg({"light.elevation_deg": elev})
    off = np.asarray(cfg.light.position_mm) - np.asarray(cfg.light.target_mm)
    # elevation = angle between the offset and its projection on the horizontal plane
    assert _angle(off, off * [1, 0, 1]) == pytest.approx(elev, abs=1e-5)
    assert math.degrees(math.atan2(off[0], off[2])) == pytest.approx(a0, abs=1e-5)
    assert np.linalg.norm(off) == pytest.approx(d0, abs=1e-5)


def test_light_azimuth_and_distance_together():
    cfg = _cfg({"light.azimuth_deg": -30.0, "light.distance_mm": 500.0,
                "light.elevation_deg": 20.0})
    off = np.asarray(cfg.light.position_mm) - TARGET
    np.testing.assert_allclose(off, 500 * np.array([math.cos(math.radians(20)) * -0.5,
                                                    math.sin(math.radians(20)),
                                                    math.cos(math.radians(20)) * math.sqrt(3) / 2]),
                               atol=1e-5)


def test_baseline_20_is_the_preset_rig_and_b_is_each_sides_angle():
    pre = load_config("tiny").cameras_cv()
    same = _cfg({"cameras.baseline_deg": 20.0}).cameras_cv()
    for v in ("left", "center", "right"):
        np.testing.assert_allclose(same[v].centre_mm, pre[v].centre_mm, atol=1e-5)
    for b in (10.0, 30.0):
        cams = _cfg({"cameras.baseline_deg": b}).cameras_cv()
        fwd = {v: cams[v].forward for v in cams}
        assert _angle(fwd["left"], fwd["center"]) == pytest.approx(b, abs=1e-5)
        assert _angle(fwd["right"], fwd["center"]) == pytest.approx(b, abs=1e-5)
        assert _angle(fwd["left"], fwd["right"]) == pytest.approx(2 * b, abs=1e-5)
        assert cams["left"].centre_mm[0] < 0 < cams["right"].centre_mm[0]  # left = world -X
        for v in ("left", "right"):
            assert np.linalg.norm(cams[v].centre_mm - TARGET) == pytest.approx(600, abs=1e-5)


def test_camera_distance_moves_every_camera_along_its_direction():
    pre = load_config("tiny").cameras_cv()
    cams = _cfg({"cameras.distance_mm": 750.0, "cameras.baseline_deg": 20.0}).cameras_cv()
    for v in cams:
        assert np.linalg.norm(cams[v].centre_mm - TARGET) == pytest.approx(750, abs=1e-5)
        np.testing.assert_allclose(cams[v].forward, pre[v].forward, atol=1e-9)


def test_aliases_map_to_rig_fields_and_share_a_capture_key():
    assert sp.point_overrides({"skin.model": "subsurface"}, "tiny") == \
        {"reflectance": {"model": "soft"}}
    assert _cfg({"skin.model": "specular"}).reflectance.model == "specular"
    assert _cfg({"sensor.read_noise": 2.0}).sensor.read_noise_e == 2.0
    assert _cfg({"sensor.exposure": 0.5, "ambient": 0.0}).sensor.exposure == 0.5
    a = plan_sweep("x", ["skin.model=subsurface"], SweepOptions(preset="tiny", heads=HEADS))
    b = plan_sweep("x", ["reflectance.model=soft"], SweepOptions(preset="tiny", heads=HEADS))
    c = plan_sweep("x", ["reflectance.model=soft"], SweepOptions(preset="tiny", heads=HEADS,
                                                                  seed=1))
    assert a.points[0].capture_key == b.points[0].capture_key != c.points[0].capture_key
    assert a.points[0].capture_key == digest({"config": _cfg({"skin.model": "subsurface"})
                                              .to_dict(), "seed": 0, "preset": "tiny",
                                              "heads": HEADS})
    assert len({t.key for t in a.tasks.values()}) == len(a.methods) >= 1


# -- values, grids, samples --------------------------------------------------------------------

def test_values_are_parsed_by_the_fields_type():
    assert sp.parse_vary("render.spp=1,2,8", "tiny").levels == (1, 2, 8)
    assert sp.parse_vary("sensor.photon_noise=true,False", "tiny").levels == (True, False)
    assert sp.parse_vary("light.position_mm=[0,100,700],[100, 0, 700]", "tiny").levels == \
        ([0.0, 100.0, 700.0], [100.0, 0.0, 700.0])
    assert sp.parse_vary("skin.model=lambert,subsurface", "tiny").levels == \
        ("lambert", "subsurface")
    assert sp.parse_vary("light.elevation_deg=10:40:4", "tiny").levels == (10.0, 20.0, 30.0, 40.0)
    assert sp.parse_vary("render.spp=1:4:4", "tiny").levels == (1, 2, 3, 4)
    assert sp.parse_vary("sensor.read_noise=0:10", "tiny").interval == (0.0, 10.0)


def test_grid_is_the_product_in_option_order():
    axes = [sp.parse_vary(s, "tiny") for s in ("light.elevation_deg=10,20,30,45",
                                               "cameras.baseline_deg=10,20,30")]
    pts = sp.grid_points(axes)
    assert len(pts) == 12 and len({tuple(p.values()) for p in pts}) == 12
    assert [p["light.elevation_deg"] for p in pts[:3]] == [10.0] * 3
    assert [p["cameras.baseline_deg"] for p in pts[:3]] == [10.0, 20.0, 30.0]


def test_samples_are_seeded_and_inside_their_ranges():
    axes = [sp.parse_vary(s, "tiny") for s in ("sensor.read_noise=0:10", "render.spp=1:3",
                                               "skin.model=lambert,specular")]
    a = sp.sample_points(axes, 20, np.random.default_rng(3))
    assert a == sp.sample_points(axes, 20, np.random.default_rng(3))
    assert a != sp.sample_points(axes, 20, np.random.default_rng(4))
    assert all(0 <= p["sensor.read_noise"] <= 10 for p in a)
    assert {p["render.spp"] for p in a} == {1, 2, 3}
    assert {p["skin.model"] for p in a} == {"lambert", "specular"}
    plan = plan_sweep("x", ["sensor.read_noise=0:10", "render.spp=1:3"],
                      SweepOptions(preset="tiny", samples=5, sample_seed=3, heads=HEADS))
    assert [p.values for p in plan.points] == sp.sample_points(axes[:2], 5,
                                                               np.random.default_rng(3))


# -- bad input: a clear error naming the parameter, before anything runs ------------------------

BAD = [
    ("light.bogus=1,2", "--vary light.bogus", "unknown parameter path"),
    ("cameras.left=1", "--vary cameras.left", "is a table"),
    ("light.elevation_deg=10,abc", "--vary light.elevation_deg", "expected a number, got 'abc'"),
    ("render.spp=1,2.5", "--vary render.spp", "expected an integer, got '2.5'"),
    ("sensor.photon_noise=yes", "--vary sensor.photon_noise", "expected true or false"),
    ("light.position_mm=[1,2]", "--vary light.position_mm", "expected 3 numbers"),
    ("skin.model=lambert,waxy", "--vary skin.model", "expected one of lambert, specular, "
                                                     "subsurface, got 'waxy'"),
    ("light.elevation_deg=", "--vary light.elevation_deg", "no values given"),
    ("light.elevation_deg=10,,20", "--vary light.elevation_deg", "empty value at position 2"),
    ("light.elevation_deg=40:10:3", "--vary light.elevation_deg", "empty range"),
    ("light.elevation_deg=10:40:0", "--vary light.elevation_deg", "empty range"),
    ("light.elevation_deg=10:10:3", "--vary light.elevation_deg", "A = B needs N = 1"),
    ("light.elevation_deg=10:40", "--vary light.elevation_deg", "needs --samples N"),
    ("light.elevation_deg=90", "--vary light.elevation_deg", "open interval (-90, 90)"),
    ("cameras.baseline_deg=0,10", "--vary cameras.baseline_deg", "open interval (0, 90)"),
    ("render.spp=1:3:5", "--vary render.spp", "repeats integers"),
    ("light.elevation_deg=10,10", "--vary light.elevation_deg", "given twice"),
    ("elevation", "--vary", "expected PATH=V1,V2,..."),
]


@pytest.mark.parametrize("spec, field, message", BAD)
def test_bad_vary_is_refused_before_anything_runs(tmp_path, spec, field, message):
    out = tmp_path / "sweep"
    with pytest.raises(InputError) as err:
        run_sweep(out, [spec], SweepOptions(preset="tiny", heads=HEADS))
    assert err.value.field == field
    assert message in str(err.value), str(err.value)
    assert not out.exists()


@pytest.mark.parametrize("specs, kw, field, message", [
    (["light.elevation_deg=10", "light.position_mm=[0,100,700]"], {}, "--vary light.position_mm",
     "which --vary light.elevation_deg sets too"),
    (["skin.model=lambert", "reflectance.model=soft"], {}, "--vary reflectance.model",
     "sets reflectance.model"),
    (["ambient=0", "ambient=0.1"], {}, "--vary ambient", "given twice"),
    ([], {}, "--vary", "nothing to vary"),
    (["ambient=0,0.1"], {"samples": 0}, "--samples", "expected an integer >= 1"),
    (["ambient=0,0.1"], {"methods": ("nope",)}, "--method", "got 'nope'"),
    (["ambient=0,0.1"], {"scheduler": "localhost:8786"}, "--scheduler", "tcp://HOST:PORT"),
    (["ambient=0,0.1"], {"retries": -1}, "--retries", "expected an integer >= 0"),
    (["ambient=0,0.1"], {"workers": available_cores() + 1}, "--workers", "exceed the"),
    (["ambient=0,0.1"], {"drjit_threads": available_cores() + 1}, "--drjit-threads",
     "exceed the"),
])
def test_inconsistent_options_are_refused(tmp_path, specs, kw, field, message):
    out = tmp_path / "sweep"
    with pytest.raises(InputError) as err:
        run_sweep(out, specs, SweepOptions(preset="tiny", heads=HEADS, **kw))
    assert err.value.field == field and message in str(err.value), str(err.value)
    assert not out.exists()


@pytest.mark.parametrize("cores, workers, threads, n_tasks, sizing", [
    (2, None, None, 4, (2, 1)),   # one worker per core, one thread each
    (8, None, None, 3, (3, 2)),   # at most one worker per task; the cores shared out: 8 // 3
    (8, None, 4, 10, (2, 4)),     # threads asked for: cores // threads workers
    (8, 3, None, 1, (3, 2)),      # workers asked for: kept, even over the tasks
    (1, None, None, 0, (1, 1)),
])
def test_local_cluster_sizing(cores, workers, threads, n_tasks, sizing):
    assert local_sizing(cores, workers, threads, n_tasks) == sizing
    assert sizing[0] * sizing[1] <= cores


@pytest.mark.parametrize("workers, threads, field", [
    (3, None, "--workers"), (None, 3, "--drjit-threads"), (2, 2, "--workers")])
def test_local_cluster_sizing_refuses_more_threads_than_cores(workers, threads, field):
    with pytest.raises(InputError) as err:
        local_sizing(2, workers, threads, 4)
    assert err.value.field == field and "exceed the 2 cores" in str(err.value)


def test_pending_tasks_are_those_without_a_current_ok_result(tmp_path):
    plan = plan_sweep(tmp_path, ["ambient=0,0.05,0.1"],
                      SweepOptions(preset="tiny", heads=HEADS, methods=("thesis",)))
    a, b, c = plan.tasks.values()
    assert all(t.key == task_digest(t.capture_key, "thesis") for t in (a, b, c))
    assert pending_tasks(plan) == {t.capture_key: [t] for t in (a, b, c)}
    (tmp_path / "results").mkdir()
    plan.result_path(a.key).write_text(json.dumps({"status": "ok", "version": RESULT_VERSION}))
    plan.result_path(b.key).write_text(json.dumps({"status": "ok", "version": 0}))
    plan.result_path(c.key).write_text("{")
    assert pending_tasks(plan) == {b.capture_key: [b], c.capture_key: [c]}
    assert read_records(plan)[c.key] == {"status": "missing",
                                         "error": f"unreadable result {c.key}.json"}


def test_a_point_the_rig_refuses_names_the_point_and_the_field(tmp_path):
    out = tmp_path / "sweep"
    with pytest.raises(InputError) as err:
        run_sweep(out, ["cameras.distance_mm=600,20"], SweepOptions(preset="tiny", heads=HEADS))
    msg = str(err.value)
    assert msg.startswith("--vary point 1 (cameras.distance_mm=20.0): cameras.left.position_mm")
    assert "inside the head" in msg
    assert not out.exists()


def test_cli_bad_vary_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "sweep"
    rc = main(["sweep", "--preset", "tiny", "--vary", "light.elevation_deg=10,x",
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith("facedetail sweep: error: --vary light.elevation_deg: expected a "
                          "number, got 'x'")
    assert not out.exists()
