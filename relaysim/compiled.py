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
        <package>-<hash>/              a plugin's kernels: the hash of its top-level package's
                                       sources and of the sources of every other package whose
                                       kernels they use

``<root>`` is ``$NUMBA_CACHE_DIR/relaysim`` when ``NUMBA_CACHE_DIR`` is set, else
``$XDG_CACHE_HOME/relaysim`` (``~/.cache/relaysim``). A change to relaysim starts a fresh
folder for everything; a change to any module of a plugin's top-level package starts a fresh
folder for that package and for every package whose kernels use its kernels.

Which other packages' kernels a kernel uses is recorded when it is decorated, from what its
module has bound by then: every relaysim kernel among the module's globals (and its closure),
and every module of a package that has relaysim kernels, each with what it uses in turn. So a
kernel must be able to see the other packages' kernels it calls when it is defined: import them
at the top of its module, as usual. numba's own key (the kernel's file) covers the rest. See
docs/design.md for why this, and not a scan of the import statements.

``relaysim cache`` shows the folders, ``relaysim cache clear`` empties the root. numba writes
its cache files through unique temporary names and renames them into place, so processes
starting together on a cold cache do not race.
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
from types import ModuleType
from typing import Any

import numba
from numba.core.dispatcher import Dispatcher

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
def _package_digest(top: str) -> str | None:
    """The hash of every source of the top-level package (or module) ``top``; None when it has
    no source files to hash."""
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.submodule_search_locations:  # a package (a namespace package may have several)
        paths = [p for folder in spec.submodule_search_locations for p in _sources(Path(folder))]
    elif spec.origin and Path(spec.origin).is_file():
        paths = [Path(spec.origin)]
    else:
        return None
    return _hash_sources(paths, top) if paths else None


@cache
def _package_folder(top: str, uses: frozenset[str] = frozenset()) -> Path:
    """The folder of the kernels of package ``top`` that use the kernels of the packages
    ``uses`` (other than ``top`` and relaysim)."""
    if top == "relaysim":
        return framework_folder() / "relaysim"
    own = _package_digest(top)
    if own is None:
        return framework_folder() / f"{top}-unhashed"
    if not uses:
        return framework_folder() / f"{top}-{own}"
    digest = hashlib.sha256(own.encode())
    for name in sorted(uses):
        digest.update(f"\0{name}\0{_package_digest(name) or 'unhashed'}".encode())
    return framework_folder() / f"{top}-{digest.hexdigest()[:16]}"


def cache_folder(module: str) -> Path:
    """Where the kernels of ``module`` that use no other package's kernels are cached: a folder
    keyed on the sources of its whole top-level package (and on relaysim's)."""
    return _package_folder(_top(module))


def _top(module: str) -> str:
    return module.partition(".")[0]


#: The other packages whose kernels each top-level package's kernels use (recorded so far), for
#: every package that has relaysim kernels.
_PACKAGE_USES: dict[str, set[str]] = {}

#: The attribute recording, on each dispatcher :func:`kernel` and :func:`step` make, the other
#: packages whose kernels it uses, and the attribute with its cache folder.
_USES = "_relaysim_uses"
_FOLDER = "_relaysim_cache_folder"


def _kernel_uses(fn: Callable[..., Any]) -> frozenset[str]:
    """The other packages (not ``fn``'s own, not relaysim) whose kernels ``fn`` can call, as far
    as its module has bound them now: relaysim kernels among its globals and closure, and modules
    of packages that have relaysim kernels, each with the packages those use in turn."""
    own = _top(fn.__module__)
    cells = [c.cell_contents for c in (getattr(fn, "__closure__", None) or ()) if _has_contents(c)]
    found: set[str] = set()
    for value in [*list(getattr(fn, "__globals__", {}).values()), *cells]:
        if isinstance(value, ModuleType):
            package = _top(value.__name__)
            if package in _PACKAGE_USES:
                found |= {package, *_PACKAGE_USES[package]}
        elif isinstance(value, Dispatcher) and _USES in value.__dict__:
            found |= {_top(value.py_func.__module__), *value.__dict__[_USES]}
    return frozenset(found - {own, "relaysim"})


def _has_contents(cell) -> bool:
    try:
        cell.cell_contents  # noqa: B018 - an empty cell raises
    except ValueError:
        return False
    return True


def _compile(fn: Callable[..., Any], **options: Any) -> Any:
    """``fn`` compiled with numba's disk cache in the folder of its package and of the packages
    whose kernels it uses; what it uses is recorded on the dispatcher for its callers."""
    top, uses = _top(fn.__module__), _kernel_uses(fn)
    folder = _package_folder(top, uses)
    with _numba_cache_dir(folder):
        dispatcher = numba.njit(cache=True, nogil=True, **options)(fn)
    dispatcher.__dict__[_USES] = uses
    dispatcher.__dict__[_FOLDER] = folder
    _PACKAGE_USES.setdefault(top, set()).update(uses)
    return dispatcher


def kernel_folder(dispatcher: Any) -> Path | None:
    """The cache folder :func:`kernel` or :func:`step` chose for ``dispatcher``; None for a
    function they did not compile."""
    return getattr(dispatcher, "__dict__", {}).get(_FOLDER) if isinstance(dispatcher, Dispatcher) else None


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
    to any module of the plugin's package is seen. Define kernels at module level, after the
    imports of the other packages' kernels they call (so that their sources key the cache too)."""
    return _compile(fn, inline="always")


def step(fn: Callable[..., Any]) -> Any:
    """Compile an engine step: like :func:`kernel` but not inlined (it is called from Python
    and from the compiled loops; inlining it would only grow them)."""
    return _compile(fn)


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
