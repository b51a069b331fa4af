# Reproduces the paper's scenario 1 (Figs. 10-12): CAPF against the fixed cruise orbit,
# full length (1.6e6 control periods), 10 paired seeds.
#   relaysim sweep scenarios/reproduce/paper-s1.yaml --out results/reproduce-s1
#   relaysim report results/reproduce-s1 --out docs/figures/s1
base: ../paper-s1.yaml
strategies: [fixed, capf]
replications: 10
