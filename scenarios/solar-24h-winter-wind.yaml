# The winter solar day in wind (issue 17): solar-24h-winter (scenario 2's geometry, 24 h from
# midnight of the winter solstice at 40 N, energy on) in paper-s2-wind's wind: the mid-latitude
# winter median (preset midlat-winter-median, 19 m/s towards the east, the same at every altitude,
# so the relay's glide to 15 km at night finds no calmer layer) with Loon's gusts.
extends: solar-24h-winter.yaml
name: solar-24h-winter-wind
description: "solar-24h-winter in the mid-latitude winter median wind (19 m/s eastward), with gusts"
wind:
  preset: midlat-winter-median
  gusts: {}
