# The solar day's sensitivity (docs/reproduction.md, "The solar day"): capf against capf-solar
# on both solstices, changing one assumption at a time from the 24-hour scenarios
# (scenarios/solar-24h-*.yaml: 8 kWh battery half charged at midnight, 15 km lowest altitude,
# 24 hours): a 12 kWh battery, a start at 0.75 state of charge, an 18 km night floor (the
# airframe's lowest altitude, which is also where the relay is lost), and 72 hours. 5 paired
# seeds per point; the trace keeps one period in 1000 (10 s) since only the summary is used.
#   relaysim sweep scenarios/reproduce/solar-sensitivity.yaml --out results/reproduce-solar
#   python scenarios/reproduce/solar_sensitivity.py       # the table of docs/reproduction.md
# The base is the winter file; the grid's summer date makes it solar-24h-summer (the two files
# differ only in start_utc, name and description).
base: ../solar-24h-winter.yaml
name: solar-sensitivity
strategies: [capf, capf-solar]
replications: 5
set: ["record.every_periods=1000"]
grid:
  start_utc: ["2026-06-21T00:00:00Z", "2026-12-21T00:00:00Z"]
zip:  # one row per variant: the first is the scenarios' own values
  energy.battery.capacity_wh: [8000, 12000, 8000, 8000, 8000]
  energy.battery.initial_soc: [0.5, 0.5, 0.75, 0.5, 0.5]
  energy.airframe.min_altitude_m: [15000, 15000, 15000, 18000, 15000]
  duration.control_periods: [8640000, 8640000, 8640000, 8640000, 25920000]
