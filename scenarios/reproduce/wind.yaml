# Paper scenario 2 in a steady wind (docs/reproduction.md, "Wind"; issue 17): fixed, capf,
# capf-game and static-best at 0, 5, 10, 15, 20, 25 and 30 m/s, blowing towards the mission UAVs
# (east, +x: from the ground station at the origin towards the UAVs at x = 330-380 km) and towards
# the ground station (west, -x). 3 paired seeds (1-3: the same fading for every strategy and wind),
# paper-s2's full length (6e6 control periods, 60,000 s; the 156 runs take about five minutes with
# --jobs 2 on two shared cores); the trace keeps one period in 1000 (10 s). The wind is the mean
# only: no gusts and no estimation error (a steady wind of the given speed; paper-s2-wind has the
# gusts). Still air is the one 0 m/s row ([0, 0], the same for both directions).
#   relaysim sweep scenarios/reproduce/wind.yaml --out results/reproduce-wind --jobs 2
#   python scenarios/reproduce/wind.py            # the table and docs/figures/wind/ranking.png
base: ../paper-s2.yaml
name: wind
strategies: [fixed, capf, capf-game, static-best]
replications: 3
set: ["record.every_periods=1000"]
zip:  # the wind's mean vector [east, north] m/s: still air, then towards the UAVs and the GS
  wind.mean_mps:
    - [0, 0]
    - [5, 0]
    - [10, 0]
    - [15, 0]
    - [20, 0]
    - [25, 0]
    - [30, 0]
    - [-5, 0]
    - [-10, 0]
    - [-15, 0]
    - [-20, 0]
    - [-25, 0]
    - [-30, 0]
