# The maneuver as keyframes of A(t), b(t) (eq. 22), latched (reliable, transient-local) by
# affine_planner_node on /formation/maneuver. The virtual leader moves along its centroid;
# a SetManeuver call publishes a new revision.

std_msgs/Header header       # stamp: time the maneuver was (re)set
uint32 revision              # 0 for the scenario's maneuver, +1 per accepted SetManeuver
uint8 dimension              # d (2 or 3)
AffineKeyframe[] keyframes   # strictly increasing maneuver times
uint32 epoch                 # replica term of the planner that latched it (formation launch --replicas): receivers
                             # keep the newest term's, so a stale replica's latched copy is ignored by late joiners
Auth auth                    # sender, sequence, stamp and Ed25519 signature (formation_ros.auth); empty signature = unsigned
