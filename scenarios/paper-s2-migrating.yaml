# Paper scenario 2 with a migrating mission area (issue 18, part 2; docs/model.md, "Mobility"):
# the same UAVs, rectangles, rates and length as paper-s2, but each rectangle's whole shape
# drifts north at 3.333333 m/s (drift_mps: [east, north]), ~200 km over the run's 60,000 s,
# while the UAVs fly it as before in the drifting frame. Not in the paper.
#
# Why north, sideways to the line GS -> UAVs (the +X axis): the mission area stays beyond the
# ground station's own range (D = 300 km) the whole run, as the paper sets it, and within reach
# through the relay: at the start the rectangles' points are 322.5-414.5 km from the GS (centres
# 330-382 km), at the end 375.0-486.0 km (centres 386-449 km); the farthest is under 2 D, so a
# relay half-way between reaches the GS and every UAV (3-D, 20 km up: 243.8 and 243.6 km) at every
# time. Yet the best place for the relay moves ~100 km north, so no static orbit is good for the
# whole run: with mean SNR (no fading, a point relay), the best static point averages psi 17.19
# against 18.39 for a point that follows the best place at every time (7.0 %, 2.3 % in paper-s2).
# Away from the GS (+X) the far corners leave every relay's reach near the end and the gap is
# smaller (4.9 %); towards it the UAVs come within the GS's own range, against the paper's premise.
extends: paper-s2.yaml
name: paper-s2-migrating
description: "Scenario 2 with its rectangles drifting 200 km north over the run (3.333333 m/s)"
mission_uavs:
  - id: m1
    path: {drift_mps: [0.0, 3.333333]}
  - id: m2
    path: {drift_mps: [0.0, 3.333333]}
  - id: m3
    path: {drift_mps: [0.0, 3.333333]}
