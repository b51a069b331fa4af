"""The compiled-code cache cannot go stale: edits to a framework kernel and to a plugin's helper
module are seen in both modes, with and without NUMBA_CACHE_DIR, and processes starting on a
cold cache together agree. Plus the cache folders' keys and `relaysim cache`."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
import tomllib
from importlib import metadata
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
    assert text.count("        links[LinkRow.RATE_TRUE, i] = r\n") == 1
    kernels.write_text(
        text.replace(
            "        links[LinkRow.RATE_TRUE, i] = r\n",
            "        r = 2.0 * r\n        links[LinkRow.RATE_TRUE, i] = r\n",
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
    compiled._package_digest.cache_clear()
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


# Two plugin packages: pkg_a has a kernel helper, pkg_b's kernels call it (by name, and through
# the module), pkg_c's kernel calls pkg_b's. The names carry a per-test tag (imported in-process).
USES_A = "from relaysim import kernel\n\n\n@kernel\ndef bias():\n    return 1.0\n"
USES_B = textwrap.dedent("""
    import {a}.helpers as helpers
    from relaysim import kernel
    from {a}.helpers import bias


    @kernel
    def by_name(x):
        return x + bias()


    @kernel
    def through_module(x):
        return x * helpers.bias()


    @kernel
    def on_its_own(x):
        return x - 1.0
""")
USES_C = textwrap.dedent("""
    from relaysim import kernel
    from {b}.decide import by_name


    @kernel
    def twice(x):
        return by_name(by_name(x))
""")


def write_uses_packages(src: Path, tag: str) -> tuple[str, str, str]:
    a, b, c = (f"{p}_{tag}" for p in ("uses_a", "uses_b", "uses_c"))
    for name, module, text in ((a, "helpers", USES_A), (b, "decide", USES_B), (c, "twice", USES_C)):
        (src / name).mkdir(parents=True)
        (src / name / "__init__.py").write_text("")
        (src / name / f"{module}.py").write_text(text.format(a=a, b=b))
    return a, b, c


@pytest.fixture
def forget_modules():
    before = set(sys.modules)
    yield
    for name in set(sys.modules) - before:
        sys.modules.pop(name, None)


def test_a_kernel_is_keyed_on_the_packages_whose_kernels_it_uses(tmp_path, monkeypatch, forget_modules):
    a, b, c = write_uses_packages(tmp_path, "keyed")
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    decide = importlib.import_module(f"{b}.decide")
    twice = importlib.import_module(f"{c}.twice")
    helpers = sys.modules[f"{a}.helpers"]
    uses = compiled._package_folder
    # pkg_a's helper uses nobody's kernels: its package's folder, as before.
    assert compiled.kernel_folder(helpers.bias) == compiled.cache_folder(f"{a}.helpers")
    # pkg_b's kernels: keyed on pkg_a too (whether they call it by name or through its module)...
    for fn in (decide.by_name, decide.through_module, decide.on_its_own):
        assert compiled.kernel_folder(fn) == uses(b, frozenset({a})) != compiled.cache_folder(b)
    # ... pkg_c's on pkg_b and, through it, pkg_a.
    assert compiled.kernel_folder(twice.twice) == uses(c, frozenset({a, b}))
    assert compiled.kernel_folder(len) is None  # not a relaysim kernel

    # Editing pkg_a's helper moves pkg_b's and pkg_c's kernels to new folders; pkg_b's own
    # sources (numba's key for them) did not change.
    before = {b: uses(b, frozenset({a})), c: uses(c, frozenset({a, b})), "own": compiled.cache_folder(b)}
    (tmp_path / a / "helpers.py").write_text(USES_A.replace("return 1.0", "return 2.0"))
    compiled._package_digest.cache_clear()
    compiled._package_folder.cache_clear()
    after = {b: uses(b, frozenset({a})), c: uses(c, frozenset({a, b})), "own": compiled.cache_folder(b)}
    assert after[b] != before[b] and after[c] != before[c] and after["own"] == before["own"]
    assert after[b].parent == compiled.framework_folder() and after[b].name.startswith(f"{b}-")


CALL_B = textwrap.dedent("""
    import json, sys
    from relaysim import compiled
    from uses_b_run.decide import by_name

    print(json.dumps([by_name(1.0), compiled.kernel_folder(by_name).name]))
""")


@pytest.mark.slow
def test_a_kernel_sees_an_edit_to_another_packages_kernel_without_clearing_the_cache(tmp_path):
    """pkg_b's kernel inlines pkg_a's helper; after the helper is edited, a fresh process gets
    the new value from the same cache root (numba's own key, pkg_b's file, did not change)."""
    src = tmp_path / "src"
    a, _, _ = write_uses_packages(src, "run")
    env = {k: v for k, v in os.environ.items() if k != "XDG_CACHE_HOME"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "numba"), PYTHONPATH=str(src))

    def call() -> list:
        out = subprocess.run(
            [sys.executable, "-c", CALL_B], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300
        )
        assert out.returncode == 0, out.stderr[-2000:]
        return json.loads(out.stdout.strip().splitlines()[-1])

    value, folder = call()
    assert value == 2.0  # 1 + bias() = 1 + 1
    cached = list((tmp_path / "numba" / "relaysim").rglob(f"{folder}/*/decide.by_name-*.nbi"))
    assert cached, "the kernel was not cached"
    assert call() == [2.0, folder]  # served from the cache

    (src / a / "helpers.py").write_text(USES_A.replace("return 1.0", "return 5.0"))
    value, edited = call()
    assert value == 6.0 and edited != folder


def test_a_namespace_package_is_keyed_on_its_sources(tmp_path, monkeypatch):
    """A plugin package without __init__.py has no origin file; its folder is still keyed on
    (and moves with) its sources, rather than one never-refreshed `-unhashed` folder."""
    pkg = tmp_path / "keyed_namespace_pkg"
    pkg.mkdir()
    (pkg / "helpers.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = compiled.cache_folder("keyed_namespace_pkg.helpers")
    (pkg / "helpers.py").write_text("X = 2\n")
    compiled._package_digest.cache_clear()
    compiled._package_folder.cache_clear()
    after = compiled.cache_folder("keyed_namespace_pkg.helpers")
    assert before != after and not before.name.endswith("-unhashed")


def test_numba_and_simpy_are_capped_at_the_releases_tested():
    """The engine relies on private numba APIs (README: Dependencies): pyproject caps numba and
    simpy, and the suite runs with versions inside the caps (the CI gets the newest allowed)."""
    from packaging.requirements import Requirement

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    requirements = {r.name: r for r in map(Requirement, project["dependencies"])}
    for name in ("numba", "simpy"):
        spec = requirements[name].specifier
        assert any(s.operator == "<" for s in spec), f"{name} has no upper bound"
        assert any(s.operator == ">=" for s in spec), f"{name} has no lower bound"
        assert spec.contains(metadata.version(name)), (name, metadata.version(name), str(spec))
