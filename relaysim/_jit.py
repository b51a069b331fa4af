"""The one place relaysim configures numba.

Per-period model functions are written once as plain Python over floats and small arrays and
decorated with :data:`kernel`, so event mode and any compiled loop run the same code. Compiled
code is cached on disk (``cache=True``), so only the first run on a machine pays compilation.

numba keys each cached function on its own source file only, so a kernel that calls a kernel
from another file could load stale machine code after that other file changed. relaysim
therefore keeps its cache in a folder named by a hash of all its kernel sources (unless
``NUMBA_CACHE_DIR`` is set): any change to any of them starts a fresh cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_ROOT = Path(__file__).resolve().parent


def _source_hash() -> str:
    """Hash of numba's version and every relaysim source file that defines kernels."""
    digest = hashlib.sha256(numba.__version__.encode())
    for folder in (_ROOT, _ROOT.parent / "strategies"):
        for path in sorted(folder.rglob("*.py")):
            source = path.read_bytes()
            if b"@kernel" in source or b"njit" in source:
                digest.update(path.name.encode() + source)
    return digest.hexdigest()[:16]


if not os.environ.get("NUMBA_CACHE_DIR"):
    _base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    numba.config.CACHE_DIR = str(  # type: ignore[attr-defined]
        _base / "relaysim" / f"numba-{_source_hash()}"
    )

#: Decorator for per-period model functions: nopython, cached on disk, no fastmath (results must
#: not depend on how the compiler reorders arithmetic).
kernel = numba.njit(cache=True, nogil=True, inline="always")


def bind(dispatcher, *example_args):
    """The compiled entry point of ``dispatcher`` for the types of ``example_args``.

    Calling it skips numba's per-call type dispatch (about half a microsecond a call here),
    which matters for the few kernels the engine calls every control period. Only for calls
    whose argument types are fixed for a run: the entry point does not check them.
    """
    return dispatcher.compile(tuple(numba.typeof(a) for a in example_args))
