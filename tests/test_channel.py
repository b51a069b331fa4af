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


def test_the_law_by_hand_at_a_few_geometries():
    # Relay at the origin at 20 km; the GS at (30 km, 40 km) on the ground: d^2 = 30^2 + 40^2 +
    # 20^2 = 2900 km^2, h = 7.84 * 100^2 / 2900 = 27.0345. The UAV right below at 5 km: d = 15 km,
    # h = 7.84 * (100 / 15)^2 = 348.444. With alpha = 3 the GS gets 7.84 (100 / 53.852)^3 = 50.2018.
    xy = np.array([[30_000.0, 40_000.0], [0.0, 0.0]])
    h, d = model().predict(np.array([0.0, 0.0]), xy)
    np.testing.assert_allclose(d, [53_851.648071, 15_000.0], rtol=1e-10)
    np.testing.assert_allclose(h, [27.034482759, 348.444444444], rtol=1e-10)
    h3 = model(path_loss_exponent=3.0).mean_csi(np.array([0.0, 0.0]), xy)
    np.testing.assert_allclose(h3[0], 50.2017742, rtol=1e-8)
    # The same relay at 15 km: GS d^2 = 2500 + 225 = 2725 km^2, h = 28.7706; the UAV 10 km below, h = 784.
    np.testing.assert_allclose(
        model().mean_csi(np.array([0.0, 0.0]), xy, altitude_m=15_000.0), [28.770642202, 784.0], rtol=1e-10
    )
    # The engine's kernel gives the same law (times the fading |g|^2).
    out_h, out_d = np.empty(2), np.empty(2)
    link_csi(0.0, 0.0, xy, model().dz2, np.array([1.0, 0.5]), model().params, out_h, out_d)
    np.testing.assert_allclose(out_h, [27.034482759, 348.444444444 * 0.5], rtol=1e-10)


def test_beyond_the_range_limit_a_link_is_out_of_range():
    m = model()  # D = 300 km
    d = m.distances(np.array([0.0, 0.0]), np.array([[299_000.0, 0.0], [0.0, 300_000.0]]))
    # 3-D: sqrt(299^2 + 20^2) = 299.668 km (in range); sqrt(300^2 + 15^2) = 300.375 km (beyond).
    np.testing.assert_allclose(d, [299_668.13, 300_374.77], rtol=1e-7)
    np.testing.assert_array_equal(m.in_range(d), [True, False])


@pytest.mark.parametrize("alpha", [2.0, 2.3, 3.5])
def test_the_batch_predictions_and_the_engine_kernel_agree_bitwise(alpha):
    from relaysim.channel import dz2_at

    rng = np.random.default_rng(3)
    m = model(path_loss_exponent=alpha, node_altitudes_m=np.array([0.0, 5000.0, 8000.0, 3000.0]))
    nodes = rng.uniform(-400_000, 400_000, (5, 4, 2))  # 5 sets of node positions
    q = rng.uniform(-300_000, 300_000, (7, 2))
    for z in (15_000.0, 20_000.0, 23_456.7):
        h, d = m.predict(q, nodes, altitude_m=z)  # (7, 5, 4)
        dz2 = np.empty(4)
        dz2_at(z, m.node_altitudes_m, dz2)
        np.testing.assert_array_equal(dz2, m.dz2_for(z)[:4])  # the geometry's first block (LinkGeo.DZ2)
        np.testing.assert_array_equal(dz2, (z - m.node_altitudes_m) * (z - m.node_altitudes_m))
        for k in range(len(q)):
            for t in range(len(nodes)):
                eh, ed = np.empty(4), np.empty(4)
                link_csi(q[k, 0], q[k, 1], nodes[t], dz2, np.ones(4), m.params, eh, ed)
                np.testing.assert_array_equal(h[k, t], eh)
                np.testing.assert_array_equal(d[k, t], ed)
        # The gradient kernel's CSI is the same too, each position against its own node set.
        hg, _ = m.mean_csi_grad(q[:5], nodes, altitude_m=z)
        np.testing.assert_array_equal(hg, h[np.arange(5), np.arange(5)])
        np.testing.assert_array_equal(m.snr_mean(d), h)


@pytest.mark.parametrize("alpha", [2.0, 3.0])
def test_the_csi_gradient_matches_a_finite_difference(alpha):
    m = model(path_loss_exponent=alpha)
    q = np.array([[80_000.0, 40_000.0], [150_000.0, -20_000.0]])
    nodes = np.array([[[0.0, 0.0], [200_000.0, 0.0]], [[10_000.0, 5_000.0], [190_000.0, 30_000.0]]])
    _, grad = m.mean_csi_grad(q, nodes, altitude_m=17_000.0)
    step = 1.0
    for axis in (0, 1):
        e = np.zeros(2)
        e[axis] = step
        hp, _ = m.mean_csi_grad(q + e, nodes, altitude_m=17_000.0)
        hm, _ = m.mean_csi_grad(q - e, nodes, altitude_m=17_000.0)
        np.testing.assert_allclose(grad[..., axis], (hp - hm) / (2 * step), rtol=1e-6)
    # By hand for the first pair: dh/dx = -alpha h x_rel / d^2, pointing away from the node.
    h, _ = m.mean_csi_grad(q, nodes, altitude_m=17_000.0)
    d2 = 80_000.0**2 + 40_000.0**2 + 17_000.0**2
    np.testing.assert_allclose(grad[0, 0], -alpha * h[0, 0] / d2 * np.array([80_000.0, 40_000.0]), rtol=1e-12)
