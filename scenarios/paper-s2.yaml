# Paper scenario 2 (Section V.B): 3 mission UAVs on analogous clockwise rectangles, 6e6 periods,
# w_i = 1, Table 2. Loop periods are 2545.18 s, 2545.18/2 s and 2545.18/3 s, so the whole system
# repeats every 2545.18 s: the longest cycle the paper's FFT (Fig. 13d) finds.
# Every number here and its reason: docs/model.md.
name: paper-s2
description: "Scenario 2: three UAVs, analogous clockwise rectangles, Table 2, w = 1"
seed: 1
strategy: capf
strategy_params:
  fixed: {radius_m: 5000}
control_period_s: 0.01
duration: {control_periods: 6000000}
ground_station: {xy_m: [0, 0], altitude_m: 0, weight: 1.0}
relay:
  start_xy_m: [150000, 0]
  altitude_m: 20000
  speed_mps: 25
  start_heading_deg: 90
rates: table2
mission_uavs:
  - id: m1          # 60 km x 41.8072 km, perimeter 203614.4 m at 80 m/s: 2545.18 s a lap
    altitude_m: 5000
    path: {kind: rectangle, center_xy_m: [380000, 40000], size_m: [60000, 41807.2],
           speed_mps: 80, clockwise: true, start_phase: 0.0}
  - id: m2          # 40 km x 23.6295 km, perimeter 127259 m at 100 m/s: 1272.59 s a lap
    altitude_m: 8000
    path: {kind: rectangle, center_xy_m: [360000, -30000], size_m: [40000, 23629.5],
           speed_mps: 100, clockwise: true, start_phase: 0.25}
  - id: m3          # 15 km x 10.4518 km, perimeter 50903.6 m at 60 m/s: 848.3933 s a lap
    altitude_m: 3000
    path: {kind: rectangle, center_xy_m: [330000, 0], size_m: [15000, 10451.8],
           speed_mps: 60, clockwise: true, start_phase: 0.5}
