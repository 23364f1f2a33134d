"""Float32 EXR layers, read and written with the OpenEXR bindings (facedetail never imports mitsuba).

A file holds named layers; a layer is ``(H, W)`` (one channel, stored as ``name``) or
``(H, W, C)`` with C in 2..4 (stored as ``name.R``, ``name.G``, ``name.B``, ``name.A``; the layer
called ``RGB`` is stored as plain ``R``, ``G``, ``B`` so that any viewer shows it).
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

import numpy as np
import OpenEXR

from facedetail.errors import InputError
from facedetail.formats.atomic import write_with

_SUFFIX = "RGBA"
# Lossless codecs by name. "zstd" (OpenEXR >= 3.5) writes 2-3x faster than "zip" and files half
# the size on our float32 layers (truth, reconstructions); "zip" is readable by every EXR reader
# and is kept for the camera frames, the dataset's input that other tools open.
COMPRESSION = {"zip": OpenEXR.ZIP_COMPRESSION, "zstd": OpenEXR.ZSTD_COMPRESSION,
               "none": OpenEXR.NO_COMPRESSION}
# Zstandard's level for every file this process writes. The bindings take no per-file level, so
# it is set once through the library's own default (OpenEXR's C API,
# exr_set_default_zstd_compression_level, exported by the bindings' module). Level 1 against the
# library's 5, on a truth view (14 float32 channels at 1024²): 0.09 s a write instead of 0.26,
# files 4 % larger; reading is no slower. Lossless at every level.
ZSTD_LEVEL = 1


def zstd_level(level: int | None = None) -> int | None:
    """Set OpenEXR's default Zstandard level to ``level`` (if given); return the level in force,
    or None where the bindings do not export OpenEXR's C API (their own default then stays)."""
    try:
        lib = ctypes.CDLL(OpenEXR.__file__)
        get, put = (lib.exr_get_default_zstd_compression_level,
                    lib.exr_set_default_zstd_compression_level)
    except (OSError, AttributeError):
        return None
    put.argtypes, put.restype = [ctypes.c_int], None
    get.argtypes, get.restype = [ctypes.POINTER(ctypes.c_int)], None
    if level is not None:
        put(int(level))
    out = ctypes.c_int(-1)
    get(ctypes.byref(out))
    return out.value


zstd_level(ZSTD_LEVEL)


def _channels_of(layers: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    shape = None
    for name, arr in layers.items():
        arr = np.asarray(arr)
        if arr.ndim not in (2, 3) or (arr.ndim == 3 and not 1 <= arr.shape[2] <= 4):
            raise ValueError(f"EXR layer {name!r}: expected (H, W) or (H, W, 1..4), got {arr.shape}")
        if shape is None:
            shape = arr.shape[:2]
        elif arr.shape[:2] != shape:
            raise ValueError(f"EXR layer {name!r}: size {arr.shape[:2]} differs from {shape}")
        if arr.ndim == 2:
            out[name] = np.ascontiguousarray(arr, dtype=np.float32)
            continue
        prefix = "" if name == "RGB" else f"{name}."
        for c in range(arr.shape[2]):
            out[f"{prefix}{_SUFFIX[c]}"] = np.ascontiguousarray(arr[..., c], dtype=np.float32)
    return out


def write_exr(path: str | os.PathLike, layers: dict[str, np.ndarray] | np.ndarray,
              compression: str = "zstd") -> None:
    """Write float32 layers to ``path`` atomically (lossless, deterministic bytes).

    layers : dict name -> (H, W) or (H, W, C) array, or one (H, W, 3) array (stored as RGB);
    compression : a key of COMPRESSION.
    """
    if compression not in COMPRESSION:
        raise ValueError(f"write_exr: compression {compression!r} is not one of "
                         f"{', '.join(COMPRESSION)}")
    if isinstance(layers, np.ndarray):
        layers = {"RGB": layers}
    channels = _channels_of(layers)
    header = {"compression": COMPRESSION[compression], "type": OpenEXR.scanlineimage}

    def _write(tmp: Path) -> None:
        with OpenEXR.File(header, channels) as f:
            f.write(str(tmp))

    write_with(path, _write)


def read_exr(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every layer of an EXR file written by :func:`write_exr`.

    Returns dict name -> (H, W) or (H, W, C) float32. Raises InputError naming the file if it is
    missing or not an EXR.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), None, "file not found (expected an EXR image)")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            # the bindings' arrays own their memory: kept as they are when float32 (no copy)
            raw = {k: np.asarray(v.pixels, dtype=np.float32) for k, v in f.channels().items()}
    except Exception as exc:  # the bindings raise a bare RuntimeError on a bad file
        raise InputError(str(path), None, f"not a readable EXR file ({exc})") from None
    groups: dict[str, dict[str, np.ndarray]] = {}
    for key, arr in raw.items():
        prefix, _, chan = key.rpartition(".")
        if chan in _SUFFIX and (prefix or chan in "RGB"):
            groups.setdefault(prefix or "RGB", {})[chan] = arr
        else:
            groups.setdefault(key, {})[""] = arr
    layers: dict[str, np.ndarray] = {}
    for name, chans in groups.items():
        if "" in chans:
            layers[name] = chans[""]
        else:
            order = [c for c in _SUFFIX if c in chans]
            layers[name] = np.stack([chans[c] for c in order], axis=-1)
    return layers


def exr_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) of an EXR file, from its header alone."""
    try:
        with OpenEXR.File(str(path), header_only=True) as f:
            lo, hi = f.header()["dataWindow"]
    except Exception as exc:
        raise InputError(str(path), None, f"not a readable EXR file ({exc})") from None
    return int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
