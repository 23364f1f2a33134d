"""The editor's speed (thesis 4.3.1, interactive editing): server work per edit, and the round
trip from a key press to the new frame on screen, measured in a real (headless) Chromium.

    python benchmarks/editor.py [--run RUN_FOLDER [--method thesis]] [--size 512] [--prototypes 26]
                                [--edits 30] [--no-browser] [--scale S]

With --run, the editor is built on a `facedetail run` output (RUN/dataset, RUN/recon_<method>),
as `facedetail edit` is. Without it, on the default preset's generic head with --prototypes
synthetic prototypes (26: the default preset's count) and --size² maps (512: the map size a
default-preset run reconstructs at; benchmarks/synthesis.py uses 1024), as
benchmarks/synthesis.py builds them.

server: one move request through Editor.handle (JSON in, 4.3.1 clamping, the 8 regional QPs,
NDM + texture blend, RBF, the changed rectangles as half floats, the binary reply), a drag of
one feature point, BLAS on one thread as `facedetail edit` runs it. browser: the page's own
figure, key press -> reply applied -> the next frame presented (two animation frames), one key
at a time; with its parts (request -> reply, and one draw of the view, GPU work included).
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from facedetail.editor.files import Folders
from facedetail.editor.protocol import Connection, Editor
from facedetail.editor.server import one_blas_thread
from facedetail.editor.session import EditSession
from facedetail.synthesis.synthesizer import PrototypeSet, Synthesizer

ap = argparse.ArgumentParser()
ap.add_argument("--run", help="a `facedetail run` output folder")
ap.add_argument("--method", default="thesis", help="which RUN/recon_<method> (default thesis)")
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--prototypes", type=int, default=26)
ap.add_argument("--edits", type=int, default=30)
ap.add_argument("--no-browser", action="store_true")
ap.add_argument("--scale", type=float, default=0, help="the page's render scale (0: its default)")
a = ap.parse_args()


def synthetic_prototypes(m: int, T: int) -> PrototypeSet:
    from synthetic_capture.head import PRESETS, make_head

    head = make_head(0, PRESETS["default"].resolution)
    generic, mv = head.generic_head()
    rng = np.random.default_rng(0)
    base = generic.vertices[mv]
    markers = np.stack([base] + [base + rng.normal(0, 3.0, base.shape) for _ in range(m - 1)])
    tu = (np.arange(T) + 0.5) / T
    U, V = np.meshgrid(tu, tu)
    face = np.zeros((T, T), bool)
    for u0, v0 in generic.uv[mv]:
        face |= (U - u0) ** 2 + (V - v0) ** 2 < 0.12 ** 2
    ndm = (rng.normal(0, 0.05, (m, T, T, 3)) * face[..., None]).astype(np.float32)
    tex = rng.random((m, T, T, 3), dtype=np.float32)
    valid = np.broadcast_to(face, (m, T, T)).copy()
    return PrototypeSet([f"p{i}" for i in range(m)], list(head.marker_ids), markers, ndm, tex,
                        valid, generic, mv, markers[0])


one_blas_thread()
t0 = time.perf_counter()
if a.run:
    from facedetail.commands.synthesize import load_inputs

    run = Path(a.run)
    capture, recon, protos = load_inputs(str(run / "dataset"), str(run / f"recon_{a.method}"))
    what = f"{run} ({a.method})"
else:
    capture = recon = None
    protos = synthetic_prototypes(a.prototypes, a.size)
    what = "synthetic prototypes on the default generic head"
synth = Synthesizer(protos, map_threads=2)          # as `facedetail edit` builds it
editor = Editor(EditSession(synth, capture, recon), Folders([], "."))
setup = time.perf_counter() - t0
T, m = synth.region_maps.shape[1], len(protos.names)
ids = protos.marker_ids
marker = "mouth_corner_l" if "mouth_corner_l" in ids else ids[len(ids) // 2]
k = ids.index(marker)
P = protos.markers[:, k]
start, goal = P[0], P.mean(axis=0)                 # a drag from the neutral into the range
print(f"editor on {what}: {m} prototypes, {T}x{T} maps, {len(protos.generic.vertices)} vertices, "
      f"{len(synth.regions)} regions; set up in {setup:.1f} s", flush=True)

conn = Connection()
editor.handle(conn, json.dumps({"op": "hello"}))
times, sizes = [], []
for i in range(a.edits + 5):
    t = (i % 20) / 19
    req = json.dumps({"op": "move", "marker": marker, "position": (start + t * (goal - start)).tolist(),
                      "group": 1})
    t1 = time.perf_counter()
    reply = editor.handle(conn, req)
    times.append(time.perf_counter() - t1)
    sizes.append(len(reply))
    assert isinstance(reply, bytes), reply
ms = np.array(times[5:]) * 1e3
print(f"server: {np.median(ms):.1f} ms per edit median (p90 {np.percentile(ms, 90):.1f}, min "
      f"{ms.min():.1f}) over {a.edits} edits of {marker}; reply {np.median(sizes[5:]) / 1e6:.2f} MB "
      f"median; target <= 33 ms: {'met' if np.median(ms) <= 33 else 'NOT met'}", flush=True)

if a.no_browser:
    sys.exit(0)
from facedetail.editor.browser import Browser, find_chromium

if find_chromium() is None:
    print("browser: skipped (no chromium on PATH)")
    sys.exit(0)
editor.session.reset()


def serve_in_child(editor):
    """The server in a forked process, as `facedetail edit` runs: its edits do not share a
    GIL with this process's DevTools client. -> (url, process)."""
    import multiprocessing as mp

    from facedetail.editor.server import serve

    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=serve, args=(editor, "127.0.0.1", 0),
                       kwargs={"ready": child.send}, daemon=True)
    proc.start()
    if not parent.poll(60):
        raise RuntimeError("the editor's server did not start")
    return parent.recv(), proc


url, server = serve_in_child(editor)
try:
    with Browser(width=1280, height=800) as b:
        b.open(url + (f"?scale={a.scale}" if a.scale else ""))
        b.wait_for("window.editor && window.editor.state.ready", timeout=120)
        b.evaluate(f"window.editor.select({json.dumps(marker)})")
        axes = b.evaluate("window.editor.axes()")
        towards = goal - start
        arrows = {"ArrowRight": np.array(axes["right"]), "ArrowLeft": -np.array(axes["right"]),
                  "ArrowUp": np.array(axes["up"]), "ArrowDown": -np.array(axes["up"])}
        key = max(arrows, key=lambda n: arrows[n] @ towards)
        back = {"ArrowRight": "ArrowLeft", "ArrowLeft": "ArrowRight", "ArrowUp": "ArrowDown",
                "ArrowDown": "ArrowUp"}[key]
        b.evaluate("new Promise(r => setTimeout(r, 300))", await_promise=True)
        n0 = b.evaluate("window.editor.stats.rtt.length")
        # wait in the page (not by polling over DevTools, which would load the page's main thread)
        done = ("new Promise(r => { const f = () => window.editor.stats.rtt.length > {n} ? r(1) :"
                " setTimeout(f, 1); f(); })")
        for i in range(a.edits + 3):
            b.key(key if (i // 6) % 2 == 0 else back)          # to and fro, 0.5 mm a press
            b.evaluate(done.replace("{n}", str(n0 + i)), await_promise=True)
        st = b.evaluate("window.editor.stats")
        draw = b.evaluate("window.editor.drawTime(10)")
        info = b.evaluate("({software: window.editor.renderer.software, scale: window.editor.renderer.scale,"
                          " w: window.editor.renderer.canvas.width, h: window.editor.renderer.canvas.height})")
finally:
    server.terminate()
    server.join(10)
rtt = np.array(st["rtt"][n0 + 3:])
net = np.array(st["net"][n0 + 3:])
transfer = np.array(st["transfer"][-len(rtt):])
upload = np.array(st["upload"][-len(rtt):])
srv_ms = np.array(st["server"][-len(rtt):])
print(f"browser: key press -> new frame on screen {np.median(rtt):.1f} ms median (p90 "
      f"{np.percentile(rtt, 90):.1f}) over {len(rtt)} presses; request -> reply {np.median(net):.1f} ms "
      f"(server {np.median(srv_ms):.1f}, transfer {np.median(transfer):.1f}, applying it "
      f"{np.median(upload):.1f}); one draw {draw:.1f} ms at {info['w']}x{info['h']} px "
      f"({'software GL, SwiftShader' if info['software'] else 'GPU'}, render scale {info['scale']}); "
      f"target <= 50 ms: {'met' if np.median(rtt) <= 50 else 'NOT met'}")
