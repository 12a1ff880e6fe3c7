name: j3cub_obstacles
description: >
  c172x_obstacles.yaml for seven Piper J-3 Cubs (JSBSim J3Cub, 10.7 m span), the second
  aircraft: the same formation, gap and shrink, flown at 30 m/s (the obstacles and keyframes
  scaled by 2/3 in x so the pass comes at the same times). Limits from the identified airframe
  (scenarios/airframes/j3cub.yaml, docs/jsbsim.md): stall 17.5 m/s, v_min 24 m/s (above
  1.3 x stall), v_max 38 m/s (below the 46 m/s level maximum), u_max 3 m/s^2 (a 17 deg bank),
  along track -0.9 .. +0.4 m/s^2 (idle drag and full throttle at 30 m/s, limits.u_along). Potential-field distances are scaled to the 60 m
  formation and the tracking gains halved for the aircraft's attitude lag (controller block).
dt: 0.1
duration: 40.0
formation:
  nominal: [[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]
initial:
  positions: [[58.2, 4.1], [33.5, 26.4], [27.1, -35.8], [3.9, 27.2], [-4.4, -25.7], [-33.6, 36.1], [-26.5, -24.2]]
  velocities: {mean: [30.0, 0.0], std: 0.5, seed: 7}
maneuver:
  - {t: 0.0, A: [[30, 0], [0, 30]], b: [0.0, 0.0]}
  - {t: 10.0, A: [[30, 0], [0, 30]], b: [300.0, 0.0]}
  - {t: 16.0, A: [[30, 0], [0, 18]], b: [480.0, 0.0]}
  - {t: 26.0, A: [[30, 0], [0, 18]], b: [780.0, 0.0]}
  - {t: 32.0, A: [[30, 0], [0, 30]], b: [960.0, 0.0]}
  - {t: 40.0, A: [[30, 0], [0, 30]], b: [1200.0, 0.0]}
obstacles:
  - {id: block_north, rect: [560, 40, 133, 60]}
  - {id: block_south, rect: [560, -100, 133, 60]}
limits: {v_min: 24.0, v_max: 38.0, u_max: 3.0, u_along: [-0.9, 0.4]}
agent_radius: 6.0
tracking_tolerance: 20.0
controller: {kp_leader: 0.5, kv_leader: 1.2, kp_follower: 0.5, kv_follower: 2.0, d_agent: 20.0, d_react: 25.0, d_vl: 150.0, sensing_range: 200.0, steer_margin: 8.0, separation_distance: 22.0, separation_horizon: 4.0, steer_horizon: 6.0}
