"""`facedetail edit` in a real browser (headless Chromium over the DevTools protocol): the page
loads and draws the head, a control point picked with the mouse and moved with the keyboard
changes the mesh and the NDM, an out-of-range drag snaps back to the clamped position with its
range drawn, save then load round-trips the edit, export equals `facedetail synthesize`, and a
bad request is shown in the page while the editor goes on."""

import json

import cv2
import numpy as np
import pytest
from test_editor import inside, make_editor, spread_marker

from facedetail.cli import main
from facedetail.editor.browser import Browser, find_chromium
from facedetail.editor.server import BackgroundServer

pytestmark = pytest.mark.skipif(find_chromium() is None, reason="chromium is not on PATH "
                                "(Debian: apt-get install chromium); the browser tests are skipped")

BACKGROUND = np.array([0.11, 0.12, 0.14]) * 255


@pytest.fixture(scope="module")
def live(sphere_dataset, sphere_recon, tmp_path_factory):
    work = tmp_path_factory.mktemp("editor_work")
    editor = make_editor(sphere_dataset, sphere_recon, work)
    with BackgroundServer(editor) as srv, Browser(width=1100, height=700) as b:
        b.open(srv.url)
        b.wait_for("window.editor && window.editor.state.ready")
        yield editor, b, work


@pytest.fixture
def page(live):
    editor, b, work = live
    act(b, "window.editor.send({op: 'reset'})")
    b.evaluate("window.editor.select(null)")
    return editor, b, work


def act(b, js: str):
    """Run js in the page and wait for the editor's reply to have been applied."""
    n = b.evaluate("window.editor.state.updates")
    b.evaluate(js)
    b.wait_for(f"window.editor.state.updates > {n} && window.editor.idle()")


def wait_reply(b, kind: str):
    return b.wait_for(f"window.editor.idle() && window.editor.state.lastReply && "
                      f"window.editor.state.lastReply.type === '{kind}' && window.editor.state.lastReply")


def canvas_pixels(b) -> np.ndarray:
    b.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    r = b.evaluate("(() => { const r = document.getElementById('view').getBoundingClientRect();"
                   " return {x: r.x, y: r.y, width: r.width, height: r.height}; })()")
    png = b.screenshot(clip=r)
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def click_marker(b, marker):
    s = b.evaluate(f"window.editor.screenOf({json.dumps(marker)})")
    b.mouse("mousePressed", s["x"], s["y"])
    b.mouse("mouseReleased", s["x"], s["y"])
    assert b.evaluate("window.editor.state.selected") == marker
    return s


def test_the_page_loads_and_draws_the_head(page):
    editor, b, _ = page
    assert b.evaluate("document.title") == "facedetail edit"
    assert b.evaluate("window.editor.state.ids.length") == len(editor.session.ids)
    img = canvas_pixels(b).astype(float)
    head = np.abs(img - BACKGROUND).max(axis=2) > 20
    assert 0.05 < head.mean() < 0.95, head.mean()            # the head covers part of the view
    assert img[head].std() > 10                              # shaded, not a flat silhouette
    bars = b.evaluate("document.querySelectorAll('#weights .wrow').length")
    assert bars == len(editor.synth.regions)


def test_a_point_moved_with_the_keyboard_changes_mesh_and_ndm(page):
    editor, b, _ = page
    mid, k, P = spread_marker(editor)
    click_marker(b, mid)
    axes = b.evaluate("window.editor.axes()")
    towards = inside(P) - editor.session.neutral[k]            # into the range
    arrows = {"ArrowRight": np.array(axes["right"]), "ArrowLeft": -np.array(axes["right"]),
              "ArrowUp": np.array(axes["up"]), "ArrowDown": -np.array(axes["up"])}
    key = max(arrows, key=lambda a: arrows[a] @ towards)
    before = {f: b.evaluate(f"window.editor.{f}()") for f in ("vertexSum", "ndmSum")}
    img0 = canvas_pixels(b)
    for _ in range(3):
        n = b.evaluate("window.editor.state.updates")
        b.key(key, "ctrl")
        b.wait_for(f"window.editor.state.updates > {n} && window.editor.idle()")
    moved = np.array(b.evaluate(f"window.editor.state.positions[{k}]"))
    assert np.linalg.norm(moved - editor.session.neutral[k]) > 1.0
    assert np.array_equal(moved, editor.session.positions[k])        # the server's state
    after = {f: b.evaluate(f"window.editor.{f}()") for f in ("vertexSum", "ndmSum")}
    assert after["vertexSum"] != before["vertexSum"] and after["ndmSum"] != before["ndmSum"]
    assert b.evaluate("window.editor.state.lastRects.length") > 0
    assert np.abs(canvas_pixels(b).astype(int) - img0).max() > 30    # and the view shows it
    assert b.evaluate("window.editor.stats.rtt.length") >= 1


def test_an_out_of_range_drag_is_clamped_and_shown(page):
    editor, b, _ = page
    mid, k, P = spread_marker(editor)
    start = click_marker(b, mid)
    end = (start["x"] + 180, start["y"] - 140)
    b.drag((start["x"], start["y"]), end)
    b.wait_for("window.editor.idle()")
    shown = np.array(b.evaluate(f"window.editor.state.positions[{k}]"))
    assert np.array_equal(shown, editor.session.positions[k])
    again, _ = editor.synth.range.clamp(editor.session.positions)
    assert np.allclose(again[k], shown, atol=1e-6)                   # inside the range
    text = b.evaluate("document.getElementById('clamp').textContent")
    assert "kept in its range" in text and mid in text
    handle = b.evaluate(f"window.editor.screenOf({json.dumps(mid)})")
    assert np.hypot(handle["x"] - end[0], handle["y"] - end[1]) > 60    # snapped back
    assert b.evaluate("window.editor.renderer.hullPoints") == len(P)    # its range drawn
    assert b.evaluate("window.editor.state.clampedMarker") == mid
    act(b, "document.getElementById('undo').click()")                   # one drag, one step
    assert np.array_equal(editor.session.positions, editor.session.neutral)


def test_save_then_load_round_trips_and_export_equals_synthesize(page, sphere_dataset, sphere_recon):
    editor, b, work = page
    mid, k, P = spread_marker(editor)
    act(b, f"window.editor.send({{op: 'move', marker: {json.dumps(mid)}, position: {inside(P).tolist()}}})")
    edited = editor.session.positions.copy()
    b.evaluate("document.getElementById('path').value = 'roundtrip.json';"
               "document.getElementById('save').click()")
    saved = wait_reply(b, "saved")
    assert saved["path"] == str(work / "roundtrip.json")
    assert json.loads((work / "roundtrip.json").read_text()) == {mid: inside(P).tolist()}
    act(b, "document.getElementById('reset').click()")
    assert np.array_equal(editor.session.positions, editor.session.neutral)
    act(b, "document.getElementById('load').click()")
    assert np.array_equal(editor.session.positions, edited)
    assert b.evaluate(f"window.editor.state.positions[{k}]") == inside(P).tolist()
    b.evaluate("document.getElementById('exportPath').value = 'from_page';"
               "document.getElementById('export').click()")
    wait_reply(b, "exported")
    assert main(["synthesize", str(sphere_dataset), str(sphere_recon), "--markers",
                 str(work / "roundtrip.json"), "--out", str(work / "from_cli")]) == 0
    names = sorted(p.name for p in (work / "from_cli").iterdir())
    assert names == sorted(p.name for p in (work / "from_page").iterdir())
    for name in names:
        assert (work / "from_page" / name).read_bytes() == (work / "from_cli" / name).read_bytes(), name


def test_a_bad_request_is_shown_in_the_page_and_the_editor_goes_on(page):
    editor, b, _ = page
    b.evaluate("document.getElementById('path').value = '/etc/passwd';"
               "document.getElementById('load').click()")
    b.wait_for("document.getElementById('status').className === 'error'")
    assert "outside the folders" in b.evaluate("document.getElementById('status').textContent")
    b.evaluate("window.editor.send({op: 'move', marker: 'no_such_point', position: [0, 0, 0]})")
    b.wait_for("document.getElementById('status').textContent.includes('unknown marker id')")
    mid, k, P = spread_marker(editor)
    act(b, f"window.editor.send({{op: 'move', marker: {json.dumps(mid)}, position: {inside(P).tolist()}}})")
    assert np.array_equal(editor.session.positions[k], inside(P))


def test_a_sequence_plays_with_and_without_the_temporal_term(page, sphere_recon):
    from facedetail.formats.recon_format import Reconstruction

    editor, b, work = page
    r = Reconstruction(sphere_recon)
    a, _ = r.markers("neutral")
    c, _ = r.markers("jaw_open")
    frames = [{m: ((1 - t) * a[k] + t * c[k]).tolist() for k, m in enumerate(r.marker_ids)}
              for t in np.linspace(0, 1, 6)]
    (work / "seq.json").write_text(json.dumps(frames))
    b.evaluate("document.getElementById('seqPath').value = 'seq.json';"
               "document.getElementById('seqLoad').click()")
    info = wait_reply(b, "sequence")
    assert info["frames"] == 6 and "6 frames" in b.evaluate("document.getElementById('seqInfo').textContent")
    for on in (True, False):
        b.evaluate(f"document.getElementById('temporal').checked = {json.dumps(on)};"
                   "document.getElementById('play').click()")
        b.wait_for("!window.editor.state.playing && window.editor.idle()", timeout=60)
        assert b.evaluate("window.editor.state.frame") == 5
        assert b.evaluate("window.editor.state.lastReply.type") == "stop"   # back to the edit
    assert np.array_equal(np.array(b.evaluate("window.editor.state.positions")), editor.session.positions)
