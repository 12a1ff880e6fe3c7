name: c172x_obstacles_weather
description: >
  c172x_obstacles.yaml in weather: 8 m/s of wind across the track (from the south), moderate
  Dryden turbulence (JSBSim's MIL-HDBK-1797 model), and each aircraft's position known through a
  navigation filter fed by fixes of sigma 1.5 m (0.3 m/s) at 5 Hz arriving 0.1 s late. The rest:
  an obstacle pass like Phase III (phase3.yaml) sized for seven Cessna 172s (JSBSim c172x,
  11 m span): Zhao's 7-agent formation at 30 m per nominal unit flies at 45 m/s between two
  200 m long blocks that leave an 80 m wide gap, shrinking the formation in y to 0.6 of its
  size (36 m wide) for the pass and back afterwards. The agents start from random positions
  within 10 m of their places. Limits from the identified airframe (scenarios/airframes/c172x.yaml,
  docs/jsbsim.md): v_min 32 m/s (1.3 x the 24.7 m/s stall with margin), v_max 55 m/s,
  u_max 3 m/s^2 (a 17 deg bank at 45 m/s), along track -0.9 .. +0.45 m/s^2 (idle drag and full
  throttle at 45 m/s, limits.u_along). Potential-field distances are scaled to the 60 m
  formation and the tracking gains halved for the aircraft's attitude lag (controller block).
dt: 0.1
duration: 40.0
formation:
  nominal: [[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]
initial:
  positions: [[58.2, 4.1], [33.5, 26.4], [27.1, -35.8], [3.9, 27.2], [-4.4, -25.7], [-33.6, 36.1], [-26.5, -24.2]]
  velocities: {mean: [45.0, 0.0], std: 0.5, seed: 7}
maneuver:
  - {t: 0.0, A: [[30, 0], [0, 30]], b: [0.0, 0.0]}
  - {t: 10.0, A: [[30, 0], [0, 30]], b: [450.0, 0.0]}
  - {t: 16.0, A: [[30, 0], [0, 18]], b: [720.0, 0.0]}
  - {t: 26.0, A: [[30, 0], [0, 18]], b: [1170.0, 0.0]}
  - {t: 32.0, A: [[30, 0], [0, 30]], b: [1440.0, 0.0]}
  - {t: 40.0, A: [[30, 0], [0, 30]], b: [1800.0, 0.0]}
obstacles:
  - {id: block_north, rect: [840, 40, 200, 60]}
  - {id: block_south, rect: [840, -100, 200, 60]}
limits: {v_min: 32.0, v_max: 55.0, u_max: 3.0, u_along: [-0.9, 0.45]}
agent_radius: 6.0
tracking_tolerance: 20.0
controller: {kp_leader: 0.5, kv_leader: 1.2, kp_follower: 0.5, kv_follower: 2.0, d_agent: 20.0, d_react: 25.0, d_vl: 150.0, sensing_range: 200.0, steer_margin: 8.0, separation_distance: 22.0, separation_horizon: 4.0, steer_horizon: 6.0}
environment:
  wind: [0.0, 8.0, 0.0]          # east, north, up [m/s]: across the +x track
  turbulence: {model: dryden, severity: moderate, seed: 13}
sensors:
  position_sigma_m: 1.5
  velocity_sigma_mps: 0.3
  rate_hz: 5.0
  latency_s: 0.1
  seed: 13
