name: phase1
description: >
  Paper section 5.1 (Phase I): seven agents start at random in a box and form the nominal
  configuration, then the formation scales in y (shrink at 6 s, enlarge at 13 s), rotates
  (from 19 s and 24 s) and shears (28 s and 36 s) while translating at 45 m/s. No obstacles.
  Values the paper leaves open are documented in docs/scenarios.md ("Shipped scenarios").
dt: 0.1
duration: 40.0
formation:
  # Zhao (IEEE TAC 2018) 7-agent example in nominal units; the maneuver A = scale * shape sizes it.
  nominal: [[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]   # agents 1-3 lead through the whole flight (section 5.1)
initial:
  # The paper's box [-3, 3] m x [-3, 3] m with headings in [-pi/2, pi/2] at 45 m/s would put
  # aircraft 1 m apart on collision courses closing at 90 m/s: no controller can separate
  # them in the 0.01 s left. Here: the box is [-6, 6] nominal units (scale 10 m / unit), agents
  # at least 20 m apart, headings in [-pi/4, pi/4] (docs/scenarios.md, "Shipped scenarios").
  positions: {random_box: {min: [-60, -60], max: [60, 60], seed: 7, min_separation: 20.0}}
  velocities: {speed: 45.0, heading_range: [-0.7853982, 0.7853982], seed: 7}
maneuver: {preset: phase1, scale: 10.0, speed: 45.0}
obstacles: []
limits: {v_min: 15.0, v_max: 80.0, u_max: 20.0}
agent_radius: 1.0
tracking_tolerance: 10.0
