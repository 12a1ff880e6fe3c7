# State of one UAV, as the UAV itself reports it (double integrator, eq. 5).
# Published by agent_node on /uav<i>/state (or by mavlink_bridge for plant: external).
# Frame: header.frame_id is the world frame ("map"): x east, y north, z up, metres.

uint8 ROLE_LEADER=0          # knows the maneuver A(t), b(t) (eq. 22)
uint8 ROLE_FOLLOWER=1        # reaches its target through the stress-matrix law

uint8 STATUS_OK=0            # flying, all inputs fresh
uint8 STATUS_DEGRADED=1      # flying, but some inputs (neighbours, transform) are stale
uint8 STATUS_CRASHED=2       # collided: stopped, no longer tracks, ignored by the others

std_msgs/Header header       # stamp: time of this sample (sim time in lockstep mode)
uint32 agent_id              # 1-based id as in scenario files; namespace is /uav<agent_id>
uint8 role                   # ROLE_*
uint8 status                 # STATUS_*
uint64 step                  # control step k this sample belongs to (state at t_k)
geometry_msgs/Point position         # p_i [m], world frame
geometry_msgs/Vector3 velocity       # v_i [m/s], world frame
geometry_msgs/Vector3 acceleration   # effective acceleration over the previous step [m/s^2] (RK4 mean slope, eqs. 16-17)
float64 apf_force            # |f_i^p| of eq. 15 at the last control evaluation [m/s^2]; the virtual leader slows as it grows
Auth auth                    # sender, sequence, stamp and Ed25519 signature (formation_ros.auth); empty signature = unsigned
