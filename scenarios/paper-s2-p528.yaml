# Paper scenario 2 under ITU-R P.528-5 (issue 19; docs/model.md "Propagation beyond the paper",
# docs/p528.md): the same relay, ground station and mission UAVs, but the mean SNR from P.528's
# basic transmission loss (2.4 GHz, the paper's link constant: free space would give the paper's
# SNR), on a round Earth, with P.528's time variability (a slow process, correlation 300 s) on
# top of the scenario's Rician fading, and no range limit D: a link carries what its SNR allows,
# so the band below the table's first threshold is an outage (rate 0), the usual reading of
# adaptive modulation; the paper's table carries its first rate at any SNR, which D bounded.
# Needs the p528 extra: pip install 'relaysim[p528]'. The first run builds the table (about 35 s
# on two cores) and caches it (relaysim cache).
extends: paper-s2.yaml
name: paper-s2-p528
description: "Scenario 2 under ITU-R P.528-5: round Earth, time variability, no range limit"
channel:
  model: p528
  range_m: null
rates: {table: table2, below_first_threshold: outage}
