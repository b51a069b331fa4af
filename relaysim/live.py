"""The live view: a local web page that shows a run as it happens (``relaysim run --live``)
or replays a finished one (``relaysim view``), served by ``websockets`` (the ``[live]`` extra).

One server does both jobs: plain HTTP for the page (static files in ``relaysim/web``, no CDN,
works offline) and a websocket at ``/stream`` for the data. The page draws; the server only
sends numbers. A :class:`LiveView` is a sink of the run's frames (relaysim.engine.frames):
``publish`` keeps the latest frame (and a thinned history for a tab that opens late) and
returns at once. Each open tab gets the newest frame at most :data:`~relaysim.engine.frames.FRAME_HZ`
times a second; a slow tab skips frames, nothing queues. The page's controls (pause, resume,
pace) set the run's :class:`~relaysim.engine.frames.Clock`.

The server runs in a thread of its own with its own event loop; it binds 127.0.0.1 unless asked
otherwise (docs/security.md). A tab that closes, or a client that speaks nonsense, is dropped
without a word: it never stops the run.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import mimetypes
import threading
from http import HTTPStatus
from importlib import resources
from typing import Any

from relaysim.engine.frames import FRAME_HZ, Clock, check_pace
from relaysim.errors import RelaysimError

#: Frames kept for a tab that opens late; beyond it every other one is dropped (so the first
#: message stays well under websockets' default 1 MiB limit for a notebook's client).
HISTORY = 1500

#: The page's files, by path.
PAGES = {"/": "index.html", "/index.html": "index.html", "/view.js": "view.js", "/view.css": "view.css"}

#: Where the page's data comes from.
STREAM = "/stream"

#: This machine's addresses and names: what the server binds to and a browser reaches it by.
LOOPBACK = ("127.0.0.1", "::1", "localhost")

_log = logging.getLogger("relaysim.live")
_log.addHandler(logging.NullHandler())
_log.propagate = False  # websockets' own notes on dropped connections are not the user's business


class LiveViewError(RelaysimError):
    """The live view cannot start (the extra is missing, the port is taken)."""


def require_websockets():
    """The ``websockets`` package, or a one-line error saying how to install it."""
    try:
        import websockets  # noqa: F401
        from websockets.asyncio.server import serve
    except ImportError:
        raise LiveViewError(
            "the live view needs the websockets package: pip install 'relaysim[live]'"
        ) from None
    return serve


def page(name: str) -> bytes:
    """A file of the page, from the package."""
    return resources.files("relaysim").joinpath("web", name).read_bytes()


class LiveView:
    """The server and the latest frame (see the module docstring). ``hello``: what a tab is
    told first (:func:`hello_for`); ``clock``: what its controls set."""

    def __init__(self, hello: dict[str, Any], clock: Clock, host: str = "127.0.0.1", port: int = 0) -> None:
        self.hello, self.clock, self.host, self.port = hello, clock, host, port
        self.url = ""
        self._latest: str | None = None
        self._seq = 0
        self._history: list[dict[str, Any]] = []
        self._stride = 1  # keep every stride-th frame in the history
        self._offered = 0
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wakers: set[asyncio.Event] = set()
        self._thread: threading.Thread | None = None
        self._stop: asyncio.Event | None = None
        self.clients = 0  # tabs open now

    # The run's side ---------------------------------------------------------------------

    def publish(self, frame: dict[str, Any]) -> None:
        """Keep ``frame`` as the latest (and in the thinned history); wake the tabs."""
        text = json.dumps(frame, allow_nan=False)
        with self._lock:
            self._latest = text
            self._seq += 1
            self._offered += 1
            if self._offered % self._stride == 0 or frame.get("done"):
                self._history.append(frame)
                if len(self._history) > HISTORY:
                    self._history = self._history[::2]
                    self._stride *= 2
        loop = self._loop
        if loop is not None:
            with contextlib.suppress(RuntimeError):  # the loop is closing
                loop.call_soon_threadsafe(self._wake)

    def start(self) -> str:
        """Start serving in a thread; the page's URL."""
        serve = require_websockets()
        ready = threading.Event()
        failure: list[BaseException] = []

        def run() -> None:
            loop = asyncio.new_event_loop()
            self._loop = loop
            try:
                loop.run_until_complete(self._serve(serve, ready))
            except BaseException as exc:  # noqa: BLE001: reported to start()
                failure.append(exc)
                ready.set()
            finally:
                self._loop = None
                loop.close()

        self._thread = threading.Thread(target=run, name="relaysim-live", daemon=True)
        self._thread.start()
        ready.wait()
        if failure:
            raise LiveViewError(f"cannot serve the live view on {self.host}:{self.port}: {failure[0]}")
        return self.url

    def close(self) -> None:
        """Stop serving (open tabs are disconnected)."""
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(stop.set)
        if self._thread is not None:
            self._thread.join(timeout=5)

    # The server's side ------------------------------------------------------------------

    def _wake(self) -> None:
        for ev in self._wakers:
            ev.set()

    async def _serve(self, serve, ready: threading.Event) -> None:
        self._stop = asyncio.Event()
        async with serve(
            self._handler,
            self.host,
            self.port,
            process_request=self._http,
            logger=_log,
            max_size=2**16,
            close_timeout=1,
        ) as server:
            sock = next(iter(server.sockets))
            host, port = sock.getsockname()[:2]
            shown = f"[{host}]" if ":" in host else host
            self.url = f"http://{shown}:{port}/"
            ready.set()
            await self._stop.wait()

    def _http(self, connection, request):
        """The page's files over plain HTTP; ``/stream`` goes on to the websocket."""
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        path = request.path.split("?", 1)[0]
        refused = self._foreign(request)
        if refused:
            return connection.respond(HTTPStatus.FORBIDDEN, refused + "\n")
        if path == STREAM:
            return None
        name = PAGES.get(path)
        if name is None:
            return connection.respond(HTTPStatus.NOT_FOUND, "not found\n")
        body = page(name)
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        headers = Headers(
            [
                ("Content-Type", f"{kind}; charset=utf-8"),
                ("Content-Length", str(len(body))),
                ("Cache-Control", "no-store"),
            ]
        )
        return Response(HTTPStatus.OK.value, HTTPStatus.OK.phrase, headers, body)

    def _foreign(self, request) -> str:
        """Why a request from elsewhere is refused, or "" (docs/security.md): bound to loopback,
        the server answers only requests addressed to loopback (no DNS rebinding); a browser's
        websocket must come from the page's own origin (no other web site may read or steer
        the run). A client that is not a browser sends no Origin and is let in."""
        host = request.headers.get("Host", "")
        if self.host in LOOPBACK and host.rsplit(":", 1)[0].strip("[]") not in LOOPBACK:
            return "this page answers only requests to 127.0.0.1 or localhost"
        origin = request.headers.get("Origin")
        if origin is not None and origin.partition("://")[2] != host:
            return "this stream is for the page served here only"
        return ""

    async def _handler(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        waker = asyncio.Event()
        self._wakers.add(waker)
        self.clients += 1
        controls = asyncio.ensure_future(self._controls(ws))
        try:
            with self._lock:
                history = list(self._history)
            hello = {**self.hello, "type": "hello", "pace": self.clock.pace, "history": history}
            await ws.send(json.dumps(hello, allow_nan=False))
            sent = -1
            while True:
                with self._lock:
                    text, seq = self._latest, self._seq
                if text is not None and seq != sent:
                    await ws.send(text)  # waits while a slow tab's buffer is full: frames skip meanwhile
                    sent = seq
                    await asyncio.sleep(1.0 / FRAME_HZ)
                    continue
                waker.clear()
                woken = asyncio.ensure_future(waker.wait())
                await asyncio.wait([woken, controls], return_when=asyncio.FIRST_COMPLETED)
                woken.cancel()
                if controls.done():  # the tab has gone
                    return
        except ConnectionClosed:
            return
        except Exception as exc:  # noqa: BLE001: one tab's trouble is not the run's
            _log.debug("live view tab dropped: %s", exc)
        finally:
            controls.cancel()
            self._wakers.discard(waker)
            self.clients -= 1
            if self.clients == 0 and self.clock.paused:  # nobody is left to resume it
                self.clock.resume()

    async def _controls(self, ws) -> None:
        """The tab's commands: ``{"cmd": "pause"}``, ``"resume"``, ``{"cmd": "pace", "value":
        X}`` (simulated seconds a wall second; null: as fast as possible). Anything else is
        ignored."""
        from websockets.exceptions import ConnectionClosed

        try:
            async for message in ws:
                try:
                    msg = json.loads(message)
                    cmd = msg.get("cmd") if isinstance(msg, dict) else None
                    if cmd == "pause":
                        self.clock.pause()
                    elif cmd == "resume":
                        self.clock.resume()
                    elif cmd == "pace":
                        self.clock.pace = check_pace(msg.get("value"))
                except (ValueError, TypeError):  # not a command, or a pace out of range: ignored
                    continue
        except ConnectionClosed:
            return


def hello_for(scenario, channel, labels: list[str], title: str) -> dict[str, Any]:
    """What a tab is told first about a run of ``scenario`` with its ``channel``
    (relaysim.channel.ChannelModel; ``labels``: one per relay drawn, the strategies): the nodes,
    the ground station, the range ring and (on a round Earth) the ground station's radio horizon
    for the relay, the rate table's top rate (a link's colour is its rate over it) and which
    series there are."""
    from relaysim.channel import horizon_m

    s = scenario
    gs = s.ground_station
    top = float(max(s.rate_table.table[1]))
    horizon = None
    if channel.sphere:
        horizon = float(horizon_m(s.relay.altitude_m) + horizon_m(gs.altitude_m))
    range_m = channel.range_m
    series = ["psi", "flow", "fair"]
    if s.energy is not None:  # (without it the altitude is the scenario's, constant)
        series += ["altitude_m", "soc", "solar_w"]
    if s.wind is not None:
        series += ["wind_mps"]
    return {
        "title": title,
        "scenario": s.name,
        "labels": labels,
        "node_ids": list(s.node_ids),
        "ground_station": [float(gs.xy_m[0]), float(gs.xy_m[1])],
        "range_m": None if range_m is None or not math.isfinite(range_m) else float(range_m),
        "horizon_m": horizon,
        "top_rate": top,
        "series": series,
        "duration_s": s.duration.control_periods * s.control_period_s,
        "pace": None,
    }
