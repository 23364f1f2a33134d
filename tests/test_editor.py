"""`facedetail edit` without a browser: the edit state (4.3.1 clamping, undo/redo, snap), the
wire format, the changed-texel rectangles, the files (edit.json in and out, export = the bytes
`facedetail synthesize` writes), bad requests answered with an error and no change, and the
server over a real websocket."""

import asyncio
import json
import socket

import aiohttp
import numpy as np
import pytest

from facedetail.cli import main
from facedetail.commands.synthesize import load_inputs
from facedetail.editor import wire
from facedetail.editor.delta import MapDelta
from facedetail.editor.files import Folders
from facedetail.editor.protocol import MAX_REQUEST, Connection, Editor
from facedetail.editor.server import MAX_FRAME, STATIC, BackgroundServer, is_loopback
from facedetail.editor.session import EditSession
from facedetail.synthesis.synthesizer import Synthesizer


def make_editor(dataset, recon, work, **kw) -> Editor:
    capture, rec, protos = load_inputs(str(dataset), str(recon))
    session = EditSession(Synthesizer(protos), capture, rec)
    return Editor(session, Folders([dataset, recon], work), **kw)


@pytest.fixture
def editor(sphere_dataset, sphere_recon, tmp_path):
    return make_editor(sphere_dataset, sphere_recon, tmp_path)


def ask(ed, conn, **req):
    """One request -> (header, arrays) for a binary reply, (dict, None) for a JSON one."""
    reply = ed.handle(conn, json.dumps(req))
    return (json.loads(reply), None) if isinstance(reply, str) else wire.decode(reply)


def spread_marker(ed):
    """The marker that moves most between the prototypes, and its positions (m, 3)."""
    P = ed.synth.p.markers
    k = int(np.argmax(np.ptp(P, axis=0).max(axis=1)))
    return ed.session.ids[k], k, P[:, k]


def inside(P):
    """A point strictly inside the prototypes' range of one marker: their centroid."""
    return P.mean(axis=0)


# -- wire and delta -------------------------------------------------------------------------------
def test_wire_round_trips_every_dtype_aligned():
    rng = np.random.default_rng(0)
    arrays = {"a": rng.random((5, 3)), "b": rng.random((3, 7, 3)).astype(np.float32),
              "c": rng.random((2, 3)).astype(np.float16), "d": np.arange(7, dtype=np.uint32),
              "e": np.arange(5, dtype=np.uint8), "f": np.zeros((0, 3), np.float32)}
    msg = wire.encode({"type": "x", "n": [1, 2]}, arrays)
    header, out = wire.decode(msg)
    assert header == {"type": "x", "n": [1, 2]}
    for k, a in arrays.items():
        assert out[k].dtype == a.dtype and np.array_equal(out[k], a), k
    table = json.loads(msg[8:8 + int.from_bytes(msg[4:8], "little")])["arrays"]
    start = 8 + int.from_bytes(msg[4:8], "little")
    start += -start % 8
    assert all((start + e["offset"]) % 8 == 0 for e in table)
    with pytest.raises(ValueError):
        wire.encode({}, {"bad": np.zeros(2, np.int64)})
    with pytest.raises(ValueError):
        wire.decode(b"nope" + msg[4:])


def test_changed_rectangles_cover_every_changed_texel(editor):
    s = editor.synth
    _, k, P = spread_marker(editor)
    a = s.synthesize(s.p.neutral_markers)
    target = s.p.neutral_markers.copy()
    target[k] = inside(P)
    b = s.synthesize(target)
    delta = MapDelta(s.region_maps)
    rects = delta.rects(delta.changed(a.weights, b.weights))
    covered = np.zeros((delta.T, delta.T), bool)
    for r0, c0, h, w in rects:
        covered[r0:r0 + h, c0:c0 + w] = True
    changed = np.any(a.ndm_uv != b.ndm_uv, axis=2) | np.any(a.texture_uv != b.texture_uv, axis=2)
    assert changed.any() and not (changed & ~covered).any()
    assert delta.rects(delta.changed(b.weights, b.weights + 1e-9)) == []
    assert delta.full() == [(0, 0, delta.T, delta.T)]


def test_rectangles_of_the_eight_regions_leave_unchanged_regions_out():
    """With the standard markers, moving one point changes only the regions it drives."""
    T = 64
    maps = np.zeros((3, T, T), np.float32)
    maps[0, :20], maps[1, 20:40], maps[2, 40:] = 1, 1, 1
    delta = MapDelta(maps, band=16)
    w0 = np.array([[1.0, 0], [1, 0], [1, 0]])
    w1 = w0.copy()
    w1[1] = [0.5, 0.5]
    assert list(delta.changed(w0, w1)) == [1]
    rects = delta.rects(delta.changed(w0, w1))
    rows = {r for r0, c0, h, w in rects for r in range(r0, r0 + h)}
    assert rows == set(range(20, 40))


# -- the edit state -------------------------------------------------------------------------------
def test_a_move_inside_the_range_is_kept_and_outside_is_clamped_onto_it(editor):
    s = editor.session
    mid, k, P = spread_marker(editor)
    step = s.move(mid, inside(P).tolist())
    assert step.clamped == [] and np.array_equal(s.positions[k], inside(P))
    far = inside(P) + np.array([0.0, 0.0, 80.0])
    step = s.move(mid, far.tolist())
    assert len(step.clamped) == 1 and step.clamped[0]["marker"] == mid
    assert step.clamped[0]["distance_mm"] > 1
    # the new position is the clamped one, inside the range (clamping it again moves nothing)
    assert np.allclose(s.positions[k], step.clamped[0]["clamped"])
    again, _ = editor.synth.range.clamp(s.positions)
    assert np.allclose(again, s.positions, atol=1e-6)
    others = np.delete(np.arange(len(s.ids)), k)
    assert np.array_equal(s.positions[others], s.neutral[others])


def test_undo_redo_reset_snap_and_drag_groups(editor):
    s = editor.session
    mid, k, P = spread_marker(editor)
    a = inside(P)
    s.move(mid, a.tolist())
    for t in np.linspace(0, 1, 5):                       # one drag: one undo step
        s.move(mid, (a + t * (P[1] - a) * 0.5).tolist(), group=7)
    dragged = s.positions.copy()
    s.undo()
    assert np.array_equal(s.positions[k], a)
    s.redo()
    assert np.array_equal(s.positions, dragged)
    s.undo(), s.undo()
    assert np.array_equal(s.positions, s.neutral) and not s.can_undo
    assert s.undo().note == "nothing to undo"
    s.snap(editor.synth.p.names[1])
    assert np.array_equal(s.positions, editor.synth.p.markers[1]) and s.result.clamping == []
    s.reset()
    assert np.array_equal(s.positions, s.neutral)
    assert s.edit() == {}


def test_save_then_load_round_trips_the_edit(editor, tmp_path):
    s = editor.session
    mid, k, P = spread_marker(editor)
    s.move(mid, inside(P).tolist())
    s.move(s.ids[(k + 1) % len(s.ids)], (s.positions[(k + 1) % len(s.ids)] + 50).tolist())  # clamped
    saved = s.positions.copy()
    s.save(tmp_path / "edit.json")
    assert json.loads((tmp_path / "edit.json").read_text()) == s.edit()
    s.reset()
    s.load(tmp_path / "edit.json")
    assert np.array_equal(s.positions, saved)


def test_export_writes_the_bytes_facedetail_synthesize_writes(editor, sphere_dataset, sphere_recon,
                                                              tmp_path):
    s = editor.session
    mid, _, P = spread_marker(editor)
    for t in (0.2, 0.5, 0.8):                 # warm the synthesizer with a few edits first
        s.move(mid, (P[0] + t * (inside(P) - P[0])).tolist())
    s.move(s.ids[0], (s.positions[0] + [3.0, -2.0, 40.0]).tolist())      # and one clamped
    s.save(tmp_path / "edit.json")
    conn = Connection()
    reply, _ = ask(editor, conn, op="export", path="exported", id=3)
    assert reply["type"] == "exported", reply
    rc = main(["synthesize", str(sphere_dataset), str(sphere_recon), "--markers",
               str(tmp_path / "edit.json"), "--out", str(tmp_path / "cli")])
    assert rc == 0
    cli = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert cli == reply["files"] and "head.ply" in cli and "ndm_uv.exr" in cli
    for name in cli:
        assert (tmp_path / "exported" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    # exporting again replaces the earlier export; other folders are refused
    assert ask(editor, conn, op="export", path="exported")[0]["type"] == "exported"
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "keep.txt").write_text("mine")
    r, _ = ask(editor, conn, op="export", path="other")
    assert r["type"] == "error" and (tmp_path / "other" / "keep.txt").read_text() == "mine"


# -- the protocol ---------------------------------------------------------------------------------
def test_hello_then_a_move_sends_only_what_changed(editor):
    conn = Connection()
    h, a = ask(editor, conn, op="hello", id=1)
    T = editor.delta.T
    assert h["type"] == "init" and h["rects"] == [[0, 0, T, T]]
    V = len(editor.synth.p.generic.vertices)
    assert a["vertices"].shape == (V, 3) and a["vertices"].dtype == np.float32
    assert a["faces"].dtype == np.uint32 and a["ndm0"].dtype == np.float16
    assert a["ndm0"].shape == (T, T, 3) and a["tex0"].shape == (T, T, 3)
    assert len(h["ranges"]) == len(h["marker_ids"]) and h["prototypes"] == editor.synth.p.names
    mid, k, P = spread_marker(editor)
    h, a = ask(editor, conn, op="move", marker=mid, position=inside(P).tolist(), id=2)
    assert h["type"] == "move" and h["id"] == 2 and "faces" not in a
    assert h["positions"][k] == inside(P).tolist()
    r = editor.session.result
    for i, (r0, c0, hh, w) in enumerate(h["rects"]):
        assert np.array_equal(a[f"ndm{i}"], r.ndm_uv[r0:r0 + hh, c0:c0 + w].astype(np.float16))
        face = editor.synth.face[r0:r0 + hh, c0:c0 + w]
        shown = (a[f"tex{i}"][face] / 255.0) ** 2                # the page squares it back
        assert a[f"tex{i}"].dtype == np.uint8
        assert np.allclose(shown, np.clip(r.texture_uv[r0:r0 + hh, c0:c0 + w][face], 0, 1), atol=0.01)
    assert np.allclose(a["vertices"], r.vertices, atol=1e-3)
    # the same position again: no weight changed, no map sent
    h, a = ask(editor, conn, op="move", marker=mid, position=inside(P).tolist(), id=3)
    assert h["rects"] == [] and not any(n.startswith("ndm") for n in a)


@pytest.mark.parametrize("text, says", [
    ("{not json", "not valid JSON"),
    ('{"op": "move", "marker": "m00", "position": [NaN, 0, 0]}', "NaN"),
    ('{"op": "move", "marker": "m00", "position": [Infinity, 0, 0]}', "Infinity"),
    ('{"op": "move", "marker": "m00", "position": [1e999, 0, 0]}', "finite"),
    ('{"op": "move", "marker": "m00", "position": [1, 2]}', "finite"),
    ('{"op": "move", "marker": "m00", "position": ["1", 2, 3]}', "finite"),
    ('{"op": "move", "marker": "nose_of_nobody", "position": [1, 2, 3]}', "unknown marker id"),
    ('{"op": "move", "marker": 3, "position": [1, 2, 3]}', "marker id"),
    ('{"op": "snap", "prototype": "nobody"}', "unknown prototype"),
    ('{"op": "rm -rf"}', "unknown op"),
    ('[1, 2]', "JSON object"),
    ('{"op": "move", "id": "x"}', "integer"),
    ('{"op": "load", "path": "/etc/passwd"}', "outside the folders"),
    ('{"op": "load", "path": "../../../etc/passwd"}', "outside the folders"),
    ('{"op": "save", "path": "/tmp/elsewhere.json"}', "outside the folders"),
    ('{"op": "export", "path": "../up"}', "outside the folders"),
    ('{"op": "save", "path": "edit.txt"}', ".json"),
    ('{"op": "load", "path": "missing.json"}', "file not found"),
    ('{"op": "sequence", "path": 5}', "file name"),
    ('{"op": "frame", "index": 0}', "no sequence"),
    ("x" * (MAX_REQUEST + 1), "too long"),
])
def test_bad_requests_get_an_error_and_change_nothing(editor, text, says):
    conn = Connection()
    ask(editor, conn, op="hello")
    mid, _, P = spread_marker(editor)
    ask(editor, conn, op="move", marker=mid, position=inside(P).tolist())
    before = editor.session.positions.copy()
    undo_depth = len(editor.session._undo)
    reply = editor.handle(conn, text)
    assert isinstance(reply, str)
    err = json.loads(reply)
    assert err["type"] == "error" and says in err["message"], err
    assert np.array_equal(editor.session.positions, before)
    assert len(editor.session._undo) == undo_depth
    h, _ = ask(editor, conn, op="undo")                  # and the editor goes on working
    assert h["type"] == "undo" and np.array_equal(editor.session.positions, editor.session.neutral)


def test_a_binary_request_and_a_bad_edit_file_are_errors(editor, tmp_path):
    conn = Connection()
    assert "binary" in json.loads(editor.handle(conn, b"\x00\x01"))["message"]
    (tmp_path / "bad.json").write_text('{"m00": [1, 2, "three"]}')
    err, _ = ask(editor, conn, op="load", path="bad.json")
    assert err["type"] == "error" and "m00" in err["message"]
    (tmp_path / "sub").mkdir()
    assert "folder" in ask(editor, conn, op="save", path="sub")[0]["message"]


def test_a_sequence_plays_with_and_without_the_temporal_term(editor, sphere_recon, tmp_path):
    from facedetail.formats.recon_format import Reconstruction

    r = Reconstruction(sphere_recon)
    a, _ = r.markers("neutral")
    b, _ = r.markers("jaw_open")
    rng = np.random.default_rng(0)
    frames = [{m: p[k].tolist() for k, m in enumerate(r.marker_ids)}
              for p in ((1 - t) * a + t * b + rng.normal(0, 0.3, a.shape) for t in np.linspace(0, 1, 10))]
    (tmp_path / "seq.json").write_text(json.dumps(frames))
    ed = make_editor(editor.session.capture.root, sphere_recon, tmp_path, temporal=50.0)
    conn = Connection()
    ask(ed, conn, op="hello")
    info, _ = ask(ed, conn, op="sequence", path="seq.json")
    assert info["type"] == "sequence" and info["frames"] == 10
    assert info["jitter"]["with_temporal"] < info["jitter"]["frame_by_frame"]
    seen = {}
    for on in (True, False):
        for i in range(10):
            h, _ = ask(ed, conn, op="frame", index=i, temporal=on)
            assert h["type"] == "frame" and h["frame"] == i and h["temporal_on"] is on
        seen[on] = np.array(h["weights"])
    assert not np.allclose(seen[True], seen[False])
    assert ask(ed, conn, op="frame", index=10)[0]["type"] == "error"
    assert ask(ed, conn, op="frame", index=1, temporal="yes")[0]["type"] == "error"
    h, _ = ask(ed, conn, op="stop")                      # back to the edit, which playing left alone
    assert np.array_equal(np.array(h["positions"]), ed.session.positions)


# -- the server -----------------------------------------------------------------------------------
def test_the_server_serves_the_page_and_survives_an_oversized_frame(editor):
    async def client(url):
        async with aiohttp.ClientSession() as http:
            async with http.get(url) as r:
                page = await r.text()
            async with http.get(url + "static/editor.js") as r:
                script = r.status
            ws = await http.ws_connect(url + "ws", max_msg_size=0)
            await ws.send_str(json.dumps({"op": "hello", "id": 1}))
            init = wire.decode(await ws.receive_bytes())[0]
            await ws.send_str(json.dumps({"op": "snap", "prototype": editor.synth.p.names[1], "id": 2}))
            snapped = wire.decode(await ws.receive_bytes())[0]
            await ws.send_str("x" * (MAX_FRAME + 10))      # closes this socket (1009) ...
            closed = await ws.receive()
            ws2 = await http.ws_connect(url + "ws", max_msg_size=0)   # ... not the server
            await ws2.send_str(json.dumps({"op": "hello", "id": 1}))
            again = wire.decode(await ws2.receive_bytes())[0]
            await ws2.close()
            return page, script, init, snapped, closed, again

    with BackgroundServer(editor) as srv:
        assert srv.url.startswith("http://127.0.0.1:")
        page, script, init, snapped, closed, again = asyncio.run(client(srv.url))
    assert "<canvas" in page and script == 200
    assert init["type"] == "init" and snapped["type"] == "snap"
    assert closed.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.CLOSING)
    assert again["positions"] == snapped["positions"]      # the state was kept


def test_the_page_and_its_scripts_are_package_data():
    for name in ("index.html", "editor.js", "render.js", "wire.js", "math.js"):
        assert (STATIC / name).is_file(), name
    import tomllib
    from pathlib import Path

    doc = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert "static/*.js" in doc["tool"]["setuptools"]["package-data"]["facedetail.editor"]
    assert doc["project"]["entry-points"]["facedetail.commands"]["edit"] == \
        "facedetail.commands.edit:register"


def test_a_port_in_use_is_one_line_and_other_hosts_warn(sphere_dataset, sphere_recon, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        rc = main(["edit", str(sphere_dataset), str(sphere_recon), "--port", str(port)])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip().count("\n") == 0
    assert f"port {port} on 127.0.0.1 is in use" in err
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.2")
    from facedetail.editor.server import warn_if_exposed

    warn_if_exposed("127.0.0.1")
    assert capsys.readouterr().err == ""
    warn_if_exposed("0.0.0.0")
    assert "warning: listening on 0.0.0.0" in capsys.readouterr().err


def test_facedetail_edit_serves_until_terminated(sphere_dataset, sphere_recon, tmp_path):
    import re
    import signal
    import subprocess
    import sys
    import urllib.request

    proc = subprocess.Popen([sys.executable, "-m", "facedetail.cli", "edit", str(sphere_dataset),
                             str(sphere_recon), "--port", "0", "--files", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        url = re.search(r"serving (http://127\.0\.0\.1:\d+/)", line).group(1)
        with urllib.request.urlopen(url, timeout=10) as r:
            assert b"<canvas" in r.read()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopped" in out and "warning" not in err
