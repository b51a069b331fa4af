# Paper scenario 1 (Section V.A): 5 mission UAVs on thoroughly distinct paths (rectangles and
# circles, clockwise and anticlockwise), 1.6e6 periods, w_i = 1, Table 1.
# Every number here and its reason: docs/model.md.
name: paper-s1
description: "Scenario 1: five UAVs, distinct rectangle and circle paths, Table 1, w = 1"
seed: 1
strategy: capf
strategy_params:
  fixed: {radius_m: 5000}
control_period_s: 0.01
duration: {control_periods: 1600000}
ground_station: {xy_m: [0, 0], altitude_m: 0, weight: 1.0}
relay:
  start_xy_m: [150000, 0]
  altitude_m: 20000
  speed_mps: 25
  start_heading_deg: 90
rates: table1
mission_uavs:
  - id: m1
    altitude_m: 5000
    path: {kind: rectangle, center_xy_m: [340000, 120000], size_m: [50000, 30000],
           speed_mps: 80, clockwise: true}
  - id: m2
    altitude_m: 7000
    path: {kind: rectangle, center_xy_m: [380000, -60000], size_m: [40000, 60000],
           speed_mps: 90, clockwise: false, start_phase: 0.3}
  - id: m3
    altitude_m: 4000
    path: {kind: circle, center_xy_m: [320000, -150000], radius_m: 20000,
           speed_mps: 70, clockwise: true}
  - id: m4
    altitude_m: 9000
    path: {kind: circle, center_xy_m: [400000, 40000], radius_m: 30000,
           speed_mps: 100, clockwise: false, start_phase: 0.5}
  - id: m5
    altitude_m: 3000
    path: {kind: rectangle, center_xy_m: [330000, 20000], size_m: [30000, 20000],
           speed_mps: 60, clockwise: true, start_phase: 0.5}
