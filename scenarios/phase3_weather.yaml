name: phase3_weather
description: >
  phase3.yaml (paper section 5.3) in weather and with real navigation: a steady 8 m/s wind from
  the south, across the track (+x), moderate MIL-F-8785C Dryden turbulence (JSBSim's own model,
  for a JSBSim plant), and each agent planning from its navigation estimate - GNSS-like fixes
  at 5 Hz with position noise sigma 1.5 m and velocity noise 0.3 m/s per axis, 0.1 s old when
  they arrive, fused with the (ideal) IMU acceleration (formation_core.sensors). On the ideal
  point-mass plant only the sensors act (its acceleration tracking is perfect in any wind).
dt: 0.1
duration: 40.0
formation:
  # Zhao (IEEE TAC 2018) 7-agent example in nominal units; the maneuver A = scale * shape sizes it.
  nominal: [[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]   # agents 1-3 lead through the whole flight (section 5.1)
initial:
  positions: {random_box: {min: [-830, -30], max: [-770, 30], seed: 11, min_separation: 8.0}}
  velocities: {mean: [45.0, 0.0], std: 1.0, seed: 11}
maneuver:
  - {t: 0.0, A: [[10, 0], [0, 10]], b: [-808.57, 0.0]}
  - {t: 8.0, A: [[10, 0], [0, 10]], b: [-488.57, 0.0]}
  - {t: 16.0, A: [[10, 0], [0, 5]], b: [-168.57, 22.0]}
  - {t: 24.0, A: [[10, 0], [0, 5]], b: [151.43, 24.0]}
  - {t: 32.0, A: [[10, 0], [0, 10]], b: [471.43, 0.0]}
  - {t: 40.0, A: [[10, 0], [0, 10]], b: [791.43, 0.0]}
obstacles:
  - {id: obstacle1, rect: [-10, -5, 30, 6]}
  - {id: obstacle2, rect: [-10, -30, 30, 50]}
  - {id: obstacle3, rect: [-10, -40, 30, 6]}
limits: {v_min: 15.0, v_max: 80.0, u_max: 20.0}
agent_radius: 1.0
tracking_tolerance: 10.0
environment:
  wind: [0.0, 8.0, 0.0]          # east, north, up [m/s]: across the +x track
  turbulence: {model: dryden, severity: moderate, seed: 13}
sensors:
  position_sigma_m: 1.5
  velocity_sigma_mps: 0.3
  rate_hz: 5.0
  latency_s: 0.1
  seed: 13
