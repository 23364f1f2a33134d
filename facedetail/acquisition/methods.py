"""Reconstruction methods by name: a coarse stage and a normal-recovery method.

A method is what ``facedetail reconstruct --method`` and ``facedetail run`` score side by side.
Its coarse stage gives the surface the normals are recovered against and that maps the image
into UV space:

- ``markers``: the thesis's — the generic head deformed by the RBF to the triangulated markers
  (4.3); the methods named after their normal method alone (``thesis``, ``coarse_guided``, ...);
- ``stereo``: that head refined by dense multi-view stereo over the face (stereo.py, then
  dense_fit.py); the methods named ``stereo_<normal method>``.

The normal methods are those of normal_methods.NORMAL_METHODS. The UV NDM's alignment of the
expression to the neutral is the markers' (through the coarse heads, 3.3), or, for the methods
named ``..._flow``, refined by optical flow on the skin's texture (dense_alignment.py); a flow
method shares its base method's normals (they are estimated once). The ``..._ratio`` methods
divide the skin's fine albedo, estimated from the neutral, out of each image before the shading
solve (albedo_ratio.py).
"""

from __future__ import annotations

from facedetail.acquisition.normal_methods import DEPTH_NORMALS, NORMAL_METHODS
from facedetail.errors import InputError

COARSE_STAGES = ("markers", "stereo")
#: the normal methods that also run on the stereo coarse stage (``stereo_<name>``); the flow
#: and ratio variants are built on the first alone. Those of DEPTH_NORMALS take the stereo's
#: depths and run on it alone.
STEREO_NORMALS = ("coarse_guided", "coarse_guided_reshade", *DEPTH_NORMALS)

ALIGNMENTS = ("markers", "flow")
ALBEDOS = ("image", "neutral")

#: name -> (coarse stage, normal method, UV alignment, albedo): "image" — the shading solve
#: reads the image as it is; "neutral" — the skin's fine albedo, estimated from the neutral,
#: is divided out of the image first (albedo_ratio.py)
METHODS = {**{m: ("markers", m, "markers", "image") for m in NORMAL_METHODS
               if m not in DEPTH_NORMALS},
           **{f"stereo_{m}": ("stereo", m, "markers", "image") for m in STEREO_NORMALS},
           **{f"stereo_{m}_flow": ("stereo", m, "flow", "image") for m in STEREO_NORMALS[:1]},
           **{f"stereo_{m}_ratio": ("stereo", m, "markers", "neutral")
              for m in STEREO_NORMALS[:1]}}


#: What ``facedetail run`` and ``facedetail sweep`` score when no --method is given: the thesis
#: and the best markers-only variant, and, on a capture with the speckle frames, the same on the
#: stereo coarse stage (SPECKLE_RUN_METHODS). Left out, each measured and runnable by name:
#: ``coarse_guided_cone`` (worse than ``coarse_guided`` on every headline row),
#: the stereo methods on ordinary frames: ``stereo_coarse_guided_reshade`` is the best method
#: there (with the rigid_gauss16 prior, ReconParams.stereo_prior_rbf: UV NDM wrinkles 4.61°
#: against 5.29° for ``coarse_guided`` and 6.84° for no detail, its head 0.29 mm from the true
#: surface against 0.79; default preset, 33 expressions), but its stereo stage and second
#: shading solve cost about 460 s of reconstruction (two processes) that the run's budget does
#: not have;
#: ``stereo_coarse_guided_flow`` and ``stereo_coarse_guided_ratio`` (no better than
#: ``stereo_coarse_guided``: 7.27° and 6.35° against 6.39°, speckle dev head),
#: ``coarse_guided_reshade`` (5.09° against 5.26 for ``coarse_guided`` on the default preset,
#: for one more shading solve an expression, which the run's time budget does not have),
#: ``stereo_coarse_guided`` (worse than ``stereo_coarse_guided_reshade`` on every headline row
#: of the default preset with speckle: UV NDM wrinkles 4.28° against 4.13°, held-out synthesis
#: 4.03° against 3.94°, relit all skin 28.67 against 28.94 dB).
RUN_METHODS = ("thesis", "coarse_guided")
SPECKLE_RUN_METHODS = ("stereo_coarse_guided_reshade", "stereo_coarse_guided_depth")


def default_methods(has_speckle: bool) -> tuple[str, ...]:
    """The methods a run scores without --method (RUN_METHODS, and SPECKLE_RUN_METHODS on a
    capture with the speckle frames)."""
    return RUN_METHODS + (SPECKLE_RUN_METHODS if has_speckle else ())


def check_method(name: str) -> str:
    """``name`` if it is a registered method, else InputError on --method."""
    if name not in METHODS:
        raise InputError(None, "--method", f"expected one of {', '.join(METHODS)}, "
                                           f"got {name!r}")
    return name


def _parts(name: str) -> tuple[str, str, str, str]:
    """A registered method's parts; a harness's own name (a Reconstructor's extra_methods,
    e.g. validation's oracle) runs on the stereo stage when it starts with ``stereo_``."""
    if name in METHODS:
        return METHODS[name]
    return ("stereo" if name.startswith("stereo_") else "markers", name, "markers", "image")


def coarse_stage(name: str) -> str:
    """The coarse stage of a method (a name outside METHODS: ``markers``)."""
    return _parts(name)[0]


def normal_method(name: str) -> str:
    """The normal-recovery method of a method (a name outside METHODS: itself)."""
    return _parts(name)[1]


def alignment(name: str) -> str:
    """The UV alignment of a method (a name outside METHODS: ``markers``)."""
    return _parts(name)[2]


def albedo(name: str) -> str:
    """What a method's shading solve takes the albedo from (a name outside METHODS: ``image``)."""
    return _parts(name)[3]
