# Paper scenario 2 with unequal weights (Fig. 14): w_0 = 1 for the ground station and
# w_i in (0, 1) for the mission UAVs. Same paths, rates and length as paper-s2.
extends: paper-s2.yaml
name: paper-s2-weighted
description: "Scenario 2, weighted: w_0 = 1, w = 0.8 / 0.5 / 0.3"
mission_uavs:
  - {id: m1, weight: 0.8}
  - {id: m2, weight: 0.5}
  - {id: m3, weight: 0.3}
