# All obstacles known to the obstacle server, active or scheduled. Latched (reliable,
# transient-local) on /formation/obstacles so late joiners get the current set.

std_msgs/Header header       # stamp: time of this snapshot; frame_id: world frame
Obstacle[] obstacles
Auth auth                    # sender, sequence, stamp and Ed25519 signature (formation_ros.auth); empty signature = unsigned
