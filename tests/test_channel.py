"""Channel: link budget, calibration at d_ref, monotone in distance, Rician fading statistics."""

import math

import numpy as np
import pytest

from relaysim.channel import ChannelModel, FadingStream, link_csi, snr_ref_from_link_budget


def model(**kw) -> ChannelModel:
    args = dict(
        snr_ref=7.84,
        d_ref_m=100_000.0,
        path_loss_exponent=2.0,
        range_m=300_000.0,
        relay_altitude_m=20_000.0,
        node_altitudes_m=np.array([0.0, 5000.0]),
    )
    args.update(kw)
    return ChannelModel(**args)


def test_link_budget_gives_the_documented_snr_ref():
    # By hand: FSPL(100 km, 2.4 GHz) = 20 log10(4 pi d f / c) = 140.05 dB; received power
    # 30 dBm + 8 dBi - 140.05 = -102.05 dBm; noise -174 + 60 + 3 = -110.98 dBm; SNR 8.93 dB = 7.82.
    snr = snr_ref_from_link_budget(2.4e9, 1.0, 4.0, 4.0, 1e6, 3.0, 100_000.0)
    assert snr == pytest.approx(7.84, rel=0.01)


def test_calibrated_at_d_ref_and_inverse_square():
    m = model()
    assert m.snr_mean(100_000.0) == pytest.approx(7.84)
    assert m.snr_mean(200_000.0) == pytest.approx(7.84 / 4)


def test_threshold_distances_match_the_documentation():
    # h = 7.84 (100 km / d)^2  =>  d = 100 km * sqrt(7.84 / h)
    for h, km in ((7.2, 104.35), (3.6, 147.57), (1.8, 208.70)):
        assert 100 * math.sqrt(7.84 / h) == pytest.approx(km, abs=0.01)
        assert model().snr_mean(km * 1000) == pytest.approx(h, rel=1e-4)


def test_mean_csi_is_monotone_decreasing_in_distance():
    m = model()
    relay = np.array([0.0, 0.0])
    xs = np.linspace(1000, 400_000, 200)
    h = np.array([m.mean_csi(relay, np.array([[0.0, 0.0], [x, 0.0]]))[1] for x in xs])
    assert np.all(np.diff(h) < 0)


def test_three_d_distance_uses_altitudes():
    m = model()
    d = m.distances(np.array([0.0, 0.0]), np.array([[30_000.0, 40_000.0], [0.0, 0.0]]))
    np.testing.assert_allclose(d, [math.sqrt(50_000**2 + 20_000**2), 15_000.0])


def test_kernel_matches_the_vectorised_model():
    m = model()
    xy = np.array([[0.0, 0.0], [250_000.0, 60_000.0]])
    fade = np.array([0.9, 1.3])
    h, d = np.empty(2), np.empty(2)
    link_csi(120_000.0, -4_000.0, xy, m.dz2, fade, m.params, h, d)
    np.testing.assert_allclose(h, m.mean_csi(np.array([120_000.0, -4_000.0]), xy) * fade, rtol=1e-14)


def test_rician_fading_has_unit_power_and_the_rician_variance():
    k_db = 12.0
    k = 10 ** (k_db / 10)
    g2 = FadingStream(np.random.default_rng(5), k_db, rho=0.0).next_block(400_000)
    assert g2.mean() == pytest.approx(1.0, abs=0.005)
    # Var |g|^2 for unit-power Rician: (1 + 2K) / (1 + K)^2
    assert g2.var() == pytest.approx((1 + 2 * k) / (1 + k) ** 2, rel=0.03)


def test_fading_is_correlated_over_the_coherence_time():
    rho = math.exp(-0.01 / 1.0)
    g2 = FadingStream(np.random.default_rng(1), 0.0, rho).next_block(200_000)  # K = 1
    x = g2 - g2.mean()
    lag1 = (x[1:] * x[:-1]).mean() / x.var()
    assert lag1 > 0.95
    iid = FadingStream(np.random.default_rng(1), 0.0, 0.0).next_block(200_000)
    y = iid - iid.mean()
    assert abs((y[1:] * y[:-1]).mean() / y.var()) < 0.02


def test_fading_does_not_depend_on_block_sizes():
    a = FadingStream(np.random.default_rng(9), 15.0, 0.99)
    b = FadingStream(np.random.default_rng(9), 15.0, 0.99)
    whole = a.next_block(1000)
    parts = np.concatenate([b.next_block(n) for n in (1, 10, 289, 700)])
    np.testing.assert_array_equal(whole, parts)
