"""docs/p528.md: 200 random points through relaysim's own path, against direct calls of p528.

    python scenarios/reproduce/p528_check.py

The table of paper-s2-p528's links, packed into the run's channel parameters and read by the
compiled kernel the engine and the planners use (relaysim.channel.table_snr_db), at random
(link, 0.5-1150 km, 1-99 %), against relaysim.p528_tables.basic_loss_db. Prints the worst and
the median error. About 25 s (the direct calls), plus the table's build if it is not cached.
"""

from __future__ import annotations

import math

import numpy as np

from relaysim import p528_tables as pt
from relaysim.channel import table_snr_db
from relaysim.channel_models import build_channel, link_constant_db
from relaysim.channel_p528 import P528
from relaysim.loading import find_scenario, load_scenario


def main(points: int = 200, seed: int = 2026) -> None:
    s = load_scenario(find_scenario("paper-s2-p528"))
    channel = build_channel(s)
    chan, table, k_db = channel.params, channel.table, link_constant_db(s)
    pairs = [P528().pair(min(h, s.relay.altitude_m), s.relay.altitude_m) for h in channel.node_altitudes_m]
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(points):
        i, d, p = (
            int(rng.integers(0, len(pairs))),
            float(rng.uniform(0.5, 1150.0)),
            float(rng.uniform(1.0, 99.0)),
        )
        snr_db, _ = table_snr_db(d * 1000.0, float(table.position_of(np.array(p))), i, chan)
        direct = pt.basic_loss_db(d, *pairs[i], 2400.0, p)
        errors.append(abs((k_db - snr_db) - direct) if math.isfinite(snr_db) else math.inf)
    e = np.array(errors)
    print(
        f"{points} random points (link, 0.5-1150 km, 1-99 %): max |error| {e.max():.3f} dB, "
        f"median {np.median(e):.4f} dB, over 0.1 dB: {int((e > 0.1).sum())}"
    )


if __name__ == "__main__":
    main()
