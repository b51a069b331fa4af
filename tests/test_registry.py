"""Strategy discovery: real and fake entry points, helpful errors, a real third-party package."""

import importlib.metadata as md
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from relaysim import registry
from relaysim.engine import simulate
from relaysim.errors import StrategyLoadError, StrategyNotFoundError
from relaysim.results import load_results
from relaysim.testing import check_strategy

from .conftest import ROOT, install_as_distribution, run_cli

EXAMPLE = ROOT / "examples" / "relaysim-weakest-link"


@pytest.fixture(autouse=True)
def fresh_registry():
    registry.refresh()
    yield
    registry.refresh()


def fake_entry_points(monkeypatch, *eps: md.EntryPoint):
    def entry_points(group=None):
        assert group == registry.GROUP
        return md.EntryPoints(eps)

    monkeypatch.setattr(registry, "entry_points", entry_points)


def test_builtins_are_found_through_entry_points():
    assert {"fixed", "capf", "capf-game"} <= set(registry.available())
    info = registry.info("capf")
    assert info.target == "relaysim_strategies.capf:Capf" and info.distribution == "relaysim"


def test_unknown_name_lists_the_installed_ones():
    with pytest.raises(
        StrategyNotFoundError, match=r"unknown strategy 'cpaf'; did you mean 'capf'\? installed: .*capf-game"
    ):
        registry.load("cpaf")


def test_import_failure_names_the_entry_point_and_the_cause(monkeypatch):
    fake_entry_points(monkeypatch, md.EntryPoint("broken", "no_such_module_xyz:Thing", registry.GROUP))
    with pytest.raises(
        StrategyLoadError,
        match=r"'broken' \(entry point no_such_module_xyz:Thing\) failed to load: ModuleNotFoundError",
    ):
        registry.load("broken")


def test_duplicate_names_warn_and_the_first_wins(monkeypatch):
    fake_entry_points(
        monkeypatch,
        md.EntryPoint("capf", "relaysim_strategies.capf:Capf", registry.GROUP),
        md.EntryPoint("capf", "other.mod:Capf", registry.GROUP),
    )
    with pytest.warns(RuntimeWarning, match="registered twice"):
        assert registry.available() == ["capf"]
    assert registry.load("capf").__name__ == "Capf"


def test_bad_parameters_are_a_load_error():
    with pytest.raises(StrategyLoadError, match="rejected its parameters"):
        registry.create("capf", {"no_such_param": 1})
    with pytest.raises(StrategyLoadError, match="radius_m must be a positive number"):
        registry.create("fixed", {"radius_m": -5})


def test_module_colon_class_names_work_without_registration():
    assert registry.load("relaysim_strategies.capf:Capf").name == "capf"
    with pytest.raises(StrategyLoadError, match="cannot load strategy 'nope.mod:X'"):
        registry.load("nope.mod:X")


def test_importing_relaysim_loads_no_strategy():
    code = (
        "import relaysim, sys; "
        "print(any(m.split('.')[0] in ('strategies', 'relaysim_strategies') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_third_party_package_through_a_real_entry_point(tmp_path, monkeypatch, tiny):
    install_as_distribution(EXAMPLE, "relaysim_weakest_link", "relaysim.strategies", tmp_path / "site")
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    registry.refresh()
    info = registry.info("weakest-link")
    assert (info.distribution, info.version) == ("relaysim-weakest-link", "0.2.0")
    cls = registry.load("weakest-link")
    check_strategy(cls, {"deadband_m": 500.0})
    tiny_sel = tiny.model_copy(
        update={"strategy": "weakest-link", "strategy_params": {"weakest-link": {"deadband_m": 500.0}}}
    )
    simulate(tiny_sel, out_dir=tmp_path / "out")
    assert load_results(tmp_path / "out").trace.strategy.unique().tolist() == ["weakest-link"]


@pytest.mark.slow
def test_pip_installed_plugin_is_listed_and_runs(tmp_path, tiny_file):
    """The whole plugin-author path: pip install the example package, then use the CLI."""
    site = tmp_path / "site"
    source = shutil.copytree(EXAMPLE, tmp_path / "src", ignore=shutil.ignore_patterns("build", "*.egg-info"))
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site), str(source)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    listed = run_cli("strategies", env=env)
    assert listed.returncode == 0 and "weakest-link" in listed.stdout and "0.2.0" in listed.stdout
    ran = run_cli(
        "run",
        str(tiny_file),
        "--strategy",
        "weakest-link",
        "--quiet",
        "--out",
        str(tmp_path / "out"),
        env=env,
    )
    assert ran.returncode == 0, ran.stderr
    assert (tmp_path / "out" / "trace" / "scenario=tiny" / "strategy=weakest-link").is_dir()


BUILTINS = {
    "fixed",
    "capf",
    "capf-game",
    "capf-solar",
    "policy",
    "pso",
    "tabu",
    "rusa",
    "ia",
    "static-best",
    "learn-static",
    "learn-track",
}

LOAD_ALL = """
import json, sys
from relaysim import registry
import relaysim, relaysim_strategies
try:
    import strategies
except ModuleNotFoundError:
    strategies = None
loaded = {n: sys.modules[registry.load(n).__module__].__file__ for n in registry.available()}
print(json.dumps([loaded, relaysim.__file__, relaysim_strategies.__file__, strategies is None]))
"""


@pytest.mark.slow
def test_the_wheel_installs_the_strategies_as_relaysim_strategies(tmp_path):
    """The built wheel has no top-level `strategies`: the folder is the package
    relaysim_strategies, every built-in entry point names it, and they all load from it."""
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(tmp_path / "w"), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = (tmp_path / "w").glob("relaysim-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        (eps,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
        entry_points = z.read(eps).decode()
    tops = {n.split("/")[0] for n in names}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"relaysim", "relaysim_strategies"}
    assert "relaysim_strategies/planning.py" in names and "relaysim_strategies/__init__.py" in names
    group = entry_points.partition("[relaysim.strategies]")[2]
    targets = dict(line.split(" = ") for line in group.splitlines() if " = " in line)
    assert set(targets) == BUILTINS
    for target in targets.values():
        module = target.split(":")[0]
        assert module.startswith("relaysim_strategies.") and module.replace(".", "/") + ".py" in names

    # Installed alone (no .pth files, so not the editable checkout), every built-in loads from it.
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site), str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), sysconfig.get_paths()["purelib"]])}
    out = subprocess.run(
        [sys.executable, "-S", "-c", LOAD_ALL],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    loaded, relaysim_file, strategies_file, no_strategies = json.loads(out.stdout.strip().splitlines()[-1])
    assert no_strategies  # no top-level `strategies` anywhere on the path
    assert set(loaded) == BUILTINS
    for path in [*loaded.values(), relaysim_file, strategies_file]:
        assert Path(path).is_relative_to(site), path
