"""The engine's positional layouts are declared once, by name (relaysim.layout): the public ones
keep their published names and offsets (append-only), every offset is derived from the
declarations, and the engine, the recorder and the built-in kernels index by name, not digit."""

from __future__ import annotations

import io
import re
import tokenize
from enum import auto
from pathlib import Path

import numpy as np
import pytest

from relaysim import columns, energy, layout, strategy
from relaysim.layout import (
    LINK_RECORD,
    LINK_ROWS,
    N_OWN,
    VEH_CMD,
    VEH_SLOTS,
    ActField,
    ChannelParam,
    CmdField,
    EnergyConst,
    Layout,
    LinkColumn,
    LinkField,
    LinkRow,
    ObsEnergy,
    ObsHeading,
    ObsPart,
    ObsPosition,
    OwnField,
    RateRow,
    TraceBase,
    TraceEnergy,
    VehSlot,
)

ROOT = Path(__file__).resolve().parents[1]

#: The published names of each public layout, in order, as of their first release. A layout may
#: grow at its end; these never move.
FROZEN = {
    OwnField: ("altitude_m", "speed_mps", "soc", "solar_w", "electrical_w", "sun_elevation_deg"),
    CmdField: ("speed_mps", "climb_mps", "target_altitude_m"),
    LinkField: ("csi", "csi_time_s", "rates_bps"),
    TraceBase: (
        "tick", "time_s", "relay_x_m", "relay_y_m", "heading_deg", "throughput_bps",
        "planned_throughput_bps", "sum_csi", "flow_bps", "fair_bps",
    ),
    TraceEnergy: (
        "altitude_m", "speed_mps", "climb_mps", "bank_deg", "speed_cmd_mps", "climb_cmd_mps", "soc",
        "solar_w", "electrical_w", "sun_elevation_deg",
    ),
    LinkColumn: ("csi", "csi_reported", "rate_bps", "distance_m", "csi_age_s", "node_x_m", "node_y_m"),
    # A trained policy depends on these whole (its observation and action sizes are checked,
    # their order cannot be): nothing may be appended either (test below).
    ObsPart: ("csi_db", "position", "rate", "age", "heading", "energy"),
    ObsPosition: ("dx", "dy"),
    ObsHeading: ("heading_cos", "heading_sin"),
    ObsEnergy: ("altitude", "speed", "soc", "solar", "electrical", "sun_sin_elevation"),
    ActField: ("turn", "speed", "climb"),
}  # fmt: skip
#: Public layouts frozen whole, not append-only.
WHOLE = (ObsPart, ObsPosition, ObsHeading, ObsEnergy, ActField)


@pytest.mark.parametrize("public", list(FROZEN), ids=lambda c: c.__name__)
def test_public_layouts_start_with_their_published_names(public):
    frozen = FROZEN[public]
    assert public.names()[: len(frozen)] == frozen
    assert [int(public[name]) for name in frozen] == list(range(len(frozen)))


@pytest.mark.parametrize("whole", WHOLE, ids=lambda c: c.__name__)
def test_the_agents_layouts_are_frozen_whole(whole):
    assert whole.names() == FROZEN[whole]


def test_private_world_parameters_are_named_in_their_packed_order():
    from relaysim.channel import ChannelModel
    from relaysim.rates import RateTable

    ch = ChannelModel(7.84, 1000.0, 2.5, 3e5, 0.0, np.zeros(2))
    p = ch.params
    assert p.shape == (len(ChannelParam),)  # the paper's law: no table after the slots
    assert (p[ChannelParam.SNR_REF], p[ChannelParam.D_REF], p[ChannelParam.ALPHA], p[ChannelParam.RANGE]) == (
        7.84, 1000.0, 2.5, 3e5
    )  # fmt: skip
    assert (p[ChannelParam.MODEL], p[ChannelParam.SPHERE], p[ChannelParam.HORIZON_CUT]) == (0.0, 0.0, 1.0)
    t = RateTable.from_values((1.8, 3.6), (1.0, 2.0, 4.0)).table
    assert t.shape == (len(RateRow), 3) == (2, 3)
    assert list(t[RateRow.LOWER]) == [0.0, 1.8, 3.6] and list(t[RateRow.RATE]) == [1.0, 2.0, 4.0]


def test_published_aliases_are_the_layouts():
    assert FROZEN[OwnField] == strategy.ENERGY_FIELDS
    aliases = (strategy.ALTITUDE, strategy.SPEED, strategy.SOC, strategy.SOLAR_W, strategy.ELECTRICAL_W,
               strategy.SUN_ELEVATION)  # fmt: skip
    assert aliases == tuple(OwnField[name] for name in FROZEN[OwnField])
    assert TraceBase.names() == columns.TRACE_BASE
    assert TraceEnergy.names() == columns.TRACE_ENERGY
    assert LinkColumn.names() == columns.LINK_COLUMNS
    assert layout.trace_columns(False) == TraceBase.names()
    assert layout.trace_columns(True) == TraceBase.names() + TraceEnergy.names()
    # energy.KA and friends are EnergyConst's members under the same names, in order.
    for member in EnergyConst:
        assert getattr(energy, member.name) is member
    assert energy.N_CONSTANTS == len(EnergyConst) == 24


def _layouts():
    found = vars(layout).values()
    return [v for v in found if isinstance(v, type) and issubclass(v, Layout) and v is not Layout]


@pytest.mark.parametrize("lay", _layouts(), ids=lambda c: c.__name__)
def test_offsets_are_contiguous_from_the_first(lay):
    values = [int(m) for m in lay]
    assert values == list(range(values[0], values[0] + len(values)))
    assert lay.end() == values[-1] + 1
    assert len(lay.__members__) == len(values)  # no member is an alias of another


def test_blocks_follow_one_another_without_overlap():
    # veh: what a strategy sees, then the engine's slots, then the commands.
    assert int(min(VehSlot)) == OwnField.end() == N_OWN
    assert VehSlot.end() == VEH_CMD
    assert VEH_CMD + len(CmdField) == VEH_SLOTS
    slots = sorted([int(m) for m in OwnField] + [int(m) for m in VehSlot] + [VEH_CMD + c for c in CmdField])
    assert slots == list(range(VEH_SLOTS))
    # links: the rows a strategy sees first (so they can be one view), then the engine's own.
    assert int(min(LinkRow)) == LinkField.end()
    rows = sorted([int(m) for m in LinkField] + [int(m) for m in LinkRow])
    assert rows == list(range(LINK_ROWS))
    assert len(LINK_RECORD) + 2 == len(LinkColumn)  # then the node position
    assert set(LINK_RECORD) <= set(rows)


def test_a_layout_numbers_from_zero_and_a_following_block_starts_where_it_ends():
    class A(Layout):
        a = auto()
        b = auto()
        c = auto()

    class B(Layout):
        d = A.end()
        e = auto()

    assert [int(m) for m in A] == [0, 1, 2] and A.end() == 3
    assert [int(m) for m in B] == [3, 4] and B.end() == 5
    assert A.names() == ("a", "b", "c")

    class A2(Layout):  # appending a name keeps every earlier offset and moves what follows
        a = auto()
        b = auto()
        c = auto()
        x = auto()

    assert [int(A2[n]) for n in A.names()] == [0, 1, 2] and A2.end() == 4


def test_the_trace_row_holds_what_its_columns_say(tiny_dict, tmp_path):
    """Each trace column holds its own quantity, worked out apart from the engine: the tick (an
    integer) and its time, the start position, the distance flown between recorded periods (a
    5 km orbit is nearly straight over ten periods), and the per-link sums of the link table."""
    from relaysim.engine import simulate
    from relaysim.results import load_results
    from relaysim.scenario import scenario_from_dict

    d = dict(tiny_dict)
    d["duration"] = {**d["duration"], "control_periods": 40}
    d["strategy"] = "fixed"
    s = scenario_from_dict(d)
    simulate(s, out_dir=tmp_path)
    res = load_results(tmp_path)
    trace = res.trace.sort_values("tick").reset_index(drop=True)
    assert trace["tick"].dtype == np.int64
    k = trace["tick"].to_numpy()
    assert list(k) == [0, 10, 20, 30]
    dt, v = s.control_period_s, s.relay.speed_mps
    assert np.allclose(trace["time_s"], k * dt, rtol=0, atol=1e-12)
    first = trace.iloc[0]
    assert (first.relay_x_m, first.relay_y_m) == tuple(map(float, s.relay.start_xy_m))
    step = np.hypot(np.diff(trace["relay_x_m"]), np.diff(trace["relay_y_m"]))
    assert np.allclose(step, 10 * v * dt, rtol=1e-3)
    assert ((trace["heading_deg"] >= -180) & (trace["heading_deg"] <= 180)).all()
    links = res.links
    for _, row in trace.iterrows():
        at = links[links["tick"] == row.tick]
        assert len(at) == len(s.node_ids)
        assert row.sum_csi == pytest.approx(at["csi"].sum(), rel=1e-12)
        assert row.throughput_bps == pytest.approx(at["rate_bps"].sum(), rel=1e-12)
        assert (at["csi_age_s"] >= 0).all() or at["csi_age_s"].isna().any()
        assert (at["distance_m"] > 0).all()


# The lint ----------------------------------------------------------------------------------

#: Files that must index layouts by name.
LINTED = sorted((ROOT / "relaysim" / "engine").glob("*.py")) + [
    ROOT / "relaysim" / "agent.py",
    ROOT / "relaysim" / "channel.py",
    ROOT / "relaysim" / "rates.py",
    ROOT / "relaysim" / "recorder.py",
    ROOT / "strategies" / "fixed.py",
    ROOT / "strategies" / "capf.py",
    ROOT / "strategies" / "capf_game.py",
    ROOT / "strategies" / "capf_solar.py",
]
#: Legitimately numeric: the two components of a 2-vector (``z``: the fading's diffuse part,
#: re and im), the axes of a shape, the first item of a queue.
TWO_VECTORS = {"heading", "relay_xy", "obs_xy", "obs_heading", "h", "xy", "center", "shape", "due", "z"}
#: Calls whose result is taken apart by position (not a layout of ours; ``predict``: the
#: channel's (CSI, distance) pair).
CALLS = ("split(", "partition(", "positions(", "predict(")

_OFFSET = re.compile(r"\[\s*[A-Za-z_][\w.]*\s*\+\s*\d+\s*\]")  # row[at + 7]
_DIGIT = re.compile(r"(\w+)\[\s*(\d+)\s*\]")  # veh[3]
_CALL_DIGIT = re.compile(r"\)\[\s*(\d+)\s*\]")  # stretch_result(st)[0]
_COLUMN = re.compile(r"\[\s*:\s*,\s*\d+\s*\]")  # trace_rows[:, 0]
_ROW = re.compile(r"\w\[\s*\d+\s*,")  # table[0, m]
_SCALED = re.compile(r"\[[^\]:]*?(?<![\w.])\d+\s*\*")  # out[5 * n + 1], out[n + 2 * i]


BLANKED = {tokenize.STRING, tokenize.COMMENT, getattr(tokenize, "FSTRING_MIDDLE", tokenize.STRING)}


def _code(source: str) -> list[str]:
    """The source's lines with strings and comments blanked (docstrings may show indices)."""
    lines = source.splitlines()
    out = [list(line) for line in lines]
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in BLANKED:
            (r0, c0), (r1, c1) = tok.start, tok.end
            for r in range(r0, r1 + 1):
                row = out[r - 1]
                a = c0 if r == r0 else 0
                b = c1 if r == r1 else len(row)
                row[a:b] = " " * (b - a)
    return ["".join(r) for r in out]


def hand_written_indices(source: str) -> list[str]:
    """Lines of ``source`` that index with a hand-written number (see the allow-lists above)."""
    bad = []
    for n, line in enumerate(_code(source), 1):
        hits = any(p.search(line) for p in (_OFFSET, _COLUMN, _ROW, _SCALED))
        for m in _DIGIT.finditer(line):
            if not (m.group(2) in ("0", "1") and m.group(1) in TWO_VECTORS):
                hits = True
        for m in _CALL_DIGIT.finditer(line):
            head = line[: m.start() + 1]
            if not (m.group(1) in ("0", "1") and any(c in head for c in CALLS)):
                hits = True
        if hits:
            bad.append(f"{n}: {line.strip()}")
    return bad


def test_the_lint_catches_hand_written_indices():
    flagged = (
        "row[at + 7] = 1.0\nx = veh[3]\nrows = stretch_result(st)[0]\ninfo[n + 2] = b\nt = rows[:, 1]\n"
        "r = table[1, m]\nout[5 * n] = c\nout[n + 2 * i + 1] = y\nsnr, d = params[0], params[1]\n"
    )
    assert len(hand_written_indices(flagged)) == 9
    fine = (
        "row[at + TraceEnergy.soc] = veh[OwnField.soc]\nn = csi.shape[0]\nhx = heading[0]\n"
        "a = '''veh[3]'''  # row[at + 7]\nname = s.split('.')[0]\nv = relay[RelaySlot.X : RelaySlot.Y + 1]\n"
        "r = table[RateRow.RATE, m]\nx = node_xy[i, 0]\nout[p + N_POSITION * i] = x\n"
        "y = rows[k2 * 3]\nw = out[1.5 * x]\n"
    )
    assert hand_written_indices(fine) == []


@pytest.mark.parametrize("path", LINTED, ids=lambda p: p.name)
def test_no_hand_written_index_outside_the_layouts(path):
    assert hand_written_indices(path.read_text()) == []
