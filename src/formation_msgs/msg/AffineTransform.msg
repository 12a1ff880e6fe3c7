# Affine maneuver sample p_i*(t) = A(t) r_i + b(t) (eq. 22) with its time derivatives,
# broadcast by affine_planner_node on /formation/affine to the leaders.
# Leaders need p*, v* = dA r + db and a* = ddA r + ddb.

std_msgs/Header header       # stamp: the time t this sample is valid at; frame_id: world frame
uint64 step                  # control step k this sample belongs to
uint8 dimension              # d (2 or 3)
float64[] a                  # A(t), d*d entries, row-major [-]
float64[] b                  # b(t), d entries [m]
float64[] a_dot              # dA/dt, row-major [1/s]
float64[] b_dot              # db/dt [m/s]
float64[] a_ddot             # d2A/dt2, row-major [1/s^2]
float64[] b_ddot             # d2b/dt2 [m/s^2]
float64 maneuver_time        # maneuver time tau at which A, b were evaluated [s] (the virtual leader's clock)
float64 speed_scale          # dtau/dt applied to the derivatives above [-]
uint32 epoch                 # replica term (formation launch --replicas): receivers accept only the newest
                             # term heard; 0 = the first active (and a single, unreplicated node)
Auth auth                    # sender, sequence, stamp and Ed25519 signature (formation_ros.auth); empty signature = unsigned
