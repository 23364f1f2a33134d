"""The editor's binary messages (server -> page): a JSON header and raw little-endian arrays.

Layout of one message (a websocket binary frame)::

    b"FDE1"          magic, 4 bytes
    n                uint32 LE: the header's length in bytes
    header           n bytes of UTF-8 JSON: {"type": ..., ..., "arrays": [...]}
    zero padding     up to the payload start P = 8 + n rounded up to a multiple of 8
    payload          the arrays, C-ordered, each starting at a multiple of 8

Each entry of ``header["arrays"]`` is {"name", "dtype", "shape", "offset", "nbytes"}, the offset
counted from P, so that the page views every array in place with a typed array
(``new Float32Array(buffer, P + offset, count)``) without copying. dtypes: "f8", "f4", "f2" (IEEE
half, uploaded to WebGL2 as HALF_FLOAT), "u4", "u2", "u1". Nothing is compressed or PNG-encoded:
on loopback raw bytes cost less than any encoder would (docs/design.md, the editor section).
"""

from __future__ import annotations

import json
import struct

import numpy as np

MAGIC = b"FDE1"
DTYPES = ("f8", "f4", "f2", "u4", "u2", "u1")
ALIGN = 8


def _pad(n: int) -> bytes:
    return b"\0" * (-n % ALIGN)


def encode(header: dict, arrays: dict[str, np.ndarray] | None = None) -> bytes:
    """header (a JSON-able dict) and {name: array} -> one binary message."""
    table, parts, offset = [], [], 0
    for name, a in (arrays or {}).items():
        a = np.asarray(a)
        code = f"{a.dtype.kind}{a.dtype.itemsize}"
        if code not in DTYPES:
            raise ValueError(f"array {name!r}: dtype {a.dtype} is not one of {', '.join(DTYPES)}")
        raw = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<")).tobytes()
        table.append({"name": name, "dtype": code, "shape": list(a.shape), "offset": offset,
                      "nbytes": len(raw)})
        parts += [raw, _pad(len(raw))]
        offset += len(raw) + len(parts[-1])
    body = json.dumps({**header, "arrays": table}, separators=(",", ":"), allow_nan=False).encode()
    head = MAGIC + struct.pack("<I", len(body)) + body
    return b"".join([head, _pad(len(head)), *parts])


def decode(data: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    """One binary message -> (header without "arrays", {name: read-only array})."""
    if len(data) < 8 or data[:4] != MAGIC:
        raise ValueError("not an editor message (bad magic)")
    (n,) = struct.unpack("<I", data[4:8])
    header = json.loads(data[8:8 + n].decode())
    start = 8 + n + (-(8 + n) % ALIGN)
    arrays = {}
    for e in header.pop("arrays", []):
        dt = np.dtype("<" + e["dtype"])
        arrays[e["name"]] = np.frombuffer(data, dt, count=e["nbytes"] // dt.itemsize,
                                          offset=start + e["offset"]).reshape(e["shape"])
    return header, arrays
