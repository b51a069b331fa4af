"""The docs run: the code blocks of docs/results.md and docs/plugins.md, and the README's
example error, executed as a reader would."""

import os
import re
import shlex
import sys

import pytest

from .conftest import ROOT, run_cli


def blocks(path, lang):
    return re.findall(rf"```{lang}\n(.*?)```", (ROOT / path).read_text(), flags=re.S)


def test_results_doc_examples_run(tmp_path, monkeypatch, capsys):
    for block in blocks("docs/results.md", "bash"):
        for line in block.strip().splitlines():
            args = shlex.split(line)
            assert args[0] == "relaysim"
            done = run_cli(*args[1:], cwd=tmp_path)
            assert done.returncode == 0, done.stderr
    monkeypatch.chdir(tmp_path)
    python = blocks("docs/results.md", "python")
    assert len(python) == 4
    for code in python:
        exec(compile(code, "docs/results.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "capf" in printed and "fixed" in printed and "complete" in printed


def test_plugins_doc_check_block_runs(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "examples" / "relaysim-weakest-link"))
    code = [b for b in blocks("docs/plugins.md", "python") if "check_strategy(" in b]
    assert code
    exec(compile(code[0], "docs/plugins.md", "exec"), {})


def test_plugins_doc_shows_the_example_package_as_it_is():
    shown = [b for b in blocks("docs/plugins.md", "python") if "class WeakestLink" in b][0]
    source = (ROOT / "examples/relaysim-weakest-link/relaysim_weakest_link/__init__.py").read_text()
    assert shown.strip().splitlines()[-1] in source
    assert shown[shown.index("class WeakestLink") :] in source


def test_readme_error_example(tmp_path):
    text = (ROOT / "README.md").read_text()
    command, expected = re.search(r"\n\$ (relaysim .*)\n(error: .*)\n", text).groups()
    done = run_cli(*shlex.split(command)[1:], cwd=ROOT)
    assert done.returncode == 1 and done.stderr.strip() == expected


@pytest.mark.skipif(sys.platform != "linux", reason="paths")
def test_readme_opens_with_the_two_commands():
    lines = (ROOT / "README.md").read_text().split("```bash\n", 1)[1].split("```")[0].strip().splitlines()
    assert lines == ["pip install -e . && relaysim run", "pip install -e '.[test]' && pytest"]
    assert os.access(ROOT / ".ci" / "run", os.X_OK)


def test_plugins_doc_fused_example_runs_identically_in_both_modes(tmp_path, monkeypatch, tiny):
    import pandas as pd

    from relaysim.engine import simulate
    from relaysim.results import load_results
    from relaysim.testing import check_strategy

    code = [b for b in blocks("docs/plugins.md", "python") if "KernelStrategy)" in b][0]
    (tmp_path / "doc_fused_plugin.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    import doc_fused_plugin

    check_strategy(doc_fused_plugin.WeakestLinkFused)
    traces = []
    for mode in ("event", "fused"):
        r = simulate(
            tiny,
            strategy="doc_fused_plugin:WeakestLinkFused",
            mode=mode,
            out_dir=tmp_path / mode,
        )
        assert r.summary["mode"] == mode
        traces.append(load_results(tmp_path / mode).trace)
    pd.testing.assert_frame_equal(traces[0], traces[1])


def test_rl_doc_example_runs():
    pytest.importorskip("gymnasium")
    code = [b for b in blocks("docs/rl.md", "python") if "gym.make" in b]
    assert len(code) == 2
    scope: dict = {}
    exec(compile(code[0], "docs/rl.md", "exec"), scope)
    assert scope["obs"].shape == scope["env"].observation_space.shape
    assert scope["info"]["tick"] == 100 and not scope["terminated"]
    suite: dict = {}
    exec(compile(code[1], "docs/rl.md", "exec"), suite)  # the benchmark suite's block
    assert suite["env"].unwrapped.every == 1000 and suite["env"].unwrapped.reward_kind == "flow"


def test_plugins_doc_energy_examples_run(tmp_path):
    from relaysim.engine.run import simulate_with
    from relaysim.loading import find_scenario, load_scenario
    from relaysim.results import load_results

    python = [b for b in blocks("docs/plugins.md", "python") if "SlowAtNight" in b]
    assert len(python) == 1
    scope: dict = {}
    exec(compile(python[0], "docs/plugins.md", "exec"), scope)
    night = ["energy={}", "site.latitude_deg=40", "site.longitude_deg=0", "start_utc=2026-12-21T00:00:00Z",
             "duration.control_periods=300", "record.every_periods=1"]  # fmt: skip
    s = load_scenario(find_scenario("paper-s2"), night)
    simulate_with(scope["SlowAtNight"](), s, out_dir=tmp_path)
    trace = load_results(tmp_path).trace
    assert trace.speed_cmd_mps.iloc[-1] == pytest.approx(1.1 * 21.0046, rel=1e-3)  # 1.1 x stall
    assert trace.climb_mps.iloc[-1] < 0  # on its way down to 16 km


def test_plugins_doc_replan_example_replans_on_schedule_in_both_modes(tmp_path, monkeypatch, tiny_dict):
    import pandas as pd

    from relaysim.engine import simulate
    from relaysim.results import load_results
    from relaysim.scenario import apply_override, scenario_from_dict
    from relaysim.testing import check_strategy

    code = [b for b in blocks("docs/plugins.md", "python") if "def replan" in b][0]
    (tmp_path / "doc_replan_plugin.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    import doc_replan_plugin

    check_strategy(doc_replan_plugin.MidpointPlanner)
    for item in ("record.every_periods=1", "duration.control_periods=2500", "control_period_s=0.5"):
        apply_override(tiny_dict, item)
    s = scenario_from_dict(tiny_dict)
    every = round(600.0 / s.control_period_s)
    traces = []
    for mode in ("event", "fused"):
        simulate(s, strategy="doc_replan_plugin:MidpointPlanner", mode=mode, out_dir=tmp_path / mode)
        traces.append(load_results(tmp_path / mode).trace.sort_values("tick").reset_index(drop=True))
    pd.testing.assert_frame_equal(traces[0], traces[1])
    # Perfect CSI: the first decision at tick 0, then one replan every 600 s: 1200 periods of
    # 0.5 s, so at ticks 0, 1200 and 2400.
    assert every == 1200
    plans = traces[0].set_index("tick").info_plans
    assert (plans.loc[:1199] == 1).all() and (plans.loc[1200:2399] == 2).all()
    assert (plans.loc[2400:] == 3).all()
