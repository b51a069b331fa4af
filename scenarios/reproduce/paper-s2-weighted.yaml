# The weighted half of the scenario-2 experiment (Fig. 14); see paper-s2.yaml.
base: ../paper-s2-weighted.yaml
strategies: [fixed, capf]
replications: 10
