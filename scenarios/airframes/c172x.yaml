# Point-mass airframe of the JSBSim c172x (paper eqs. 1-2), identified from JSBSim
# 1.3.3's own trims at 300 m AMSL (ISA) by
#   formation airframe identify --aircraft c172x -o scenarios/airframes/c172x.yaml
# (mavlink_bridge.airframe_id; docs/jsbsim.md explains the method and shows the residuals).
# Fitted: cd0, k_induced, cl_alpha, cl0 (least squares over level/climb/descent/turn trims),
# alpha_max (reproduces JSBSim's stall speed), thrust_max / thrust_min (full-throttle / idle
# thrust at the cruise speed 60.3 m/s). mass and wing_area are JSBSim's.
# Not identified: bank_max 45 deg (ArduPlane's default roll limit 45 deg unless --bank-max-deg),
# n_max 3.8 / n_min -1.52 (FAR 23.337 normal category).
# Scenario limits (identified.limits): v_min 27.6 m/s, v_max 65.9 m/s,
# u_max 9.81 m/s^2 (sustained level turn at full throttle at cruise: n = 2.431,
# g sqrt(n^2 - 1) = 21.73 m/s^2, or a level turn at bank_max where less).
name: jsbsim-c172x
mass: 1124.91
wing_area: 16.1651
cd0: 0.0398424
k_induced: 0.0323216
cl_alpha: 9.27219
cl0: 0.297905
alpha_max: 0.242788
thrust_max: 2057.66
thrust_min: -210.528
bank_max: 0.785398
n_max: 3.8
n_min: -1.52
identified:
  aircraft: c172x
  altitude_m: 300.0
  jsbsim_version: 1.3.3
  thrust_curve:
    airspeed_mps: [21.2109, 26.17, 31.1291, 36.0882, 41.0472, 46.0063, 50.9654, 55.9244, 60.8835, 65.8426, 70.8017,
      75.7607]
    thrust_n: [1959.57, 2014.06, 2081.49, 2152.26, 2226.34, 2283.16, 2246.57, 2163.31, 2042.72, 1909.52, 1747.46,
      1588.54]
  idle_thrust_curve:
    airspeed_mps: [21.2109, 26.17, 31.1291, 36.0882, 41.0472, 46.0063, 50.9654, 55.9244, 60.8835, 65.8426, 70.8017,
      75.7607]
    thrust_n: [134.348, 95.6528, 58.6836, -21.8795, -112.16, -174.249, -195.001, -205.174, -211.285, -213.184, -214.707,
      -216.341]
  sustained_turn:
    airspeed_mps: [21.2109, 26.17, 31.1291, 36.0882, 41.0472, 46.0063, 50.9654, 55.9244, 60.8835, 65.8426, 70.8017,
      75.7607]
    load_factor: [1.0, 1.52226, 2.01308, 2.29457, 2.552, 2.76028, 2.81905, 2.71629, 2.37471, 1.62162, 0.0, 0.0]
  limits: {stall_speed_mps: 21.2109, v_min_mps: 27.5742, v_max_mps: 65.8789, v_max_thrust_mps: 67.7064, v_max_trim_mps: 65.8789,
    cruise_speed_mps: 60.2692, sustained_load_factor: 2.43148, u_max_sustained_mps2: 21.7347, u_max_mps2: 9.80665,
    along_track_accel_max_mps2: 0.491577, along_track_brake_mps2: -1.52475}
  residuals:
    fit_alpha_deg: {rms: 0.154466, max: 0.855505, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 50}
    fit_thrust_n: {rms: 26.4778, max: 74.8669, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 50}
    fit_thrust_accel_mps2: {rms: 0.0235377, max: 0.0665537, unit: m/s^2 (thrust residual / m), points: 50}
    validation_alpha_deg: {rms: 0.123343, max: 0.313101, unit: deg (model alpha at the trim's n vs JSBSim's alpha),
      points: 44}
    validation_thrust_n: {rms: 26.8366, max: 66.6424, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 44}
    validation_thrust_accel_mps2: {rms: 0.0238567, max: 0.0592425, unit: m/s^2 (thrust residual / m), points: 44}
    turn_alpha_deg: {rms: 0.186461, max: 0.855505, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 35}
    turn_thrust_n: {rms: 27.5157, max: 74.8669, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 35}
    turn_thrust_accel_mps2: {rms: 0.0244603, max: 0.0665537, unit: m/s^2 (thrust residual / m), points: 35}
    thrust_curve_n: {rms: 6.47215, max: 15.8048, unit: N (the table between its speeds vs JSBSim's engine), points: 11}
    idle_thrust_curve_n: {rms: 5.41854, max: 12.2871, unit: N (the table between its speeds vs JSBSim's engine),
      points: 11}
