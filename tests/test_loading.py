"""Reading scenario files and --set values: only regular files, bounded, no duplicate keys, no
deep nesting, no alias bombs, and bundled names that stay in the bundled folder."""

import os
import threading
import time

import pytest
import yaml

from relaysim.errors import ScenarioError
from relaysim.loading import MAX_FILE_BYTES, apply_override, find_scenario, load_scenario

from .conftest import run_cli


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom", "/dev/null"])
def test_devices_are_refused_at_once(device, tmp_path):
    with pytest.raises(ScenarioError, match="not a regular file"):
        load_scenario(device)
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {device}\nname: c\n")
    with pytest.raises(ScenarioError, match="not a regular file"):
        load_scenario(child)


def test_a_fifo_does_not_block(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    done = []
    worker = threading.Thread(target=lambda: done.append(pytest.raises(ScenarioError, load_scenario, fifo)))
    worker.start()
    worker.join(timeout=5)
    assert not worker.is_alive() and done, "reading a FIFO blocked"
    assert "not a regular file" in str(done[0].value)


def test_the_size_limit_is_on_what_is_read(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("name: x\n" + "#" * (MAX_FILE_BYTES + 10) + "\n")
    with pytest.raises(ScenarioError, match="too large"):
        load_scenario(big)


def test_duplicate_keys_are_refused(tmp_path, tiny_dict):
    text = yaml.safe_dump(tiny_dict) + "seed: 9\n"
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"duplicate key 'seed' \(first at line \d+\)"):
        load_scenario(path)


def test_deep_nesting_is_one_line_from_a_file_and_from_set(tmp_path, tiny_file):
    deep = tmp_path / "deep.yaml"
    deep.write_text("name: x\nrelay: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError, match="nested"):
        load_scenario(deep)
    with pytest.raises(ScenarioError, match="nested"):
        load_scenario(tiny_file, ["relay.start_xy_m=" + "[" * 5000 + "]" * 5000])
    done = run_cli("run", str(tiny_file), "--set", "seed=" + "{a: " * 3000 + "1" + "}" * 3000)
    assert done.returncode == 1 and done.stderr.count("\n") == 1 and "nested" in done.stderr


def test_an_alias_bomb_through_set_is_refused_quickly(tiny_file):
    levels = ["&a0 [x, x, x, x, x, x, x, x, x, x]"]
    levels += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    started = time.perf_counter()
    with pytest.raises(ScenarioError, match="expands to more than"):
        load_scenario(tiny_file, ["description=[" + ", ".join(levels) + "]"])
    assert time.perf_counter() - started < 5


def test_a_huge_set_value_is_refused():
    with pytest.raises(ScenarioError, match="characters; use a file"):
        apply_override({}, "description=" + "x" * (MAX_FILE_BYTES + 1))


@pytest.mark.parametrize("name", ["../../x", "../scenarios/paper-s2", "/etc/passwd-nope", ".hidden"])
def test_bundled_names_stay_in_the_bundled_folder(name):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        find_scenario(name)


def test_a_polyline_key_hint_comes_from_the_polyline(tiny_dict, tmp_path):
    from relaysim.loading import scenario_from_dict

    tiny_dict["mission_uavs"][0]["path"] = {
        "kind": "polyline", "speed_mps": 60, "vertices_m": [[0, 0], [1000, 0]], "clockwise": True,
    }  # fmt: skip
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(tiny_dict, source="t.yaml")
    text = str(info.value)
    assert "unknown key 'clockwise'" in text and "did you mean 'clockwise'" not in text
    assert "speed_mps" in text and "vertices_m" in text  # the polyline's own keys


def test_non_json_values_are_one_line(tmp_path, tiny_dict):
    path = tmp_path / "binary.yaml"
    path.write_text(yaml.safe_dump(tiny_dict).replace("name: tiny", "name: tiny\ndescription: !!binary aGk="))
    with pytest.raises(ScenarioError, match="bytes is not JSON serializable .*use numbers, strings"):
        load_scenario(path)


def test_times_stay_the_text_they_were_written_as(tmp_path, tiny_dict):
    # YAML would make these datetimes; the scenario model parses start_utc itself.
    text = yaml.safe_dump(tiny_dict).replace("name: tiny", "name: tiny\ndescription: 2020-01-01")
    path = tmp_path / "date.yaml"
    path.write_text(text + "start_utc: 2026-06-21T00:00:00Z\n")
    s = load_scenario(path)
    assert s.description == "2020-01-01"
    assert s.start_utc == "2026-06-21T00:00:00Z" and s.start_datetime.hour == 0


def test_a_nul_byte_in_extends_is_one_line(tmp_path):
    path = tmp_path / "nul.yaml"
    path.write_text('extends: "a\\0b"\nname: x\n')
    with pytest.raises(ScenarioError, match="extends must be a file name"):
        load_scenario(path)


def test_a_bad_set_value_is_blamed_on_the_set_not_the_file(tmp_path):
    paper = find_scenario("paper-s2")
    with pytest.raises(ScenarioError) as err:
        load_scenario(paper, ["channel.range_m=-1"])
    assert str(err.value) == "--set channel.range_m: Input should be greater than 0 (got -1)"
    with pytest.raises(ScenarioError, match=r"^--set channel: channel\.earth: Input should be 'flat'"):
        load_scenario(paper, ["channel={earth: round}"])
    with pytest.raises(ScenarioError, match=r"^--set mission_uavs\.0\.path\.speed_mps: "):
        load_scenario(paper, ["mission_uavs.0.path.speed_mps=-3"])
    # A bad value the file itself holds is still the file's, whatever else --set changed.
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"extends: {paper}\nchannel: {{range_m: -5}}\n")
    with pytest.raises(ScenarioError, match=rf"^{bad}: channel\.range_m: "):
        load_scenario(bad, ["seed=3"])
