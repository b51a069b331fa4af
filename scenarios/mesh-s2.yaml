# Paper scenario 2 with two relays (issue 22; docs/model.md, "Several relays"): one near the
# ground station, one near the mission area, 180 km apart, each on a fixed 5 km orbit around
# its start by default. The ground station is served by the relay it hears best (gs-side), the
# mission UAVs by theirs (uav-side), and their traffic crosses the relay-to-relay link.
extends: paper-s2.yaml
name: mesh-s2
description: "Scenario 2 with two relays: 100 km and 280 km from the ground station"
strategy: fixed
relays:
  - {id: gs-side, start_xy_m: [100000, 0], altitude_m: 20000, speed_mps: 25, start_heading_deg: 90}
  - {id: uav-side, start_xy_m: [280000, 0], altitude_m: 20000, speed_mps: 25, start_heading_deg: 90}
