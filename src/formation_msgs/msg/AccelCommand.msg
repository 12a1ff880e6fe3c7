# The virtual control u_i agent i commands its aircraft ("Affine Formation Maneuver Control for
# Multi-Agent Based on Optimal Flight System", eqs. 1-4 and 16-18; DOI 10.3390/app14062292).
# Published by agent i on /uav<i>/cmd_accel and flown by its MAVLink bridge, which turns it into
# bank / load factor / thrust setpoints. Signed like every message the swarm acts on: only uav<i>
# may publish it (formation_ros.keys), so a rogue on the domain cannot steer an aircraft.

std_msgs/Header header       # stamp: lockstep, k dt of the step it commands (0 before the first step); real time, the
                             # agent's clock when it computed u; frame_id: world frame ("map")
uint32 agent_id              # 1-based id of the commanding agent (= the topic's uav<i>)
geometry_msgs/Vector3 acceleration  # u = (u_x, u_y, u_h) [m/s^2], saturated to the scenario's limits (eq. 18)
Auth auth                    # sender uav<i>; last field (formation_ros.auth)
