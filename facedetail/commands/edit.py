"""``facedetail edit``: the thesis's interactive editor (4.3.1, Fig. 19) as a local web page."""

from __future__ import annotations

import os
import time

from facedetail.commands.synthesize import COMPOSITION_CHOICES


def register(sub) -> None:
    p = sub.add_parser("edit", help="edit an expression in the browser: drag the control points, "
                                    "see the detailed head follow (thesis 4.3.1)",
                       description="Serve a page that draws the synthesised head (WebGL2, the NDM "
                                   "as a normal map) with its control points: pick one with the "
                                   "mouse, move it with the arrow keys (Shift: depth) or by "
                                   "dragging, within the range the prototypes allow. Edits are "
                                   "loaded and saved as the edit.json of `facedetail synthesize "
                                   "--markers`; export writes what that command writes.")
    p.add_argument("dataset", help="dataset folder with capture.json")
    p.add_argument("recon", help="reconstruction folder (facedetail reconstruct)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any free)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1, this machine only; anything "
                        "else is reachable from the network and prints a warning)")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument("--files", default=".", metavar="DIR",
                   help="work folder: edits are saved and exported only inside it, and read "
                        "from it, DATASET or RECON (default: the current folder)")
    p.add_argument("--temporal", type=float, default=1.0,
                   help="temporal coherence weight when a sequence plays with the term on "
                        "(as synthesize --temporal)")
    p.add_argument("--solver", choices=("daqp", "active_set"), default=None,
                   help="solver of the blend-weight QP (as synthesize --solver)")
    p.add_argument("--composition", choices=COMPOSITION_CHOICES, default="thesis",
                   help="the detail map each prototype adds to the head (as synthesize "
                        "--composition)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from facedetail.commands.synthesize import load_inputs
    from facedetail.editor.files import Folders
    from facedetail.editor.protocol import Editor
    from facedetail.editor.server import serve, warn_if_exposed
    from facedetail.editor.session import EditSession
    from facedetail.errors import InputError
    from facedetail.synthesis.synthesizer import Synthesizer

    if not 0 <= args.port <= 65535:
        raise InputError(None, "--port", f"expected 0-65535, got {args.port}")
    if not os.path.isdir(args.files):
        raise InputError(args.files, None, "--files: not a folder")
    t0 = time.perf_counter()
    capture, recon, protos = load_inputs(args.dataset, args.recon, args.composition)
    synth = Synthesizer(protos, solver=args.solver, map_threads=2)
    session = EditSession(synth, capture, recon)
    editor = Editor(session, Folders([args.dataset, args.recon], args.files),
                    temporal=args.temporal)
    warn_if_exposed(args.host)

    def ready(url):
        print(f"facedetail edit: serving {url} ({len(protos.names)} prototypes, "
              f"{synth.region_maps.shape[1]}² maps, ready in {time.perf_counter() - t0:.1f} s; "
              "Ctrl-C to stop)", flush=True)
        if args.open:
            import webbrowser
            webbrowser.open(url)

    try:
        serve(editor, args.host, args.port, ready=ready)
    except KeyboardInterrupt:   # a second Ctrl-C while closing
        pass
    print("facedetail edit: stopped", flush=True)
    return 0
