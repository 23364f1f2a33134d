"""``facedetail edit``: the interactive editor of thesis 4.3.1 (Fig. 19) as a local web app.

The thesis's editing interface shows the head with its control points; a point is picked with
the mouse and moved with the keyboard, only within the range the prototypes allow, and the
synthesised geometry and details (the NDM rendered by a pixel shader) follow at interactive
rates. Here:

- :mod:`~facedetail.editor.server` — an aiohttp server on 127.0.0.1 holding one warm
  :class:`~facedetail.synthesis.synthesizer.Synthesizer`; one websocket per page;
- :mod:`~facedetail.editor.protocol` — the requests (move, undo, snap, load, save, export,
  sequence, ...) and their replies; :mod:`~facedetail.editor.session` — the edit state (undo/redo,
  clamping); :mod:`~facedetail.editor.delta` — which texels an edit changed;
  :mod:`~facedetail.editor.wire` — the binary messages; :mod:`~facedetail.editor.files` — the
  folders the page may read and write; :mod:`~facedetail.editor.hulls` — the ranges drawn;
  :mod:`~facedetail.editor.sequence` — playing a marker sequence, with or without the temporal
  term;
- ``static/`` — the page: plain WebGL2, no three.js. The head is one indexed mesh, one texture
  pair and a few points; raw WebGL2 draws that in ~300 lines with nothing to vendor, no npm at
  build time and no licence file to ship, and it takes half-float textures (the NDM arrives as
  IEEE halves, uploaded as they are) and 32-bit indices without extensions;
- :mod:`~facedetail.editor.browser` — a minimal Chrome DevTools Protocol client (over aiohttp's
  websocket client) that drives headless Chromium for the tests and benchmarks/editor.py.
"""
