"""The live view (relaysim.live) and the frames it is fed (relaysim.engine.frames): results do
not move with frames, pacing or pause; the websocket serves frames, obeys pause and resume, and
shrugs off a closed tab; the page loads in a real headless browser and draws the relay."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.request

import pandas as pd
import pytest

from relaysim.engine import simulate
from relaysim.engine.frames import Clock
from relaysim.loading import find_scenario, load_scenario

websockets = pytest.importorskip("websockets")

from relaysim.live import LiveView, LiveViewError, hello_for  # noqa: E402


class Keep:
    """A sink that keeps every frame."""

    def __init__(self):
        self.frames = []

    def publish(self, frame):
        self.frames.append(frame)


def paper_s2(periods, *more):
    return load_scenario(find_scenario("paper-s2"), [f"duration.control_periods={periods}", *more])


@pytest.mark.parametrize("mode", ["event", "fused"])
def test_frames_and_pacing_change_nothing_in_the_results(tmp_path, mode):
    s = paper_s2(20_000, "csi.latency_s=0.05")  # deliveries stop stretches too: the two must mix
    simulate(s, strategy="capf", mode=mode, out_dir=tmp_path / "plain")
    sink = Keep()
    simulate(s, strategy="capf", mode=mode, out_dir=tmp_path / "live", sinks=[sink], clock=Clock(pace=400.0))
    for table in ("trace", "links"):
        a, b = pd.read_parquet(tmp_path / "plain" / table), pd.read_parquet(tmp_path / "live" / table)
        pd.testing.assert_frame_equal(a, b)
    assert len(sink.frames) > 5 and sink.frames[-1]["done"] and sink.frames[-1]["tick"] == 20_000


def test_a_frame_shows_the_relay_and_the_nodes_where_they_are(tmp_path):
    s = paper_s2(10_000)
    sink = Keep()
    simulate(s, strategy="fixed", mode="fused", out_dir=tmp_path, sinks=[sink])
    trace = pd.read_parquet(tmp_path / "trace").set_index("tick")
    for f in sink.frames[:-1]:
        t = f["tick"] * 0.01
        # m1 climbs the west side of its rectangle at 80 m/s from (350000, 19096.4) (paper-s2.yaml).
        assert f["nodes"][0] == [0.0, 0.0]
        assert f["nodes"][1] == pytest.approx([350_000.0, 19_096.4 + 80.0 * t])
        assert f["t"] == pytest.approx(t)
        if f["tick"] in trace.index:  # the relay where the recorded period starts
            assert f["relays"][0]["x"] == trace.relay_x_m[f["tick"]]
            assert f["relays"][0]["y"] == trace.relay_y_m[f["tick"]]
        # fixed circles its start; its view_target is the orbit's centre.
        assert f["relays"][0]["target"] == [150_000.0, 0.0]
    ticks = [f["tick"] for f in sink.frames]
    assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)


def test_a_paced_run_takes_at_least_its_simulated_time_over_its_pace(tmp_path):
    s = paper_s2(300)  # 3 s simulated at 10 s a second: 0.3 s at least
    simulate(s, strategy="fixed", out_dir=tmp_path / "warm")
    started = time.perf_counter()
    sink = Keep()
    simulate(s, strategy="fixed", out_dir=tmp_path / "paced", sinks=[sink], clock=Clock(pace=10.0))
    assert time.perf_counter() - started >= 0.3 * 0.95
    # Frames every pace / 20 simulated seconds: 0.5 s, 50 periods.
    assert [f["tick"] for f in sink.frames[:4]] == [0, 50, 100, 150]


@pytest.mark.parametrize("pace", [0.0, -1.0, float("nan"), float("inf"), 1e-12, 1e308, "abc", True])
def test_a_bad_pace_is_refused(pace):
    with pytest.raises(ValueError, match="pace must be a number"):
        Clock(pace=pace)
    clock = Clock(pace=10.0)
    with pytest.raises(ValueError, match="pace must be a number"):
        clock.pace = pace
    assert clock.pace == 10.0


def test_a_pause_shows_in_the_frames_and_a_fresh_frame_follows_the_resume(tmp_path):
    s = paper_s2(20_000)
    clock = Clock()
    seen = []

    class Pauser:
        def publish(self, frame):
            seen.append(frame)
            if len(seen) == 3:
                clock.pause()
                threading.Timer(0.3, clock.resume).start()

    simulate(s, strategy="fixed", mode="fused", out_dir=tmp_path, sinks=[Pauser()], clock=clock)
    paused = [i for i, f in enumerate(seen) if f["paused"]]
    assert paused == [3]  # the frame again, saying so, before the run waits
    assert seen[3]["tick"] == seen[2]["tick"] == seen[4]["tick"] and not seen[4]["paused"]  # resumed
    assert seen[-1]["done"] and seen[-1]["tick"] == 20_000


def test_a_target_that_is_not_a_pair_of_floats_draws_nothing():
    from relaysim.engine.frames import Frames

    class Odd:
        def __init__(self, target):
            self.target = target

        def view_target(self):
            return self.target

    class W:
        dt_s, info = 0.01, []

    for bad in [(10**400, 0), (1.0,), "xy", None, (float("nan"), 0.0)]:
        assert Frames(W(), [], Clock(), Odd(bad)).target_now() is None
    assert Frames(W(), [], Clock(), Odd((1, 2))).target_now() == [1.0, 2.0]


def test_the_first_message_stays_small_however_long_the_run():
    s = paper_s2(100)
    from relaysim.channel_models import build_channel

    view = LiveView(hello_for(s, build_channel(s), ["capf"], "t"), Clock())
    frame = {"type": "frame", "tick": 0, "t": 0.0, "nodes": [[350000.123, -18185.25]] * 4,
             "relays": [{"x": 149469.6130425058, "y": 870.0639992968529, "rates": [2.0] * 4,
                         "psi": 7.1759375, "flow": 2.258125, "fair": 2.1215625}]}  # fmt: skip
    for k in range(20_000):
        view.publish({**frame, "tick": k})
    assert len(json.dumps({**view.hello, "history": view._history})) < 2**20 // 2


@pytest.fixture
def served(tmp_path):
    """A run of paper-s2 in a thread, paced at 200 s a second, with its live view."""
    s = paper_s2(200_000)
    from relaysim.channel_models import build_channel

    clock = Clock(pace=200.0)
    view = LiveView(hello_for(s, build_channel(s), ["capf"], "test"), clock)
    url = view.start()
    out = {}

    def run():
        try:
            out["result"] = simulate(s, strategy="capf", out_dir=tmp_path, sinks=[view], clock=clock)
        except BaseException as exc:  # noqa: BLE001
            out["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    yield view, clock, url, thread, out
    clock.pace = None
    clock.resume()
    thread.join(60)
    view.close()


def ws_url(url):
    return url.replace("http://", "ws://") + "stream"


async def frames(ws, count):
    got = []
    while len(got) < count:
        msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
        if msg["type"] == "frame":
            got.append(msg)
    return got


def test_frames_arrive_in_time_order_and_pause_and_resume_work(served):
    view, clock, url, thread, out = served

    async def client():
        async with websockets.connect(ws_url(url)) as ws:
            hello = json.loads(await asyncio.wait_for(ws.recv(), 10))
            assert hello["type"] == "hello" and hello["node_ids"] == ["gs", "m1", "m2", "m3"]
            assert hello["range_m"] == 300_000.0 and hello["top_rate"] == 6.0  # Table 2
            first = await frames(ws, 3)
            ts = [f["t"] for f in first]
            assert ts == sorted(ts) and ts[-1] > ts[0]
            await ws.send(json.dumps({"cmd": "pause"}))
            await asyncio.sleep(0.5)
            assert clock.paused
            t_paused = view_t(view)
            await asyncio.sleep(0.5)
            assert view_t(view) == t_paused  # no period runs while paused
            await ws.send(json.dumps({"cmd": "resume"}))
            after = await frames(ws, 3)
            assert after[-1]["t"] > t_paused and not after[-1]["paused"]
            for bad in (-3, 1e308, 1e-300, "abc"):  # ignored
                await ws.send(json.dumps({"cmd": "pace", "value": bad}))
            await ws.send("not json")  # ignored
            await asyncio.sleep(0.2)
            assert clock.pace == 200.0
            await ws.send(json.dumps({"cmd": "pace", "value": None}))  # as fast as it goes: the run ends

    asyncio.run(client())
    thread.join(60)
    assert "error" not in out and out["result"].periods == 200_000


def view_t(view):
    with view._lock:
        return json.loads(view._latest)["t"]


def test_a_closed_tab_neither_stops_the_run_nor_prints_a_traceback(served, capfd):
    view, clock, url, thread, out = served

    async def leave():
        ws = await websockets.connect(ws_url(url))
        await frames(ws, 2)
        ws.transport.abort()  # the tab is closed without a goodbye

    asyncio.run(leave())
    time.sleep(0.3)
    clock.pace = None
    thread.join(60)
    assert "error" not in out and out["result"].periods == 200_000
    captured = capfd.readouterr()
    assert "Traceback" not in captured.err and "Error" not in captured.err


def test_a_tab_that_pauses_and_closes_does_not_leave_the_run_paused(served):
    view, clock, url, thread, out = served

    async def pause_and_leave():
        async with websockets.connect(ws_url(url)) as ws:
            await frames(ws, 1)
            await ws.send(json.dumps({"cmd": "pause"}))
            await asyncio.sleep(0.3)
            assert clock.paused

    asyncio.run(pause_and_leave())
    time.sleep(0.3)
    assert not clock.paused  # the last tab is gone: nobody could resume it


def test_other_web_sites_and_other_host_names_are_refused(served):
    view, clock, url, thread, out = served
    port = url.rsplit(":", 1)[1].strip("/")

    async def from_elsewhere():
        with pytest.raises(websockets.exceptions.InvalidStatus) as err:
            await websockets.connect(ws_url(url), origin="http://evil.example")
        assert err.value.response.status_code == 403
        async with websockets.connect(ws_url(url), origin=f"http://127.0.0.1:{port}") as ws:  # the page's own
            assert json.loads(await ws.recv())["type"] == "hello"

    asyncio.run(from_elsewhere())
    request = urllib.request.Request(url, headers={"Host": f"attacker.example:{port}"})  # DNS rebinding
    with pytest.raises(urllib.error.HTTPError) as err:
        get(request)
    assert err.value.code == 403
    err.value.close()


def test_the_page_is_served_offline_from_the_package(served):
    view, clock, url, thread, out = served
    html = get(url).decode()
    assert "view.js" in html and "http" not in html  # nothing from a CDN
    with urllib.request.urlopen(url + "view.js", timeout=10) as js:
        assert js.headers["Content-Type"].startswith("text/javascript")
    with pytest.raises(urllib.error.HTTPError) as err:
        get(url + "../pyproject.toml")
    assert err.value.code == 404
    err.value.close()


def get(url):
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.read()


def test_a_port_in_use_is_one_line():
    s = paper_s2(100)
    from relaysim.channel_models import build_channel

    hello = hello_for(s, build_channel(s), ["fixed"], "t")
    first = LiveView(hello, Clock())
    url = first.start()
    port = int(url.rsplit(":", 1)[1].strip("/"))
    try:
        with pytest.raises(LiveViewError, match=f"cannot serve the live view on 127.0.0.1:{port}"):
            LiveView(hello, Clock(), port=port).start()
    finally:
        first.close()


def test_the_cli_serves_the_run_and_leaves_quietly_on_ctrl_c(tmp_path):
    cmd = [sys.executable, "-m", "relaysim", "run", "paper-s2", "--set", "duration.control_periods=2000",
           "--live", "--out", str(tmp_path)]  # fmt: skip
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ)
    url = None
    lines = []
    while True:  # (a cold numba cache can take minutes on a busy machine: no deadline but its exit)
        line = p.stderr.readline()
        lines.append(line)
        if "its page stays at" in line:
            url = line.split("stays at ", 1)[1].split()[0]
            break
        if not line and p.poll() is not None:
            break
    assert url is not None, "".join(lines)
    assert "live view: http://127.0.0.1:" in "".join(lines)
    assert b"view.js" in get(url)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=30)
    assert p.returncode == 0, stderr
    assert "Traceback" not in stderr
    assert "mean throughput" in stdout
    assert len(pd.read_parquet(tmp_path / "trace")) == 20


def test_a_bad_pace_on_the_command_line_is_one_line():
    r = subprocess.run(
        [sys.executable, "-m", "relaysim", "run", "--pace", "0"], capture_output=True, text=True
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr and "--pace" in r.stderr


BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.mark.skipif(BROWSER is None, reason="no Chromium installed")
def test_the_page_draws_the_relay_in_a_real_headless_browser(served, tmp_path):
    from relaysim.devtools import Browser

    view, clock, url, thread, out = served
    with Browser(BROWSER, width=1200, height=800) as b:
        b.open(url)
        state = b.wait_for("window.relaysim.frames > 3 && window.relaysim.drawn > 0", timeout=30)
        assert state
        px = b.evaluate("window.relaysim.relayPx[0]")
        # The relay is a filled disc of its colour (#1f5fbf) at where the page says it drew it.
        rgba = b.evaluate(
            f"Array.from(document.getElementById('map').getContext('2d')"
            f".getImageData({px[0]} * devicePixelRatio, {px[1]} * devicePixelRatio, 1, 1).data)"
        )
        # (within 3 of each channel: the canvas may convert colour spaces)
        assert all(abs(a - b) <= 3 for a, b in zip(rgba[:3], [0x1F, 0x5F, 0xBF], strict=True)), rgba
        assert rgba[3] == 255
        assert b.evaluate("document.getElementById('state').textContent") in ("running", "finished")


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """fixed and capf on paper-s2, seed 1, 2,000 periods recorded every 100."""
    out = tmp_path_factory.mktemp("compared")
    s = paper_s2(2000, "record.every_periods=100")
    for name in ("fixed", "capf"):
        simulate(s, strategy=name, out_dir=out)
    return out


def test_a_replay_draws_each_strategy_from_its_trace_and_the_nodes_from_the_links(compared):
    from relaysim.replay import load_replay

    r = load_replay(compared)
    assert r.strategies == ["capf", "fixed"] and r.seed == 1
    assert r.ticks.tolist() == list(range(0, 2000, 100))
    trace = pd.read_parquet(compared / "trace")
    clock = Clock()
    f = r.frame(5, clock, None, False, since=2)  # rows 3, 4 and 5: ticks 300, 400, 500
    for relay, name in zip(f["relays"], r.strategies, strict=True):
        t = trace[trace.strategy == name].set_index("tick")
        assert relay["x"] == t.relay_x_m[500] and relay["y"] == t.relay_y_m[500]
        assert relay["psi"] == pytest.approx(t.throughput_bps[[300, 400, 500]].mean())
        assert relay["flow"] == pytest.approx(t.flow_bps[[300, 400, 500]].mean())
    # m1 at 5 s: (350000, 19096.4 + 80 * 5) (paper-s2.yaml), as the links table recorded it.
    assert f["nodes"][1] == pytest.approx([350_000.0, 19_496.4]) and f["t"] == pytest.approx(5.0)


def test_a_replay_as_fast_as_possible_lasts_five_seconds(compared):
    from relaysim.replay import Player, load_replay

    player = Player(load_replay(compared), Keep(), Clock())
    assert player.default_pace == pytest.approx(19.0 / 60.0) and player.fastest_pace == pytest.approx(
        19.0 / 5.0
    )


def test_a_replay_plays_to_its_end_at_its_pace(compared):
    from relaysim.replay import Player, load_replay

    r = load_replay(compared, strategies=["fixed"])
    sink = Keep()
    player = Player(r, sink, Clock(pace=100.0))  # 19 s simulated: about 0.2 s
    player.start()
    assert player.finished.wait(10)
    ticks = [f["tick"] for f in sink.frames]
    assert ticks == sorted(ticks) and ticks[-1] == 1900 and sink.frames[-1]["done"]
    assert len(sink.frames[-1]["relays"]) == 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "nope"], "no runs of scenario 'nope' here; there are: paper-s2"),
        (["--seed", "7"], "no runs of 'paper-s2' with seed 7; seeds: [1]"),
        (["-s", "pso"], "no runs of pso on 'paper-s2'; there are: capf, fixed"),
    ],
)
def test_a_replay_of_what_is_not_there_is_one_line(compared, args, message):
    r = subprocess.run(
        [sys.executable, "-m", "relaysim", "view", str(compared), *args], capture_output=True, text=True
    )
    assert r.returncode == 1 and r.stderr.strip() == f"error: {message}"


@pytest.mark.skipif(BROWSER is None, reason="no Chromium installed")
def test_view_screenshot_writes_the_page_as_a_png(compared, tmp_path):
    png = tmp_path / "view.png"
    r = subprocess.run(
        [sys.executable, "-m", "relaysim", "view", str(compared), "--screenshot", str(png)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_the_live_bench_times_both_cases():
    from relaysim.bench import time_live

    ns = time_live("paper-s2", 20_000, 1, 100)
    assert list(ns) == ["without --live", "with --live (a tab reading)"]
    assert all(len(v) == 1 and v[0] > 0 for v in ns.values())
