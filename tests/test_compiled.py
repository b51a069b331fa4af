"""The compiled-code cache cannot go stale: edits to a framework kernel and to a plugin's helper
module are seen in both modes, with and without NUMBA_CACHE_DIR, and processes starting on a
cold cache together agree. Plus the cache folders' keys and `relaysim cache`."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from relaysim import compiled
from tests.conftest import ROOT, TINY, run_cli

HELPER = textwrap.dedent("""
    from relaysim import kernel


    @kernel
    def bias():
        return 1.0
""")

DECIDE = textwrap.dedent("""
    import numpy as np
    from relaysim import KernelStrategy, kernel

    from stale_plugin.helpers import bias


    @kernel
    def eastish(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
        info[0] = bias()
        return 1.0, 0.1 * info[0]


    class Biased(KernelStrategy):
        name = "biased"
        kernel = eastish
        info_keys = ("bias",)
""")

CHILD = textwrap.dedent("""
    import json, sys
    from relaysim.engine import simulate
    from relaysim.results import load_results
    from relaysim.scenario import scenario_from_dict

    s = scenario_from_dict(json.loads(sys.argv[1]))
    out = {}
    for mode in ("event", "fused"):
        r = simulate(s, strategy="stale_plugin:Biased", mode=mode, out_dir=sys.argv[2] + "/" + mode)
        trace = load_results(sys.argv[2] + "/" + mode).trace
        out[mode] = [r.mean_throughput_bps, float(trace.info_bias.iloc[-1]), compiled.framework_folder().name]
    print(json.dumps(out))
""").replace("import json, sys", "import json, sys\nfrom relaysim import compiled")


def make_tree(root: Path) -> Path:
    """A copy of relaysim (and the built-in strategies) plus a two-module plugin package."""
    src = root / "src"
    for package, name in (("relaysim", "relaysim"), ("strategies", "relaysim_strategies")):
        shutil.copytree(ROOT / package, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    plugin = src / "stale_plugin"
    plugin.mkdir()
    (plugin / "__init__.py").write_text("")
    (plugin / "helpers.py").write_text(HELPER)
    (plugin / "decide.py").write_text(DECIDE)
    (plugin / "__init__.py").write_text("from stale_plugin.decide import Biased\n")
    return src


def start(src: Path, out: Path, cache: dict) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(cache, PYTHONPATH=str(src))
    scenario = {**TINY, "duration": {"control_periods": 1500}}
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, json.dumps(scenario), str(out)],
        env=env,
        cwd=out.parent,  # not the repository: `python -c` imports from the working directory first
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def results(*procs: subprocess.Popen) -> list[dict]:
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr[-2000:]
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


@pytest.mark.slow
def test_edits_to_framework_and_plugin_kernels_are_seen_in_both_modes(tmp_path):
    src = make_tree(tmp_path)
    with_dir = {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    default = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    # Cold caches; two processes start on the same one at once.
    a1, a2, b = results(
        start(src, tmp_path / "a1", with_dir),
        start(src, tmp_path / "a2", with_dir),
        start(src, tmp_path / "b", default),
    )
    assert a1 == a2 == b
    assert a1["event"] == a1["fused"] and a1["event"][1] == 1.0
    assert (tmp_path / "numba" / "relaysim" / a1["event"][2]).is_dir()  # a folder of its own
    assert (tmp_path / "xdg" / "relaysim" / b["event"][2]).is_dir()

    # Edit a framework kernel (the rates carried are doubled) and the plugin's helper module.
    kernels = src / "relaysim" / "engine" / "kernels.py"
    text = kernels.read_text()
    assert text.count("        links[RATE_TRUE, i] = r\n") == 1
    kernels.write_text(
        text.replace(
            "        links[RATE_TRUE, i] = r\n", "        r = 2.0 * r\n        links[RATE_TRUE, i] = r\n"
        )
    )
    helpers = src / "stale_plugin" / "helpers.py"
    helpers.write_text(helpers.read_text().replace("return 1.0", "return 2.0"))

    a, b = results(start(src, tmp_path / "a3", with_dir), start(src, tmp_path / "b2", default))
    for after in (a, b):
        for mode in ("event", "fused"):
            assert after[mode][1] == 2.0  # the helper's new value, in both modes
            assert after[mode][0] > 0 and after[mode][2] != a1[mode][2]
        assert after["event"] == after["fused"]
    # The framework edit doubles the rates carried and nothing else (the strategy sees the
    # reported rates): against the unedited framework with the same helper, exactly twice.
    kernels.write_text(text)
    (c,) = results(start(src, tmp_path / "c", with_dir))
    assert a["event"][0] == pytest.approx(2 * c["event"][0], rel=0, abs=1e-12)


def test_framework_folder_is_keyed_on_the_kernel_sources_only():
    names = {p.relative_to(ROOT / "relaysim").as_posix() for p in compiled.framework_sources()}
    assert {"engine/kernels.py", "engine/period.py", "engine/state.py", "channel.py", "rates.py"} <= names
    assert "cli.py" not in names and "report.py" not in names
    folder = compiled.framework_folder()
    assert folder.parent == compiled.cache_root() and folder.name.startswith("relaysim-")


def test_plugin_folders_are_keyed_on_the_whole_package(tmp_path, monkeypatch):
    pkg = tmp_path / "keyed_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "helpers.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = compiled._package_folder("keyed_pkg")
    (pkg / "helpers.py").write_text("X = 2\n")
    compiled._package_folder.cache_clear()
    after = compiled._package_folder("keyed_pkg")
    assert before != after and before.parent == after.parent == compiled.framework_folder()
    assert compiled.cache_folder("keyed_pkg.helpers") == after


def test_cache_root_follows_numba_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "n"))
    assert compiled.cache_root() == tmp_path / "n" / "relaysim"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert compiled.cache_root() == tmp_path / "x" / "relaysim"


def test_cache_command_shows_and_clears(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "n")}
    root = tmp_path / "n" / "relaysim"
    (root / "relaysim-0.0.0-stale").mkdir(parents=True)
    (root / "relaysim-0.0.0-stale" / "a.nbc").write_bytes(b"x" * 2000)
    shown = run_cli("cache", env=env)
    assert shown.returncode == 0 and str(root) in shown.stdout.replace("\n", "")
    assert "relaysim-0.0.0-stale" in shown.stdout and "1 folders" in shown.stdout
    cleared = run_cli("cache", "clear", env=env)
    assert cleared.returncode == 0 and "cleared" in cleared.stdout
    assert root.is_dir() and not any(root.iterdir())
    assert "0 folders" in run_cli("cache", env=env).stdout
