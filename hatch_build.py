"""Build hook: editable installs import the repository's ``strategies/`` as ``relaysim_strategies``.

A wheel installs ``strategies/`` under the name ``relaysim_strategies`` (the ``sources`` rewrite in
pyproject.toml), so relaysim puts no top-level ``strategies`` package into anyone's environment.
hatchling's editable installs cannot rename a package (they only put folders on ``sys.path``), so
for them this hook adds two files to the editable wheel: a module with an import finder that
answers for ``relaysim_strategies`` (and nothing else) with the repository's folder, and a ``.pth``
file that imports it at start-up. Submodules are then found through the package's ``__path__``,
so edits to ``strategies/`` are seen without reinstalling, as for ``relaysim/``.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

PACKAGE = "relaysim_strategies"
MODULE = "_relaysim_strategies_editable"

FINDER = '''"""relaysim's editable install: the package {package} is the folder {folder}."""

import importlib.util
import os
import sys

FOLDER = {folder!r}


class StrategiesFinder:
    """Finds {package} (only) in FOLDER; its submodules are found through its __path__."""

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname != {package!r} or not os.path.isfile(os.path.join(FOLDER, "__init__.py")):
            return None
        return importlib.util.spec_from_file_location(
            fullname, os.path.join(FOLDER, "__init__.py"), submodule_search_locations=[FOLDER]
        )


if not any(getattr(f, "__name__", "") == "StrategiesFinder" for f in sys.meta_path):
    sys.meta_path.append(StrategiesFinder)
'''


class EditableStrategies(BuildHookInterface):
    """Adds the finder module and its ``.pth`` to editable wheels; standard wheels are untouched."""

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if version != "editable":
            return
        self._tmp = Path(tempfile.mkdtemp(prefix="relaysim-editable-"))
        folder = str(Path(self.root).resolve() / "strategies")
        (self._tmp / f"{MODULE}.py").write_text(FINDER.format(package=PACKAGE, folder=folder))
        (self._tmp / f"{MODULE}.pth").write_text(f"import {MODULE}\n")
        build_data["force_include_editable"].update(
            {
                str(self._tmp / f"{MODULE}.py"): f"{MODULE}.py",
                str(self._tmp / f"{MODULE}.pth"): f"{MODULE}.pth",
            }
        )

    def finalize(self, version: str, build_data: dict[str, Any], artifact_path: str) -> None:
        tmp = getattr(self, "_tmp", None)
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
