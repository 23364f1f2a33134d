// WebGL2 drawing of the synthesised head (thesis 4.3.1, Fig. 19): the deformed generic mesh,
// shaded per pixel with the detailed normal normalize(n_model + NDM) (thesis Fig. 13), the
// synthesised texture (the server puts the neutral's outside the face, where no prototype has
// details), a movable light; the control points as handles and the selected point's range as a
// faint hull. On a software renderer (SwiftShader, llvmpipe: no GPU) the canvas is drawn at half
// resolution without multisampling, which keeps a frame near 30 ms on 2 cores instead of 150;
// ?scale=1 in the page's URL draws at full resolution anyway.
import { mul, transform } from "./math.js";

const HEAD_VS = `#version 300 es
layout(location = 0) in vec3 aPos;
layout(location = 1) in vec3 aNrm;
layout(location = 2) in vec2 aUV;
uniform mat4 uMVP;
out vec3 vN; out vec2 vUV; out vec3 vP;
void main() { vN = aNrm; vUV = aUV; vP = aPos; gl_Position = uMVP * vec4(aPos, 1.0); }`;

const HEAD_FS = `#version 300 es
precision highp float;
in vec3 vN; in vec2 vUV; in vec3 vP;
uniform sampler2D uNDM, uTex;
uniform vec3 uLight, uEye;
uniform int uMode;        // 0 textured, 1 clay, 2 normals
uniform bool uDetails;    // the NDM on or off
out vec4 outColor;
void main() {
  vec3 n = normalize(vN);
  if (uDetails) n = normalize(n + texture(uNDM, vUV).xyz);          // thesis Fig. 13
  vec3 t = texture(uTex, vUV).rgb;                                   // sqrt of linear RGB
  vec3 albedo = uMode == 1 ? vec3(0.7) : t * t;
  vec3 L = normalize(uLight), V = normalize(uEye - vP), H = normalize(L + V);
  float d = max(dot(n, L), 0.0);
  float s = uMode == 2 ? 0.0 : 0.12 * pow(max(dot(n, H), 0.0), 48.0) * step(0.0, dot(n, L));
  vec3 c = albedo * (0.12 + 0.88 * d) + s;
  c = uMode == 2 ? 0.5 * n + 0.5 : pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2));
  outColor = vec4(c, 1.0);
}`;

const FLAT_VS = `#version 300 es
layout(location = 0) in vec3 aPos;
layout(location = 1) in vec4 aColor;
uniform mat4 uMVP; uniform float uSize;
out vec4 vColor;
void main() { vColor = aColor; gl_Position = uMVP * vec4(aPos, 1.0); gl_PointSize = uSize * aColor.a; }`;

const FLAT_FS = `#version 300 es
precision mediump float;
in vec4 vColor; uniform bool uRound; uniform float uAlpha;
out vec4 outColor;
void main() {
  if (uRound) { vec2 p = gl_PointCoord - 0.5; if (dot(p, p) > 0.25) discard;
                if (dot(p, p) > 0.16) { outColor = vec4(0.0, 0.0, 0.0, 1.0); return; } }
  outColor = vec4(vColor.rgb, uAlpha);
}`;

function isSoftware() {   // a renderer without a GPU: SwiftShader, llvmpipe, ...
  const gl = document.createElement("canvas").getContext("webgl2");
  if (!gl) return false;
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const name = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
  gl.getExtension("WEBGL_lose_context")?.loseContext();
  return /swiftshader|llvmpipe|softpipe|software/i.test(String(name));
}

function program(gl, vs, fs) {
  const p = gl.createProgram();
  for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    gl.attachShader(p, s);
  }
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
  const u = {};
  for (let i = 0; i < gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS); i++) {
    const name = gl.getActiveUniform(p, i).name;
    u[name] = gl.getUniformLocation(p, name);
  }
  return { p, u };
}

export class Renderer {
  constructor(canvas) {
    this.software = isSoftware();
    const asked = +new URLSearchParams(location.search).get("scale");
    this.scale = asked > 0 ? Math.min(asked, 2) : this.software ? 0.5 : 1;
    const gl = canvas.getContext("webgl2", { antialias: !this.software, preserveDrawingBuffer: false });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    this.canvas = canvas;
    this.head = program(gl, HEAD_VS, HEAD_FS);
    this.flat = program(gl, FLAT_VS, FLAT_FS);
    this.mode = 0;
    this.details = true;
    this.outward = this.gl.CCW;     // the winding of faces seen from outside (setVertices)
  }

  // faces (F*3) u32, uv (V*2) f32; T: the map side
  setMesh(faces, uv, T) {
    const gl = this.gl;
    this.faces = faces;
    this.nv = uv.length / 2;
    this.normals = new Float32Array(this.nv * 3);
    this.vao = gl.createVertexArray();
    gl.bindVertexArray(this.vao);
    this.posBuf = this._attr(0, 3, new Float32Array(this.nv * 3), gl.DYNAMIC_DRAW);
    this.nrmBuf = this._attr(1, 3, this.normals, gl.DYNAMIC_DRAW);
    this._attr(2, 2, uv, gl.STATIC_DRAW);
    const ib = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ib);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, faces, gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    this.T = T;
    this.ndm = this._texture(gl.RGB16F, gl.RGB, gl.HALF_FLOAT, T);
    this.tex = this._texture(gl.RGB8, gl.RGB, gl.UNSIGNED_BYTE, T);
    this.pointsVao = gl.createVertexArray();
    gl.bindVertexArray(this.pointsVao);
    this.pointPos = this._attr(0, 3, new Float32Array(3), gl.DYNAMIC_DRAW);
    this.pointCol = this._attr(1, 4, new Float32Array(4), gl.DYNAMIC_DRAW);
    gl.bindVertexArray(null);
    this.hullVao = gl.createVertexArray();
    gl.bindVertexArray(this.hullVao);
    this.hullPos = this._attr(0, 3, new Float32Array(3), gl.DYNAMIC_DRAW);
    this.hullCol = this._attr(1, 4, new Float32Array(4), gl.DYNAMIC_DRAW);
    gl.bindVertexArray(null);
    this.hullCount = 0;
    this.hullPoints = 0;
  }

  _attr(loc, size, data, usage) {
    const gl = this.gl, b = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, b);
    gl.bufferData(gl.ARRAY_BUFFER, data, usage);
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
    return b;
  }

  _texture(internal, format, type, T) {
    const gl = this.gl, t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texStorage2D(gl.TEXTURE_2D, 1, internal, T, T);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    t.format = format; t.type = type;
    return t;
  }

  // a rectangle (r0, c0, h, w) of a map: "ndm" h*w*3 halves, "tex" h*w*3 bytes
  upload(which, r0, c0, h, w, data) {
    const gl = this.gl, t = this[which];
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texSubImage2D(gl.TEXTURE_2D, 0, c0, r0, w, h, t.format, t.type, data);
  }

  // vertices (V*3) f32: the deformed head; its area-weighted vertex normals computed here
  setVertices(v) {
    const gl = this.gl, f = this.faces, n = this.normals;
    const o = [0, 0, 0];                    // the vertices' centroid, to see which way faces point
    for (let k = 0; k < v.length; k += 3) { o[0] += v[k]; o[1] += v[k + 1]; o[2] += v[k + 2]; }
    o.forEach((s, i) => { o[i] = s / Math.max(1, v.length / 3); });
    let out = 0;                            // > 0: the faces wind counter-clockwise seen from outside
    n.fill(0);
    for (let i = 0; i < f.length; i += 3) {
      const a = 3 * f[i], b = 3 * f[i + 1], c = 3 * f[i + 2];
      const ux = v[b] - v[a], uy = v[b + 1] - v[a + 1], uz = v[b + 2] - v[a + 2];
      const wx = v[c] - v[a], wy = v[c + 1] - v[a + 1], wz = v[c + 2] - v[a + 2];
      const nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
      out += nx * (v[a] - o[0]) + ny * (v[a + 1] - o[1]) + nz * (v[a + 2] - o[2]);
      for (const k of [a, b, c]) { n[k] += nx; n[k + 1] += ny; n[k + 2] += nz; }
    }
    this.outward = out >= 0 ? gl.CCW : gl.CW;
    gl.bindBuffer(gl.ARRAY_BUFFER, this.posBuf);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, v);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.nrmBuf);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, n);
  }

  // points: [[x, y, z], ...]; colours: [[r, g, b, size factor], ...]
  setPoints(points, colours) {
    this._fill(this.pointPos, this.pointCol, points, colours);
    this.pointCount = points.length;
  }

  // the selected point's range: triangles over its prototype positions, and the positions
  setHull(points, triangles) {
    const tri = [], col = [];
    for (const t of triangles) for (const k of t) { tri.push(points[k]); col.push([1, 0.8, 0.3, 1]); }
    for (const p of points) { tri.push(p); col.push([1, 0.8, 0.3, 0.45]); }
    this._fill(this.hullPos, this.hullCol, tri, col);
    this.hullCount = triangles.length * 3;
    this.hullPoints = points.length;
  }

  _fill(posBuf, colBuf, pts, cols) {
    const gl = this.gl;
    gl.bindBuffer(gl.ARRAY_BUFFER, posBuf);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(pts.flat()), gl.DYNAMIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, colBuf);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(cols.flat()), gl.DYNAMIC_DRAW);
  }

  resize() {
    const c = this.canvas, dpr = (window.devicePixelRatio || 1) * this.scale;
    const w = Math.max(1, Math.round(c.clientWidth * dpr)), h = Math.max(1, Math.round(c.clientHeight * dpr));
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  }

  // view: {proj, view, eye}, light: [x, y, z]
  draw(view, light) {
    const gl = this.gl;
    this.resize();
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(0.11, 0.12, 0.14, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (!this.vao) return;
    const mvp = mul(view.proj, view.view), px = (window.devicePixelRatio || 1) * this.scale;
    gl.enable(gl.DEPTH_TEST);
    gl.disable(gl.BLEND);
    gl.depthMask(true);
    const h = this.head;
    gl.useProgram(h.p);
    gl.uniformMatrix4fv(h.u.uMVP, false, mvp);
    gl.uniform3fv(h.u.uLight, light);
    gl.uniform3fv(h.u.uEye, view.eye);
    gl.uniform1i(h.u.uMode, this.mode);
    gl.uniform1i(h.u.uDetails, this.details ? 1 : 0);
    [["uNDM", this.ndm], ["uTex", this.tex]].forEach(([n, t], i) => {
      gl.activeTexture(gl.TEXTURE0 + i);
      gl.bindTexture(gl.TEXTURE_2D, t);
      gl.uniform1i(h.u[n], i);
    });
    gl.enable(gl.CULL_FACE);          // the inside of the head is never seen from outside
    gl.frontFace(this.outward);
    gl.bindVertexArray(this.vao);
    gl.drawElements(gl.TRIANGLES, this.faces.length, gl.UNSIGNED_INT, 0);
    gl.disable(gl.CULL_FACE);
    const f = this.flat;
    gl.useProgram(f.p);
    gl.uniformMatrix4fv(f.u.uMVP, false, mvp);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    if (this.hullCount || this.hullPoints) {          // the range: faint, seen through the head
      gl.disable(gl.DEPTH_TEST);
      gl.depthMask(false);
      gl.bindVertexArray(this.hullVao);
      gl.uniform1i(f.u.uRound, 0);
      gl.uniform1f(f.u.uAlpha, 0.16);
      gl.uniform1f(f.u.uSize, 1);
      if (this.hullCount) gl.drawArrays(gl.TRIANGLES, 0, this.hullCount);
      gl.uniform1i(f.u.uRound, 1);
      gl.uniform1f(f.u.uAlpha, 0.9);
      gl.uniform1f(f.u.uSize, 12 * px);
      gl.drawArrays(gl.POINTS, this.hullCount, this.hullPoints);
    }
    if (this.pointCount) {                            // the handles, always on top
      gl.disable(gl.DEPTH_TEST);
      gl.bindVertexArray(this.pointsVao);
      gl.uniform1i(f.u.uRound, 1);
      gl.uniform1f(f.u.uAlpha, 1);
      gl.uniform1f(f.u.uSize, 11 * px);
      gl.drawArrays(gl.POINTS, 0, this.pointCount);
    }
    gl.bindVertexArray(null);
    gl.depthMask(true);
  }

  // clip-space projection of a world point -> [x px, y px, ndc z, w] in CSS pixels
  project(view, p) {
    const c = transform(mul(view.proj, view.view), p);
    const r = this.canvas.getBoundingClientRect();
    return [(c[0] / c[3] * 0.5 + 0.5) * r.width, (0.5 - c[1] / c[3] * 0.5) * r.height, c[2] / c[3], c[3]];
  }
}
