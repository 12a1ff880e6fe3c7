name: phase2
description: >
  Paper section 5.2 (Phase II): local trajectory planning. The formation starts in the box
  [-50, -40] x [-60, -50] and follows the virtual leader at [5, 5] m/s; its desired path runs
  straight through the wall [-10, -5, 60, 6] (x, y, width, height), so the agents must plan
  their way around it (Algorithm 1). Speeds 1-15 m/s and accelerations up to 2 m/s^2 are the
  paper's; at this scale the formation is 15 m x 10 m (5 m per nominal unit).
dt: 0.1
duration: 40.0
formation:
  # Zhao (IEEE TAC 2018) 7-agent example in nominal units; the maneuver A = scale * shape sizes it.
  nominal: [[2, 0], [1, 1], [1, -1], [0, 1], [0, -1], [-1, 1], [-1, -1]]
  edges: [[1, 2], [1, 3], [3, 5], [5, 7], [6, 7], [4, 6], [2, 4], [2, 7], [3, 6], [1, 4], [4, 5], [1, 5]]
  leaders: [1, 2, 3]   # agents 1-3 lead through the whole flight (section 5.1)
initial:
  positions: {random_box: {min: [-50, -60], max: [-40, -50], seed: 3, min_separation: 2.5}}
  velocities: {speed: 5.0, heading_range: [0.0, 1.5707963], seed: 3}
maneuver:
  # Centroid of 5 r is (1.429, 0): b puts it at the centre of the start box, then moves at (5, 5) m/s.
  - {t: 0.0, A: [[5, 0], [0, 5]], b: [-46.429, -55.0]}
  - {t: 40.0, A: [[5, 0], [0, 5]], b: [153.571, 145.0]}
obstacles:
  - {id: wall, rect: [-10, -5, 60, 6]}
limits: {v_min: 1.0, v_max: 15.0, u_max: 2.0}
agent_radius: 0.5
tracking_tolerance: 10.0
controller:
  d_agent: 3.5
  separation_distance: 2.5
  separation_horizon: 2.0
  steer_margin: 1.0
  sensing_range: 10.0
  d_react: 12.0
  d_vl: 12.0
  lambda_io: 1.0
  lambda_ij: 1.0
  vl_force_ref: 0.5
  vl_s_min: 0.2
  obstacle_brake: 0.5   # stopping-distance constraint at the wall (docs/algorithm.md, section 5)
  detour: 0.3           # boundary following round the nearer end of the wall
  lambda_iv: 10.0       # stragglers pulled back towards the virtual leader (held-peak attraction)
  follower_recall: 3.0  # followers fall back to their own affine target after the split (D22)
  recall_limit: 10.0    # eq. 21's position error bounded: no saturated overshoot on the way back
  vl_detour: 2.0        # the virtual leader's centroid path re-planned round the wall's nearer end (D23)
