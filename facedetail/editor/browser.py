"""Headless Chromium driven over the Chrome DevTools Protocol, for the editor's tests and benchmark.

No Selenium, no Playwright, no driver binary: Chromium is started with
``--remote-debugging-port=0``, its port read from ``DevToolsActivePort`` in the profile folder,
and the page's DevTools websocket spoken to with aiohttp's client (the editor's own dependency).
The few commands used: Page.navigate, Runtime.evaluate, Input.dispatchKeyEvent,
Input.dispatchMouseEvent, Page.captureScreenshot. WebGL2 runs on SwiftShader (software), as on a
machine without a GPU.

    with Browser() as b:
        b.open("http://127.0.0.1:8765/")
        b.wait_for("window.editor && window.editor.state.ready")
        b.key("ArrowRight")
        png = b.screenshot()
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Self

import aiohttp

KEYS = {"ArrowLeft": 37, "ArrowUp": 38, "ArrowRight": 39, "ArrowDown": 40, "Escape": 27}
MODIFIERS = {"alt": 1, "ctrl": 2, "meta": 4, "shift": 8}


def find_chromium() -> str | None:
    """The system Chromium (Debian's package), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class BrowserError(RuntimeError):
    pass


class Browser:
    """One headless Chromium with one page; ``width`` x ``height`` CSS pixels."""

    def __init__(self, executable: str | None = None, *, width: int = 1280, height: int = 800,
                 timeout: float = 30.0):
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise BrowserError("no Chromium on PATH (Debian: apt-get install chromium)")
        self.width, self.height, self.timeout = width, height, timeout
        self._ids = itertools.count(1)
        self.events: list[dict] = []
        self._loop = asyncio.new_event_loop()

    # -- life -------------------------------------------------------------------------------------
    def __enter__(self) -> Self:
        self._profile = tempfile.TemporaryDirectory(prefix="facedetail-chromium-",
                                                    ignore_cleanup_errors=True)
        profile = Path(self._profile.name)
        self._proc = subprocess.Popen(
            [self.executable, "--headless", "--no-sandbox", "--remote-debugging-port=0",
             f"--user-data-dir={profile}", f"--window-size={self.width},{self.height}",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", "--hide-scrollbars", "--mute-audio",
             "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
             "--disable-backgrounding-occluded-windows", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = profile / "DevToolsActivePort"
        t0 = time.monotonic()
        while not (port_file.is_file() and port_file.read_text().strip()):
            if self._proc.poll() is not None or time.monotonic() - t0 > self.timeout:
                self.close()
                raise BrowserError("Chromium did not start its DevTools endpoint")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        self._run(self._connect(port))
        for domain in ("Page", "Runtime"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if getattr(self, "_session", None) is not None:
            self._run(self._session.close())
            self._session = None
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
        if getattr(self, "_profile", None) is not None:
            self._profile.cleanup()
            self._profile = None
        if not self._loop.is_closed():
            self._loop.close()

    def _run(self, coro):
        return self._loop.run_until_complete(asyncio.wait_for(coro, self.timeout))

    async def _connect(self, port: int) -> None:
        self._session = aiohttp.ClientSession()
        t0 = time.monotonic()
        while True:
            async with self._session.get(f"http://127.0.0.1:{port}/json/list") as r:
                pages = [t for t in await r.json() if t.get("type") == "page"]
            if pages or time.monotonic() - t0 > self.timeout:
                break
            await asyncio.sleep(0.05)
        if not pages:
            raise BrowserError("Chromium has no page to drive")
        self._ws = await self._session.ws_connect(pages[0]["webSocketDebuggerUrl"],
                                                  max_msg_size=0)

    async def _call(self, method: str, params: dict):
        i = next(self._ids)
        await self._ws.send_str(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            msg = await self._ws.receive()
            if msg.type != aiohttp.WSMsgType.TEXT:
                raise BrowserError(f"DevTools connection closed ({msg.type})")
            data = json.loads(msg.data)
            if data.get("id") == i:
                if "error" in data:
                    raise BrowserError(f"{method}: {data['error'].get('message')}")
                return data.get("result", {})
            self.events.append(data)

    # -- commands ---------------------------------------------------------------------------------
    def call(self, method: str, **params):
        """One DevTools command -> its result (events received meanwhile go to ``events``)."""
        return self._run(self._call(method, params))

    def open(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str, *, await_promise: bool = False):
        """The value of a JavaScript expression in the page (JSON-able), or BrowserError."""
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                      awaitPromise=await_promise)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            why = d.get("exception", {}).get("description") or d.get("text")
            raise BrowserError(f"{expression[:80]}: {why}")
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float | None = None, interval: float = 0.02):
        """Poll until the expression is truthy -> its value; BrowserError on timeout."""
        t0 = time.monotonic()
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() - t0 > (timeout or self.timeout):
                raise BrowserError(f"timed out waiting for {expression}")
            time.sleep(interval)

    def key(self, key: str, *modifiers: str) -> None:
        """Press and release one key (``KEYS``), with modifiers "shift", "ctrl", "alt", "meta"."""
        mask = sum(MODIFIERS[m] for m in modifiers)
        common = {"key": key, "code": key, "windowsVirtualKeyCode": KEYS.get(key, 0),
                  "modifiers": mask}
        self.call("Input.dispatchKeyEvent", type="rawKeyDown", **common)
        self.call("Input.dispatchKeyEvent", type="keyUp", **common)

    def mouse(self, kind: str, x: float, y: float, *, button: str = "left") -> None:
        """kind: "mousePressed", "mouseMoved" (with the button held) or "mouseReleased"."""
        held = 1 if kind != "mouseReleased" and button == "left" else 0
        self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button=button,
                  buttons=held, clickCount=1 if kind != "mouseMoved" else 0)

    def drag(self, start, end, steps: int = 8) -> None:
        """Press at ``start`` (x, y), move in ``steps`` to ``end``, release."""
        self.mouse("mousePressed", *start)
        for k in range(1, steps + 1):
            t = k / steps
            self.mouse("mouseMoved", start[0] + t * (end[0] - start[0]),
                       start[1] + t * (end[1] - start[1]))
        self.mouse("mouseReleased", *end)

    def screenshot(self, path: str | Path | None = None, clip: dict | None = None) -> bytes:
        """PNG bytes of the viewport (or ``clip`` {x, y, width, height}); written to ``path``."""
        params = {"format": "png"}
        if clip:
            params["clip"] = {**clip, "scale": 1}
        png = base64.b64decode(self.call("Page.captureScreenshot", **params)["data"])
        if path is not None:
            Path(path).write_bytes(png)
        return png
