import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("FACEDETAIL_QUIET", "1")
sys.path.insert(0, str(Path(__file__).parent))

SPHERE_SIZE = 192


@pytest.fixture(scope="session")
def sphere_dataset(tmp_path_factory):
    """A capture of the rig's analytic sphere head at 192 px (markers big enough to find)."""
    import synthetic_capture.rig.analytic as analytic
    from synthetic_capture.capture import run_capture

    root = tmp_path_factory.mktemp("sphere") / "dataset"
    ov = {"cameras": {v: {"fov_deg": 16.0, "width": SPHERE_SIZE, "height": SPHERE_SIZE}
                      for v in ("left", "center", "right")}}
    run_capture(root, preset="tiny", heads=analytic, overrides=ov)
    return root


@pytest.fixture(scope="session")
def sphere_recon(sphere_dataset, tmp_path_factory):
    from facedetail.acquisition.reconstruct import ReconParams, reconstruct
    from facedetail.formats.capture_format import read_capture

    out = tmp_path_factory.mktemp("sphere_recon") / "recon"
    reconstruct(read_capture(sphere_dataset), ReconParams(method="thesis", uv_size=64), out)
    return out


def tiny_run_options(**kw):
    """The tiny preset of the procedural head, every stage, kept small."""
    from validation.run import RunOptions

    kw.setdefault("methods", ("thesis", "coarse_guided_cone"))
    return RunOptions(preset="tiny", relight_expressions=1, relight_lights=2,
                      attribution_expressions=1, attribution_methods=("thesis",), **kw)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """`facedetail run` on the tiny preset: (output folder, run()'s result)."""
    from validation.run import run

    out = tmp_path_factory.mktemp("run")
    return out, run(out, tiny_run_options())
