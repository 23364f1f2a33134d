"""Reconstruction methods by name: a coarse stage and a normal-recovery method.

A method is what ``facedetail reconstruct --method`` and ``facedetail run`` score side by side.
Its coarse stage gives the surface the normals are recovered against and that maps the image
into UV space:

- ``markers``: the thesis's — the generic head deformed by the RBF to the triangulated markers
  (4.3); the methods named after their normal method alone (``thesis``, ``coarse_guided``, ...);
- ``stereo``: that head refined by dense multi-view stereo over the face (stereo.py, then
  dense_fit.py); the methods named ``stereo_<normal method>``.

The normal methods are those of normal_methods.NORMAL_METHODS.
"""

from __future__ import annotations

from facedetail.acquisition.normal_methods import NORMAL_METHODS
from facedetail.errors import InputError

COARSE_STAGES = ("markers", "stereo")
#: the normal methods that also run on the stereo coarse stage (``stereo_<name>``)
STEREO_NORMALS = ("coarse_guided",)

METHODS = {**{m: ("markers", m) for m in NORMAL_METHODS},
           **{f"stereo_{m}": ("stereo", m) for m in STEREO_NORMALS}}


def check_method(name: str) -> str:
    """``name`` if it is a registered method, else InputError on --method."""
    if name not in METHODS:
        raise InputError(None, "--method", f"expected one of {', '.join(METHODS)}, "
                                           f"got {name!r}")
    return name


def coarse_stage(name: str) -> str:
    """The coarse stage of a method (a name outside METHODS: ``markers``)."""
    return METHODS.get(name, ("markers", name))[0]


def normal_method(name: str) -> str:
    """The normal-recovery method of a method (a name outside METHODS: itself)."""
    return METHODS.get(name, ("markers", name))[1]
