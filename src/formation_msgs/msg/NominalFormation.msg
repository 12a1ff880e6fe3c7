# Nominal configuration r, graph and stress matrix Omega (eqs. 7-11), latched (reliable,
# transient-local) by affine_planner_node on /formation/nominal. A bag that holds this
# message can be analysed without the scenario file.

std_msgs/Header header       # stamp: time the plan was (re)computed; frame_id: world frame
string scenario              # scenario name
uint8 dimension              # d (2 or 3)
uint32[] agent_ids           # 1-based ids of the agents in the plan, in row order
float64[] nominal            # r, N*d entries, row-major [m]
uint32[] edges               # graph edges as consecutive pairs of 1-based ids (i1, j1, i2, j2, ...)
uint32[] leaders             # 1-based ids of the leaders
float64[] stress             # Omega, N*N entries, row-major [-]
float64 agent_radius         # collision radius of one agent [m]
float64 tracking_tolerance   # e_xmax for the track-accuracy metric [m]
float64 dt                   # control step [s]
string method                # "proposed" or "affine"
uint32 epoch                 # replica term of the planner that latched it (formation launch --replicas): receivers
                             # keep the newest term's, so a stale replica's latched copy is ignored by late joiners
Auth auth                    # sender, sequence, stamp and Ed25519 signature (formation_ros.auth); empty signature = unsigned
