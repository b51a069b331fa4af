"""The one place relaysim configures numba.

Per-period model functions are written once as plain Python over floats and small arrays and
decorated with :data:`kernel`, so event mode and any compiled loop run the same code. Compiled
code is cached on disk (``cache=True``), so only the first run on a machine pays compilation.
"""

from __future__ import annotations

import numba

#: Decorator for per-period model functions: nopython, cached on disk, no fastmath (results must
#: not depend on how the compiler reorders arithmetic).
kernel = numba.njit(cache=True, nogil=True)


def bind(dispatcher, *example_args):
    """The compiled entry point of ``dispatcher`` for the types of ``example_args``.

    Calling it skips numba's per-call type dispatch (about half a microsecond a call here),
    which matters for the few kernels the engine calls every control period. Only for calls
    whose argument types are fixed for a run: the entry point does not check them.
    """
    return dispatcher.compile(tuple(numba.typeof(a) for a in example_args))
