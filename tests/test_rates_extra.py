"""Rates beyond the paper's tables: DVB-S2's MODCODs, Shannon's staircase, and mode_of's search.

Hand values: DVB-S2's spectral efficiencies from the code parameters of ETSI EN 302 307-1
(K_bch of Table 5a, the 80-bit BBHEADER, the 90-symbol PLHEADER), its thresholds as Table 13
prints them; Shannon's rate and the staircase's bound worked out in docs/model.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from relaysim.errors import ScenarioError
from relaysim.rates import (
    COUNT_ALL_UP_TO,
    DVBS2_MODCODS,
    RateTable,
    dvbs2_table,
    mode_of,
    shannon_table,
)
from relaysim.scenario import find_scenario, load_scenario

from .test_fused import assert_identical, both_modes

S2 = find_scenario("paper-s2")

# DVB-S2 -------------------------------------------------------------------------------------

#: EN 302 307-1 Table 5a (normal FECFRAME, n_ldpc = 64 800): the BCH code's information bits.
K_BCH = {"1/4": 16008, "1/3": 21408, "2/5": 25728, "1/2": 32208, "3/5": 38688, "2/3": 43040,
         "3/4": 48408, "4/5": 51648, "5/6": 53840, "8/9": 57472, "9/10": 58192}  # fmt: skip
BITS = {"QPSK": 2, "8PSK": 3, "16APSK": 4, "32APSK": 5}


def test_dvbs2_has_table_13s_28_modcods():
    names = [n for n, _, _ in DVBS2_MODCODS]
    assert len(names) == len(set(names)) == 28
    per = {m: sum(n.split()[0] == m for n in names) for m in BITS}
    assert per == {"QPSK": 11, "8PSK": 6, "16APSK": 6, "32APSK": 5}


@pytest.mark.parametrize(("name", "efficiency", "esn0_db"), DVBS2_MODCODS)
def test_dvbs2_efficiency_is_the_frames_information_bits_per_symbol(name, efficiency, esn0_db):
    # (K_bch - BBHEADER) / (data symbols + PLHEADER), no pilots; Table 13 prints six decimals.
    modulation, rate = name.split()
    symbols = 64800 / BITS[modulation] + 90
    assert efficiency == pytest.approx((K_BCH[rate] - 80) / symbols, abs=5e-7)


@pytest.mark.parametrize(("name", "efficiency", "esn0_db"), DVBS2_MODCODS)
def test_dvbs2_thresholds_lie_a_little_above_shannons_limit(name, efficiency, esn0_db):
    # A real code needs more Es/N0 than capacity does for its efficiency (2^eta - 1), but not
    # much more: DVB-S2's LDPC codes are 1-4 dB from it (QPSK 1/2: 1.00 dB vs -0.07 dB).
    gap_db = esn0_db - 10 * math.log10(2**efficiency - 1)
    assert 0.5 < gap_db < 4.0


def test_dvbs2_thresholds_by_hand():
    # EN 302 307-1 Table 13, ideal Es/N0 (dB) for QEF at normal FECFRAME.
    table = {n: (eff, e) for n, eff, e in DVBS2_MODCODS}
    assert table["QPSK 1/4"] == (0.490243, -2.35)
    assert table["QPSK 1/2"] == (0.988858, 1.00)
    assert table["8PSK 3/5"] == (1.779991, 5.50)
    assert table["16APSK 2/3"] == (2.637201, 8.97)
    assert table["32APSK 9/10"] == (4.453027, 16.05)
    for modulation in BITS:  # a higher code rate needs more Es/N0
        row = [e for n, _, e in DVBS2_MODCODS if n.split()[0] == modulation]
        assert row == sorted(row)


def _rates(overrides):
    return load_scenario(S2, overrides).rate_table


def db(x):
    return 10.0 ** (x / 10.0)


def test_dvbs2_rate_at_an_snr_for_a_symbol_rate():
    # 2 MBd over the default 1 MHz noise bandwidth: Es/N0 = SNR - 3.01 dB. At SNR 7 dB, Es/N0 =
    # 3.99 dB: QPSK 2/3 (3.10 dB) works, QPSK 3/4 (4.03 dB) not: 2e6 x 1.322253 bit/s.
    t = _rates(["rates={dvbs2: {symbol_rate_baud: 2.0e6}}"])
    assert t.rate(db(7.0)) == pytest.approx(2e6 * 1.322253, rel=1e-12)
    # 1 dB margin: 3.99 dB meets only thresholds up to 2.99 dB: QPSK 3/5 (2.23 dB).
    t = _rates(["rates={dvbs2: {symbol_rate_baud: 2.0e6, margin_db: 1.0}}"])
    assert t.rate(db(7.0)) == pytest.approx(2e6 * 1.188304, rel=1e-12)


def test_dvbs2_default_symbol_rate_is_the_noise_bandwidth_so_esn0_is_the_snr():
    t = _rates(["rates={dvbs2: {}}"])
    assert t.rate(db(-2.35)) == pytest.approx(1e6 * 0.490243)  # the threshold itself (inclusive)
    assert t.rate(db(-2.36)) == 0.0  # below QPSK 1/4: an outage
    assert t.rate(0.0) == 0.0 and t.rate(np.nan) == 0.0
    assert t.rate(db(16.05)) == pytest.approx(1e6 * 4.453027)  # 32APSK 9/10, and above
    assert t.rate(1e9) == pytest.approx(1e6 * 4.453027)
    # A link budget over 2 MHz: the default symbol rate follows it (2 MBd, Es/N0 = SNR)...
    lb = ["channel.link_budget={bandwidth_hz: 2.0e6}"]
    t = load_scenario(S2, [*lb, "rates={dvbs2: {}}"]).rate_table
    assert t.rate(db(1.0)) == pytest.approx(2e6 * 0.988858)
    # ...and 1 MBd over a 2 MHz SNR has Es/N0 = SNR + 3.01 dB: SNR -2 dB is Es/N0 1.01 dB, QPSK 1/2.
    t = load_scenario(S2, [*lb, "rates={dvbs2: {symbol_rate_baud: 1.0e6}}"]).rate_table
    assert t.rate(db(-2.0)) == pytest.approx(1e6 * 0.988858)


def test_dvbs2_picks_the_fastest_modcod_whose_threshold_is_met():
    t = dvbs2_table(1.0)
    # 6.3 dB meets QPSK 8/9 (6.20 dB, 1.766451) but 8PSK 3/5 (5.50 dB, 1.779991) is faster.
    assert t.rate(db(6.3)) == 1.779991
    # QPSK 8/9, 8PSK 5/6, 8/9, 9/10, 16APSK 8/9, 9/10 are each beaten by a MODCOD with a lower
    # threshold: 28 - 6 = 22 thresholds, and the rates ascend strictly.
    assert t.thresholds.size == 22 and np.all(np.diff(t.rates_bps) > 0)
    assert t.rates_bps[0] == 0.0
    # Only QPSK and 8PSK: at 9 dB, 8PSK 3/4 (7.91 dB) instead of 16APSK 2/3 (8.97 dB).
    assert t.rate(db(9.0)) == 2.637201
    assert dvbs2_table(1.0, modcods="qpsk-8psk").rate(db(9.0)) == 2.228124
    # A list of MODCODs: exactly those.
    t = _rates(['rates={dvbs2: {modcods: ["QPSK 1/2", "8PSK 2/3"]}}'])
    got = t.rate([db(0.99), db(1.0), db(6.61), db(6.62), db(30)]) / 1e6
    assert got.tolist() == pytest.approx([0.0, 0.988858, 0.988858, 1.980636, 1.980636], rel=1e-12)


# Shannon ------------------------------------------------------------------------------------


def shannon(h, bandwidth, gap_db):
    return bandwidth * np.log2(1.0 + h / db(gap_db))


def test_shannon_staircase_by_hand():
    t = _rates(["rates={shannon: {}}"])  # 1 MHz, no gap, 0.05 dB from -10 to 40 dB
    assert t.thresholds.size == 1001
    assert t.thresholds[0] == pytest.approx(0.1) and t.thresholds[-1] == pytest.approx(1e4)
    # paper-s2 at 150 km: h = 7.84 (100/150)^2 = 3.4844 = 5.4213 dB, in the band from 5.40 dB:
    # 1e6 log2(1 + 10^0.54) = 2.159425 Mbit/s (the continuous rate is 2.164929 Mbit/s).
    h = 7.84 * (100 / 150) ** 2
    assert t.rate(h) == pytest.approx(1e6 * math.log2(1 + 10**0.54), rel=1e-12)
    assert t.rate(h) == pytest.approx(2.159425e6, abs=1)
    assert t.rate(0.0999) == 0.0  # below the floor
    assert t.rate(1e6) == pytest.approx(1e6 * math.log2(1 + 1e4))  # above the ceiling: held


@pytest.mark.parametrize(
    ("params", "bandwidth", "gap_db", "step_db", "noise_hz"),
    [
        ("{}", 1e6, 0.0, 0.05, 1e6),
        ("{bandwidth_hz: 5.0e6, gap_db: 3.0, step_db: 0.2}", 5e6, 3.0, 0.2, 1e6),
        ("{gap_db: 1.5, step_db: 0.01, floor_db: 0, ceiling_db: 30}", 1e6, 1.5, 0.01, 1e6),
    ],
)
def test_shannon_staircase_is_below_the_curve_and_within_its_bound(params, bandwidth, gap_db, step_db,
                                                                   noise_hz):  # fmt: skip
    s = load_scenario(S2, [f"rates={{shannon: {params}}}"])
    t, sh = s.rate_table, s.rates.shannon
    rng = np.random.default_rng(19)
    snr_db = rng.uniform(sh.floor_db, sh.ceiling_db, 20_000)
    h = db(snr_db) * bandwidth / noise_hz  # the channel's SNR over noise_hz
    exact = shannon(db(snr_db), bandwidth, gap_db)
    got = t.rate(h)
    assert np.all(got <= exact)
    # Within a band [s, s r), r = 10^(step/10): short by B log2((1 + r x)/(1 + x)) < B log2 r,
    # and by a fraction < 1 - 1/r (log2(1 + x) is concave and 0 at 0).
    bound = bandwidth * step_db / (10 * math.log10(2))
    assert np.all(exact - got < bound)
    assert np.all(got > exact * 10 ** (-step_db / 10))
    # The bound is tight: at high SNR the shortfall approaches it.
    high = snr_db > sh.ceiling_db - 5
    assert np.max((exact - got)[high]) > 0.95 * bound


def test_shannon_bandwidth_other_than_the_noise_bandwidth():
    # The link budget's 1 MHz SNR h is h / 4 over 4 MHz: at h = 10 (10 dB over 1 MHz) the SNR is
    # 3.98 dB over 4 MHz; with 0.05 dB steps from 0 dB the band starts at 3.95 dB.
    t = _rates(["rates={shannon: {bandwidth_hz: 4.0e6, floor_db: 0.0}}"])
    assert t.rate(10.0) == pytest.approx(4e6 * math.log2(1 + 10**0.395), rel=1e-12)


# mode_of: the count and the search ---------------------------------------------------------


def count(h, thresholds):
    return int(np.count_nonzero(thresholds <= h))  # NaN: no threshold is <= NaN


@pytest.mark.parametrize("size", [1, 3, COUNT_ALL_UP_TO, COUNT_ALL_UP_TO + 1, COUNT_ALL_UP_TO + 2, 257, 1001])
def test_mode_of_equals_the_count_on_random_tables(size):
    rng = np.random.default_rng(size)
    for _ in range(5):
        thr = np.cumsum(rng.exponential(1.0, size)) + rng.uniform(0, 1)
        t = RateTable.from_values(thr, np.arange(size + 1.0))
        table = np.ascontiguousarray(t.table)
        hs = np.concatenate(
            (
                rng.uniform(-1, thr[-1] + 2, 300),
                thr,  # exactly on a threshold (lower bounds are inclusive)
                np.nextafter(thr, -np.inf),  # just below one
                [0.0, -1.0, np.nan, np.inf, -np.inf],
            )
        )
        for h in hs:
            assert mode_of(h, table) == count(h, thr), (size, h)
        assert np.array_equal(t.mode(hs), [count(h, thr) for h in hs])


def test_the_paper_tables_are_counted_whole_and_large_tables_searched():
    # The two paths are the same function: a table at the boundary is counted, one above searched.
    assert RateTable.named("table2").thresholds.size <= COUNT_ALL_UP_TO
    assert dvbs2_table(1.0).thresholds.size <= COUNT_ALL_UP_TO
    assert shannon_table(1.0).thresholds.size > COUNT_ALL_UP_TO


# Bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("{dvbs2: {modcods: broadcast}}", "unknown DVB-S2 MODCOD set 'broadcast'; the sets are 'all', 'qpsk"),
        ("{dvbs2: {modcods: [QPSK 1/5]}}", "unknown DVB-S2 MODCOD 'QPSK 1/5'; did you mean"),
        ("{dvbs2: {modcods: [QPSK 1/2, QPSK 1/2]}}", "'QPSK 1/2' is listed twice"),
        ("{dvbs2: {modcods: []}}", "needs at least one MODCOD"),
        ("{dvbs2: {symbol_rate_baud: -1.0e6}}", "rates.dvbs2.symbol_rate_baud: Input should be greater than"),
        ("{dvbs2: {margin_db: -1}}", "rates.dvbs2.margin_db: Input should be greater than or equal to 0"),
        ("{dvbs2: {margn_db: 1}}", "rates.dvbs2.margn_db: unknown key 'margn_db'; did you mean 'margin_db'?"),
        ("{shannon: {bandwidth_hz: -1.0e6}}", "rates.shannon.bandwidth_hz: Input should be greater than 0"),
        ("{shannon: {step_db: 0}}", "rates.shannon.step_db: Input should be greater than 0"),
        ("{shannon: {step_db: 0.001}}", "50001 thresholds, more than 10000; take larger steps"),
        ("{shannon: {floor_db: 5, ceiling_db: 5}}", "floor_db (5) must be below ceiling_db (5)"),
        ("{shanon: {}}", "rates.shanon: unknown key 'shanon'; did you mean 'shannon'?"),
        # The typo's member is the one with the fewest unknown keys (was: the first member's).
        (
            "{thresholds: [1], rates_bp: [1, 2]}",
            "rates.rates_bp: unknown key 'rates_bp'; did you mean 'rates_bps'",
        ),
        (
            "{thresholds: [1], rates_bps: [1, 2], below: x}",
            "unknown key 'below'; valid keys: below_first_threshold",
        ),
    ],
)
def test_bad_rates_get_one_line(value, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario(S2, [f"rates={value}"])
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_bad_modcod_set_in_a_file_is_named_with_the_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(f"extends: {S2}\nrates: {{dvbs2: {{modcods: all-of-them}}}}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: rates.dvbs2: ")
    assert "unknown DVB-S2 MODCOD set 'all-of-them'" in str(info.value)


def test_the_independent_reference_refuses_the_new_tables():
    from relaysim.reference import ReferenceUnsupported, inputs_from

    for value in ("{dvbs2: {}}", "{shannon: {}}"):
        with pytest.raises(ReferenceUnsupported, match="rate tables other than the paper's"):
            inputs_from(load_scenario(S2, [f"rates={value}"]))


# Runs --------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["{dvbs2: {}}", "{shannon: {gap_db: 1.5}}"])
def test_paper_s2_runs_with_each_option_identically_in_both_modes(tmp_path, value):
    out = both_modes(tmp_path, "paper-s2", "capf", [f"rates={value}"], ("duration.control_periods=3000",
                     "record.every_periods=7", "record.chunk_rows=64"))  # fmt: skip
    assert_identical(out)
    r, res = out["fused"]
    s = load_scenario(S2, [f"rates={value}"])
    assert r.mean_throughput_bps > 0
    # Every recorded link rate is one of the table's rates (0 outside it), at Mbit/s scale.
    allowed = set(s.rate_table.rates_bps.tolist()) | {0.0}
    assert set(res.links["rate_bps"].unique()) <= allowed
    assert res.links["rate_bps"].max() > 1e5


def test_the_docs_examples_load():
    from .conftest import ROOT

    text = (ROOT / "docs/model.md").read_text()
    block = next(b for b in text.split("```yaml\n")[1:] if "rates: {dvbs2" in b).split("```")[0]
    lines = [line.split("#")[0].strip() for line in block.strip().splitlines()]
    assert len(lines) == 4
    for line in lines:
        assert load_scenario(S2, [line.replace(": ", "=", 1)]).rate_table.rates_bps[-1] > 1e6
