"""Scenario validation: every kind of bad input gives one clear ScenarioError."""

import math

import pytest
import yaml

from relaysim.errors import ScenarioError
from relaysim.scenario import apply_override, find_scenario, load_scenario, scenario_from_dict


def bad(tiny_dict, path, value, match):
    node = tiny_dict
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(tiny_dict, source="t.yaml")


def test_tiny_is_valid_and_resolves_defaults(tiny):
    r = tiny.resolved()
    assert r["derived"]["snr_ref"] == 7.84
    assert r["derived"]["max_turn_rate_deg_s"] == pytest.approx(1.96634, abs=1e-4)
    assert r["derived"]["rates_bps"] == [1.0, 2.0, 4.0, 6.0]
    assert tiny.node_ids == ("gs", "m1", "m2")


def test_unknown_key_suggests_the_nearest(tiny_dict):
    tiny_dict["relay"]["sped_mps"] = 30
    with pytest.raises(
        ScenarioError, match=r"t.yaml: relay.sped_mps: unknown key 'sped_mps'; did you mean 'speed_mps'\?"
    ):
        scenario_from_dict(tiny_dict, source="t.yaml")


def test_unknown_key_inside_a_path(tiny_dict):
    tiny_dict["mission_uavs"][0]["path"]["spede_mps"] = 30
    with pytest.raises(
        ScenarioError,
        match=r"mission_uavs\[0\]\.path\.spede_mps: unknown key 'spede_mps'; did you mean 'speed_mps'",
    ):
        scenario_from_dict(tiny_dict, source="t.yaml")


def test_unknown_top_level_key(tiny_dict):
    tiny_dict["chanel"] = {}
    with pytest.raises(ScenarioError, match="did you mean 'channel'"):
        scenario_from_dict(tiny_dict, source="t.yaml")


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("relay", "speed_mps"), "fast", r"relay\.speed_mps: .*number"),
        (("relay", "speed_mps"), -25, r"relay\.speed_mps: .*greater than 0"),
        (("relay", "speed_mps"), 0, r"relay\.speed_mps: .*greater than 0"),
        (("control_period_s",), 0, r"control_period_s: .*greater than or equal to 0.000001"),
        (("control_period_s",), 1e308, r"control_period_s: .*less than or equal to 3600"),
        (("control_period_s",), 1e30, r"control_period_s: .*less than or equal to 3600"),
        (("control_period_s",), 4e-13, r"control_period_s: .*greater than or equal to 0.000001"),
        (("duration", "control_periods"), 10**400, "control_periods"),
        (("duration", "control_periods"), True, r"control_periods: Input should be a valid integer"),
        (("duration", "control_periods"), "100", r"control_periods: Input should be a valid integer"),
        (("relay", "speed_mps"), True, r"relay\.speed_mps: Input should be a valid number"),
        (("relay", "speed_mps"), "25", r"relay\.speed_mps: Input should be a valid number"),
        (("relay", "speed_mps"), 1e300, r"relay\.speed_mps: .*less than or equal to 10000"),
        (("channel",), {"k_factor_air_db": 10000}, r"channel\.k_factor_air_db: .*less than or equal to 60"),
        (("csi",), {"latency_s": 1e300}, r"csi\.latency_s: .*less than or equal to 3600"),
        (("seed",), 2**70, "seed"),
        (("record",), {"chunk_rows": 10**12}, r"record\.chunk_rows"),
        (("mission_uavs",), [{"id": "x"}] * 1001, r"mission_uavs: List should have at most 1000 items"),
        (("control_period_s",), -0.01, "control_period_s"),
        (("mission_uavs", 1, "path", "radius_m"), 0, r"mission_uavs\[1\]\.path\.radius_m"),
        (("mission_uavs", 0, "path", "speed_mps"), -80, r"mission_uavs\[0\]\.path\.speed_mps"),
        (("channel",), {"range_m": -1}, r"channel\.range_m"),
        (("channel",), {"range_m": 0}, r"channel\.range_m"),
        (("rates",), {"thresholds": [3.6, 1.8, 7.2], "rates_bps": [1, 2, 3, 4]}, "strictly ascending"),
        (("rates",), {"thresholds": [1.8], "rates_bps": [2, 1]}, "non-decreasing"),
        (("rates",), "table9", "rates"),
        (("relay", "altitude_m"), math.nan, r"relay\.altitude_m: .*finite"),
        (("relay", "speed_mps"), math.inf, r"relay\.speed_mps: .*finite"),
        (("duration", "control_periods"), 0, "control_periods"),
        (("duration", "control_periods"), 1.5, "control_periods"),
        (("csi",), {"period_s": 0.015}, "not a whole multiple"),
        (("csi",), {"loss_probability": 1.0}, "loss_probability"),
        (("control_period_s",), 0.0000015, "microseconds"),
        (("mission_uavs", 1, "id"), "m1", "unique"),
        (("mission_uavs",), [], "mission_uavs"),
        (("mission_uavs", 0, "weight"), 0, r"weight: .*greater than 0"),
        (("mission_uavs", 0, "path", "kind"), "spiral", "kind"),
    ],
)
def test_bad_values_are_refused(tiny_dict, path, value, match):
    bad(tiny_dict, path, value, match)


def test_unaligned_csi_period_can_be_allowed(tiny_dict):
    tiny_dict["csi"] = {"period_s": 0.015, "allow_unaligned_period": True}
    assert scenario_from_dict(tiny_dict).csi_period_s == 0.015


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")


def test_yaml_syntax_error_names_the_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("name: x\nrelay:\n  start_xy_m: [1, 2\nseed: 1\n")
    with pytest.raises(ScenarioError, match=r"broken.yaml: YAML syntax error at line 4"):
        load_scenario(p)


def test_not_a_mapping(tmp_path):
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match="must be a YAML mapping"):
        load_scenario(p)


def test_alias_bomb_is_refused_quickly(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 12):
        prev = f"*a{i - 1}"
        lines.append(f"a{i}: &a{i} [{', '.join([prev] * 10)}]")
    lines.append("name: *a11")
    p = tmp_path / "bomb.yaml"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ScenarioError, match="expands to more than"):
        load_scenario(p)


def test_huge_document_is_refused(tmp_path):
    p = tmp_path / "huge.yaml"
    p.write_text("name: x\ndescription: '" + "y" * 3_000_000 + "'\n")
    with pytest.raises(ScenarioError, match="too large"):
        load_scenario(p)


def test_overrides_parse_yaml_values(tiny_dict):
    apply_override(tiny_dict, "duration.control_periods=20000")
    apply_override(tiny_dict, "relay.max_turn_rate_deg_s=null")
    apply_override(tiny_dict, "mission_uavs.1.path.clockwise=true")
    apply_override(tiny_dict, "csi.latency_s=0.05")
    s = scenario_from_dict(tiny_dict)
    assert s.duration.control_periods == 20000
    assert s.relay.max_turn_rate_rad_s is None
    assert s.mission_uavs[1].path.clockwise is True
    assert s.csi.latency_s == 0.05


@pytest.mark.parametrize(
    ("item", "match"),
    [
        ("duration", "KEY.PATH=VALUE"),
        ("mission_uavs.7.weight=1", "not an index"),
        ("seed.x=1", "is a value"),
        ("relay.speed_mps=[1", "YAML syntax error"),
    ],
)
def test_bad_overrides(tiny_dict, item, match):
    with pytest.raises(ScenarioError, match=match):
        apply_override(tiny_dict, item)


def test_override_of_an_unknown_key_is_caught_by_validation(tiny_dict):
    apply_override(tiny_dict, "relay.sped_mps=3")
    with pytest.raises(ScenarioError, match="did you mean 'speed_mps'"):
        scenario_from_dict(tiny_dict)


def test_extends_merges_mission_uavs_by_id(tmp_path, tiny_dict):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(tiny_dict))
    (tmp_path / "child.yaml").write_text(
        "extends: base.yaml\nname: child\nmission_uavs:\n  - {id: m2, weight: 0.5}\n"
    )
    s = load_scenario(tmp_path / "child.yaml")
    assert s.name == "child"
    assert [u.weight for u in s.mission_uavs] == [1.0, 0.5]
    assert s.mission_uavs[1].path.kind == "circle"


def test_extends_cycle(tmp_path):
    (tmp_path / "a.yaml").write_text("extends: b.yaml\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n")
    with pytest.raises(ScenarioError, match="cycle"):
        load_scenario(tmp_path / "a.yaml")


def test_bundled_scenarios_by_name():
    for name in ("default", "paper-s1", "paper-s2", "paper-s2-weighted", "paper-s3"):
        load_scenario(find_scenario(name))
    with pytest.raises(ScenarioError, match="not a bundled scenario"):
        find_scenario("paper-s9")


def test_paper_s2_longest_cycle_is_2545_18_s():
    from relaysim.engine.world import build_paths

    periods = [p.loop_period_s for p in build_paths(load_scenario(find_scenario("paper-s2")))[1:]]
    assert periods[0] == pytest.approx(2545.18, abs=1e-9)
    for p in periods:
        assert 2545.18 / p == pytest.approx(round(2545.18 / p), abs=1e-9)


def test_config_hash_changes_with_content(tiny_dict):
    a = scenario_from_dict(tiny_dict).config_hash
    tiny_dict["seed"] = 4  # the seed is not the configuration (relaysim.identity)
    assert scenario_from_dict(tiny_dict).config_hash == a
    tiny_dict["relay"]["speed_mps"] = 30.0
    assert scenario_from_dict(tiny_dict).config_hash != a


@pytest.mark.parametrize(
    ("rates", "match"),
    [
        ({"table": "table3"}, r"rates\.table: Input should be 'table1' or 'table2' \(got 'table3'\)"),
        ({"table": "table1", "below_first_threshold": "never"}, r"rates\.below_first_threshold: .*'outage'"),
        ("table9", r"rates: Input should be 'table1' or 'table2' \(got 'table9'\)"),
        ({"tabel": "table1"}, r"unknown key 'tabel'; did you mean 'table'\?"),
    ],
)
def test_rate_table_errors_name_the_member_that_fits(tiny_dict, rates, match):
    tiny_dict["rates"] = rates
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(tiny_dict, source="t.yaml")


def test_the_outage_reading_of_the_lowest_band(tiny_dict, tmp_path):
    from relaysim.engine import simulate
    from relaysim.results import load_results

    tiny_dict["rates"] = {"table": "table2", "below_first_threshold": "outage"}
    outage = scenario_from_dict(tiny_dict)
    assert outage.rate_table.rate([1.0, 1.8, 3.6, 7.2]).tolist() == [0.0, 2.0, 4.0, 6.0]
    tiny_dict["rates"] = "table2"
    paper = scenario_from_dict(tiny_dict)
    links = {}
    for name, s in (("paper", paper), ("outage", outage)):  # fixed: the path does not depend on rates
        simulate(s, strategy="fixed", out_dir=tmp_path / name)
        links[name] = load_results(tmp_path / name).links.sort_values(["tick", "link"]).reset_index(drop=True)
    a, b = links["paper"], links["outage"]
    assert (a.rate_bps == 1.0).any()  # the lowest band occurs in this run
    expected = a.rate_bps.where(a.rate_bps != 1.0, 0.0)
    assert b.rate_bps.tolist() == expected.tolist()
