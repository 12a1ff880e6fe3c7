# Virtual leader (eq. 12): moves along the centroid of the planned configurations and slows
# the maneuver down as the agents' potential-field forces grow (section 3.2, last paragraph).
# Published by virtual_leader_node on /formation/virtual_leader.

std_msgs/Header header       # stamp: time t of this sample; frame_id: world frame
uint64 step                  # control step k this sample belongs to
geometry_msgs/Point position         # p_vl [m]
geometry_msgs/Vector3 velocity       # v_vl [m/s]
geometry_msgs/Vector3 acceleration   # a_vl [m/s^2]
float64 speed_scale          # dtau/dt currently applied to the maneuver, in [s_min, 1] [-]
float64 maneuver_time        # maneuver time tau [s]
float64 max_apf_force        # largest |f_i^p| reported by the agents that set speed_scale [m/s^2]
uint32[] agents             # 1-based ids of the agents whose state for this step was received (lockstep:
                             # the agents expected to step; an agent missing here timed out and is dropped)
uint32 epoch                 # replica term (formation launch --replicas): receivers accept only the newest
                             # term heard; 0 = the first active (and a single, unreplicated node)
Auth auth                    # sender, sequence, stamp and Ed25519 signature (formation_ros.auth); empty signature = unsigned
