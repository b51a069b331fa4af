"""The SimPy engine: phase order, CSI feedback, determinism, common random numbers, kinematics."""

import math

import numpy as np
import pandas as pd
import pytest
import simpy

from relaysim.channel import ChannelModel
from relaysim.engine import simulate
from relaysim.engine.processes import CONTROL, CSI, DELIVERY, MOTION, At
from relaysim.engine.world import build_channel
from relaysim.results import load_results
from relaysim.scenario import apply_override, scenario_from_dict


def scenario(tiny_dict, *overrides):
    for item in overrides:
        apply_override(tiny_dict, item)
    return scenario_from_dict(tiny_dict)


def run(s, tmp_path, strategy=None, name="r"):
    out = tmp_path / name
    result = simulate(s, strategy=strategy, out_dir=out)
    return result, load_results(out)


def test_phases_fire_in_order_whatever_the_scheduling_order():
    env = simpy.Environment()
    fired = []
    for phase in (CONTROL, DELIVERY, CSI, MOTION):
        At(env, 10, phase).callbacks.append(lambda e, p=phase: fired.append(p))
    env.run()
    assert fired == [MOTION, CSI, DELIVERY, CONTROL]


def test_perfect_csi_is_measured_in_the_same_instant(tiny, tmp_path):
    _, r = run(tiny, tmp_path)
    assert (r.links.csi_age_s == 0).all()
    np.testing.assert_array_equal(r.links.csi, r.links.csi_reported)
    np.testing.assert_array_equal(r.trace.throughput_bps, r.trace.planned_throughput_bps)


def test_csi_latency_is_a_real_delay(tiny_dict, tmp_path):
    s = scenario(tiny_dict, "csi.latency_s=0.05")
    _, r = run(s, tmp_path)
    links = r.links[r.links.tick >= 10]
    np.testing.assert_allclose(links.csi_age_s, 0.05, atol=1e-9)
    first = r.trace.sort_values("tick")
    # No report before t = 0.05 s: the strategy is not asked and the relay keeps its heading.
    assert math.isnan(first.info_rule.iloc[0]) and first.heading_deg.iloc[0] == pytest.approx(90.0)
    assert not first[first.tick >= 10].info_rule.isna().any()


def test_lost_reports_age(tiny_dict, tmp_path):
    s = scenario(tiny_dict, "csi.loss_probability=0.5")
    _, r = run(s, tmp_path)
    age = r.links.csi_age_s
    # A report survives with probability 1/2 each period: the mean age is Tc * p / (1 - p).
    assert 0.005 < age.mean() < 0.02 and (age > 0).any()


def test_estimation_error_costs_throughput(tiny_dict, tmp_path):
    s = scenario(tiny_dict, "csi.error_db=3")
    result, r = run(s, tmp_path)
    assert (r.links.csi != r.links.csi_reported).all()
    assert (r.trace.throughput_bps <= r.trace.planned_throughput_bps).all()
    assert result.mean_throughput_bps < result.mean_planned_throughput_bps


def test_same_seed_same_data_different_seed_different_fading(tiny, tmp_path):
    _, a = run(tiny, tmp_path, name="a")
    _, b = run(tiny, tmp_path, name="b")
    for table in ("trace", "links"):
        files_a = sorted((tmp_path / "a" / table).rglob("*.parquet"))
        files_b = sorted((tmp_path / "b" / table).rglob("*.parquet"))
        assert len(files_a) == len(files_b) > 1
        assert [f.read_bytes() for f in files_a] == [f.read_bytes() for f in files_b]
    pd.testing.assert_frame_equal(a.trace, b.trace)
    pd.testing.assert_frame_equal(a.links, b.links)
    other = simulate(tiny, seed=4, out_dir=tmp_path / "c")
    c = load_results(tmp_path / "c")
    assert other.seed == 4
    assert not np.allclose(a.links.csi, c.links.csi)


def fading(r, channel: ChannelModel) -> np.ndarray:
    links = r.links.sort_values(["tick", "link"])
    return (links.csi / channel.snr_mean(links.distance_m)).to_numpy()


def test_strategies_see_the_same_fading(tiny, tmp_path):
    channel = build_channel(tiny)
    _, fixed = run(tiny, tmp_path, "fixed", "f")
    _, capf = run(tiny, tmp_path, "capf", "c")
    assert not np.allclose(fixed.trace.relay_x_m, capf.trace.relay_x_m)
    np.testing.assert_allclose(fading(fixed, channel), fading(capf, channel), rtol=1e-12)


def test_summary_covers_every_period_not_only_recorded_ones(tiny_dict, tmp_path):
    every1 = scenario(dict(tiny_dict), "record.every_periods=1")
    r1, t1 = run(every1, tmp_path, name="e1")
    tiny_dict["record"]["every_periods"] = 100
    r100, _ = run(scenario_from_dict(tiny_dict), tmp_path, name="e100")
    assert r1.mean_throughput_bps == pytest.approx(t1.trace.throughput_bps.mean(), rel=1e-12)
    assert r100.mean_throughput_bps == pytest.approx(r1.mean_throughput_bps, rel=1e-12)
    per_link = t1.links.groupby("link").rate_bps.mean().to_numpy()
    np.testing.assert_allclose(list(r1.link_mean_rate_bps.values()), per_link, rtol=1e-12)


def test_relay_flies_at_cruise_speed_within_the_turn_limit(tiny, tmp_path):
    _, r = run(tiny, tmp_path)
    t = r.trace.sort_values("tick")
    step = np.hypot(np.diff(t.relay_x_m), np.diff(t.relay_y_m))
    assert step.max() <= 10 * 25 * 0.01 + 1e-9 and step.min() > 10 * 25 * 0.01 * 0.999
    turn = np.abs(np.remainder(np.diff(t.heading_deg) + 180, 360) - 180)
    assert turn.max() <= 10 * 1.96634 * 0.01 + 1e-6


def test_unlimited_turns(tiny_dict, tmp_path):
    s = scenario(tiny_dict, "relay.max_turn_rate_deg_s=null")
    _, r = run(s, tmp_path)
    assert np.isfinite(r.trace.relay_x_m).all()


def test_unaligned_csi_period(tiny_dict, tmp_path):
    s = scenario(tiny_dict, "csi.period_s=0.015", "csi.allow_unaligned_period=true")
    _, r = run(s, tmp_path)
    assert r.links.csi_age_s.max() <= 0.015 + 1e-9 and r.links.csi_age_s.max() > 0


@pytest.mark.parametrize("mode", ["event", "fused"])
def test_the_links_table_carries_each_node_where_it_was_when_the_period_started(tmp_path, mode):
    # paper-s2's m1 flies a 60 km x 41.8072 km rectangle centred on (380, 40) km clockwise at
    # 80 m/s from phase 0, the lower left corner (350000, 40000 - 20903.6): up the west side.
    from relaysim.loading import find_scenario, load_scenario

    overrides = ["duration.control_periods=1001", "record.every_periods=100"]
    s = load_scenario(find_scenario("paper-s2"), overrides)
    simulate(s, strategy="fixed", mode=mode, out_dir=tmp_path)
    links = pd.read_parquet(tmp_path / "links")
    gs, m1 = links[links.link == 0], links[links.link == 1].set_index("tick")
    assert (gs.node_x_m == 0).all() and (gs.node_y_m == 0).all()
    for tick in (0, 100, 1000):
        t = tick * 0.01
        assert m1.node_x_m[tick] == pytest.approx(350_000.0)
        assert m1.node_y_m[tick] == pytest.approx(40_000.0 - 20_903.6 + 80.0 * t)
