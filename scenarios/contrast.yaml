name: contrast
description: >
  Paper section 5.4 contrast test (Figure 10): the Phase I maneuver (Figure 7a) flown from the
  nominal configuration, with a sudden obstacle inserted between t = 13 s and t = 19 s on the
  planned path of agent 5. The classic affine maneuver has no obstacle awareness and flies into
  it; the proposed method avoids it.
dt: 0.1
duration: 40.0
formation:
  # Zhao (IEEE TAC 2018) 7-agent example in nominal units; the maneuver A = scale * shape sizes it.
  nominal: [[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]   # agents 1-3 lead through the whole flight (section 5.1)
initial:
  # In formation at p*(0) = 10 r_i, with offsets of up to 2 m, flying 45 m/s along +x.
  positions: [[21.2, 0.4], [9.3, 11.1], [10.8, -9.1], [-1.5, 10.6], [0.7, -11.4], [-9.2, 8.7], [-11.0, -10.3]]
  velocities: [[45, 0], [45, 0], [45, 0], [45, 0], [45, 0], [45, 0], [45, 0]]
maneuver: {preset: phase1, scale: 10.0, speed: 45.0}
obstacles:
  # Agent 5's planned position at t = 16 s is (720, -9.48): the circle sits on its path.
  - {id: sudden, circle: {center: [720.0, -9.5], radius: 3.0}, appear_at: 13.0, vanish_at: 19.0}
limits: {v_min: 15.0, v_max: 80.0, u_max: 20.0}
agent_radius: 1.0
tracking_tolerance: 10.0
