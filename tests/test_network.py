"""Several relays: who serves whom, the widest routes to the ground, and the end-to-end metrics
over the graph (relaysim.network), against networks worked out by hand."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from relaysim.engine.kernels import end_to_end
from relaysim.layout import LINK_ROWS, LinkRow
from relaysim.network import UNSERVED, network_rates, scratch


def solve(csi, node_rates, relay_rates, ground):
    csi, node_rates = np.array(csi, float), np.array(node_rates, float)
    k, n = csi.shape
    relay = np.zeros((k, k)) if relay_rates is None else np.array(relay_rates, float)
    serving, rates = np.empty(n, dtype=np.int64), np.empty(n)
    work = scratch(k, n)
    for a in work:  # whatever the scratch held before must not matter
        a.fill(7)
    flow, fair, available = network_rates(
        csi, node_rates, relay, np.array(ground, bool), serving, rates, work
    )
    return flow, fair, available, serving.tolist(), rates.tolist()


def test_one_relay_shares_the_ground_hop_max_min_fairly():
    # GS hop 6, UAV hops 1, 4, 4: UAV 1 stops at 1; the others rise to (6 - 1) / 2 = 2.5 each.
    flow, fair, available, serving, rates = solve([[9, 1, 5, 5]], [[6, 1, 4, 4]], None, [1, 0, 0, 0])
    assert rates == [0.0, 1.0, 2.5, 2.5] and serving == [0, 0, 0, 0]
    assert flow == 6.0 and fair == 3.0 and available  # min(6, 1 + 4 + 4); 3 * min(6 / 3, 1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, 1.0, 2.0, 4.0, 6.0]), min_size=2, max_size=6))
def test_with_one_relay_it_is_the_single_relays_flow_and_fair(c):
    links = np.zeros((LINK_ROWS, len(c)))
    links[LinkRow.RATE_TRUE] = c
    want_flow, want_fair = end_to_end(links)
    flow, fair, available, _, _ = solve([[1.0] * len(c)], [c], None, [1] + [0] * (len(c) - 1))
    assert flow == pytest.approx(want_flow, abs=1e-12) and fair == pytest.approx(want_fair, abs=1e-12)
    assert available == (min(c) > 0)


# A chain: GS (node 0) -- relay 0 -- relay 1 -- UAVs 1 and 2. Each node is served by the relay it
# hears best: the GS by relay 0, the UAVs by relay 1.
CHAIN_CSI = [[9.0, 1.0, 1.0], [1.0, 9.0, 9.0]]


def chain(gs_hop, relay_hop, uav_hops):
    node_rates = [[gs_hop, 1.0, 1.0], [1.0, *uav_hops]]  # the weaker links carry something too
    return solve(CHAIN_CSI, node_rates, [[0, relay_hop], [relay_hop, 0]], [1, 0, 0])


def test_a_two_relay_chain_carries_its_min_cut():
    # GS hop 3 < relay hop 4 < the UAV hops' 2 + 2: the cut is the GS hop, split 1.5 / 1.5.
    flow, fair, available, serving, rates = chain(3.0, 4.0, (2.0, 2.0))
    assert serving == [0, 1, 1] and rates == [0.0, 1.5, 1.5] and flow == 3.0 and fair == 3.0 and available
    # GS hop 6: the UAV hops (2 + 2) and the relay hop (4) fill at once: 2 each.
    flow, fair, _, _, rates = chain(6.0, 4.0, (2.0, 2.0))
    assert rates == [0.0, 2.0, 2.0] and flow == 4.0
    # UAV 1's hop is 1: it stops there; UAV 2 rises to its own hop, 2 (the relay hop has 3 left).
    flow, fair, _, _, rates = chain(6.0, 4.0, (1.0, 2.0))
    assert rates == [0.0, 1.0, 2.0] and flow == 3.0 and fair == 2.0


def test_a_broken_chain_carries_nothing_and_is_not_available():
    flow, fair, available, serving, rates = chain(6.0, 0.0, (2.0, 2.0))
    assert rates == [0.0, 0.0, 0.0] and flow == 0.0 and fair == 0.0 and not available


def test_a_uav_no_relay_hears_is_unserved_and_the_network_not_available():
    csi = [[9.0, 5.0, 0.5]]
    flow, fair, available, serving, rates = solve(csi, [[6.0, 2.0, 0.0]], None, [1, 0, 0])
    assert serving == [0, 0, UNSERVED] and rates == [0.0, 2.0, 0.0]
    assert flow == 2.0 and fair == 0.0 and not available


def test_the_widest_route_to_either_ground_station_is_taken():
    # GS A (node 0) at relay 0, GS B (node 1) at relay 1, the UAV (node 2) at relay 1. Down to B
    # directly is 1 wide; over relay 0 to A it is min(4, 6) = 4: that route, and the UAV's hop
    # (6) leaves it 4.
    csi = [[9.0, 1.0, 1.0], [1.0, 9.0, 9.0]]
    node_rates = [[6.0, 0.0, 0.0], [0.0, 1.0, 6.0]]
    flow, fair, available, serving, rates = solve(csi, node_rates, [[0, 4], [4, 0]], [1, 1, 0])
    assert serving == [0, 1, 1] and rates == [0.0, 0.0, 4.0] and flow == 4.0 and available


def test_seven_relays_in_a_line_carry_the_weakest_hop():
    # Loon's chain: GS -- r0 -- r1 -- ... -- r6 -- UAV, hops of 6 but one of 2 in the middle.
    k = 7
    relay = np.zeros((k, k))
    hops = [6.0, 6.0, 2.0, 6.0, 6.0, 6.0]
    for a, w in enumerate(hops):
        relay[a, a + 1] = relay[a + 1, a] = w
    csi = np.full((k, 2), 0.1)
    csi[0, 0], csi[6, 1] = 9.0, 9.0
    node_rates = np.zeros((k, 2))
    node_rates[0, 0], node_rates[6, 1] = 6.0, 4.0
    flow, fair, available, serving, rates = solve(csi, node_rates, relay, [1, 0])
    assert serving == [0, 6] and rates == [0.0, 2.0] and flow == 2.0 and fair == 2.0 and available
    assert math.isfinite(flow)
