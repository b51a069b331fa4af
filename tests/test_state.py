"""The run state's storage: compiled code borrows the arrays, the Python handle owns them."""

import gc
import sys

import numpy as np

from relaysim.engine.period import csi_phase
from relaysim.engine.state import set_recording
from relaysim.engine.world import World
from relaysim.layout import LinkRow, RelaySlot
from relaysim.strategy import Decision


def test_the_compiled_state_holds_no_reference_to_the_arrays_it_is_given(tiny):
    world = World(tiny)
    st = world.state
    trace, links, info = world.trace_buffers(1)[0], world.trace_buffers(1)[1], np.zeros(1)
    before = [sys.getrefcount(a) for a in (trace, links, info)]
    set_recording(st, trace, links, info)
    # One new reference each: the handle's owners. A state that held its own (numba's meminfo of
    # an unboxed array) would add a second.
    assert [sys.getrefcount(a) for a in (trace, links, info)] == [b + 1 for b in before]
    assert st.owners["trace_out"] is trace and st.owners["info"] is info
    # Set again: the handle lets the previous arrays go.
    set_recording(st, *world.trace_buffers(1), np.zeros(1))
    assert [sys.getrefcount(a) for a in (trace, links, info)] == before


def test_what_the_compiled_steps_write_lands_in_the_arrays_python_holds(tiny):
    # The borrowed views are the World's memory: the true distances the CSI phase computes are
    # in world.links, and they are the 3-D distances worked out here from the same positions.
    world = World(tiny)
    world.fill_block(0, 10)
    csi_phase(world.state, 0)
    nodes = world.block.node_xy[0]
    dx, dy = nodes[:, 0] - world.relay[RelaySlot.X], nodes[:, 1] - world.relay[RelaySlot.Y]
    expected = np.sqrt(dx * dx + dy * dy + (tiny.relay.altitude_m - world.node_alt) ** 2)
    np.testing.assert_allclose(world.links[LinkRow.D_TRUE], expected, rtol=1e-15)


class Keeper:
    """A Python strategy that keeps the observation arrays it is handed (no copies)."""

    name = "keeper"

    def __init__(self):
        self.kept = []
        self.seen = []

    def reset(self, ctx):
        pass

    def decide(self, obs):
        self.kept = [obs.relay_xy, obs.node_xy, obs.csi, obs.links]
        self.seen = [a.copy() for a in self.kept]
        return Decision(heading=(1.0, 0.0))


def test_observation_arrays_kept_by_a_strategy_stay_valid_after_the_run(tiny, tmp_path):
    from relaysim.engine.run import simulate_with

    keeper = Keeper()
    simulate_with(keeper, tiny.model_copy(update={"mode": "event"}), out_dir=tmp_path)
    gc.collect()
    junk = [np.full(64, 7.0) for _ in range(2000)]  # reuse of freed memory would show here
    for kept, seen in zip(keeper.kept, keeper.seen, strict=True):
        assert kept.base is not None or kept.flags.owndata  # numpy owns or references its memory
        np.testing.assert_array_equal(kept, seen)
    del junk
