"""A user's channel model from a separate package (examples/relaysim-log-distance): found
through the ``relaysim.channels`` entry point, passes ``check_channel_model``, runs in fused mode
and carries what its law says; the conformance check catches a broken model."""

import math

import numpy as np
import pytest

from relaysim import registry
from relaysim.channel_models import TabulatedModel, build_channel, carrier_hz, link_constant_db
from relaysim.engine.run import simulate
from relaysim.loading import load_scenario
from relaysim.results import load_results
from relaysim.testing import check_channel_model

from .conftest import ROOT, install_as_distribution

EXAMPLE = ROOT / "examples" / "relaysim-log-distance"


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """The example on a path with real .dist-info metadata, read from its own pyproject.toml."""
    site = tmp_path / "site"
    install_as_distribution(EXAMPLE, "relaysim_log_distance", "relaysim.channels", site)
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    registry.refresh()
    yield
    registry.refresh()


def test_an_installed_channel_plugin_runs_in_fused_mode(installed, tmp_path):
    assert "log-distance" in registry.CHANNELS.available()
    info = registry.CHANNELS.info("log-distance")
    assert (info.distribution, info.version) == ("relaysim-log-distance", "0.1.0")
    check_channel_model(registry.CHANNELS.load("log-distance"), {"exponent": 2.4})
    s = load_scenario(ROOT / "scenarios" / "paper-s2.yaml", [
        "name=log-distance", "channel.model=log-distance", "channel.model_params={exponent: 2.4}",
        "channel.range_m=null", "duration.control_periods=5000", "mode=fused",
    ])  # fmt: skip
    result = simulate(s, strategy="capf", out_dir=tmp_path / "out")
    assert result.summary["mode"] == "fused"
    # Its law by hand at one distance: the median SNR at 200 km ground, a 5 km UAV, 20 km relay:
    # d = sqrt(200^2 + 15^2) km; L = FSPL(10 km) + 24 log10(d / 10 km); SNR = K - L.
    channel = build_channel(s)
    d = math.hypot(200_000.0, 15_000.0)
    f = carrier_hz(s)
    loss = 20 * math.log10(4 * math.pi * 10_000.0 * f / 299_792_458.0) + 24.0 * math.log10(d / 10_000.0)
    h, _ = channel.predict(np.array([0.0, 0.0]), np.array([[0.0, 0.0], [200_000.0, 0.0], [0, 0], [0, 0]]))
    assert 10 * math.log10(h[1]) == pytest.approx(link_constant_db(s) - loss, abs=0.01)
    trace = load_results(tmp_path / "out", tables=("trace",)).trace
    assert trace.throughput_bps.mean() > 0


class Broken(TabulatedModel):
    """Less loss at a higher time percentage, and NaN far away: two breaches of the contract."""

    percentages = (10.0, 90.0)

    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        out = np.tile([120.0, 110.0], (len(d_km), 1))
        out[-1] = np.nan
        return out


def test_the_check_names_what_is_broken():
    with pytest.raises(AssertionError) as err:
        check_channel_model(Broken)
    assert "NaN" in str(err.value)
    with pytest.raises(AssertionError, match="percentages must ascend"):
        check_channel_model(type("Bad", (Broken,), {"percentages": (90.0, 10.0)}))
