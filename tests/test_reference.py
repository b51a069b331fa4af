"""The independent reference loop (relaysim/reference.py): written apart from the engine, the
paper's physics (positions, Rician fading, rates, CAPF, the turn limit) checked by hand, and the
same physics as the engine's capf on a shortened paper-s2 run."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

import relaysim.reference as R
from relaysim.engine.run import simulate
from relaysim.loading import find_scenario, load_scenario, scenario_from_dict

TABLE2 = (np.array([1.8, 3.6, 7.2]), np.array([1.0, 2.0, 4.0, 6.0]))


def test_imports_nothing_of_the_engine():
    """Its only relaysim import is the error base class: no engine, channel, mobility,
    kinematics, rates, compiled helpers or strategies, at module level or inside functions."""
    tree = ast.parse(Path(R.__file__).read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add(node.module or "")
    ours = {n for n in names if n.split(".")[0] in ("relaysim", "strategies")}
    assert ours == {"relaysim.errors"}, ours


def small_scenario(**relay):
    return scenario_from_dict(
        {
            "name": "ref",
            "duration": {"control_periods": 10},
            "relay": {"start_xy_m": [100_000.0, 0.0], **relay},
            "rates": "table2",
            "mission_uavs": [
                {  # SW corner (80, 40); clockwise SW, NW, NE, SE; perimeter 120 m at 10 m/s
                    "id": "r",
                    "altitude_m": 5000,
                    "path": {
                        "kind": "rectangle",
                        "center_xy_m": [100, 50],
                        "size_m": [40, 20],
                        "speed_mps": 10,
                        "clockwise": True,
                    },
                },
                {  # radius 100 m, a lap in 40 s, from the easternmost point
                    "id": "c",
                    "altitude_m": 5000,
                    "path": {
                        "kind": "circle",
                        "center_xy_m": [0, 0],
                        "radius_m": 100,
                        "speed_mps": 2 * math.pi * 100 / 40,
                        "start_phase": 0.0,
                    },
                },
                {  # half a lap on: the NE corner (120, 60)
                    "id": "r2",
                    "altitude_m": 5000,
                    "path": {
                        "kind": "rectangle",
                        "center_xy_m": [100, 50],
                        "size_m": [40, 20],
                        "speed_mps": 10,
                        "clockwise": True,
                        "start_phase": 0.5,
                    },
                },
            ],
        }
    )


def world(p, times_s, normals=None, zr=None, zi=None, rho=None):
    """Run world_block for periods at ``times_s`` (whole multiples of the period, ascending)."""
    n1 = p.kind.shape[0]
    ks = np.round(np.asarray(times_s) / p.dt_s).astype(int)
    out_x, out_y, out_f = [], [], []
    seg = np.zeros(n1, dtype=np.int64)
    zr = np.zeros(n1) if zr is None else zr
    zi = np.zeros(n1) if zi is None else zi
    los = np.sqrt(p.k_linear / (p.k_linear + 1.0))
    diffuse = np.sqrt(1.0 / (p.k_linear + 1.0))
    for k in ks:
        nx, ny, f = np.empty((1, n1)), np.empty((1, n1)), np.empty((1, n1))
        nrm = np.zeros((1, n1, 2)) if normals is None else normals
        R.world_block(int(k), p.dt_s, p.kind, p.path, p.vertex_at, p.vertices, p.cum, p.cum_at, seg,
                      nrm, zr, zi, los, diffuse, p.rho if rho is None else rho, nx, ny, f)  # fmt: skip
        out_x.append(nx[0])
        out_y.append(ny[0])
        out_f.append(f[0])
    return np.array(out_x), np.array(out_y), np.array(out_f)


def test_paths_by_arc_length():
    p = R.inputs_from(small_scenario())
    x, y, _ = world(p, [0.0, 1.0, 3.0, 7.0, 10.0, 12.0])
    # Rectangle, clockwise from SW (80, 40): 10 m north, then NW (80, 60) at 20 m, 10 m east at
    # 30 m, NE (120, 60) at 60 m, 10 m south of it at 70 m, SE (120, 40) at 80 m
    # and 20 m west of it at 100 m, back at SW after 120 m.
    rect = np.stack([x[:, 1], y[:, 1]], axis=1)
    np.testing.assert_allclose(
        rect, [[80, 40], [80, 50], [90, 60], [120, 50], [100, 40], [80, 40]], atol=1e-9
    )
    # Circle, anticlockwise, a quarter lap in 10 s: east, ..., north.
    np.testing.assert_allclose([x[0, 2], y[0, 2]], [100, 0], atol=1e-9)
    np.testing.assert_allclose([x[4, 2], y[4, 2]], [0, 100], atol=1e-9)
    # Half a lap on, the NE corner; the ground station stays at the origin.
    np.testing.assert_allclose([x[0, 3], y[0, 3]], [120, 60], atol=1e-9)
    np.testing.assert_allclose(x[:, 0], 0.0)
    np.testing.assert_allclose(y[:, 0], 0.0)


def test_fading_by_hand():
    p = R.inputs_from(small_scenario())
    k_gs, k_air = 10**1.2, 10**1.5  # 12 dB to the GS, 15 dB air to air
    # No diffuse part: |g|^2 is the LOS power K / (K + 1).
    _, _, f = world(p, [0.0])
    np.testing.assert_allclose(f[0], [k_gs / (k_gs + 1), *[k_air / (k_air + 1)] * 3], rtol=1e-12)
    # rho = 1 keeps z = (1, 0): |g|^2 = (sqrt(K) + 1)^2 / (K + 1).
    n1 = p.kind.shape[0]
    _, _, f = world(p, [0.0], zr=np.ones(n1), rho=1.0)
    np.testing.assert_allclose(f[0, 0], (math.sqrt(k_gs) + 1) ** 2 / (k_gs + 1), rtol=1e-12)


def test_fading_statistics():
    """Unit power, the variance of unit-power Rician power, (2K + 1) / (K + 1)^2, and the
    autocorrelation of |g|^2 at lag L, (2K rho^L + rho^2L) / (2K + 1), for K = 15 dB and
    rho = exp(-0.01 / 1) (1e6 periods, 10,000 coherence times: the estimates' standard errors
    are about 0.003, 2 % and 0.01; the tolerances are four of them)."""
    p = R.inputs_from(small_scenario())
    n, n1 = 1_000_000, p.kind.shape[0]
    rng = np.random.default_rng(5)
    nx, ny, f = np.empty((n, n1)), np.empty((n, n1)), np.empty((n, n1))
    zr, zi = rng.standard_normal(n1) * math.sqrt(0.5), rng.standard_normal(n1) * math.sqrt(0.5)
    los = np.sqrt(p.k_linear / (p.k_linear + 1.0))
    diffuse = np.sqrt(1.0 / (p.k_linear + 1.0))
    paths = (p.kind, p.path, p.vertex_at, p.vertices, p.cum, p.cum_at, np.zeros(n1, dtype=np.int64))
    normals = rng.standard_normal((n, n1, 2))
    R.world_block(0, p.dt_s, *paths, normals, zr, zi, los, diffuse, p.rho, nx, ny, f)
    g = f[:, 1]
    k, rho, lag = 10**1.5, math.exp(-0.01), 100
    assert p.rho == pytest.approx(rho)
    assert g.mean() == pytest.approx(1.0, abs=0.012)
    assert g.var() == pytest.approx((2 * k + 1) / (k + 1) ** 2, rel=0.08)
    c = np.corrcoef(g[:-lag], g[lag:])[0, 1]
    assert c == pytest.approx((2 * k * rho**lag + rho ** (2 * lag)) / (2 * k + 1), abs=0.04)


def one_period(delta_min, prev):
    """Relay at (100 km, 0), 20 km up, heading north; the GS at the origin (h = 7.84 (1e10 /
    1.04e10) = 7.538: rate 6) and one UAV 150 km north at the relay's altitude (h = 7.84 / 2.25 =
    3.484: rate 2); no fading."""
    p = R.inputs_from(small_scenario())
    relay = np.array([100_000.0, 0.0, 0.0, 1.0, prev, 0.25])
    nx, ny = np.array([[0.0, 100_000.0]]), np.array([[0.0, 150_000.0]])
    sums = np.zeros(5)
    track = np.empty((1, 2))
    links = (np.ones((1, 2)), np.array([20_000.0**2, 0.0]), np.ones(2), p.channel, *TABLE2)
    rows = R.periods_block(0, 1, 1, relay, nx, ny, *links, p.max_turn_rad, delta_min, True, sums, track, 0)
    return p, relay, sums, track[:rows]


def test_one_period_by_hand():
    p, relay, sums, track = one_period(delta_min=1e-4, prev=math.nan)
    np.testing.assert_allclose(sums, [8.0, 2.0, 2.0, 6.0, 2.0])  # psi, flow, fair, rates
    np.testing.assert_allclose(track, [[100_000.0, 0.0]])
    # Force: (-1 / 7.538, 1 / 3.484) = (-0.1327, 0.2870), 24.8 deg left of north: psi_-1 is nan,
    # the angle rule follows it, and the turn is limited to omega Tc, g tan(5 deg) / 25 * 0.01.
    turn = 9.80665 * math.tan(math.radians(5)) / 25 * 0.01
    assert p.max_turn_rad == pytest.approx(turn)
    np.testing.assert_allclose(relay[2:4], [-math.sin(turn), math.cos(turn)], rtol=1e-12)
    np.testing.assert_allclose(relay[:2], [100_000.0 - 0.25 * math.sin(turn), 0.25 * math.cos(turn)])
    assert relay[4] == 8.0  # psi of this period, for the next comparison


def test_algorithm_1_branches():
    # The angle (24.8 deg) below delta_min: keep the heading, unless psi fell (8 < 100).
    _, relay, _, _ = one_period(delta_min=math.radians(30), prev=math.nan)
    np.testing.assert_allclose(relay[:4], [100_000.0, 0.25, 0.0, 1.0])
    _, relay, _, _ = one_period(delta_min=math.radians(30), prev=100.0)
    assert relay[2] < 0.0 and relay[3] < 1.0


def test_unsupported_scenarios_are_refused():
    with pytest.raises(R.ReferenceUnsupported, match="energy model"):
        R.inputs_from(load_scenario(find_scenario("solar-24h-summer")))
    with pytest.raises(R.ReferenceUnsupported, match="latency"):
        R.inputs_from(load_scenario(find_scenario("paper-s2"), ["csi.latency_s=0.1"]))


def test_same_physics_as_the_engine_on_a_short_paper_s2_run(tmp_path):
    """3000 s of paper-s2 (the relay flies 75 km out towards the UAVs), capf in the engine and
    the reference, each with its own random numbers. Over six seeds these runs' mean psi had a
    standard deviation of 0.06 (engine) and 0.03 (reference), about 0.7 % and 0.3 % of 9.0, and
    their means agreed within 0.1 %: 3 % is four standard deviations of one pair's difference.
    Both ended within 1 km of (224, 2.7) km; 2 km allows for the fading's turns. A 20 m/s relay
    ends 15 km short, Table 1 gives 11 % less psi."""
    s = load_scenario(
        find_scenario("paper-s2"), ["duration.control_periods=300000", "record.every_periods=1000"]
    )
    e = simulate(s, strategy="capf", mode="fused", out_dir=tmp_path)
    r = R.run_reference(s, every=1000)
    assert r.mean_psi == pytest.approx(e.mean_planned_throughput_bps, rel=0.03)
    assert r.track.shape == (300, 2)
    import pandas as pd

    trace = pd.read_parquet(next(tmp_path.glob("trace/**/*.parquet")))
    end = trace[["relay_x_m", "relay_y_m"]].to_numpy()[-1]
    assert np.hypot(*(r.track[-1] - end)) < 2000.0
    links = np.array(list(e.link_mean_rate_bps.values()))
    np.testing.assert_allclose(r.link_mean_rate, links, rtol=0.05, atol=0.05)
