# The bundled default for `relaysim run`: paper scenario 2 shortened to 3e5 control periods
# (3000 s, a little more than one full 2545.18 s system cycle), so it finishes in seconds.
extends: paper-s2.yaml
name: default
description: "Scenario 2 geometry, 3000 s: the quick-start run"
duration: {control_periods: 300000}
