// The page of `facedetail edit` (thesis 4.3.1, Fig. 19): pick a control point with the mouse,
// move it with the arrow keys (Shift+Up/Down: depth, Ctrl: 5x) or by dragging in the view
// plane; the server clamps it into its range and the head follows. One request in flight at a
// time: moves made meanwhile are merged into the next one, so the page never queues stale edits.
import { decode } from "./wire.js";
import { Renderer } from "./render.js";
import { add, cross, invert, mul, norm, perspective, lookAt, scale, sub, transform } from "./math.js";

const $ = (id) => document.getElementById(id);
const COLOURS = ["#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1",
                 "#ff9da7", "#9c755f", "#bab0ac"];
const STEP_MM = 0.5;

const state = {
  ready: false, ids: [], positions: [], editPositions: [], gNew: [], weights: [], prototypes: [], regions: [],
  ranges: [], selected: null, clampedMarker: null, vertices: null, ndm: null, tex: null, T: 0,
  updates: 0, errors: [], lastReply: null, sequence: null, playing: false, frame: 0,
};
const stats = { rtt: [], net: [], server: [], transfer: [], upload: [] };
const cam = { yaw: 0, pitch: 0.05, dist: 600, target: [0, 0, 0], fovy: 0.5 };
let renderer, ws, nextId = 1, inflight = null, queue = [], group = 0, drag = null, dirty = false;

function status(text, kind = "") {
  const s = $("status");
  s.textContent = text;
  s.className = kind;
  if (kind === "error") state.errors.push(text);
}

// ---------------------------------------------------------------------------- connection
function connect() {
  ws = new WebSocket(`ws://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  ws.onopen = () => { inflight = null; queue = []; send({ op: "hello" }); };
  ws.onmessage = (ev) => onReply(ev.data);
  ws.onclose = (ev) => {
    state.ready = false;
    status(`disconnected from the editor (${ev.code}${ev.reason ? ": " + ev.reason : ""}); ` +
           "reconnecting", "error");
    setTimeout(connect, 1000);
  };
}

function send(req, tInput = performance.now()) {
  const item = { req, tInput };
  if (req.op === "move" && queue.length) {      // merge a move into the queued one
    const last = queue[queue.length - 1];
    if (last.req.op === "move" && last.req.marker === req.marker && last.req.group === req.group) {
      last.req.position = req.position;
      pump();
      return;
    }
  }
  queue.push(item);
  pump();
}

function pump() {
  if (inflight || !queue.length || !ws || ws.readyState !== 1) return;
  inflight = queue.shift();
  inflight.req.id = nextId++;
  inflight.tSent = performance.now();
  ws.send(JSON.stringify(inflight.req));
}

function onReply(data) {
  const tArrived = performance.timeOrigin + performance.now();
  const done = inflight;
  inflight = null;
  try {
    if (typeof data === "string") onJSON(JSON.parse(data));
    else {
      const msg = decode(data);
      if (msg.header.sent_at_ms) stats.transfer.push(tArrived - msg.header.sent_at_ms);
      onBinary(msg, done);
    }
  } catch (err) {
    status(`could not apply the reply: ${err}`, "error");
  }
  pump();
}

function onJSON(m) {
  state.lastReply = m;
  if (m.type === "error") status(m.message, "error");
  else if (m.type === "saved") status(`saved ${m.path} (${m.markers} moved points)`);
  else if (m.type === "exported") status(`exported ${m.path}: ${m.files.join(", ")}`);
  else if (m.type === "sequence") {
    state.sequence = m;
    $("frame").max = String(m.frames - 1);
    $("frame").value = "0";
    $("seqInfo").textContent = `${m.frames} frames; weight jitter ${m.jitter.with_temporal.toFixed(4)} ` +
      `with the temporal term (${m.temporal}), ${m.jitter.frame_by_frame.toFixed(4)} frame by frame`;
    status(`loaded sequence ${m.path}`);
  }
}

function onBinary({ header: h, arrays: a }, done) {
  const t0 = performance.now();
  if (h.type === "init") init(h, a);
  state.positions = h.positions;                     // what the handles show
  if (h.type !== "frame") state.editPositions = h.positions;   // the edit (frames leave it)
  state.gNew = h.g_new;
  state.weights = h.weights;
  renderer.setVertices(a.vertices.data);
  state.vertices = a.vertices.data;
  h.rects.forEach(([r0, c0, hh, w], i) => {
    renderer.upload("ndm", r0, c0, hh, w, a[`ndm${i}`].data);
    renderer.upload("tex", r0, c0, hh, w, a[`tex${i}`].data);
    copyRect(state.ndm, a[`ndm${i}`].data, r0, c0, hh, w);
    copyRect(state.tex, a[`tex${i}`].data, r0, c0, hh, w);
  });
  state.updates += 1;
  state.lastReply = h;
  state.lastRects = h.rects;
  if (h.type === "frame") { state.frame = h.frame; $("frame").value = String(h.frame); }
  showClamping(h);
  showWeights();
  showSelection();
  $("undo").disabled = !h.can_undo;
  $("redo").disabled = !h.can_redo;
  if (h.note) status(h.note);
  else if (h.type === "frame") status(`frame ${h.frame} (temporal term ${h.temporal_on ? "on" : "off"})`);
  else if (h.type === "move") status(`${done ? done.req.marker : "point"} moved: ${h.server_ms.toFixed(0)} ms on the server`);
  else status(`${h.type}: done (${h.server_ms.toFixed(0)} ms)`);
  stats.upload.push(performance.now() - t0);
  stats.server.push(h.server_ms);
  draw();
  if (done && (h.type === "move" || h.type === "frame")) {
    // key press (or mouse move) to the new frame on screen: the frame drawn in the next
    // animation frame, whose callback runs once the previous one has been presented
    const tInput = done.tInput;
    stats.net.push(t0 - done.tSent);
    requestAnimationFrame(() => requestAnimationFrame(() => { stats.rtt.push(performance.now() - tInput); }));
  }
  if (h.type === "frame" && state.playing) setTimeout(nextFrame, 0);
}

function copyRect(dst, src, r0, c0, h, w) {
  const T = state.T;
  for (let r = 0; r < h; r++) dst.set(src.subarray(r * w * 3, (r + 1) * w * 3), ((r0 + r) * T + c0) * 3);
}

function init(h, a) {
  state.ids = h.marker_ids;
  state.prototypes = h.prototypes;
  state.regions = h.regions;
  state.ranges = h.ranges;
  state.T = h.size;
  state.ndm = new Uint16Array(h.size * h.size * 3);
  state.tex = new Uint8Array(h.size * h.size * 3);
  renderer.setMesh(a.faces.data, a.uv.data, h.size);
  $("work").textContent = h.work;
  const sel = $("proto");
  sel.innerHTML = "";
  for (const p of h.prototypes) sel.add(new Option(p, p));
  // frame the head: its bounding box
  const v = a.vertices.data, lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < v.length; i += 3) for (let k = 0; k < 3; k++) {
    lo[k] = Math.min(lo[k], v[i + k]); hi[k] = Math.max(hi[k], v[i + k]);
  }
  cam.target = scale(add(lo, hi), 0.5);
  const extent = Math.max(hi[0] - lo[0], hi[1] - lo[1], 1);
  cam.dist = 1.2 * (extent / 2) / Math.tan(cam.fovy / 2) + (hi[2] - lo[2]) / 2;
  state.ready = true;
  status(`ready: ${h.marker_ids.length} control points, ${h.prototypes.length} prototypes, ` +
         `${h.size}² maps — click a point, then use the arrow keys or drag it`);
}

// ---------------------------------------------------------------------------- view
function view() {
  const c = [Math.sin(cam.yaw) * Math.cos(cam.pitch), Math.sin(cam.pitch), Math.cos(cam.yaw) * Math.cos(cam.pitch)];
  const eye = add(cam.target, scale(c, cam.dist));
  const r = renderer.canvas.getBoundingClientRect();
  return { eye, view: lookAt(eye, cam.target, [0, 1, 0]),
           proj: perspective(cam.fovy, r.width / Math.max(r.height, 1), cam.dist * 0.05, cam.dist * 5) };
}

function axes() {   // the camera's right, up and towards-the-viewer directions in world space
  const v = view().view;
  return { right: [v[0], v[4], v[8]], up: [v[1], v[5], v[9]], back: [v[2], v[6], v[10]] };
}

function light() {
  const az = +$("lightAz").value * Math.PI / 180, el = +$("lightEl").value * Math.PI / 180;
  return [Math.sin(az) * Math.cos(el), Math.sin(el), Math.cos(az) * Math.cos(el)];
}

// a frame is asked for only when something changed: an idle page leaves the cores to the
// server (an animation-frame loop running on every display frame made each edit slower)
function draw() {
  if (!dirty) requestAnimationFrame(frameLoop);
  dirty = true;
}

function frameLoop() {
  if (dirty && renderer) {
    dirty = false;
    if (state.ready) {
      const pts = [], cols = [];
      state.positions.forEach((p, k) => {
        pts.push(p);
        const id = state.ids[k];
        cols.push(id === state.selected ? [1, 0.85, 0.1, 1.45] : id === state.clampedMarker ? [1, 0.25, 0.2, 1.2] : [0.3, 0.85, 1, 1]);
      });
      renderer.setPoints(pts, cols);
      const k = state.ids.indexOf(state.selected);
      if (k >= 0) renderer.setHull(state.ranges[k].points, state.ranges[k].triangles);
      else renderer.setHull([], []);
    }
    renderer.draw(view(), light());
  }
}

function screenOf(id) {
  const k = state.ids.indexOf(id);
  const r = renderer.canvas.getBoundingClientRect();
  const p = renderer.project(view(), state.positions[k]);
  return { x: r.left + p[0], y: r.top + p[1], z: p[2] };
}

function pick(x, y) {   // the nearest handle within 14 px of the CSS pixel (x, y), or null
  let best = null, bestD = 14;
  state.ids.forEach((id) => {
    const s = screenOf(id);
    const d = Math.hypot(s.x - x, s.y - y);
    if (d < bestD) { best = id; bestD = d; }
  });
  return best;
}

function unproject(x, y, ndcZ) {
  const v = view(), r = renderer.canvas.getBoundingClientRect();
  const nx = ((x - r.left) / r.width) * 2 - 1, ny = 1 - ((y - r.top) / r.height) * 2;
  const w = transform(invert(mul(v.proj, v.view)), [nx, ny, ndcZ]);
  return [w[0] / w[3], w[1] / w[3], w[2] / w[3]];
}

// ---------------------------------------------------------------------------- editing
function select(id) {
  state.selected = id;
  showSelection();
  draw();
}

function moveTo(id, position, g = null, tInput) {
  send({ op: "move", marker: id, position, group: g }, tInput);
}

function basePosition(id) {   // where the next nudge starts: the newest requested position
  for (let i = queue.length - 1; i >= 0; i--) if (queue[i].req.op === "move" && queue[i].req.marker === id) return queue[i].req.position;
  if (inflight && inflight.req.op === "move" && inflight.req.marker === id) return inflight.req.position;
  return state.editPositions[state.ids.indexOf(id)];
}

function onKey(ev) {
  if (ev.target.tagName === "INPUT" || ev.target.tagName === "SELECT") return;
  if ((ev.ctrlKey || ev.metaKey) && ev.key.toLowerCase() === "z") {
    send({ op: ev.shiftKey ? "redo" : "undo" }); ev.preventDefault(); return;
  }
  if ((ev.ctrlKey || ev.metaKey) && ev.key.toLowerCase() === "y") { send({ op: "redo" }); ev.preventDefault(); return; }
  if (ev.key === "Escape") { select(null); return; }
  if (!state.selected || !ev.key.startsWith("Arrow")) return;
  ev.preventDefault();
  const { right, up, back } = axes();
  const step = STEP_MM * (ev.ctrlKey || ev.altKey ? 5 : 1);
  let d;
  if (ev.shiftKey && (ev.key === "ArrowUp" || ev.key === "ArrowDown")) d = scale(back, ev.key === "ArrowUp" ? step : -step);
  else d = { ArrowLeft: scale(right, -step), ArrowRight: scale(right, step), ArrowUp: scale(up, step), ArrowDown: scale(up, -step) }[ev.key];
  moveTo(state.selected, add(basePosition(state.selected), d), null, performance.now());
}

function onMouseDown(ev) {
  renderer.canvas.focus();
  const id = pick(ev.clientX, ev.clientY);
  if (id && ev.button === 0) {
    select(id);
    drag = { kind: "point", id, group: ++group, z: screenOf(id).z, x: ev.clientX, y: ev.clientY };
  } else {
    drag = { kind: ev.button === 0 && !ev.shiftKey ? "orbit" : "light", x: ev.clientX, y: ev.clientY };
  }
  ev.preventDefault();
}

function onMouseMove(ev) {
  if (!drag) return;
  const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
  if (drag.kind === "point") {
    moveTo(drag.id, unproject(ev.clientX, ev.clientY, drag.z), drag.group, performance.now());
    return;
  }
  drag.x = ev.clientX; drag.y = ev.clientY;
  if (drag.kind === "orbit") {
    cam.yaw -= dx * 0.008;
    cam.pitch = Math.max(-1.4, Math.min(1.4, cam.pitch + dy * 0.008));
  } else {
    $("lightAz").value = String(+$("lightAz").value + dx * 0.5);
    $("lightEl").value = String(Math.max(-85, Math.min(85, +$("lightEl").value - dy * 0.5)));
  }
  draw();
}

// ---------------------------------------------------------------------------- panel
function showSelection() {
  const k = state.ids.indexOf(state.selected);
  $("selected").textContent = k < 0 ? "none (click a point)" :
    `${state.selected}  [${state.positions[k].map((x) => x.toFixed(2)).join(", ")}] mm`;
}

function showClamping(h) {
  if (h.clamping && h.clamping.length) {
    const c = h.clamping[0];
    state.clampedMarker = c.marker;
    $("clamp").textContent = `${c.marker} kept in its range: moved back ${c.distance_mm.toFixed(2)} mm`;
    $("clamp").className = "warn";
  } else if (h.type === "move") {
    state.clampedMarker = null;
    $("clamp").textContent = "within the range";
    $("clamp").className = "";
  }
}

function showWeights() {
  const box = $("weights");
  box.innerHTML = "";
  state.regions.forEach((r, i) => {
    const row = document.createElement("div");
    row.className = "wrow";
    const label = document.createElement("span");
    label.className = "wlabel";
    label.textContent = r;
    const bar = document.createElement("span");
    bar.className = "wbar";
    (state.weights[i] || []).forEach((w, j) => {
      if (w <= 1e-4) return;
      const seg = document.createElement("span");
      seg.style.width = `${(100 * w).toFixed(2)}%`;
      seg.style.background = COLOURS[j % COLOURS.length];
      seg.title = `${state.prototypes[j]}: ${w.toFixed(3)}`;
      seg.dataset.prototype = state.prototypes[j];
      seg.dataset.weight = String(w);
      bar.appendChild(seg);
    });
    row.append(label, bar);
    box.appendChild(row);
  });
  const legend = $("legend");
  legend.innerHTML = "";
  state.prototypes.forEach((p, j) => {
    const s = document.createElement("span");
    s.innerHTML = `<i style="background:${COLOURS[j % COLOURS.length]}"></i>${p}`;
    legend.appendChild(s);
  });
}

function nextFrame() {
  if (!state.playing || !state.sequence) return;
  const i = state.frame + 1;
  if (i >= state.sequence.frames) { stopPlaying(); send({ op: "stop" }); return; }
  setTimeout(() => send({ op: "frame", index: i, temporal: $("temporal").checked }), 30);
}

function stopPlaying() {
  state.playing = false;
  $("play").textContent = "Play";
}

function wire() {
  const c = renderer.canvas;
  c.addEventListener("mousedown", onMouseDown);
  window.addEventListener("mousemove", onMouseMove);
  window.addEventListener("mouseup", () => { drag = null; });
  c.addEventListener("wheel", (ev) => { cam.dist *= Math.exp(ev.deltaY * 0.001); draw(); ev.preventDefault(); }, { passive: false });
  c.addEventListener("contextmenu", (ev) => ev.preventDefault());
  window.addEventListener("keydown", onKey);
  window.addEventListener("resize", draw);
  $("undo").onclick = () => send({ op: "undo" });
  $("redo").onclick = () => send({ op: "redo" });
  $("reset").onclick = () => send({ op: "reset" });
  $("snap").onclick = () => send({ op: "snap", prototype: $("proto").value });
  $("load").onclick = () => send({ op: "load", path: $("path").value });
  $("save").onclick = () => send({ op: "save", path: $("path").value });
  $("export").onclick = () => send({ op: "export", path: $("exportPath").value });
  $("seqLoad").onclick = () => send({ op: "sequence", path: $("seqPath").value });
  $("play").onclick = () => {
    if (!state.sequence) { status("load a sequence first", "error"); return; }
    if (state.playing) { stopPlaying(); send({ op: "stop" }); return; }
    state.playing = true;
    $("play").textContent = "Stop";
    if (state.frame >= state.sequence.frames - 1) state.frame = -1;
    state.frame = Math.max(-1, state.frame);
    send({ op: "frame", index: state.frame + 1, temporal: $("temporal").checked });
  };
  $("frame").oninput = () => send({ op: "frame", index: +$("frame").value, temporal: $("temporal").checked });
  for (const id of ["lightAz", "lightEl"]) $(id).oninput = draw;
  $("details").onchange = () => { renderer.details = $("details").checked; draw(); };
  $("mode").onchange = () => { renderer.mode = +$("mode").value; draw(); };
}

function sum(a) { let s = 0; if (a) for (let i = 0; i < a.length; i++) s += a[i]; return s; }

// what the tests and benchmarks/editor.py read and drive
window.editor = {
  state, stats, cam, send, select, screenOf, pick, axes, get renderer() { return renderer; },
  drawTime: (n = 10) => {   // ms per draw, GPU work included (a pixel read back waits for it)
    const t = performance.now();
    const px = new Uint8Array(4);
    for (let i = 0; i < n; i++) { renderer.draw(view(), light()); renderer.gl.readPixels(0, 0, 1, 1, renderer.gl.RGBA, renderer.gl.UNSIGNED_BYTE, px); }
    return (performance.now() - t) / n;
  },
  ndmSum: () => sum(state.ndm), texSum: () => sum(state.tex), vertexSum: () => sum(state.vertices),
  idle: () => !inflight && queue.length === 0,
};

try {
  renderer = new Renderer($("view"));
  wire();
  connect();
  draw();
} catch (err) {
  status(`cannot start the editor: ${err}`, "error");
}
