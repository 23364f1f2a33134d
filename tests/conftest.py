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
    from facedetail.capture_format import read_capture
    from facedetail.reconstruct import ReconParams, reconstruct

    out = tmp_path_factory.mktemp("sphere_recon") / "recon"
    reconstruct(read_capture(sphere_dataset), ReconParams(method="thesis", uv_size=64), out)
    return out
