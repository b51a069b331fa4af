"""Compiled code: the public ``kernel`` decorator and a numba cache that cannot go stale.

Per-period model functions are written once as plain Python over floats and small arrays and
decorated with :func:`kernel`, so event mode and the compiled loops run the same code. Compiled
code is cached on disk, so only the first run on a machine pays compilation.

numba keys each cached function on its own source file only. A kernel that calls (and, with
``inline="always"``, inlines) a kernel from another file would load stale machine code after
that other file changed. So every kernel's cache lives in a folder whose name is a hash of all
the sources it can depend on:

    <root>/relaysim-<version>-<hash of numba's version and every relaysim source>/
        relaysim/                      relaysim's own kernels
        <package>-<hash of the package's sources>/   a plugin's kernels, per top-level package

``<root>`` is ``$NUMBA_CACHE_DIR/relaysim`` when ``NUMBA_CACHE_DIR`` is set, else
``$XDG_CACHE_HOME/relaysim`` (``~/.cache/relaysim``). A change to relaysim starts a fresh
folder for everything; a change to any module of a plugin's top-level package starts a fresh
folder for that package. ``relaysim cache`` shows the folders, ``relaysim cache clear`` empties
the root. numba writes its cache files through unique temporary names and renames them into
place, so processes starting together on a cold cache do not race.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import sys
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numba

from relaysim import __version__

_PACKAGE_DIR = Path(__file__).resolve().parent


def cache_root() -> Path:
    """The folder holding every relaysim numba cache (see the module docstring)."""
    base = os.environ.get("NUMBA_CACHE_DIR")
    if base:
        return Path(base) / "relaysim"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "relaysim"


def _hash_sources(paths: list[Path], salt: str) -> str:
    digest = hashlib.sha256(salt.encode())
    for path in paths:
        digest.update(str(path.name).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _sources(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


_COMPILED = re.compile(rb"^@(kernel|step|structref\.register)\b", re.MULTILINE)
_IMPORTS = re.compile(rb"^(?:from|import)\s+relaysim((?:\.\w+)*)", re.MULTILINE)


def framework_sources() -> list[Path]:
    """The relaysim sources compiled code can depend on: this module, every module that defines
    compiled code, and every relaysim module those import at module level (transitively)."""
    texts = {p: p.read_bytes() for p in _sources(_PACKAGE_DIR)}
    todo = [p for p, text in texts.items() if _COMPILED.search(text)] + [Path(__file__).resolve()]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        for match in _IMPORTS.finditer(texts[path]):
            parts = match.group(1).decode().strip(".").split(".") if match.group(1) else []
            target = _PACKAGE_DIR.joinpath(*parts)
            for candidate in (target.with_suffix(".py"), target / "__init__.py"):
                if candidate in texts:
                    todo.append(candidate)
    return sorted(seen)


@cache
def framework_folder() -> Path:
    """The cache folder of this relaysim: its version, numba's and Python's, and the sources
    of :func:`framework_sources`."""
    salt = f"{__version__}|{numba.__version__}|{sys.version}"
    return cache_root() / f"relaysim-{__version__}-{_hash_sources(framework_sources(), salt)}"


@cache
def _package_folder(top: str) -> Path:
    if top == "relaysim":
        return framework_folder() / "relaysim"
    spec = importlib.util.find_spec(top)
    origin = Path(spec.origin) if spec is not None and spec.origin else None
    if origin is None or not origin.exists():
        return framework_folder() / f"{top}-unhashed"
    paths = _sources(origin.parent) if origin.name == "__init__.py" else [origin]
    return framework_folder() / f"{top}-{_hash_sources(paths, top)}"


def cache_folder(module: str) -> Path:
    """Where the kernels of ``module`` are cached: a folder keyed on the sources of its whole
    top-level package (and on relaysim's)."""
    return _package_folder(module.split(".")[0])


@contextmanager
def _numba_cache_dir(folder: Path):
    # numba reads config.CACHE_DIR when a cached function is decorated (its cache locator is
    # made then), so pointing it at the folder for the duration of the decoration is enough.
    before = numba.config.CACHE_DIR  # type: ignore[attr-defined]
    numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]
    try:
        yield
    finally:
        numba.config.CACHE_DIR = before  # type: ignore[attr-defined]


def kernel(fn: Callable[..., Any]) -> Any:
    """Compile ``fn`` for per-period use: nopython, no GIL, inlined into compiled callers, no
    fastmath (results must not depend on how the compiler reorders arithmetic), cached on disk
    in the folder of its package (see the module docstring).

    Decorate every compiled function a strategy's decision kernel reaches with it, so a change
    to any module of the plugin's package is seen. Define kernels at module level."""
    with _numba_cache_dir(cache_folder(fn.__module__)):
        return numba.njit(cache=True, nogil=True, inline="always")(fn)


def step(fn: Callable[..., Any]) -> Any:
    """Compile an engine step: like :func:`kernel` but not inlined (it is called from Python
    and from the compiled loops; inlining it would only grow them)."""
    with _numba_cache_dir(cache_folder(fn.__module__)):
        return numba.njit(cache=True, nogil=True)(fn)


def bind(dispatcher, *example_args):
    """The compiled entry point of ``dispatcher`` for the types of ``example_args``.

    Calling it skips numba's per-call type dispatch, which matters for the few compiled steps
    the engine calls from Python every control period. Only for calls whose argument types are
    fixed for a run: the entry point does not check them."""
    return dispatcher.compile(tuple(numba.typeof(a) for a in example_args))


@dataclass(frozen=True, slots=True)
class CacheEntry:
    """One folder under the cache root."""

    name: str
    current: bool  # the folder of the relaysim sources running now
    files: int
    bytes: int


def cache_entries() -> list[CacheEntry]:
    """Every folder under :func:`cache_root`, with its file count and size."""
    root = cache_root()
    if not root.is_dir():
        return []
    out = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        files = [p for p in folder.rglob("*") if p.is_file()]
        out.append(
            CacheEntry(
                folder.name,
                folder == framework_folder(),
                len(files),
                sum(p.stat().st_size for p in files),
            )
        )
    return out


def clear_cache() -> int:
    """Remove everything under :func:`cache_root`; returns the bytes freed."""
    freed = sum(e.bytes for e in cache_entries())
    root = cache_root()
    if root.is_dir():
        for child in root.iterdir():
            if child.is_dir():
                shutil.rmtree(child, ignore_errors=True)
            else:
                child.unlink(missing_ok=True)
    return freed
