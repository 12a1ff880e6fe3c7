name: c172x_contrast
description: >
  The contrast test (contrast.yaml, paper section 5.4) sized for seven Cessna 172s (JSBSim
  c172x, 11 m span): Zhao's 7-agent formation at 30 m per nominal unit (60 m between the lead
  and the tail pair), the Phase I schedule with gentler shape changes (shrink to 0.7, rotation
  15 deg, shear 0.25) at 45 m/s, and a sudden 12 m obstacle on agent 5's planned path from
  t = 11 s to t = 19 s (about 5 s of warning). Limits from the identified airframe
  (scenarios/airframes/c172x.yaml, docs/jsbsim.md): stall 24.7 m/s clean at 300 m, v_min = 32 m/s
  (1.3 x stall), v_max 55 m/s (below the level-flight maximum), u_max 3 m/s^2 (a 17 deg
  bank at 45 m/s: a C172's sustained turn at its cruise power has n = 1.4, so 3 m/s^2 leaves the
  autopilot margin; along track the aircraft accelerates at under 0.6 m/s^2 and brakes at
  about 0.7 m/s^2, which the bridge's report shows as realisation error). Potential-field
  distances are scaled to the 60 m formation, and the tracking gains halved for the aircraft's attitude lag (controller block).
dt: 0.1
duration: 40.0
formation:
  nominal: [[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]
initial:
  # In formation at p*(0) = 30 r_i, with offsets of up to 3 m, flying 45 m/s along +x.
  positions: [[61.5, 0.9], [28.2, 32.1], [31.8, -27.4], [-2.1, 31.6], [1.4, -32.2], [-28.9, 27.3], [-31.7, -30.8]]
  velocities: [[45, 0], [45, 0], [45, 0], [45, 0], [45, 0], [45, 0], [45, 0]]
maneuver: {preset: phase1, scale: 30.0, speed: 45.0, shrink: 0.7, angle: 0.2618, shear_k: 0.25}
obstacles:
  - {id: sudden, circle: {center: [720.0, -21.0], radius: 12.0}, appear_at: 11.0, vanish_at: 19.0}
limits: {v_min: 32.0, v_max: 55.0, u_max: 3.0, u_along: [-0.9, 0.45]}
agent_radius: 6.0
tracking_tolerance: 20.0
controller: {kp_leader: 0.5, kv_leader: 1.2, kp_follower: 0.5, kv_follower: 2.0, d_agent: 20.0, d_react: 25.0, d_vl: 150.0, sensing_range: 200.0, steer_margin: 8.0, separation_distance: 22.0, separation_horizon: 4.0, steer_horizon: 6.0}
