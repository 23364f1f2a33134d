"""The editor's web server (aiohttp): the page, its script, and one websocket per page.

Bound to 127.0.0.1 unless ``host`` says otherwise (then a warning is printed: whoever reaches
the port can edit, and save files into the work folder). The requests are answered in the event
loop, one at a time, by :class:`facedetail.editor.protocol.Editor`: a synthesis takes a few tens
of milliseconds and the page sends its next edit only once the last is answered, so there is
nothing to gain from threads. permessage-deflate is off: zlib on megabytes of maps would cost
more than loopback ever saves.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import ipaddress
import signal
import sys
import threading
from pathlib import Path
from typing import Self

from aiohttp import WSMsgType, web

from facedetail.editor.protocol import Connection, Editor
from facedetail.errors import FaceDetailError

STATIC = Path(__file__).with_name("static")
MAX_FRAME = 1 << 20   # bytes: a larger websocket frame closes its socket (1009); the page reconnects


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def make_app(editor: Editor) -> web.Application:
    async def index(_request):
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def socket(request):
        ws = web.WebSocketResponse(max_msg_size=MAX_FRAME, compress=False)
        await ws.prepare(request)
        conn = Connection()
        async for msg in ws:
            if msg.type in (WSMsgType.TEXT, WSMsgType.BINARY):
                reply = editor.handle(conn, msg.data)
                if isinstance(reply, bytes):
                    await ws.send_bytes(reply)
                else:
                    await ws.send_str(reply)
            elif msg.type == WSMsgType.ERROR:
                break
        return ws

    app = web.Application()
    app.router.add_get("/", index)
    app.router.add_get("/ws", socket)
    app.router.add_static("/static/", STATIC, append_version=False)
    return app


async def start(editor: Editor, host: str, port: int) -> tuple[web.AppRunner, str]:
    """Listen on host:port (0: any free port) -> (runner, the page's URL)."""
    runner = web.AppRunner(make_app(editor), access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        if exc.errno == errno.EADDRINUSE:
            raise FaceDetailError(f"port {port} on {host} is in use; choose another with "
                                  "--port") from None
        raise FaceDetailError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    bound = runner.addresses[0][1]
    shown = f"[{host}]" if ":" in host else host
    return runner, f"http://{shown}:{bound}/"


def one_blas_thread():
    """Keep BLAS to one thread in this process: an edit's products are small ((V, N) x (N, 3)),
    and a second BLAS thread waiting for a core another program holds made an edit twice as
    slow on 2 cores (32 ms instead of 15 at 512², measured)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def serve(editor: Editor, host: str, port: int, *, ready=None) -> None:
    """Serve until SIGINT or SIGTERM; ``ready(url)`` is called once listening."""
    one_blas_thread()

    async def main():
        runner, url = await start(editor, host, port)
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):   # Ctrl-C or kill: close the sockets, exit 0
            with contextlib.suppress(NotImplementedError, RuntimeError):
                asyncio.get_running_loop().add_signal_handler(sig, stop.set)
        try:
            if ready is not None:
                ready(url)
            await stop.wait()
        finally:
            await runner.cleanup()

    asyncio.run(main())


class BackgroundServer:
    """The server in a thread of this process (tests, benchmarks): ``url`` once started."""

    def __init__(self, editor: Editor, host: str = "127.0.0.1", port: int = 0):
        self.editor, self.host, self.port = editor, host, port
        self.url = None
        self._loop = asyncio.new_event_loop()
        self._started = threading.Event()
        self._error = None
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        asyncio.set_event_loop(self._loop)
        try:
            self._runner, self.url = self._loop.run_until_complete(
                start(self.editor, self.host, self.port))
        except BaseException as exc:   # noqa: BLE001 - handed to the starting thread
            self._error = exc
            self._started.set()
            return
        self._started.set()
        self._loop.run_forever()
        self._loop.run_until_complete(self._runner.cleanup())

    def __enter__(self) -> Self:
        self._thread.start()
        self._started.wait(30)
        if self._error is not None:
            raise self._error
        return self

    def __exit__(self, *exc) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(30)


def warn_if_exposed(host: str) -> None:
    if not is_loopback(host):
        print(f"facedetail edit: warning: listening on {host}, beyond this machine's loopback: "
              "anyone who can reach this port can edit, save and export into the work folder",
              file=sys.stderr, flush=True)
