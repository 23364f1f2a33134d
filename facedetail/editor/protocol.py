"""The editor's requests and replies, independent of the web server (tested and timed directly).

A request is one JSON text message from the page, ``{"op": ..., "id": n, ...}``; each gets one
reply with the same ``id``: a binary :mod:`~facedetail.editor.wire` message for what changes the
head (``init``, ``update``), JSON text otherwise (``saved``, ``exported``, ``sequence``,
``error``). The ops::

    hello                             -> init: the mesh, the maps, the ranges, the state
    move {marker, position, group}    -> update (4.3.1: the point clamped into its range)
    undo | redo | reset               -> update
    snap {prototype}                  -> update: every point where that prototype has it
    load {path} | save {path}         -> update | saved: an edit.json (synthesize --markers)
    export {path}                     -> exported: what `facedetail synthesize` writes
    sequence {path}                   -> sequence: frames, jitter with and without the term
    frame {index, temporal}           -> update: one frame of the sequence (bool temporal)
    stop                              -> update: back to the edit

A bad request (not JSON, too long, NaN or Infinity, an unknown op, marker or prototype, a file
outside the editor's folders, a file that does not parse) gets ``{"type": "error", "message"}``
and changes nothing. An update carries the control points, G_new, the weights (R, m), the
clamping report, and as arrays: ``vertices`` (V, 3) f4, and per changed rectangle i
(:mod:`~facedetail.editor.delta`) ``ndm{i}`` (h, w, 3) f2 and ``tex{i}`` (h, w, 3) u1 (sqrt of
the linear texture: the synthesised one on the face, the neutral's elsewhere). ``init`` adds
``faces`` (F, 3) u4 and ``uv`` (V, 2) f4.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from dataclasses import dataclass

import cv2
import numpy as np

from facedetail.commands.synthesize import load_sequence
from facedetail.editor import wire
from facedetail.editor.delta import MapDelta
from facedetail.editor.files import Folders
from facedetail.editor.hulls import marker_ranges
from facedetail.editor.sequence import SequencePlayer
from facedetail.editor.session import EditSession, Step
from facedetail.errors import FaceDetailError, InputError

MAX_REQUEST = 64 * 1024   # bytes: every request is a few hundred


def display_bytes(a: np.ndarray) -> np.ndarray:
    """Linear RGB float32 (h, w, 3), possibly a strided view -> uint8 of sqrt(a) (gamma 2: the
    page squares it back), for a texture shown, not measured: half the bytes of a half float."""
    if a.size == 0:
        return np.zeros(a.shape, np.uint8)
    flat = cv2.sqrt(np.maximum(a.reshape(a.shape[0], -1), 0.0))
    return cv2.convertScaleAbs(flat, alpha=255.0).reshape(a.shape)


def half(a: np.ndarray) -> np.ndarray:
    """float32 (h, w, C), possibly a strided view -> float16, IEEE round to nearest (OpenCV's
    conversion: 5x NumPy's astype, the same bits)."""
    if a.size == 0:
        return a.astype(np.float16)
    return cv2.add(a.reshape(a.shape[0], -1), 0.0, dtype=cv2.CV_16F).reshape(a.shape)


@dataclass
class Connection:
    """What one page holds: the weights its maps were synthesised with (None: nothing yet)."""

    weights: np.ndarray | None = None


def _reject_constant(name):
    raise ValueError(f"{name} is not a number this editor accepts")


class Editor:
    """session : the EditSession; folders : what may be read and written; temporal : the weight
    of the temporal term for sequences."""

    def __init__(self, session: EditSession, folders: Folders, *, temporal: float = 1.0):
        self.session, self.folders, self.temporal = session, folders, float(temporal)
        self.synth = session.synth
        self.delta = MapDelta(self.synth.region_maps)
        self.player: SequencePlayer | None = None
        self.ranges = marker_ranges(self.synth.p.markers)
        p = self.synth.p
        # outside the face no prototype has details and the synthesised texture is 0: the page
        # is sent the neutral's texture there (one texture to sample, not two and a mask)
        same = [i for i in range(len(p.names)) if np.array_equal(p.markers[i], p.neutral_markers)]
        self.base_texture = display_bytes(np.ascontiguousarray(p.texture[same[0] if same else 0]))
        self.off_face = ~self.synth.face[..., None]

    # -- requests -------------------------------------------------------------------------------
    def handle(self, conn: Connection, text) -> bytes | str:
        """One request (str or bytes) -> its reply; never raises for the page's input."""
        t0 = time.perf_counter()
        rid = None
        try:
            req = self._parse(text)
            rid = req.get("id")
            op = req.get("op")
            fn = getattr(self, f"_op_{op}", None) if isinstance(op, str) else None
            if fn is None:
                raise InputError(None, "op", f"unknown op {op!r}")
            return fn(conn, req, rid, t0)
        except FaceDetailError as err:
            return self._error(rid, str(err))
        except Exception as err:  # noqa: BLE001 - a bug: report it, keep serving and the state
            traceback.print_exc(file=sys.stderr)
            return self._error(rid, f"internal error: {type(err).__name__}: {err}")

    def _parse(self, text) -> dict:
        if isinstance(text, (bytes, bytearray)):
            raise InputError(None, "message", "expected a JSON text message, got binary")
        if len(text) > MAX_REQUEST:
            raise InputError(None, "message", f"too long ({len(text)} characters; at most "
                                              f"{MAX_REQUEST})")
        try:
            req = json.loads(text, parse_constant=_reject_constant)
        except ValueError as exc:
            raise InputError(None, "message", f"not valid JSON ({exc})") from None
        if not isinstance(req, dict):
            raise InputError(None, "message", "expected a JSON object {op: ...}")
        rid = req.get("id")
        if rid is not None and (isinstance(rid, bool) or not isinstance(rid, int)):
            raise InputError(None, "id", f"expected an integer, got {rid!r}")
        return req

    @staticmethod
    def _error(rid, message: str) -> str:
        return json.dumps({"type": "error", "id": rid, "message": message})

    @staticmethod
    def _path(req) -> str:
        path = req.get("path")
        if not isinstance(path, str):
            raise InputError(None, "path", f"expected a file name, got {path!r}")
        return path

    def _op_hello(self, conn, req, rid, t0):
        conn.weights = None
        self.player = None
        s, p = self.session, self.synth.p
        g = p.generic
        extra = {
            "marker_ids": s.ids, "prototypes": p.names, "regions": self.synth.regions,
            "neutral": s.neutral.tolist(), "ranges": self.ranges, "size": self.delta.T,
            "work": str(self.folders.work), "temporal": self.temporal,
        }
        arrays = {"faces": np.asarray(g.faces, np.uint32), "uv": np.asarray(g.uv, np.float32)}
        return self._update(conn, "init", Step(s.result), s.positions, rid, t0, extra, arrays)

    def _op_move(self, conn, req, rid, t0):
        group = req.get("group")
        if group is not None and (isinstance(group, bool) or not isinstance(group, int)):
            raise InputError(None, "group", f"expected an integer, got {group!r}")
        step = self.session.move(req.get("marker"), req.get("position"), group)
        return self._update(conn, "move", step, self.session.positions, rid, t0)

    def _state_op(method, kind):
        def op(self, conn, req, rid, t0):
            step = getattr(self.session, method)()
            return self._update(conn, kind, step, self.session.positions, rid, t0)
        return op

    _op_undo = _state_op("undo", "undo")
    _op_redo = _state_op("redo", "redo")
    _op_reset = _state_op("reset", "reset")
    _op_stop = _state_op("current", "stop")
    del _state_op

    def _op_snap(self, conn, req, rid, t0):
        step = self.session.snap(req.get("prototype"))
        return self._update(conn, "snap", step, self.session.positions, rid, t0)

    def _op_load(self, conn, req, rid, t0):
        path = self.folders.readable(self._path(req))
        step = self.session.load(path)
        step.note = f"loaded {path}"
        return self._update(conn, "load", step, self.session.positions, rid, t0)

    def _op_save(self, conn, req, rid, t0):
        path = self.folders.writable(self._path(req))
        if path.suffix.lower() != ".json":
            raise InputError(req["path"], None, "expected a .json file name for the edit")
        self.session.save(path)
        return json.dumps({"type": "saved", "id": rid, "path": str(path),
                           "markers": len(self.session.edit())})

    def _op_export(self, conn, req, rid, t0):
        path = self.folders.writable(self._path(req), folder=True)
        result = self.session.export(path)
        return json.dumps({"type": "exported", "id": rid, "path": str(path),
                           "files": sorted(f.name for f in path.iterdir()),
                           "clamping": result.clamping, "degradations": result.degradations})

    def _op_sequence(self, conn, req, rid, t0):
        path = self.folders.readable(self._path(req))
        frames = load_sequence(str(path), self.session.ids, self.session.neutral)
        self.player = SequencePlayer(self.synth, frames, self.temporal)
        return json.dumps({"type": "sequence", "id": rid, "path": str(path),
                           "frames": len(self.player), "temporal": self.temporal,
                           "jitter": {"with_temporal": self.player.jitter[True],
                                      "frame_by_frame": self.player.jitter[False]}})

    def _op_frame(self, conn, req, rid, t0):
        if self.player is None:
            raise InputError(None, "frame", "no sequence loaded; load one first")
        on = req.get("temporal", True)
        if not isinstance(on, bool):
            raise InputError(None, "temporal", f"expected true or false, got {on!r}")
        index = req.get("index")
        result = self.player.frame(index, on)
        shown = np.array(self.player.frames[index], np.float64)
        for c in result.clamping:
            shown[self.session.ids.index(c["marker"])] = c["clamped"]
        return self._update(conn, "frame", Step(result, result.clamping), shown, rid, t0,
                            {"frame": index, "temporal_on": on})

    # -- replies --------------------------------------------------------------------------------
    def _update(self, conn, kind, step: Step, positions, rid, t0, extra=None, arrays=None):
        r = step.result
        if conn.weights is None or conn.weights.shape != r.weights.shape:
            rects, conn.weights = self.delta.full(), np.array(r.weights)
        else:    # the regions the page holds other weights for: sent, and then it holds these
            changed = self.delta.changed(conn.weights, r.weights)
            rects = self.delta.rects(changed)
            conn.weights[changed] = r.weights[changed]
        out = dict(arrays or {})
        out["vertices"] = np.asarray(r.vertices, np.float32)
        for i, (r0, c0, h, w) in enumerate(rects):
            out[f"ndm{i}"] = half(r.ndm_uv[r0:r0 + h, c0:c0 + w])
            tex = display_bytes(r.texture_uv[r0:r0 + h, c0:c0 + w])
            np.copyto(tex, self.base_texture[r0:r0 + h, c0:c0 + w],
                      where=self.off_face[r0:r0 + h, c0:c0 + w])
            out[f"tex{i}"] = tex
        s = self.session
        header = {
            "type": kind, "id": rid, "positions": np.asarray(positions).tolist(),
            "g_new": r.markers.tolist(), "weights": r.weights.tolist(), "rects": rects,
            "clamping": step.clamped, "degradations": r.degradations, "note": step.note,
            "can_undo": s.can_undo, "can_redo": s.can_redo, "edited": len(s.edit()),
            **(extra or {}),
        }
        header["server_ms"] = (time.perf_counter() - t0) * 1e3
        header["sent_at_ms"] = time.time() * 1e3   # for the page's transfer time (one clock)
        return wire.encode(header, out)
