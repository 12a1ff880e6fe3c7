# Running formation quality, published by affine_planner_node on /formation/metrics.
# Same definitions as metrics.json (docs/scenarios.md).

std_msgs/Header header       # stamp: time of the last sample included
uint64 step                  # last control step included
float64 tracking_error_rms   # RMS of |p_i - p_i*| over non-crashed agents at this step [m]
float64 tracking_error_max   # max of |p_i - p_i*| at this step [m]
float64 track_accuracy_pct   # share of samples so far with |p_i - p_i*| <= tracking tolerance [%]
float64 min_interagent_distance  # smallest distance between two non-crashed agents at this step [m]
float64 min_obstacle_clearance   # smallest signed clearance to an active obstacle minus agent radius [m]; +inf if none
uint32 collisions            # collision events so far
uint32 agents_alive          # agents publishing and not crashed
