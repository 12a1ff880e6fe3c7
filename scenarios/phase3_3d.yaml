name: phase3_3d
description: >
  A 3-D formation (d = 3) of 8 agents led by 4 non-coplanar leaders (agents 1-4: the d + 1 = 4
  affinely independent leaders of Lemmas 1-3 in 3-D) stands up from a flat random start, then
  climbs 15 m while it flies at 40 m/s through an 18 m gap between two walls (vertical prisms:
  y outside [-9, 9] for x in [-10, 20]) that its 30 m wide nominal shape cannot pass. The
  maneuver trades width for height (A squeezes y by 0.35 and stretches z by 1.8): relative to
  the centroid the top agent rises and the bottom one sinks 8 m while the formation passes,
  then it recovers its width. The planned flight-path angles stay below 10.2 deg, within the
  default airframe's steady climb (12.8 deg at 40 m/s). docs/scenarios.md, "A 3-D scenario".
dt: 0.1
duration: 24.0
formation:
  # Nominal units; the maneuver A = 10 * shape sizes it. Agents 1-3 span z = 0, agent 4 is above it.
  nominal:
    - [2.0, 0.0, 0.0]
    - [0.0, 1.5, 0.0]
    - [0.0, -1.5, 0.0]
    - [0.0, 0.0, 1.0]
    - [0.0, 0.0, -1.0]
    - [-1.0, 1.0, 0.5]
    - [-1.0, -1.0, 0.5]
    - [-2.0, 0.0, -0.5]
  edges: [[1, 2], [1, 3], [1, 4], [1, 5], [2, 3], [2, 4], [2, 5], [2, 6], [3, 4], [3, 5], [3, 7],
          [4, 6], [4, 7], [5, 6], [5, 7], [5, 8], [6, 7], [6, 8], [7, 8], [4, 8], [1, 6], [1, 7]]
  leaders: [1, 2, 3, 4]
initial:
  positions: {random_box: {min: [-590, -30, 95], max: [-530, 30, 105], seed: 11, min_separation: 8.0}}
  velocities: {mean: [45.0, 0.0, 0.0], std: 1.0, seed: 11}
maneuver:
  - {t: 0.0, A: [[10, 0, 0], [0, 10, 0], [0, 0, 10]], b: [-560.0, 0.0, 100.0]}
  - {t: 6.0, A: [[10, 0, 0], [0, 10, 0], [0, 0, 10]], b: [-320.0, 0.0, 100.0]}
  - {t: 12.0, A: [[10, 0, 0], [0, 3.5, 0], [0, 0, 18]], b: [-80.0, 0.0, 115.0]}
  - {t: 16.0, A: [[10, 0, 0], [0, 3.5, 0], [0, 0, 18]], b: [80.0, 0.0, 115.0]}
  - {t: 22.0, A: [[10, 0, 0], [0, 10, 0], [0, 0, 10]], b: [320.0, 0.0, 115.0]}
  - {t: 24.0, A: [[10, 0, 0], [0, 10, 0], [0, 0, 10]], b: [400.0, 0.0, 115.0]}
obstacles:
  - {id: wall_north, rect: [-10, 9, 30, 40]}
  - {id: wall_south, rect: [-10, -49, 30, 40]}
limits: {v_min: 15.0, v_max: 80.0, u_max: 20.0}
agent_radius: 1.0
tracking_tolerance: 10.0
