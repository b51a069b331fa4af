"""Tabulated channel models (relaysim/channel_models.py): a free-space model written as a
plugin reproduces the paper's law through the table; the table is the model at its nodes; a
model's time variability is a slow process that both modes see alike; bad models get one line."""

import numpy as np
import pytest

from relaysim.channel_models import TabulatedModel, build_channel, free_space_loss_db
from relaysim.engine.run import simulate
from relaysim.errors import ScenarioError
from relaysim.loading import load_scenario
from relaysim.results import load_results

from .conftest import ROOT

BASE = ROOT / "scenarios" / "paper-s2.yaml"
HERE = "tests.test_channel_models"


class FreeSpace(TabulatedModel):
    """Free space over the straight line between the terminals (a flat Earth's 3-D distance)."""

    name = "free-space"
    earth = "flat"
    calls = 0

    def __init__(self, extra_db: float = 0.0) -> None:
        self.extra_db = extra_db

    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        type(self).calls += 1
        slant_m = np.hypot(np.asarray(d_km) * 1000.0, h_2_m - h_1_m)
        loss = np.array([free_space_loss_db(x, f_mhz * 1e6) for x in slant_m]) + self.extra_db
        return np.repeat(loss[:, None], len(p), axis=1)


class Spread(FreeSpace):
    """Free space with a time variability: 6 dB more loss at 90 % of the time, 6 dB less at 10 %."""

    percentages = (10.0, 50.0, 90.0)

    def loss_db(self, d_km, h_1_m, h_2_m, f_mhz, p):
        return super().loss_db(d_km, h_1_m, h_2_m, f_mhz, p) + np.array([-6.0, 0.0, 6.0])[None, :]


def scenario(model, *extra):
    target = f"{HERE}:{model}"  # a module's class: allowed because asked for, as --channel-model does
    return load_scenario(
        BASE, [f"channel.model={target}", "duration.control_periods=4000", *extra], imports={target}
    )


def test_free_space_through_the_table_is_the_papers_law():
    s = scenario("FreeSpace")
    paper = build_channel(load_scenario(BASE))
    table = build_channel(s)
    assert table.table is not None and paper.table is None
    rng = np.random.default_rng(5)
    q = rng.uniform([0, -200_000], [400_000, 200_000], (50, 2))
    nodes = rng.uniform([0, -200_000], [500_000, 200_000], (20, 4, 2))
    h_paper, d_paper = paper.predict(q, nodes)
    h_table, d_table = table.predict(q, nodes)
    np.testing.assert_array_equal(d_table, d_paper)  # the same geometry (flat)
    # The table's 1 km steps, linear in dB: within 0.01 dB of the law.
    assert np.max(np.abs(10 * np.log10(h_table / h_paper))) < 0.01
    # The gradient: the table's slope, against the paper's analytic one, within 1 %.
    q5, n5 = q[:20], nodes
    _, g_paper = paper.mean_csi_grad(q5, n5)
    _, g_table = table.mean_csi_grad(q5, n5)
    np.testing.assert_allclose(g_table, g_paper, rtol=0.02, atol=1e-12 * np.abs(g_paper).max())


def test_a_run_under_the_table_carries_what_the_paper_carries(tmp_path):
    for name, model in (("paper", "paper"), ("table", f"{HERE}:FreeSpace")):
        over = [f"name=fs-{name}", f"channel.model={model}", "duration.control_periods=4000"]
        s = load_scenario(BASE, over, imports={f"{HERE}:FreeSpace"})
        simulate(s, strategy="capf", out_dir=tmp_path)
    summary = load_results(tmp_path, tables=("summary",)).summary.set_index("scenario")
    a, b = summary.loc["fs-paper"], summary.loc["fs-table"]
    # Within 0.01 dB the SNRs agree; a mode changes only where a link sits on a threshold.
    assert b.mean_throughput_bps == pytest.approx(a.mean_throughput_bps, rel=0.01)


def test_the_table_is_the_model_evaluated_once_a_link_at_its_nodes():
    FreeSpace.calls = 0
    table = build_channel(scenario("FreeSpace")).table
    assert FreeSpace.calls == 4  # one call a link, at the run's start
    np.testing.assert_array_equal(table.d_m, np.arange(1001) * 1000.0)  # step_m up to max_distance_m
    assert table.snr_db.shape == (4, 1001, 1)
    other = build_channel(scenario("FreeSpace", "channel.model_params={extra_db: 1.0}")).table
    np.testing.assert_allclose(other.snr_db, table.snr_db - 1.0, atol=1e-9)  # a parameter reaches the law


def spread_db(links, paper):
    """The spread (std, dB) of the true CSI against the paper's law at the true distance: what
    fading and any slow variability add to the median."""
    ratio = links.csi.to_numpy() / paper.snr_mean(links.distance_m.to_numpy())
    return float(np.std(10 * np.log10(ratio)))


def test_time_variability_is_the_same_in_both_modes_and_widens_the_snr(tmp_path):
    traces = {}
    for model, mode in (("Spread", "event"), ("Spread", "fused"), ("FreeSpace", "fused")):
        s = scenario(model, f"name={model}-{mode}", f"mode={mode}", "channel.variability_time_s=20",
                     "duration.control_periods=20000", "record.every_periods=1")  # fmt: skip
        simulate(s, strategy="capf", out_dir=tmp_path)
        links = load_results(tmp_path, tables=("links",)).links
        traces[model, mode] = links[links.scenario == f"{model}-{mode}"].reset_index(drop=True)
    e, f = traces["Spread", "event"], traces["Spread", "fused"]
    for col in ("csi", "csi_reported", "rate_bps", "distance_m"):
        np.testing.assert_array_equal(e[col].to_numpy(), f[col].to_numpy())
    # Free space through the table: the Rician fading alone (K 12/15 dB: about 1 dB). With the
    # +-6 dB at 10 %/90 %, u ~ N(0, 1) read through the table adds about 6/1.28 = 4.7 dB.
    paper = build_channel(load_scenario(BASE))
    alone, wide = spread_db(traces["FreeSpace", "fused"], paper), spread_db(f, paper)
    assert alone < 2.0
    assert 3.0 < wide < 7.0


def test_bad_models_get_one_line():
    with pytest.raises(ScenarioError, match="unknown channel model 'p5288'"):
        build_channel(load_scenario(BASE, ["channel.model=p5288"]))
    with pytest.raises(ScenarioError, match="channel model .*FreeSpace.*unexpected keyword"):
        build_channel(scenario("FreeSpace", "channel.model_params={bogus: 1}"))
    with pytest.raises(ScenarioError, match="the paper's law takes none"):
        build_channel(load_scenario(BASE, ["channel.model_params={extra_db: 1}"]))
    with pytest.raises(ScenarioError, match="needs a constant relay altitude"):
        solar = ROOT / "scenarios" / "solar-24h-summer.yaml"
        build_channel(
            load_scenario(solar, [f"channel.model={HERE}:FreeSpace"], imports={f"{HERE}:FreeSpace"})
        )
