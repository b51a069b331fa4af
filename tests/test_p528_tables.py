"""relaysim.p528_tables: ITU-R P.528 losses from the p528 package, fast tables, their
interpolation and their cache (skipped without the [p528] extra)."""

import sys

import numpy as np
import pytest

p528 = pytest.importorskip("p528")

from relaysim import p528_tables as pt  # noqa: E402
from relaysim.errors import ScenarioError  # noqa: E402

# NTIA's reference values: the "Example Values" table of NTIA's README, github.com/NTIA/p528,
# README.md at commit 74870ab0c9051f3db41c15055a6ef9395644cfc5 (2024-02-01):
# d__km, h_1__meter, h_2__meter, f__mhz, T_pol (0 horizontal, 1 vertical), time (%), A__db.
NTIA_EXAMPLES = [
    (15.0, 10.0, 1_000.0, 500.0, "horizontal", 50.0, 110.0),
    (100.0, 100.0, 15_000.0, 3_600.0, "horizontal", 90.0, 151.6),
    (1_500.0, 15.0, 10_000.0, 5_700.0, "horizontal", 10.0, 293.4),
    (30.0, 8.0, 20_000.0, 22_000.0, "vertical", 50.0, 151.1),
]


def direct(d, h_1, h_2, f, p, pol=1):
    """The package itself, called as its README says (no relaysim code in between)."""
    return p528.p528(d, h_1, h_2, f, pol, p).A__db


@pytest.mark.parametrize("d, h_1, h_2, f, pol, p, expected", NTIA_EXAMPLES)
def test_ntia_reference_values_through_the_wrapper(d, h_1, h_2, f, pol, p, expected):
    # NTIA's README gives one decimal: within 0.1 dB (the package is within 0.05 of each).
    assert pt.basic_loss_db(d, h_1, h_2, f, p, pol) == pytest.approx(expected, abs=0.1)


@pytest.mark.parametrize("d, h_1, h_2, f, pol, p, expected", NTIA_EXAMPLES)
def test_ntia_reference_values_through_a_small_table_and_interpolate(d, h_1, h_2, f, pol, p, expected):
    # A table around the example (built and refined as every table is) on the default
    # percentages next to the example's; the example's distance falls inside an interval.
    k = int(np.searchsorted(pt.DEFAULT_P, p))
    percentages = pt.DEFAULT_P[k - 1 : k + 2]
    table = pt.build_table(f, [(h_1, h_2)], d_km=[d - 1.3, d + 2.9], p=percentages, polarization=pol)
    assert d not in table.d_km
    assert table.interpolate(0, d, p) == pytest.approx(expected, abs=0.1)


def test_the_fast_table_is_the_package_to_the_last_bit():
    pairs = [(1.5, 20_000.0), (5_000.0, 20_000.0)]  # radio horizons 571 and 860 km
    d_km = [3.0, 250.0, 560.0, 575.0, 862.0, 1_150.0]
    p = [1.0, 9.999, 50.0, 97.0]
    before = pt._MEMO.trace_calls
    table = pt.loss_table(2_400.0, pairs, d_km, p, workers=1)
    traced = pt._MEMO.trace_calls - before
    # The package's own pieces, restored after the build, and the memo emptied.
    assert sys.modules["p676.ray_trace"].ray_trace.__module__ == "p676.ray_trace"
    assert sys.modules["p528.los"].ray_trace.__module__ == "p676.ray_trace"
    assert not pt._MEMO.traces and not pt._MEMO.layers
    points = [(0, 0, 0), (0, 2, 1), (0, 3, 3), (0, 4, 2), (0, 5, 1)]  # (pair, distance, percentage)
    points += [(1, 1, 3), (1, 3, 0), (1, 4, 1), (1, 5, 2)]
    modes = set()
    for i, j, k in points:
        result = p528.p528(d_km[j], *pairs[i], 2_400.0, 1, p[k])
        assert table[i, j, k] == result.A__db
        modes.add(result.propagation_mode)
    assert modes == {p528.PROP_MODE__LOS, p528.PROP_MODE__DIFFRACTION, p528.PROP_MODE__SCATTERING}
    # Each distance's traces are reused for all its percentages: a direct call traces at least
    # 3 times (two terminals and the path), so 2 x 6 x 4 calls would trace at least 144 times.
    assert traced <= 2 * 3 + 2 * len(d_km) * 2


def test_a_table_on_a_process_pool_is_the_table_in_this_process():
    pairs, d_km, p = [(3_000.0, 20_000.0)], [0.0, 100.0, 900.0], [5.0, 50.0]
    seen = []
    pooled = pt.loss_table(2_400.0, pairs, d_km, p, workers=2, progress=lambda *a: seen.append(a))
    assert np.array_equal(pooled, pt.loss_table(2_400.0, pairs, d_km, p, workers=1))
    assert seen[-1] == (3, 3)


def test_distance_zero_is_the_limit_from_above():
    # The package's d = 0 is a special case (elevation exactly 90 deg); a table holds the loss at
    # 1 m, flat to the loss at 50 m within 0.01 dB (the vertical path barely changes).
    table = pt.loss_table(2_400.0, [(9_000.0, 15_000.0)], [0.0, 10.0], [1.0, 99.0])
    for k, p in enumerate([1.0, 99.0]):
        assert table[0, 0, k] == direct(pt.D_ZERO_KM, 9_000.0, 15_000.0, 2_400.0, p)
        assert table[0, 0, k] == pytest.approx(direct(0.05, 9_000.0, 15_000.0, 2_400.0, p), abs=0.01)


def test_the_horizon_is_where_the_package_switches_modes():
    h = pt.horizon_km(2_400.0, 3_000.0, 20_000.0)
    below = p528.p528(h - pt.HORIZON_BELOW_KM, 3_000.0, 20_000.0, 2_400.0, 1, 50.0)
    above = p528.p528(h + pt.HORIZON_ABOVE_KM, 3_000.0, 20_000.0, 2_400.0, 1, 50.0)
    assert below.propagation_mode == p528.PROP_MODE__LOS
    assert above.propagation_mode == p528.PROP_MODE__DIFFRACTION
    assert above.A__db - below.A__db > 1.0  # the jump the table's two nodes keep to 1.2 m
    # Where the package fails (the last metre before the horizon) the loss just beyond it.
    assert pt.basic_loss_db(h - 0.0005, 3_000.0, 20_000.0, 2_400.0, 50.0) == above.A__db


def test_interpolation_is_within_a_tenth_of_a_db_of_the_package():
    # The hardest stretch: 24 km before to 16 km beyond a horizon (the jump, kinks of 4 dB/km
    # in the last 3 km before it), and the first 20 km (the curvature of the free-space loss).
    rng = np.random.default_rng(19)
    pairs = [(8_000.0, 20_000.0)]
    h = pt.horizon_km(2_400.0, *pairs[0])
    for start, stop, n in ((h - 24.0, h + 16.0, 16), (0.0, 20.0, 6)):
        table = pt.build_table(2_400.0, pairs, d_km=np.arange(start, stop + 1e-9, 4.0))
        assert {h - pt.HORIZON_BELOW_KM, h + pt.HORIZON_ABOVE_KM} <= set(table.d_km) or start == 0.0
        for d, p in zip(rng.uniform(start, stop, n), rng.uniform(1.0, 99.0, n), strict=True):
            assert table.interpolate(0, d, p) == pytest.approx(direct(d, *pairs[0], 2_400.0, p), abs=0.1)


def test_interpolate_by_hand():
    table = np.array([[[0.0, 10.0], [2.0, 30.0], [4.0, 50.0]]])  # one pair, d 0, 1, 3; p 10, 20
    d_grid, p_grid = [0.0, 1.0, 3.0], [10.0, 20.0]
    # d = 0.5, p = 15: a = 0 + 0.5 * 2 = 1, b = 10 + 0.5 * 20 = 20, 1 + 0.5 * 19 = 10.5.
    assert pt.interpolate(table, d_grid, p_grid, 0, 0.5, 15.0) == 10.5
    # d = 2, p = 10: halfway from 2 to 4 = 3; the grid's ends are nodes.
    assert pt.interpolate(table, d_grid, p_grid, 0, 2.0, 10.0) == 3.0
    assert pt.interpolate(table, d_grid, p_grid, 0, 3.0, 20.0) == 50.0
    out = pt.interpolate(table, d_grid, p_grid, 0, np.array([0.0, 1.0]), 20.0)
    assert out.tolist() == [10.0, 30.0]
    for bad in ((3.5, 15.0), (1.0, 25.0), (float("nan"), 15.0)):
        with pytest.raises(ScenarioError, match="outside the table"):
            pt.interpolate(table, d_grid, p_grid, 0, *bad)
    with pytest.raises(ScenarioError, match="pair must be an index"):
        pt.interpolate(table, d_grid, p_grid, 1, 0.5, 15.0)


@pytest.mark.parametrize(
    "args, message",
    [
        ((100.0, 1_000.0, 25_000.0, 2_400.0, 50.0), "up to 20 km: h_2_m = 25000 m is above"),
        ((100.0, 21_000.0, 22_000.0, 2_400.0, 50.0), "up to 20 km: h_1_m = 21000 m is above"),
        ((100.0, 0.0, 20_000.0, 2_400.0, 50.0), "from 1.5 m: h_1_m = 0 m is below"),
        ((100.0, 5_000.0, 1_000.0, 2_400.0, 50.0), "lower terminal first"),
        ((0.0, 1_000.0, 1_000.0, 2_400.0, 50.0), "same height"),
        ((100.0, 1_000.0, 20_000.0, 50.0, 50.0), "100 MHz to 30 GHz"),
        ((100.0, 1_000.0, 20_000.0, 2_400.0, 99.5), "from 1 to 99"),
        ((-1.0, 1_000.0, 20_000.0, 2_400.0, 50.0), "must not be negative"),
        ((float("nan"), 1_000.0, 20_000.0, 2_400.0, 50.0), "finite"),
        (("far", 1_000.0, 20_000.0, 2_400.0, 50.0), "must be a number"),
    ],
)
def test_inputs_outside_p528_are_refused_in_one_line(args, message):
    # The package itself returns 0 dB for most of these (its p528() drops the error code).
    with pytest.raises(ScenarioError, match=message) as refused:
        pt.basic_loss_db(*args)
    assert "\n" not in str(refused.value)
    with pytest.raises(ScenarioError, match="polarization must be"):
        pt.basic_loss_db(100.0, 1_000.0, 20_000.0, 2_400.0, 50.0, "circular")


def test_the_packages_silent_zero_and_its_exceptions_become_one_line(monkeypatch):
    monkeypatch.setattr(p528, "p528", lambda *args: p528.Result())  # a zeroed result: mode NOT_SET
    with pytest.raises(ScenarioError, match="refused .* no propagation mode and 0 dB"):
        pt.basic_loss_db(100.0, 1_000.0, 20_000.0, 2_400.0, 50.0)

    def fails(*args):
        raise ValueError("math domain error")

    monkeypatch.setattr(p528, "p528", fails)
    with pytest.raises(ScenarioError, match="p528 package failed at d = 100 km.*math domain error"):
        pt.basic_loss_db(100.0, 1_000.0, 20_000.0, 2_400.0, 50.0)


def test_the_cache_is_reused_and_listed(monkeypatch, tmp_path):
    from click.testing import CliRunner

    from relaysim.cli import cli

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    calls = []
    package_p528 = p528.p528
    monkeypatch.setattr(p528, "p528", lambda *a: calls.append(a) or package_p528(*a))
    args = (2_400.0, [(1.5, 20_000.0)], [0.0, 4.0, 8.0], [10.0, 50.0])
    first = pt.cached_loss_table(*args)
    assert calls and first.path == pt.table_file(*args)
    assert first.path.parent == tmp_path / "cache" / "relaysim" / "p528" == pt.cache_folder()
    n = len(calls)
    second = pt.cached_loss_table(*args)
    assert len(calls) == n  # read, not recomputed
    assert np.array_equal(second.loss_db, first.loss_db) and np.array_equal(second.d_km, first.d_km)
    assert second.path == first.path
    assert [f.name for f in first.path.parent.iterdir()] == [first.path.name]  # no temporary left
    # Another input is another file; a damaged file is rebuilt.
    other = pt.table_file(2_400.0, [(1.5, 20_000.0)], [0.0, 4.0, 8.0], [10.0, 90.0])
    assert other != first.path
    first.path.write_bytes(b"not a table")
    third = pt.cached_loss_table(*args)
    assert len(calls) > n and np.array_equal(third.loss_db, first.loss_db)
    listed = CliRunner().invoke(cli, ["cache"], terminal_width=250)
    assert listed.exit_code == 0, listed.output
    assert first.path.name in listed.output and "1.5-20000" in listed.output and "2400" in listed.output


def test_table_arguments_are_checked():
    for kwargs, message in (
        ({"d_km": [0.0, 8.0, 4.0]}, "strictly ascending"),
        ({"p": [50.0, 120.0]}, "from 1 to 99"),
        ({"pairs": [(1.5, 20_000.0, 3.0)]}, r"\(h_1_m, h_2_m\) pairs"),
        ({"pairs": [(1.5, 20_000.0), (1.5, 20_000.0)]}, "listed twice"),
        ({"workers": 0}, "workers must be a positive integer"),
    ):
        call = {"f_mhz": 2_400.0, "pairs": [(1.5, 20_000.0)], "d_km": [0.0, 4.0], "p": [50.0], **kwargs}
        with pytest.raises(ScenarioError, match=message):
            pt.loss_table(**call)
