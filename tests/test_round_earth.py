"""The round Earth (channel.earth: sphere): the radio horizon, the chord between two heights,
the elevation angle, against values worked out by hand; a link beyond the horizon carries
nothing; the flat Earth is the paper's."""

import math

import numpy as np
import pytest

from relaysim.channel import EARTH_RADIUS_M, ChannelModel, elevation_deg, horizon_m
from relaysim.engine.run import simulate
from relaysim.loading import load_scenario
from relaysim.results import load_results

from .conftest import ROOT


def model(sphere=True, **kw):
    alts = np.array([0.0, 5_000.0])
    base = dict(snr_ref=7.84, d_ref_m=100_000.0, path_loss_exponent=2.0, range_m=math.inf,
                relay_altitude_m=20_000.0, node_altitudes_m=alts, sphere=sphere)  # fmt: skip
    return ChannelModel(**{**base, **kw})


def test_radio_horizons_by_hand():
    # a_e = 4/3 * 6371 km = 8494.667 km; the arc a_e * acos(a_e / (a_e + h)):
    # h = 20 km: acos(8494.667 / 8514.667) = 0.0685543 rad -> 582.34 km (sqrt(2 a_e h) = 582.91 km).
    assert horizon_m(20_000.0) == pytest.approx(582_341.0, abs=5.0)
    assert horizon_m(10.0) == pytest.approx(13_034.3, abs=0.5)  # a 10 m mast: 13.0 km
    assert horizon_m(5_000.0) == pytest.approx(291_385.0, abs=5.0)
    # The figures: a ground station (10 m) sees a 20 km relay to about 595 km; two
    # aircraft at 5 km and 20 km see each other to about 874 km (800-970 km for such pairs).
    assert horizon_m(10.0) + horizon_m(20_000.0) == pytest.approx(595_375.0, abs=10.0)
    assert 800e3 < horizon_m(5_000.0) + horizon_m(20_000.0) < 970e3


def test_elevation_angles_by_hand():
    # A 20 km relay seen from the ground 300 km away: atan(20/300) = 3.814 deg on a flat Earth;
    # on the 4/3 Earth, theta = 300/8494.667 rad, elevation atan2(8514.667 cos(theta) - 8494.667,
    # 8514.667 sin(theta)) = 2.797 deg (the "2.8 deg at 300 km").
    assert elevation_deg(300_000.0, 0.0, 20_000.0, sphere=False) == pytest.approx(3.8141, abs=1e-3)
    assert elevation_deg(300_000.0, 0.0, 20_000.0) == pytest.approx(2.7975, abs=1e-3)
    # At the horizon the ray grazes: elevation 0 for a ground terminal.
    assert elevation_deg(horizon_m(20_000.0), 0.0, 20_000.0) == pytest.approx(0.0, abs=1e-6)


def test_the_chord_between_two_heights_over_the_ground():
    # Independent of the half-angle formula the kernel uses: the two points as vectors from the
    # Earth's centre, (0, R + h1) and ((R + h2) sin(s/R), (R + h2) cos(s/R)).
    m = model()
    for ground in (1_000.0, 120_000.0, 300_000.0, 550_000.0):
        _, d = m.predict(np.array([0.0, 0.0]), np.array([[ground, 0.0], [0.0, ground * 0.8]]))
        for i, (h, s) in enumerate(((0.0, ground), (5_000.0, ground * 0.8))):
            th = s / EARTH_RADIUS_M
            a = np.array([0.0, EARTH_RADIUS_M + h])
            b = (EARTH_RADIUS_M + 20_000.0) * np.array([math.sin(th), math.cos(th)])
            assert d[i] == pytest.approx(np.linalg.norm(b - a), rel=1e-12)
    # 300 km on the ground: 301.11 km on the round Earth, sqrt(300^2 + 20^2) = 300.67 km on a flat one.
    _, d_flat = model(sphere=False).predict(np.array([0.0, 0.0]), np.array([[300_000.0, 0.0], [0.0, 0.0]]))
    assert d_flat[0] == pytest.approx(math.hypot(300_000.0, 20_000.0), rel=1e-12)


def test_beyond_the_horizon_a_link_has_no_signal():
    m = model()
    reach = horizon_m(0.0) + horizon_m(20_000.0)  # the ground station's: 582.34 km
    sets = np.array([[[reach - 500.0, 0.0], [0.0, 0.0]], [[reach + 500.0, 0.0], [0.0, 0.0]]])
    h, d = m.predict(np.array([0.0, 0.0]), sets)
    assert h[0, 0] > 0 and h[1, 0] == 0.0
    assert math.isfinite(d[1, 0])  # the distance is still the distance
    # The gradient is 0 there too (nothing to climb).
    _, grad = m.mean_csi_grad(np.array([[-(reach + 500.0), 0.0]]), np.zeros((1, 2, 2)))
    assert np.all(grad[0, 0] == 0.0)


def test_a_run_on_the_round_earth_carries_nothing_beyond_the_horizon(tmp_path):
    # paper-s2 with the ground station 650 km or more from the relay (it starts at x = 150 km and
    # flies east): beyond a 20 km relay's 582 km horizon. With D lifted, a flat Earth carries it.
    base = ROOT / "scenarios" / "paper-s2.yaml"
    runs = {}
    for earth in ("flat", "sphere"):
        s = load_scenario(base, [
            "name=far-gs-" + earth, "duration.control_periods=3000", f"channel.earth={earth}",
            "channel.range_m=null", "ground_station.xy_m=[-500000, 0]",
        ])  # fmt: skip
        simulate(s, strategy="fixed", out_dir=tmp_path)
        table = load_results(tmp_path, tables=("link_summary",)).link_summary
        runs[earth] = table[table.scenario == f"far-gs-{earth}"]
    gs = {e: r.set_index("node").loc["gs"] for e, r in runs.items()}
    assert gs["flat"]["mean_rate_bps"] > 0
    assert gs["sphere"]["mean_rate_bps"] == 0.0
