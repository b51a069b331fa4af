"""End-to-end throughput metrics next to psi: flow and fair, by hand and against the links."""

import math

import numpy as np
import pytest

from relaysim.engine import simulate
from relaysim.engine.kernels import end_to_end
from relaysim.layout import LINK_ROWS, LinkRow
from relaysim.results import load_results
from relaysim.scenario import scenario_from_dict


@pytest.mark.parametrize(
    ("rates", "flow", "fair"),
    [
        ([4.0, 1.0, 2.0], 3.0, 2.0),  # GS hop wider than the UAVs' sum: flow = 1 + 2; fair = 2 min(2, 1)
        ([1.0, 4.0, 6.0], 1.0, 1.0),  # GS hop the bottleneck: flow = 1; fair = 2 min(0.5, 4)
        ([6.0, 2.0, 2.0, 0.0], 4.0, 0.0),  # one UAV out: max-min fair total is 0
        ([0.0, 6.0], 0.0, 0.0),  # no GS link: nothing flows end to end
    ],
)
def test_end_to_end_by_hand(rates, flow, fair):
    links = np.zeros((LINK_ROWS, len(rates)))
    links[LinkRow.RATE_TRUE] = rates
    assert end_to_end(links) == (flow, fair)


def test_trace_and_summary_carry_the_metrics(tiny_dict, tmp_path):
    tiny_dict["record"] = {"every_periods": 1, "chunk_rows": 4096}
    r = simulate(scenario_from_dict(tiny_dict), out_dir=tmp_path)
    res = load_results(tmp_path)
    trace = res.trace.sort_values("tick").reset_index(drop=True)
    rates = res.links.pivot_table(index="tick", columns="link", values="rate_bps").sort_index().to_numpy()
    c0, uavs = rates[:, 0], rates[:, 1:]
    n = uavs.shape[1]
    np.testing.assert_array_equal(trace.throughput_bps, rates.sum(axis=1))
    np.testing.assert_array_equal(trace.flow_bps, np.minimum(c0, uavs.sum(axis=1)))
    np.testing.assert_array_equal(trace.fair_bps, n * np.minimum(c0 / n, uavs.min(axis=1)))
    assert r.summary["mean_flow_bps"] == pytest.approx(trace.flow_bps.mean(), rel=1e-12)
    assert r.summary["mean_fair_bps"] == pytest.approx(trace.fair_bps.mean(), rel=1e-12)
    assert r.summary["mean_fair_bps"] <= r.summary["mean_flow_bps"] <= r.mean_throughput_bps
    assert not math.isnan(res.summary.mean_flow_bps.iloc[0])


def test_compare_on_another_metric_and_baseline(tiny, tmp_path):
    from relaysim.experiment import compare

    table, _ = compare(tiny, ["fixed", "capf"], [1, 2, 3], tmp_path, metric="fair", baseline="capf")
    summary = load_results(tmp_path).summary
    per_seed = summary.pivot_table(index="seed", columns="strategy", values="mean_fair_bps")
    gains = 100 * (per_seed["fixed"] - per_seed["capf"]) / per_seed["capf"]
    row = table.set_index("strategy").loc["fixed"]
    assert row.metric == "fair" and row.baseline == "capf"
    assert row.mean_throughput_bps == pytest.approx(per_seed["fixed"].mean())
    assert row.gain_pct == pytest.approx(gains.mean())
    assert table.set_index("strategy").loc["capf"].gain_pct == 0.0
