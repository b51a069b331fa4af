# Paper scenario 3 (Section V.C, Fig. 15): the scenario-2 paths, 2e6 periods, Table 1,
# initial weights 1, for CAPF with cooperative-game weights (Algorithm 2) against CAPF.
extends: paper-s2.yaml
name: paper-s3
description: "Scenario 3: scenario-2 paths, Table 1, capf-game vs capf"
strategy: capf-game
duration: {control_periods: 2000000}
rates: table1
