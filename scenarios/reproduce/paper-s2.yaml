# Reproduces the paper's scenario 2 (Figs. 13-14): CAPF against the fixed cruise orbit with
# w = 1 and with w_0 = 1, w_i in (0, 1), full length (6e6 control periods), 10 paired seeds.
#   relaysim sweep scenarios/reproduce/paper-s2.yaml --out results/reproduce-s2
#   relaysim sweep scenarios/reproduce/paper-s2-weighted.yaml --out results/reproduce-s2
#   relaysim report results/reproduce-s2 --out docs/figures/s2
base: ../paper-s2.yaml
strategies: [fixed, capf]
replications: 10
