"""The fused decision contracts, in one table, and the one function that calls a kernel from an
:class:`~relaysim.strategy.Observation`.

A strategy's decision kernel (``relaysim.strategy.FusedDecide``) honours one of three contracts,
told apart by how many positional arguments it takes (docs/plugins.md, "The fused contracts"):

* **packed** (9, the one to use)::

      kernel(time_s, relay_xy, heading, node_xy, links, own, params, info, command) -> (dx, dy)

  ``links`` is the per-link block, rows :class:`~relaysim.layout.LinkField` (``links[LinkField.csi]``
  ...), ``own`` the relay's own block, fields :class:`~relaysim.layout.OwnField`
  (``own[OwnField.throughput_bps]``, ``own[OwnField.soc]`` ...), ``command`` the speed, climb
  and target altitude (:class:`~relaysim.layout.CmdField`, nan: hold). Both layouts are
  append-only: a field added later goes after the existing ones, so a packed kernel compiled
  against fewer fields reads the same slots and keeps working; a new field reaches kernels
  without a new contract.
* **steer** (11, the first contract; kept unchanged): the observation's fields one by one,
  ``(time_s, relay_xy, heading, node_xy, csi, csi_time_s, rates_bps, throughput_bps,
  prev_throughput_bps, params, info)``.
* **controls** (13, kept unchanged): steer's eleven, then ``energy`` (the first six
  ``OwnField`` fields, ``relaysim.strategy.ENERGY_FIELDS``, exactly six) and ``command``.

Each contract's compiled signature and its *hold* kernel (keep the heading: what fills the run
state's slot of a contract the strategy does not use) are here, so the engine
(``relaysim.engine.decision``, ``period.run_stretch``), ``KernelStrategy`` and
``relaysim.testing`` tell the contracts apart through this table only.
"""

from __future__ import annotations

import inspect
import math
from typing import Any, NamedTuple

import numpy as np
from numba import types

from relaysim.compiled import kernel
from relaysim.layout import N_OWN, LinkField, OwnField

f8 = types.float64
_v, _m = f8[::1], f8[:, ::1]
_XY = types.UniTuple(f8, 2)

#: How many fields of ``OwnField`` a controls kernel's ``energy`` holds (always six).
N_ENERGY = 6
#: Rows of the per-link block a packed kernel and ``Observation.links`` hold.
N_LINK_FIELDS = LinkField.end()


@kernel
def hold_steer(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info):
    """The steer kernel of a state whose strategy decides from Python: keep the heading."""
    return heading[0], heading[1]


@kernel
def hold_controls(t_s, relay_xy, heading, node_xy, csi, csi_time, rates, psi, prev, params, info, energy,
                  command):  # fmt: skip
    """The controls kernel of a state whose strategy has none: keep the heading (never called)."""
    return heading[0], heading[1]


@kernel
def hold_packed(t_s, relay_xy, heading, node_xy, links, own, params, info, command):
    """The packed kernel of a state whose strategy has none: keep the heading (never called)."""
    return heading[0], heading[1]


class Contract(NamedTuple):
    """One fused decision contract."""

    name: str
    code: int  # stored in the run state (``st.contract``): which kernel slot is called
    args: tuple[str, ...]  # the kernel's positional arguments, in order
    signature: Any  # numba signature the kernel is compiled for
    hold: Any  # its hold kernel (keeps the heading)


_STEER_ARGS = (
    "time_s",
    "relay_xy",
    "heading",
    "node_xy",
    "csi",
    "csi_time_s",
    "rates_bps",
    "throughput_bps",
    "prev_throughput_bps",
    "params",
    "info",
)
STEER = Contract("steer", 0, _STEER_ARGS, _XY(f8, _v, _v, _m, _v, _v, _v, f8, f8, _v, _v), hold_steer)
CONTROLS = Contract(
    "controls",
    1,
    (*_STEER_ARGS, "energy", "command"),
    _XY(f8, _v, _v, _m, _v, _v, _v, f8, f8, _v, _v, _v, _v),
    hold_controls,
)
PACKED = Contract(
    "packed",
    2,
    ("time_s", "relay_xy", "heading", "node_xy", "links", "own", "params", "info", "command"),
    _XY(f8, _v, _v, _m, _m, _v, _v, _v, _v),
    hold_packed,
)
#: Every contract, by code (the order of the state's kernel slots).
CONTRACTS = (STEER, CONTROLS, PACKED)
_BY_ARITY = {len(c.args): c for c in CONTRACTS}


def positional_arity(fn) -> tuple[int, int] | None:
    """(positional parameters, all parameters) of a kernel's Python function, or None if it has
    no signature."""
    py = getattr(fn, "py_func", fn)
    try:
        params = list(inspect.signature(py).parameters.values())
    except (TypeError, ValueError):
        return None
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional), len(params)


def contract_of(fn) -> Contract | None:
    """The contract a decision kernel honours, by its positional arguments; None for none."""
    arity = positional_arity(fn)
    if arity is None or arity[0] != arity[1]:
        return None
    return _BY_ARITY.get(arity[0])


def describe() -> str:
    """The contracts in one line (for the error that refuses a kernel honouring none)."""
    steer, controls, packed = CONTRACTS
    return (
        f"the contract is {len(packed.args)} positional arguments ({', '.join(packed.args)}), "
        f"or the older {len(steer.args)} ({', '.join(steer.args)}) or {len(controls.args)} "
        f"(those and {', '.join(controls.args[len(steer.args) :])}), returning (dx, dy)"
    )


# Calling a kernel from an Observation -------------------------------------------------------


def _typed(a, ndim: int) -> bool:
    return type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == ndim and a.flags.c_contiguous


def _same(a: float, b: float) -> bool:
    return (a != a and b != b) or a == b


def _vector(a, size: int) -> np.ndarray:
    """``a`` (None, or shorter than ``size``) as a float64 vector of ``size``, nan beyond it."""
    out = np.full(size, math.nan)
    if a is not None:
        a = np.asarray(a, dtype=np.float64).ravel()[:size]
        out[: a.shape[0]] = a
    return out


def own_block(obs) -> np.ndarray:
    """A packed kernel's ``own`` from ``obs``: ``obs.energy`` if it is the whole block already
    (float64, C-contiguous, ``N_OWN`` long, its throughputs ``obs``'s), else a copy padded with
    nan whose throughputs are ``obs.throughput_bps`` and ``obs.prev_throughput_bps``."""
    e, psi, prev = obs.energy, float(obs.throughput_bps), float(obs.prev_throughput_bps)
    if (
        _typed(e, 1)
        and e.shape[0] == N_OWN
        and _same(e[OwnField.throughput_bps], psi)
        and _same(e[OwnField.prev_throughput_bps], prev)
    ):
        return e
    own = _vector(e, N_OWN)
    own[OwnField.throughput_bps], own[OwnField.prev_throughput_bps] = psi, prev
    return own


def links_block(obs) -> np.ndarray:
    """A packed kernel's ``links`` from ``obs``: ``obs.links`` if it is the block (float64,
    C-contiguous, ``N_LINK_FIELDS`` rows), else one built from ``obs.csi``, ``csi_time_s`` and
    ``rates_bps`` (nan in any further row)."""
    links = getattr(obs, "links", None)
    if _typed(links, 2) and links.shape[0] == N_LINK_FIELDS:
        return links
    n = np.shape(obs.csi)[0]
    out = np.full((N_LINK_FIELDS, n), math.nan)
    if links is not None:
        have = np.asarray(links, dtype=np.float64)[:N_LINK_FIELDS]
        out[: have.shape[0]] = have
    out[LinkField.csi], out[LinkField.csi_time_s] = obs.csi, obs.csi_time_s
    out[LinkField.rates_bps] = obs.rates_bps
    return out


#: The dimensions of :func:`kernel_arrays`' arrays, by contract code.
_NDIMS = ((1, 1, 2, 1, 1, 1), (1, 1, 2, 1, 1, 1, 1), (1, 1, 2, 2, 1))


def kernel_arrays(contract: Contract, obs) -> tuple[tuple, bool]:
    """(the array arguments ``contract`` takes from ``obs``, whether they are all ``obs``'s own
    arrays rather than copies). Steer: relay_xy, heading, node_xy, csi, csi_time_s, rates_bps;
    controls: those and energy (its first six fields); packed: relay_xy, heading, node_xy,
    links, own. Arrays that are not float64 and C-contiguous are copied."""
    xy, h, node = obs.relay_xy, obs.heading, obs.node_xy
    head = (xy, h, node)
    if contract is PACKED:
        arrays = (*head, links_block(obs), own_block(obs))
        own = arrays[4] is obs.energy and arrays[3] is getattr(obs, "links", None)
    else:
        arrays = (*head, obs.csi, obs.csi_time_s, obs.rates_bps)
        own = True
        if contract is CONTROLS:
            e = obs.energy
            if _typed(e, 1) and e.shape[0] >= N_ENERGY:
                energy = e[:N_ENERGY]
            else:
                energy, own = _vector(e, N_ENERGY), False
            arrays = (*arrays, energy)
    ndims = _NDIMS[contract.code]
    typed = tuple(
        a if _typed(a, d) else np.ascontiguousarray(a, dtype=np.float64)
        for a, d in zip(arrays, ndims, strict=True)
    )
    own = own and all(a is b for a, b in zip(typed, arrays, strict=True))
    return typed, own


def call_kernel(contract: Contract, fn, obs, params: np.ndarray, info: np.ndarray, command: np.ndarray,
                arrays: tuple | None = None) -> tuple[float, float]:  # fmt: skip
    """``fn``'s decision on ``obs`` as fused mode calls it under ``contract``: ``command`` set to
    nan (hold) first; ``arrays``: :func:`kernel_arrays`'s, if already made. The one place that
    calls a decision kernel from an Observation."""
    a = kernel_arrays(contract, obs)[0] if arrays is None else arrays
    t = obs.time_s
    if contract is STEER:
        return fn(t, *a, obs.throughput_bps, obs.prev_throughput_bps, params, info)
    for i in range(command.shape[0]):
        command[i] = math.nan
    if contract is CONTROLS:
        xy, h, node, csi, csi_time, rates, energy = a
        return fn(t, xy, h, node, csi, csi_time, rates, obs.throughput_bps, obs.prev_throughput_bps, params,
                  info, energy, command)  # fmt: skip
    xy, h, node, links, own = a
    return fn(t, xy, h, node, links, own, params, info, command)


def entry_point(contract: Contract, fn):
    """``fn``'s compiled entry point for ``contract``'s signature, if it has one (calling it
    skips numba's dispatch: about a microsecond a call)."""
    overload = getattr(fn, "overloads", {}).get(contract.signature.args)
    return None if overload is None else overload.entry_point
