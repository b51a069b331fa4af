"""A mission area that migrates: ``drift_mps`` on a mission UAV's path translates the path's whole
shape at a constant ground velocity (relaysim/mobility.py, docs/model.md "Mobility"). Positions
are checked against values worked out by hand; an absent drift leaves every result as it was."""

from __future__ import annotations

import copy
import math

import numpy as np
import pandas as pd
import pytest
import yaml

from relaysim import mobility
from relaysim.engine import simulate
from relaysim.engine.world import World, build_paths
from relaysim.errors import ScenarioError
from relaysim.loading import find_scenario, load_scenario, scenario_from_dict
from relaysim.reference import ReferenceUnsupported, inputs_from
from relaysim.results import load_results

from .conftest import TINY, run_cli

# A circle of radius 100 m about (1000, -500) with a lap of 400 s (speed 2 pi 100 / 400 m/s),
# anticlockwise from its easternmost point, drifting (2, -1) m/s. By hand: at t = 100 s a quarter
# lap, the north point (1000, -400), moved 200 m east and 100 m south; at 200 s the west point
# (900, -500) moved (400, -200); at 300 s the south point (1000, -600) moved (600, -300); at 500 s
# a lap and a quarter, the north point again, moved (1000, -500).
CIRCLE_T = [0.0, 100.0, 200.0, 300.0, 500.0]
CIRCLE_AT = [(1100, -500), (1200, -500), (1300, -700), (1600, -900), (2000, -900)]
# Clockwise, the quarter lap is the south point: (1000, -600) + (200, -100).
CIRCLE_CW_AT_100 = (1200, -700)

# A 400 m x 200 m rectangle about the origin, anticlockwise from its south-west corner (-200, -100)
# at 10 m/s (perimeter 1200 m, a lap of 120 s), drifting (0.5, 3) m/s. By hand: at 20 s 200 m
# along the south side, (0, -100); at 40 s the south-east corner (200, -100); at 50 s 100 m up
# the east side, (200, 0); at 130 s a lap and 100 m, (-100, -100); each moved (0.5 t, 3 t).
RECT_T = [0.0, 20.0, 40.0, 50.0, 130.0]
RECT_AT = [(-200, -100), (10, -40), (220, 20), (225, 150), (-35, 290)]


def _scenario(path: dict, **extra) -> dict:
    doc = copy.deepcopy(TINY)
    doc["mission_uavs"] = [{"id": "m1", "altitude_m": 5000, "path": path}]
    doc.update(extra)
    return doc


def test_a_drifting_circle_by_hand():
    speed = 2 * math.pi * 100 / 400
    path = mobility.Drifting(mobility.Circle((1000.0, -500.0), 100.0, speed), (2.0, -1.0))
    np.testing.assert_allclose(path.positions(np.array(CIRCLE_T)), CIRCLE_AT, rtol=0, atol=1e-9)
    cw = mobility.Drifting(mobility.Circle((1000.0, -500.0), 100.0, speed, clockwise=True), (2.0, -1.0))
    np.testing.assert_allclose(cw.positions(np.array([100.0]))[0], CIRCLE_CW_AT_100, rtol=0, atol=1e-9)
    assert path.loop_period_s == pytest.approx(400.0)  # the lap in the drifting frame


def test_a_drifting_rectangle_by_hand():
    path = mobility.Drifting(mobility.rectangle((0.0, 0.0), (400.0, 200.0), 10.0), (0.5, 3.0))
    np.testing.assert_allclose(path.positions(np.array(RECT_T)), RECT_AT, rtol=0, atol=1e-9)
    # times of any shape: (2, 1) in, (2, 1, 2) out, the same values
    grid = path.positions(np.array([[20.0], [130.0]]))
    assert grid.shape == (2, 1, 2)
    np.testing.assert_allclose(grid[:, 0], [RECT_AT[1], RECT_AT[4]], rtol=0, atol=1e-9)


def test_the_scenario_schema_builds_drifting_paths():
    speed = 2 * math.pi * 100 / 400
    circle = {"kind": "circle", "center_xy_m": [1000, -500], "radius_m": 100, "speed_mps": speed,
              "drift_mps": [2, -1]}  # fmt: skip
    rect = {"kind": "rectangle", "center_xy_m": [0, 0], "size_m": [400, 200], "speed_mps": 10,
            "drift_mps": [0.5, 3]}  # fmt: skip
    # the rectangle's corners as a polyline (the same path, the same start)
    poly = {"kind": "polyline", "vertices_m": [[-200, -100], [200, -100], [200, 100], [-200, 100]],
            "speed_mps": 10, "drift_mps": [0.5, 3]}  # fmt: skip
    for path, times, at in ((circle, CIRCLE_T, CIRCLE_AT), (rect, RECT_T, RECT_AT), (poly, RECT_T, RECT_AT)):
        built = build_paths(scenario_from_dict(_scenario(path)))[1]
        np.testing.assert_allclose(built.positions(np.array(times)), at, rtol=0, atol=1e-9)


def test_an_absent_drift_is_the_bare_path_of_the_formula():
    s = load_scenario(find_scenario("paper-s2"))
    paths = build_paths(s)
    assert not any(isinstance(p, mobility.Drifting) for p in paths)
    # m3: 15 km x 10.4518 km about (330 km, 0), clockwise from SW (SW, NW, NE, SE) at 60 m/s,
    # start_phase 0.5: half the perimeter, 25451.8 m, is the NE corner (337500, 5225.9); 100 s
    # later 6000 m down the east side, (337500, -774.1); 200 s: 12000 m, past SE by 1548.2 m
    # along the south side westwards, (335951.8, -5225.9).
    np.testing.assert_allclose(
        paths[3].positions(np.array([0.0, 100.0, 200.0])),
        [(337500, 5225.9), (337500, -774.1), (335951.8, -5225.9)],
        rtol=0,
        atol=1e-6,
    )
    assert "drift_mps" not in s.to_json()  # the document, and every hash, as before the option


def _tables(out):
    res = load_results(out)
    return {name: getattr(res, name).drop(columns="scenario") for name in ("trace", "links", "link_summary")}


def test_an_explicitly_absent_drift_gives_bit_identical_runs(tmp_path):
    short = ["duration.control_periods=3000", "record.every_periods=7", "record.chunk_rows=64"]
    none = [f"mission_uavs.{i}.path.drift_mps=null" for i in range(3)]
    plain = load_scenario(find_scenario("paper-s2"), short)
    explicit = load_scenario(find_scenario("paper-s2"), [*short, *none])
    unmigrated = load_scenario(find_scenario("paper-s2-migrating"), [*short, *none])
    assert plain.model_hash == explicit.model_hash == unmigrated.model_hash
    runs = {}
    for key, s in (("plain", plain), ("explicit", explicit), ("unmigrated", unmigrated)):
        simulate(s, strategy="capf", mode="fused", out_dir=tmp_path / key)
        runs[key] = _tables(tmp_path / key)
    for key in ("explicit", "unmigrated"):
        for name, table in runs["plain"].items():
            pd.testing.assert_frame_equal(table, runs[key][name], check_exact=True)


def test_the_engine_flies_the_drift(tmp_path):
    """The recorded link distance is the 3-D distance from the relay to the drifting circle's
    position worked out by hand (the blocks of positions), and positions between control ticks
    (World.sense_between) drift too."""
    r, lap, drift = 20000.0, 400.0, (-30.0, 40.0)
    path = {"kind": "circle", "center_xy_m": [250000, 0], "radius_m": r, "speed_mps": 2 * math.pi * r / lap,
            "drift_mps": list(drift)}  # fmt: skip
    s = scenario_from_dict(_scenario(path, strategy="fixed", duration={"control_periods": 20000},
                                     record={"every_periods": 2500, "chunk_rows": 64}))  # fmt: skip
    simulate(s, mode="fused", out_dir=tmp_path)
    res = load_results(tmp_path)
    links = res.links[res.links.node == "m1"].set_index("tick")
    trace = res.trace.set_index("tick")
    for tick in trace.index:
        t = tick * 0.01
        a = 2 * math.pi * t / lap
        x, y = 250000 + r * math.cos(a) + drift[0] * t, r * math.sin(a) + drift[1] * t
        want = math.sqrt((trace.relay_x_m[tick] - x) ** 2 + (trace.relay_y_m[tick] - y) ** 2 + 15000.0**2)
        assert links.distance_m[tick] == pytest.approx(want, rel=1e-12), tick
    # 100 s, a quarter lap: the north point (250 km, 20 km) moved 3 km west and 4 km north
    rx, ry = trace.relay_x_m[10000], trace.relay_y_m[10000]
    assert links.distance_m[10000] == pytest.approx(math.hypot(rx - 247000, ry - 24000, 15000), rel=1e-12)
    w = World(s)
    w.fill_block(0, 100)
    xy = w.sense_between(0.355, 35)[2]
    a = 2 * math.pi * 0.355 / lap
    want = (250000 + r * math.cos(a) - 30 * 0.355, r * math.sin(a) + 40 * 0.355)
    np.testing.assert_allclose(xy[1], want, rtol=0, atol=1e-6)


@pytest.mark.parametrize("strategy", ["fixed", "capf"])
def test_the_migrating_scenario_runs_identically_in_both_modes(tmp_path, strategy):
    s = load_scenario(
        find_scenario("paper-s2-migrating"),
        ["duration.control_periods=4000", "record.every_periods=7", "record.chunk_rows=64"],
    )
    assert [u.path.drift_mps for u in s.mission_uavs] == [(0.0, 3.333333)] * 3
    out = {}
    for mode in ("event", "fused"):
        r = simulate(s, strategy=strategy, mode=mode, out_dir=tmp_path / mode)
        assert r.summary["mode"] == mode
        out[mode] = (r, load_results(tmp_path / mode))
    (re, e), (rf, f) = out["event"], out["fused"]
    for table in ("trace", "links", "link_summary"):
        pd.testing.assert_frame_equal(getattr(e, table), getattr(f, table), check_exact=True)
    assert re.mean_throughput_bps == rf.mean_throughput_bps
    assert re.link_mean_rate_bps == rf.link_mean_rate_bps


def test_the_migrating_scenario_drifts_200_km_north():
    s = load_scenario(find_scenario("paper-s2-migrating"))
    base = load_scenario(find_scenario("paper-s2"))
    end = s.duration.control_periods * s.control_period_s
    assert end == 60000.0
    t = np.array([0.0, 1234.5, end])
    for moved, still in zip(build_paths(s)[1:], build_paths(base)[1:], strict=True):
        moved_by = moved.positions(t) - still.positions(t)
        np.testing.assert_allclose(
            moved_by, [(0, 0), (0, 3.333333 * 1234.5), (0, 199999.98)], rtol=0, atol=1e-6
        )


@pytest.mark.parametrize(
    ("drift", "words"),
    [
        ([float("nan"), 0.0], "finite number"),
        ([6000.0, 8000.0 + 1e-9], "above 10000 m/s"),
        ([1.0, 2.0, 3.0], "at most 2 items"),
        ("fast", "valid array"),
        ([True, 0.0], "valid number"),
    ],
)
def test_bad_drift_is_one_line(drift, words):
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(_scenario({**TINY["mission_uavs"][0]["path"], "drift_mps": drift}), "s.yaml")
    text = str(exc.value)
    assert "\n" not in text and "mission_uavs[0].path" in text and "drift_mps" in text and words in text


def test_the_drift_bound_is_inclusive():
    path = {**TINY["mission_uavs"][0]["path"], "drift_mps": [6000.0, 8000.0]}  # 10000 m/s exactly
    assert scenario_from_dict(_scenario(path)).mission_uavs[0].path.drift_mps == (6000.0, 8000.0)


@pytest.mark.parametrize(
    ("text", "words"),
    [("[.nan, 0]", "finite number"), ("[20000, 0]", "above 10000 m/s"), ("3", "drift_mps")],
)
def test_a_bad_drift_in_a_file_is_one_error_line(tmp_path, text, words):
    doc = _scenario({**TINY["mission_uavs"][0]["path"], "drift_mps": "DRIFT"})
    body = yaml.safe_dump(doc).replace("DRIFT", text)
    (tmp_path / "bad.yaml").write_text(body)
    result = run_cli("run", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], result.stderr
    assert "Traceback" not in result.stderr + result.stdout


def test_the_independent_reference_refuses_a_drifting_path():
    inputs_from(load_scenario(find_scenario("paper-s2")))  # fixed paths: modelled
    why = "^the independent reference does not model drifting paths$"
    with pytest.raises(ReferenceUnsupported, match=why):
        inputs_from(load_scenario(find_scenario("paper-s2-migrating")))
