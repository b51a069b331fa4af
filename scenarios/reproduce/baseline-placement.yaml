# How much of "CAPF over fixed" is where the fixed orbit is parked: scenario 1, full length,
# 3 paired seeds, with the common start (where the relay starts and the fixed orbit is centred)
# moved from 150 km (the paper's reading) to 300 km along the +X axis.
#   relaysim sweep scenarios/reproduce/baseline-placement.yaml --out results/reproduce-placement
#   python scenarios/reproduce/placement.py        # the table and docs/figures/placement.png
base: ../paper-s1.yaml
name: placement
strategies: [fixed, capf]
replications: 3
grid:
  relay.start_xy_m: [[150000, 0], [200000, 0], [250000, 0], [300000, 0]]
