# Attitude autopilot gains of the JSBSim J3Cub (mavlink_bridge.autopilot, ArduPlane's
# roll / pitch / yaw controller structure). Tuned on JSBSim's J3Cub at 30 m/s, 300 m; the step
# responses they give are in docs/jsbsim.md, reproduced by
#   python -m mavlink_bridge.autopilot_steps --aircraft J3Cub --gains scenarios/airframes/J3Cub_autopilot.yaml
name: J3Cub
roll_tau: 0.5          # [s] roll angle error -> rate demand
roll_rate_max: 0.785   # [rad/s] 45 deg/s
roll_p: 0.4
roll_i: 1.0
roll_ff: 0.6
roll_imax: 0.3
pitch_tau: 0.5
pitch_rate_max: 0.349  # [rad/s] 20 deg/s
pitch_p: 1.0
pitch_i: 3.0
pitch_ff: 0.5
pitch_imax: 0.6
yaw_damp: 1.0
yaw_beta: 1.0
yaw_i: 0.5
yaw_imax: 0.3
throttle_slew: 2.0     # [1/s] full travel in 0.5 s
scaling_speed: 30.0    # [m/s] speed at which the gains above hold
