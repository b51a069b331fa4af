"""``channel.model: p528`` (relaysim/channel_p528.py) through relaysim's own path: the table
packed into the channel's parameters and looked up by the compiled kernel the engine and the
planners use. NTIA's reference values come out within 0.1 dB; random points agree with direct
calls of the package within 0.1 dB; a run is identical in both modes; heights above 20 km are
refused unless clamped."""

import math

import numpy as np
import pytest

p528 = pytest.importorskip("p528")

from relaysim import p528_tables as pt  # noqa: E402
from relaysim.channel import ChannelModel, table_snr_db  # noqa: E402
from relaysim.channel_models import Table, build_channel  # noqa: E402
from relaysim.channel_p528 import P528  # noqa: E402
from relaysim.engine.run import simulate  # noqa: E402
from relaysim.errors import ScenarioError  # noqa: E402
from relaysim.loading import find_scenario, load_scenario  # noqa: E402
from relaysim.results import load_results  # noqa: E402

# NTIA's "Example Values" (github.com/NTIA/p528 README, commit 74870ab): d km, h_1 m, h_2 m,
# f MHz, polarization, p %, basic transmission loss dB.
#: A coarser start for P.528's grid than the default 4 km (the refinement still puts nodes beside
#: every horizon and wherever the loss bends, to 0.05 dB): a quarter of the build time.
GRID = {"grid_km": 16.0}
P528_SETS = ["channel.model=p528", "channel.range_m=null", "channel.model_params={grid_km: 16}"]

NTIA_EXAMPLES = [
    (15.0, 10.0, 1_000.0, 500.0, "horizontal", 50.0, 110.0),
    (100.0, 100.0, 15_000.0, 3_600.0, "horizontal", 90.0, 151.6),
    (1_500.0, 15.0, 10_000.0, 5_700.0, "horizontal", 10.0, 293.4),
    (30.0, 8.0, 20_000.0, 22_000.0, "vertical", 50.0, 151.1),
]


def packed(table: pt.LossTable) -> np.ndarray:
    """The channel parameters of a table as relaysim packs them, with K = 0 dB (SNR = -loss)."""
    t = Table(table.d_km * 1000.0, table.p, -table.loss_db)
    return ChannelModel(1.0, 1.0, 2.0, math.inf, 20_000.0, np.zeros(len(table.pairs)), True, t, False).params


def looked_up(chan, table: pt.LossTable, pair: int, d_km: float, p: float) -> float:
    """The loss the compiled kernel gives at ``d_km`` and ``p`` for ``pair``."""
    t = Table(table.d_km * 1000.0, table.p, -table.loss_db)
    snr_db, _ = table_snr_db(d_km * 1000.0, float(t.position_of(np.array([p]))[0]), pair, chan)
    return -snr_db


@pytest.mark.parametrize("d, h_1, h_2, f, pol, p, expected", NTIA_EXAMPLES)
def test_ntias_reference_values_through_the_compiled_lookup(d, h_1, h_2, f, pol, p, expected):
    grid = np.unique(np.r_[0.0, np.linspace(0.5 * d, 1.5 * d, 5)])
    table = pt.build_table(f, [(h_1, h_2)], grid, [max(1.0, p - 5.0), p, min(99.0, p + 5.0)], pol)
    assert looked_up(packed(table), table, 0, d, p) == pytest.approx(expected, abs=0.1)


@pytest.fixture(scope="module")
def s2_table():
    """P.528's table for paper-s2's links as the runs below build it (GRID: the same cache entry,
    so built once on a machine)."""
    model = P528(**GRID)
    pairs = [model.pair(h, 20_000.0) for h in (0.0, 5_000.0, 8_000.0, 3_000.0)]
    grid = np.arange(0.0, pt.DEFAULT_D_KM[-1] + 1e-9, GRID["grid_km"])
    return pt.cached_loss_table(2_400.0, pairs, grid, model.percentages)


def test_random_points_agree_with_direct_calls(s2_table):
    chan = packed(s2_table)
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(40):  # 200 once by hand for the note: see docs/p528.md
        pair = int(rng.integers(0, len(s2_table.pairs)))
        h_1, h_2 = s2_table.pairs[pair]
        d = float(rng.uniform(0.5, 900.0))
        if abs(d - s2_table.horizon_km[pair]) < 0.01:  # P.528's own jump: no value between
            continue
        p = float(rng.uniform(1.0, 99.0))
        direct = pt.basic_loss_db(d, h_1, h_2, 2_400.0, p)
        worst = max(worst, abs(looked_up(chan, s2_table, pair, d, p) - direct))
    assert worst < 0.1


def test_beside_the_horizon_the_jump_is_kept(s2_table):
    chan = packed(s2_table)
    for pair, h in enumerate(s2_table.horizon_km):
        h_1, h_2 = s2_table.pairs[pair]
        for d in (h - 0.05, h + 0.05):
            assert looked_up(chan, s2_table, pair, d, 50.0) == pytest.approx(
                pt.basic_loss_db(d, h_1, h_2, 2_400.0, 50.0), abs=0.1
            )


def test_the_bundled_p528_scenario_runs_identically_in_both_modes(tmp_path):
    traces = {}
    for mode in ("event", "fused"):
        s = load_scenario(find_scenario("paper-s2-p528"), [
            "channel.model_params={grid_km: 16}", f"mode={mode}", f"name=p528-{mode}",
            "duration.control_periods=6000", "record.every_periods=10",
        ])  # fmt: skip
        simulate(s, strategy="capf", out_dir=tmp_path)
        links = load_results(tmp_path, tables=("links",)).links
        traces[mode] = links[links.scenario == f"p528-{mode}"].reset_index(drop=True)
    for col in ("csi", "csi_reported", "rate_bps", "distance_m"):
        np.testing.assert_array_equal(traces["event"][col].to_numpy(), traces["fused"][col].to_numpy())
    assert traces["fused"].rate_bps.sum() > 0


def test_the_planners_prediction_is_the_engines_law_at_the_median():
    s = load_scenario(find_scenario("paper-s2"), P528_SETS)
    channel = build_channel(s)
    assert channel.sphere and not channel.horizon_cut
    # The ground station 250 km from the relay: SNR = K - L(250 km, 1.5 m, 20 km, 2.4 GHz, 50 %).
    h, _ = channel.predict(np.array([250_000.0, 0.0]), np.array([[0.0, 0.0], [0, 0], [0, 0], [0, 0]]))
    from relaysim.channel_models import link_constant_db

    expected = link_constant_db(s) - pt.basic_loss_db(250.0, 1.5, 20_000.0, 2_400.0, 50.0)
    assert 10 * math.log10(h[0]) == pytest.approx(expected, abs=0.1)


def test_heights_above_20_km_are_refused_unless_clamped():
    with pytest.raises(ScenarioError, match="up to 20 km .* 21000 m.*clamp_heights: true"):
        P528().heights(5_000.0, 21_000.0)
    assert P528(clamp_heights=True).heights(5_000.0, 21_000.0) == (5_000.0, 20_000.0)
    assert P528().heights(0.0, 20_000.0) == (1.5, 20_000.0)  # P.528's lowest antenna
    with pytest.raises(ScenarioError, match="channel model 'p528': polarization"):
        build_channel(load_scenario(find_scenario("paper-s2"), [
            "channel.model=p528", "channel.model_params={polarization: circular}"]))  # fmt: skip
