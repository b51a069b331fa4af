"""A headless Chromium driven over its DevTools protocol: what the live view's browser test
and the docs' screenshots (``relaysim view --screenshot``) need, and no more: open a page,
evaluate JavaScript, wait for a condition, capture a PNG. Needs ``websockets`` (the ``[live]``
extra) and a Chromium on the machine (Debian: ``apt install chromium``).
"""

from __future__ import annotations

import asyncio
import base64
import json
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

from relaysim.errors import RelaysimError


class BrowserError(RelaysimError):
    """No browser, or it did not answer."""


def find_browser() -> str | None:
    """The path of a Chromium, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with one page (a context manager)."""

    def __init__(self, path: str | None = None, width: int = 1400, height: int = 860) -> None:
        self.path = path or find_browser()
        if self.path is None:
            raise BrowserError("no Chromium found: install one (Debian: apt install chromium)")
        self.width, self.height = width, height
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._proc: subprocess.Popen | None = None
        self._ws = None
        self._id = 0

    def __enter__(self) -> Browser:
        # Chromium's helper processes may still write into the profile as it exits: its removal
        # must not fail the caller.
        self._profile = tempfile.TemporaryDirectory(prefix="relaysim-chromium-", ignore_cleanup_errors=True)
        self._proc = subprocess.Popen(
            [self.path, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--remote-debugging-port=0", f"--user-data-dir={self._profile.name}",
             f"--window-size={self.width},{self.height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        port_file = Path(self._profile.name) / "DevToolsActivePort"
        deadline = time.time() + 30
        while not port_file.exists() or not port_file.read_text().strip():
            if time.time() > deadline or self._proc.poll() is not None:
                self.__exit__(None, None, None)
                raise BrowserError(f"{self.path} did not start its DevTools server")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        tabs = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10))
        target = next(t for t in tabs if t["type"] == "page")["webSocketDebuggerUrl"]
        self._thread.start()
        self._ws = self._run(self._connect(target))
        self.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)  # fmt: skip
        return self

    def __exit__(self, *exc) -> None:
        if self._ws is not None:
            self._run(self._ws.close())
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5)
        if not self._loop.is_running():
            self._loop.close()
        if self._proc is not None:
            self._proc.terminate()
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
        self._profile.cleanup()

    def _run(self, coro, timeout: float = 60):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    async def _connect(self, url: str):
        import websockets

        return await websockets.connect(url, max_size=2**27)

    async def _call(self, method: str, params: dict[str, Any]) -> dict[str, Any]:
        self._id += 1
        await self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(await self._ws.recv())
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error'].get('message')}")
                return msg.get("result", {})

    def call(self, method: str, **params) -> dict[str, Any]:
        """One DevTools command; its result."""
        return self._run(self._call(method, params))

    def open(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page."""
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in r:
            raise BrowserError(f"{expression!r:.60}: {r['exceptionDetails'].get('text')}")
        return r["result"].get("value")

    def wait_for(self, condition: str, timeout: float = 30) -> bool:
        """Whether the JavaScript ``condition`` became true within ``timeout`` seconds."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                if self.evaluate(f"!!({condition})"):
                    return True
            except BrowserError:
                pass
            time.sleep(0.1)
        return False

    def screenshot(self, path: str | Path) -> None:
        """The page as a PNG."""
        data = self.call("Page.captureScreenshot", format="png")["data"]
        Path(path).write_bytes(base64.b64decode(data))
