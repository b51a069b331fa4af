"""Shared fixtures: a tiny scenario (as a dict, a file and a model) and a results folder."""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import settings

from relaysim.scenario import scenario_from_dict

# The first call of a numba kernel compiles it (or loads it from the cache): that is not what
# property tests time, so they have no deadline.
settings.register_profile("relaysim", deadline=None)
settings.load_profile("relaysim")


ROOT = Path(__file__).resolve().parents[1]

TINY = {
    "name": "tiny",
    "seed": 3,
    "strategy": "capf",
    "duration": {"control_periods": 2000},
    "relay": {"start_xy_m": [150000.0, 0.0]},
    "rates": "table2",
    "record": {"every_periods": 10, "chunk_rows": 64},
    "mission_uavs": [
        {
            "id": "m1",
            "altitude_m": 5000,
            "path": {
                "kind": "rectangle",
                "center_xy_m": [360000, 20000],
                "size_m": [40000, 30000],
                "speed_mps": 80,
                "clockwise": True,
            },
        },
        {
            "id": "m2",
            "altitude_m": 7000,
            "path": {"kind": "circle", "center_xy_m": [340000, -50000], "radius_m": 15000, "speed_mps": 90},
        },
    ],
}


@pytest.fixture
def tiny_dict() -> dict:
    return copy.deepcopy(TINY)


@pytest.fixture
def tiny(tiny_dict):
    return scenario_from_dict(tiny_dict)


@pytest.fixture
def tiny_file(tmp_path, tiny_dict) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_dict))
    return path


def relaysim_command() -> list[str]:
    """The installed console script (what a user runs), else ``python -m relaysim``."""
    exe = shutil.which(
        "relaysim", path=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", "")
    )
    return [exe] if exe else [sys.executable, "-m", "relaysim"]


def run_cli(*args: str, cwd: Path | None = None, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*relaysim_command(), *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=600
    )


def register_plugins(folder: Path, module: str, source: str, names: dict[str, str], monkeypatch) -> None:
    """Install ``module`` (``source``) in ``folder`` as a distribution whose entry points
    register ``names`` (strategy name -> attribute), for this process and its children: what
    `pip install` of a plugin does, without pip."""
    from relaysim import registry

    (folder / f"{module}.py").write_text(source)
    dist = folder / f"{module}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 0.1\n")
    lines = "\n".join(f"{name} = {module}:{attr}" for name, attr in names.items())
    (dist / "entry_points.txt").write_text(f"[relaysim.strategies]\n{lines}\n")
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join(filter(None, [str(folder), os.environ.get("PYTHONPATH")]))
    )
    registry.refresh()  # the caller refreshes again after undoing monkeypatch


def install_as_distribution(example: Path, package: str, group: str, target: Path) -> None:
    """Put the example package folder ``example`` (its import package ``package``) on ``target``
    with real .dist-info metadata and its ``group`` entry points, as pip would, read from its own
    pyproject.toml (so the docs' package is what is tested)."""
    import tomllib

    meta = tomllib.loads((example / "pyproject.toml").read_text())["project"]
    shutil.copytree(example / package, target / package)
    info = target / f"{package}-{meta['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {meta['name']}\nVersion: {meta['version']}\n"
    )
    eps = meta["entry-points"][group]
    (info / "entry_points.txt").write_text(f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()))
