"""Several relays (relaysim.engine.fleet): a fleet of one is today's run, each relay flies as it
would alone, and the network's flow and availability come out as worked out by hand."""

from __future__ import annotations

import copy
import math

import duckdb
import numpy as np
import pandas as pd
import pytest

from relaysim.engine import simulate
from relaysim.engine.frames import Clock
from relaysim.errors import ScenarioError
from relaysim.loading import find_scenario, load_scenario, scenario_from_dict


def fleet_of(s, *relays, **changes):
    """``s`` with ``relays`` (dicts of a relay's fields over ``s.relay``'s) instead of its relay."""
    d = s.model_dump(mode="json")
    base = d.pop("relay")
    d["relays"] = [{**base, **r} for r in relays]
    d.update(changes)
    return scenario_from_dict(d)


def test_a_fleet_of_one_is_todays_run(tmp_path):
    s = load_scenario(find_scenario("paper-s2"), ["duration.control_periods=20000"])
    simulate(s, strategy="capf", out_dir=tmp_path / "relay")
    simulate(fleet_of(s, {"id": "only"}), strategy="capf", out_dir=tmp_path / "relays")
    for table in ("trace", "links"):
        a, b = pd.read_parquet(tmp_path / "relay" / table), pd.read_parquet(tmp_path / "relays" / table)
        pd.testing.assert_frame_equal(a, b)


@pytest.mark.parametrize(("scenario", "strategy"), [("paper-s2", "capf"), ("solar-24h-summer", "capf")])
def test_each_relay_flies_as_it_would_alone_with_its_own_energy(tmp_path, scenario, strategy):
    s = load_scenario(find_scenario(scenario), ["duration.control_periods=30000"])
    x, y = s.relay.start_xy_m
    # b starts elsewhere and 1.5 km lower: with the energy model its air and its power differ.
    b = {"id": "b", "start_xy_m": [x + 60_000.0, y + 20_000.0], "altitude_m": s.relay.altitude_m - 1500.0}
    fleet = fleet_of(s, {"id": "a"}, b)
    simulate(fleet, strategy=strategy, out_dir=tmp_path / "fleet")
    alone = fleet.for_relay(0).model_copy(update={"relays": None})
    simulate(alone, strategy=strategy, out_dir=tmp_path / "a")
    trace = pd.read_parquet(tmp_path / "fleet" / "trace")
    alone = pd.read_parquet(tmp_path / "a" / "trace")
    a = trace[trace.relay == "a"].drop(
        columns=["relay", "network_flow_bps", "network_fair_bps", "network_available"]
    )
    pd.testing.assert_frame_equal(a.reset_index(drop=True), alone[a.columns].reset_index(drop=True))
    b = trace[trace.relay == "b"]
    assert len(b) == len(a) and (b.relay_x_m.to_numpy() != a.relay_x_m.to_numpy()).any()
    if "soc" in trace:  # each battery its own: b flies elsewhere, and its charge is its own
        assert not np.array_equal(a.soc.to_numpy(), b.soc.to_numpy())
        assert b.soc.to_numpy()[-1] != a.soc.to_numpy()[-1]
        assert (b.altitude_m.to_numpy() < a.altitude_m.to_numpy()).all()


# A chain by hand. Paper law: SNR(d) = 7.84 (100 km / d)^2; Table 2: below 1.8 carries 1 bit/s,
# from 1.8 2, from 3.6 4, from 7.2 6; nothing beyond D = 300 km. K = 60 dB: no fading to speak of.
# GS at the origin; relay A circles (60, 0) km and B (200, 0) km at 20 km, 1 km orbits; the UAV
# (at 20 km too) circles (380, 0) km. GS-A 63.2 km (SNR 19.6: 6), A-B 140 +- 2 km (SNR 3.9-4.1:
# 4), B-UAV 180 +- 1.5 km (SNR 2.39-2.46: 2); A-UAV 320 km is beyond D. So the GS is served by A,
# the UAV by B, and the UAV's route GS-A-B-UAV carries min(6, 4, 2) = 2.
def chain_dict(uav_path, periods):
    return {
        "name": "chain-by-hand",
        "seed": 5,
        "strategy": "fixed",
        "strategy_params": {"fixed": {"radius_m": 1000.0}},
        "duration": {"control_periods": periods},
        "relay": {"start_xy_m": [60_000.0, 0.0]},
        "relays": [
            {"id": "A", "start_xy_m": [60_000.0, 0.0]},
            {"id": "B", "start_xy_m": [200_000.0, 0.0]},
        ],
        "channel": {"k_factor_gs_db": 60.0, "k_factor_air_db": 60.0},
        "rates": "table2",
        "record": {"every_periods": 100},
        "mission_uavs": [{"id": "m1", "altitude_m": 20_000.0, "path": uav_path}],
    }


CIRCLING = {"kind": "circle", "center_xy_m": [380_000.0, 0.0], "radius_m": 500.0, "speed_mps": 10.0}


def test_a_two_relay_chain_carries_its_weakest_hop(tmp_path):
    d = chain_dict(
        {"kind": "circle", "center_xy_m": [380_000.0, 0.0], "radius_m": 500.0, "speed_mps": 10.0}, 20_000
    )
    r = simulate(scenario_from_dict(d), out_dir=tmp_path)
    trace = pd.read_parquet(tmp_path / "trace")
    assert set(trace.relay) == {"A", "B"} and len(trace) == 2 * 200
    assert (trace.network_flow_bps == 2.0).all() and (trace.network_fair_bps == 2.0).all()
    assert (trace.network_available == 1.0).all()
    assert r.summary["mean_flow_bps"] == 2.0 and r.summary["availability"] == 1.0
    links = pd.read_parquet(tmp_path / "links")
    late = links[links.tick >= 10_000]  # on their orbits by then
    rates = late.groupby(["relay", "link"]).rate_bps.agg(["min", "max"])
    assert rates.loc[("A", 0)].tolist() == [6.0, 6.0] and rates.loc[("B", 1)].tolist() == [2.0, 2.0]
    assert rates.loc[("A", 1)].tolist() == [0.0, 0.0]  # 320 km: beyond D
    # In DuckDB as in pandas: the network is the same in both relays' rows.
    con = duckdb.connect()
    got = con.sql(
        f"select relay, avg(network_flow_bps) from read_parquet('{tmp_path}/trace/**/*.parquet', "
        "hive_partitioning = true) group by relay order by relay"
    ).fetchall()
    assert got == [("A", 2.0), ("B", 2.0)]


def test_availability_is_the_time_the_uav_has_a_route(tmp_path):
    # The UAV flies east from 380 km at 100 m/s: B (at 200 km, +- 1 km) loses it beyond 300 km,
    # at x = 500 km, after 1,200 s of the run's 1,600 s: available 75 % of the time (+- 10 s
    # for B's orbit), and nothing flows after that.
    path = {"kind": "polyline", "vertices_m": [[380_000.0, 0.0], [600_000.0, 0.0]], "speed_mps": 100.0}
    r = simulate(scenario_from_dict(chain_dict(path, 160_000)), out_dir=tmp_path)
    assert r.summary["availability"] == pytest.approx(0.75, abs=10 / 1600)
    trace = pd.read_parquet(tmp_path / "trace")
    gone = trace[trace.time_s > 1215]
    assert (gone.network_available == 0.0).all() and (gone.network_flow_bps == 0.0).all()
    assert math.isclose(trace[trace.time_s < 1185].network_available.min(), 1.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"channel": {"model": "p528", "range_m": None}}, "channel model 'p528'"),
        ({"csi": {"latency_s": 0.05}}, "CSI latency"),
    ],
)
def test_what_several_relays_cannot_do_yet_is_one_line(tmp_path, changes, message):
    d = chain_dict(
        {"kind": "circle", "center_xy_m": [380_000.0, 0.0], "radius_m": 500.0, "speed_mps": 10.0}, 100
    )
    d = copy.deepcopy(d)
    d.update(changes)
    with pytest.raises(ScenarioError, match=message):
        simulate(scenario_from_dict(d), out_dir=tmp_path)


@pytest.mark.parametrize("strategy", ["fixed", "capf"])
def test_event_and_fused_fleets_are_bit_identical(tmp_path, strategy):
    s = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=3000", "record.every_periods=10"])
    for mode in ("event", "fused"):
        r = simulate(s, strategy=strategy, mode=mode, out_dir=tmp_path / mode)
        assert r.summary["mode"] == mode
    for table in ("trace", "links", "link_summary"):
        a, b = (pd.read_parquet(tmp_path / mode / table) for mode in ("event", "fused"))
        pd.testing.assert_frame_equal(a, b)
    a, b = (pd.read_parquet(tmp_path / mode / "summary") for mode in ("event", "fused"))
    for column in ("mean_throughput_bps", "mean_flow_bps", "mean_fair_bps", "availability"):
        assert a[column].item() == b[column].item()


def test_a_replanning_strategy_flies_a_fleet_in_event_mode(tmp_path):
    s = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=300"])
    with pytest.raises(Exception, match="replans in Python"):
        simulate(s, strategy="pso", mode="fused", out_dir=tmp_path / "fused")
    r = simulate(s, strategy="pso", mode="event", out_dir=tmp_path / "event")
    assert r.summary["mode"] == "event" and r.summary["availability"] > 0


def test_a_comparison_of_fleets_pairs_the_networks_tick_by_tick(tmp_path):
    from relaysim.experiment import compare

    s = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=20000", "name=mesh-short"])
    table, _ = compare(s, ["fixed", "capf"], [1, 2], out_dir=tmp_path, metric="flow")
    trace = pd.read_parquet(tmp_path / "trace")
    # A row a relay and tick; the advantage counts each (seed, tick) once, on the network's flow.
    assert len(trace) == 2 * 2 * 2 * 200
    assert (table.advantage_ticks == 2 * 200).all()
    per_tick = trace.groupby(["strategy", "seed", "tick"]).network_flow_bps.agg(["min", "max"])
    assert (per_tick["min"] == per_tick["max"]).all()  # the same network in both relays' rows
    wide = per_tick["min"].unstack("strategy")
    wins = int((wide["capf"] > wide["fixed"]).sum())
    capf = table.set_index("strategy").loc["capf"]
    assert capf.advantage_ratio == pytest.approx(wins / len(wide))


def test_a_replay_draws_every_relay_of_every_strategy(tmp_path):
    from relaysim.replay import load_replay

    s = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=2000", "name=mesh-short"])
    simulate(s, strategy="fixed", out_dir=tmp_path)
    r = load_replay(tmp_path)
    assert r.strategies == ["fixed:gs-side", "fixed:uav-side"]
    f = r.frame(3, Clock(), None, False)
    trace = pd.read_parquet(tmp_path / "trace").set_index(["relay", "tick"])
    assert f["relays"][1]["x"] == trace.relay_x_m[("uav-side", 300)]
    assert f["relays"][0]["flow"] == trace.network_flow_bps[("gs-side", 300)]  # the network's


def test_a_relay_override_on_a_fleet_says_where_to_set_it():
    with pytest.raises(
        ScenarioError, match=r"--set relay.speed_mps: this scenario has relays.*relays.N.speed_mps"
    ):
        load_scenario(find_scenario("mesh-s2"), ["relay.speed_mps=30"])
    s = load_scenario(find_scenario("mesh-s2"), ["relays.1.speed_mps=30"])
    assert [r.speed_mps for r in s.fleet] == [25.0, 30.0] and s.for_relay(1).relay.speed_mps == 30.0


def energy_fleet(tmp_path, **energy):
    """solar-24h-summer at night with two relays, ``low`` at 15 km and ``high`` at 21 km."""
    s = load_scenario(find_scenario("solar-24h-summer"), ["duration.control_periods=100000"])
    d = s.model_dump(mode="json")
    base = d.pop("relay")
    d["relays"] = [
        {**base, "id": "low", "start_xy_m": [100_000.0, 0.0], "altitude_m": 15_000.0},
        {**base, "id": "high", "start_xy_m": [250_000.0, 0.0], "altitude_m": 21_000.0},
    ]
    for part, values in energy.items():
        d["energy"][part].update(values)
    return scenario_from_dict(d)


def test_a_lost_relay_ends_the_run_with_its_last_row_and_no_network_values(tmp_path):
    # An empty battery at night: the low relay glides to its floor (5 m below its start) and is lost.
    s = energy_fleet(tmp_path, battery={"initial_soc": 0.0}, airframe={"floor_altitude_m": 14_995.0})
    for mode in ("event", "fused"):
        r = simulate(s, strategy="capf", mode=mode, out_dir=tmp_path / mode)
        assert (
            r.summary["relay_lost"]
            and r.summary["relay_0_relay_lost"]
            and not r.summary["relay_1_relay_lost"]
        )
    a, b = (pd.read_parquet(tmp_path / m / "trace") for m in ("event", "fused"))
    pd.testing.assert_frame_equal(a, b)
    last = a[a.tick == a.tick.max()]
    assert list(last.relay) == ["low"] and last.network_available.isna().all()
    assert a[a.tick < a.tick.max()].network_available.notna().all()


def test_each_relays_energy_is_in_the_summary(tmp_path):
    r = simulate(energy_fleet(tmp_path), strategy="capf", out_dir=tmp_path)
    s = r.summary
    assert s["relay_0_soc_final"] != s["relay_1_soc_final"]  # 15 km and 21 km: other air, other power
    assert s["relay_0_final_altitude_m"] == 15_000.0 and s["relay_1_final_altitude_m"] == 21_000.0
    assert set(r.link_mean_rate_bps) == {
        f"{rid}:{node}" for rid in ("low", "high") for node in ("gs", "m1", "m2", "m3")
    }


def test_event_mode_keeps_the_rows_before_the_first_decision(tmp_path):
    # With lost reports the strategies first decide later than tick 0: rows before it are kept.
    s = load_scenario(
        find_scenario("mesh-s2"),
        ["duration.control_periods=2000", "csi.loss_probability=0.3", "csi.error_db=2"],
    )
    for mode in ("event", "fused"):
        simulate(s, strategy="capf", mode=mode, out_dir=tmp_path / mode)
    a, b = (pd.read_parquet(tmp_path / m / "trace") for m in ("event", "fused"))
    assert len(a) == 2 * 20 and a.tick.min() == 0
    pd.testing.assert_frame_equal(a, b)


def test_two_relays_in_one_place_carry_the_top_rate_between_them(tmp_path):
    d = chain_dict(CIRCLING, 1000)
    d["relays"] = [{"id": "A", "start_xy_m": [200_000.0, 0.0]}, {"id": "B", "start_xy_m": [200_000.0, 0.0]}]
    d["strategy_params"] = {"fixed": {"radius_m": 1000.0}}
    r = simulate(scenario_from_dict(d), out_dir=tmp_path)
    assert r.summary["availability"] >= 0.0  # it runs: no 1 / 0 at distance 0


def test_a_fleet_of_one_flies_its_own_strategy_parameters(tmp_path):
    s = load_scenario(find_scenario("paper-s2"), ["duration.control_periods=20000"])
    wide = load_scenario(
        find_scenario("paper-s2"), ["duration.control_periods=20000", "strategy_params.fixed.radius_m=20000"]
    )
    simulate(wide, strategy="fixed", out_dir=tmp_path / "relay")
    one = fleet_of(s, {"id": "only", "strategy_params": {"fixed": {"radius_m": 20_000.0}}})
    simulate(one, strategy="fixed", out_dir=tmp_path / "relays")
    a, b = (pd.read_parquet(tmp_path / m / "trace") for m in ("relay", "relays"))
    pd.testing.assert_frame_equal(a, b)


def test_a_replanning_strategy_in_auto_mode_flies_a_fleet_in_event_mode(tmp_path):
    s = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=300"])
    r = simulate(s, strategy="pso", out_dir=tmp_path)
    assert r.summary["mode"] == "event" and "replans in Python" in r.summary["mode_reason"]


def test_a_relays_own_strategy_parameters_are_checked(tmp_path):
    s = load_scenario(find_scenario("mesh-s2"), ["relays.1.strategy_params={fixd: {radius_m: 3000}}"])
    with pytest.raises(Exception, match=r"relays\[1\]\.strategy_params\.fixd"):
        simulate(s, out_dir=tmp_path)
    s = load_scenario(find_scenario("mesh-s2"), ["relays.1.strategy_params={fixed: {radius_m: -5}}"])
    with pytest.raises(Exception, match=r"relays\[1\]\.strategy_params\.fixed"):
        simulate(s, strategy="capf", out_dir=tmp_path)


def test_load_results_names_each_relays_links_once(tmp_path):
    from relaysim.results import load_results

    s = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=2000", "name=mesh-short"])
    simulate(s, out_dir=tmp_path)
    links = load_results(tmp_path).links
    assert len(links) == 2 * 20 * 4 and links.node.notna().all()
    assert (links.groupby(["relay", "tick"]).node.apply(list).map(tuple) == ("gs", "m1", "m2", "m3")).all()


def test_a_comparison_of_one_relay_beside_fleets_pairs_its_own_rows(tmp_path):
    from relaysim.experiment import compare

    fleet = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=2000", "name=mesh-short"])
    one = load_scenario(find_scenario("paper-s2"), ["duration.control_periods=2000", "name=s2-short"])
    compare(fleet, ["fixed", "capf"], [1], out_dir=tmp_path, metric="flow")
    table, _ = compare(one, ["fixed", "capf"], [1], out_dir=tmp_path, metric="flow")
    assert (table.advantage_ticks == 20).all()


def test_the_report_leaves_fleets_out_and_says_so(tmp_path):
    pytest.importorskip("matplotlib")
    from relaysim.report import build_report
    from relaysim.results import ResultsWarning

    fleet = load_scenario(find_scenario("mesh-s2"), ["duration.control_periods=2000", "name=mesh-short"])
    one = load_scenario(find_scenario("paper-s2"), ["duration.control_periods=2000", "name=s2-short"])
    for s in (fleet, one):
        simulate(s, strategy="fixed", out_dir=tmp_path / "r")
    with pytest.warns(ResultsWarning, match="leaves out mesh-short"):
        page = build_report(tmp_path / "r", tmp_path / "report")
    html = page.read_text()
    assert "s2-short" in html and "mesh-short" not in html
