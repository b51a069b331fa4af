# Paper scenario 2 in wind (issue 17; docs/model.md, "Wind" and "Flight in wind"): the same
# geometry, rates and length as paper-s2, in the mid-latitude winter median wind at 19-22 km
# (preset midlat-winter-median: 19 m/s towards the east, i.e. from the ground station towards the
# mission UAVs, the same at every altitude) with Gauss-Markov gusts of Loon's wind-forecast error
# model (sigma 3.6 m/s, time scale 9.6 h, one sample a second). The relay knows the wind exactly
# (no estimate_error). Not in the paper: the paper's relay flies in still air.
extends: paper-s2.yaml
name: paper-s2-wind
description: "Scenario 2 in the mid-latitude winter median wind at 20 km (19 m/s eastward), with gusts"
wind:
  preset: midlat-winter-median
  gusts: {}
