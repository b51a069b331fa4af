# Reproduces the paper's scenario 3 (Fig. 15): CAPF with cooperative-game weights against
# CAPF, full length (2e6 control periods), 10 paired seeds.
#   relaysim sweep scenarios/reproduce/paper-s3.yaml --out results/reproduce-s3
#   relaysim report results/reproduce-s3 --out docs/figures/s3
base: ../paper-s3.yaml
strategies: [capf, capf-game]
replications: 10
