"""Several relays: the topology of one period (who serves whom, each node's route to the ground)
and the end-to-end metrics over that graph (docs/model.md, "Several relays").

The graph of a period has the relays, the ground stations and the mission UAVs as vertices, and
as edges the links that carry something this period (rate > 0): every relay to relay link, and
each ground station's and each mission UAV's link to the relay that serves it. A node is served
by the relay whose link to it is strongest (the highest true CSI; the lowest relay index on a
tie), if any of its links carries something.

Each mission UAV's traffic takes one route: from its relay through relay-to-relay links to a
relay that serves a ground station, and down that station's link: the route whose weakest link
is strongest (the widest path; ties to the fewest hops, then the lowest relay index). Shared
links are split max-min fairly (progressive filling): every UAV's rate rises together, and a UAV
stops rising when a link on its route is full; the others go on. So each UAV gets the largest
rate it can without taking from one that has less. From those rates:

* ``flow``: their sum, the total carried between the ground and the mission UAVs;
* ``fair``: ``n`` times the least of them, the total when every UAV gets the same rate;
* ``available``: every mission UAV has a route with room (its rate is positive).

With one relay and one ground station this is the single relay's ``flow = min(C_0, sum C_i)``
and ``fair = n min(C_0 / n, min C_i)`` (:func:`relaysim.engine.kernels.end_to_end`, which a
one-relay run keeps).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from relaysim.compiled import kernel

#: A node with no serving relay.
UNSERVED = -1


class Scratch(NamedTuple):
    """Working arrays of :func:`network_rates` for K relays and N nodes, made once a run
    (:func:`scratch`): allocating them every period would cost more than the arithmetic."""

    width: np.ndarray  # (K,) the widest route's weakest link from each relay to the ground
    hops: np.ndarray  # (K,) int: its relay-to-relay hops
    toward: np.ndarray  # (K,) int: the next relay on it, or K + the ground station's index
    done: np.ndarray  # (K,) bool
    room: np.ndarray  # (K*K + K*N,) what each link has left
    users: np.ndarray  # (K*K + K*N,) int: the routes still rising through it
    full: np.ndarray  # (K*K + K*N,) bool
    route: np.ndarray  # (N, K+2) int: each UAV's links, -1 after the last
    active: np.ndarray  # (N,) bool: still rising


def scratch(k_relays: int, n: int) -> Scratch:
    """The :class:`Scratch` of a network of ``k_relays`` relays and ``n`` nodes."""
    links = k_relays * k_relays + k_relays * n
    i8, b1 = np.int64, np.bool_
    return Scratch(
        np.empty(k_relays), np.empty(k_relays, dtype=i8), np.empty(k_relays, dtype=i8),
        np.empty(k_relays, dtype=b1),
        np.empty(links), np.empty(links, dtype=i8), np.empty(links, dtype=b1),
        np.empty((n, k_relays + 2), dtype=i8), np.empty(n, dtype=b1),
    )  # fmt: skip


@kernel
def associate(csi: np.ndarray, rates: np.ndarray, serving: np.ndarray) -> None:
    """Into ``serving`` (N,): each node's relay, the one with the strongest link that carries
    something (``csi``, ``rates``: (K, N), relay by node), or :data:`UNSERVED`."""
    k_relays, n = csi.shape
    for i in range(n):
        best, at = -math.inf, UNSERVED
        for r in range(k_relays):
            if rates[r, i] > 0.0 and csi[r, i] > best:
                best, at = csi[r, i], r
        serving[i] = at


@kernel
def widest_to_ground(
    node_rates: np.ndarray,  # (K, N) relay to node
    relay_rates: np.ndarray,  # (K, K) relay to relay (symmetric)
    ground: np.ndarray,  # (N,) the node is a ground station
    serving: np.ndarray,  # (N,) associate's
    width: np.ndarray,  # out (K,): the widest route's weakest link from each relay to the ground
    hops: np.ndarray,  # out (K,): its relay-to-relay hops
    toward: np.ndarray,  # out (K,): the next relay on it, or the ground station's index (>= K)
    done: np.ndarray,  # scratch (K,)
) -> None:
    """The widest route from every relay to the ground (a Dijkstra on bottlenecks, from the
    ground up): width 0 where there is none."""
    k_relays, n = node_rates.shape
    for r in range(k_relays):
        width[r], hops[r], toward[r], done[r] = 0.0, 0, UNSERVED, False
    for g in range(n):  # the relays that serve a ground station: its link
        r = serving[g]
        if ground[g] and r != UNSERVED and node_rates[r, g] > width[r]:
            width[r], toward[r] = node_rates[r, g], k_relays + g
    for _ in range(k_relays):
        best = UNSERVED
        for r in range(k_relays):  # the widest relay not yet final (fewest hops, lowest index on ties)
            if (
                not done[r]
                and width[r] > 0.0
                and (
                    best == UNSERVED
                    or width[r] > width[best]
                    or (width[r] == width[best] and hops[r] < hops[best])
                )
            ):
                best = r
        if best == UNSERVED:
            break
        done[best] = True
        for r in range(k_relays):
            if done[r] or relay_rates[best, r] <= 0.0:
                continue
            w = min(width[best], relay_rates[best, r])
            if w > width[r] or (w == width[r] and hops[best] + 1 < hops[r]):
                width[r], hops[r], toward[r] = w, hops[best] + 1, best


@kernel
def network_rates(
    csi: np.ndarray,  # (K, N) true CSI, relay by node
    node_rates: np.ndarray,  # (K, N) rates carried, relay by node
    relay_rates: np.ndarray,  # (K, K) rates carried, relay to relay (symmetric; the diagonal unused)
    ground: np.ndarray,  # (N,) bool: the node is a ground station
    serving: np.ndarray,  # out (N,) int: each node's relay (associate)
    rates: np.ndarray,  # out (N,): each mission UAV's end-to-end rate (0 for a ground station)
    work: Scratch,  # scratch(K, N)
) -> tuple[float, float, bool]:
    """(flow, fair, available) of one period (see the module docstring); each UAV's rate in
    ``rates``."""
    associate(csi, node_rates, serving)
    return routed_rates(node_rates, relay_rates, ground, serving, rates, work)


@kernel
def routed_rates(
    node_rates: np.ndarray,
    relay_rates: np.ndarray,
    ground: np.ndarray,
    serving: np.ndarray,  # (N,) who serves whom, as associate filled it
    rates: np.ndarray,
    work: Scratch,
) -> tuple[float, float, bool]:
    """:func:`network_rates` once :func:`associate` has filled ``serving`` (for a caller that
    needs the serving relays first)."""
    k_relays, n = node_rates.shape
    width, hops, toward = work.width, work.hops, work.toward
    widest_to_ground(node_rates, relay_rates, ground, serving, width, hops, toward, work.done)
    # The links a route can use, numbered: relay-to-relay (a, b) with a < b as a * K + b, then
    # relay r's link to node i as K * K + r * N + i. Each UAV's route as a list of those.
    n_links = k_relays * k_relays + k_relays * n
    room, users, full, route, active = work.room, work.users, work.full, work.route, work.active
    for e in range(n_links):
        room[e], users[e] = 0.0, 0
    uavs = 0
    for i in range(n):
        rates[i] = 0.0
        active[i] = False
        for m in range(route.shape[1]):
            route[i, m] = -1
        if ground[i]:
            continue
        uavs += 1
        r = serving[i]
        if r == UNSERVED or width[r] <= 0.0:
            continue  # no route: rate 0
        m = 0
        e = k_relays * k_relays + r * n + i  # its own link
        route[i, m], room[e] = e, node_rates[r, i]
        m += 1
        while toward[r] < k_relays:  # up the relays
            nxt = toward[r]
            a, b = min(r, nxt), max(r, nxt)
            e = a * k_relays + b
            route[i, m], room[e] = e, relay_rates[a, b]
            m += 1
            r = nxt
        g = toward[r] - k_relays  # and down to the ground station
        e = k_relays * k_relays + r * n + g
        route[i, m], room[e] = e, node_rates[r, g]
        active[i] = True
    for i in range(n):
        if active[i]:
            for m in range(route.shape[1]):
                if route[i, m] >= 0:
                    users[route[i, m]] += 1
    # Progressive filling: raise every active UAV by the least share a used link has left.
    while True:
        step = math.inf
        for e in range(n_links):
            if users[e] > 0:
                step = min(step, room[e] / users[e])
        if step == math.inf:
            break
        for e in range(n_links):
            full[e] = False
            if users[e] > 0:
                full[e] = room[e] / users[e] == step
                room[e] = 0.0 if full[e] else max(0.0, room[e] - step * users[e])
        for i in range(n):
            if not active[i]:
                continue
            rates[i] += step
            stops = False
            for m in range(route.shape[1]):
                if route[i, m] >= 0 and full[route[i, m]]:
                    stops = True
            if stops:  # a link of its route is full: it rises no more
                active[i] = False
                for m in range(route.shape[1]):
                    if route[i, m] >= 0:
                        users[route[i, m]] -= 1
    flow, least, available = 0.0, math.inf, True
    for i in range(n):
        if ground[i]:
            continue
        flow += rates[i]
        least = min(least, rates[i])
        available = available and rates[i] > 0.0
    if uavs == 0:
        return 0.0, 0.0, True
    return flow, uavs * least, available
