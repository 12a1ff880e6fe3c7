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
cd0: 0.0398404
k_induced: 0.0323191
cl_alpha: 9.27202
cl0: 0.297924
alpha_max: 0.24279
thrust_max: 2056.94
thrust_min: -210.525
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
    thrust_n: [1959.59, 2014.1, 2081.54, 2152.32, 2226.42, 2283.0, 2246.14, 2162.39, 2041.62, 1907.72, 1745.41,
      1586.15]
  idle_thrust_curve:
    airspeed_mps: [21.2109, 26.17, 31.1291, 36.0882, 41.0472, 46.0063, 50.9654, 55.9244, 60.8835, 65.8426, 70.8017,
      75.7607]
    thrust_n: [134.314, 95.6077, 58.6039, -22.1357, -112.427, -174.422, -195.09, -205.215, -211.296, -213.187, -214.71,
      -216.345]
  sustained_turn:
    airspeed_mps: [21.2109, 26.17, 31.1291, 36.0882, 41.0472, 46.0063, 50.9654, 55.9244, 60.8835, 65.8426, 70.8017,
      75.7607]
    load_factor: [1.0, 1.52226, 2.0132, 2.29472, 2.55219, 2.76027, 2.81874, 2.71519, 2.37284, 1.61607, 0.0, 0.0]
  thrust_map:
    airspeed_mps: [21.2109, 26.17, 31.1291, 36.0882, 41.0472, 46.0063, 50.9654, 55.9244, 60.8835, 65.8426, 70.8017,
      75.7607]
    throttle: [0.0, 0.25, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
    thrust_n:
    - [134.314, 95.6077, 58.6039, -22.1357, -112.427, -174.422, -195.09, -205.215, -211.296, -213.187, -214.71,
      -216.345]
    - [325.308, 286.703, 235.811, 190.291, 149.55, 107.225, -4.29045, -175.749, -305.014, -347.693, -370.394, -384.982]
    - [643.831, 647.733, 621.642, 573.043, 508.98, 452.176, 401.656, 356.629, 311.755, 266.021, 200.459, 39.1408]
    - [837.373, 861.118, 859.046, 828.823, 778.754, 709.942, 646.56, 586.001, 539.675, 494.091, 448.08, 401.412]
    - [1094.84, 1128.45, 1163.67, 1158.49, 1130.99, 1081.19, 1013.04, 938.972, 877.598, 814.336, 767.004, 721.844]
    - [1425.8, 1470.23, 1517.33, 1566.85, 1568.9, 1554.09, 1503.28, 1446.77, 1370.14, 1293.39, 1232.49, 1169.78]
    - [1781.98, 1833.8, 1894.5, 1957.65, 2024.14, 2035.78, 2028.41, 1989.28, 1939.69, 1805.74, 1643.26, 1484.79]
    - [1959.59, 2014.1, 2081.54, 2152.32, 2226.42, 2283.0, 2246.14, 2162.39, 2041.62, 1907.72, 1745.41, 1586.15]
  limits: {stall_speed_mps: 21.2109, v_min_mps: 27.5742, v_max_mps: 65.8789, v_max_thrust_mps: 67.6846, v_max_trim_mps: 65.8789,
    cruise_speed_mps: 60.2547, sustained_load_factor: 2.43102, u_max_sustained_mps2: 21.7298, u_max_mps2: 9.80665,
    along_track_accel_max_mps2: 0.491555, along_track_brake_mps2: -1.52413}
  residuals:
    fit_alpha_deg: {rms: 0.154558, max: 0.862814, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 50}
    fit_thrust_n: {rms: 26.443, max: 75.7299, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 50}
    fit_thrust_accel_mps2: {rms: 0.0235068, max: 0.0673209, unit: m/s^2 (thrust residual / m), points: 50}
    validation_alpha_deg: {rms: 0.122682, max: 0.310498, unit: deg (model alpha at the trim's n vs JSBSim's alpha),
      points: 44}
    validation_thrust_n: {rms: 26.7586, max: 67.2014, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 44}
    validation_thrust_accel_mps2: {rms: 0.0237874, max: 0.0597394, unit: m/s^2 (thrust residual / m), points: 44}
    turn_alpha_deg: {rms: 0.186935, max: 0.862814, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 35}
    turn_thrust_n: {rms: 27.643, max: 75.7299, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 35}
    turn_thrust_accel_mps2: {rms: 0.0245735, max: 0.0673209, unit: m/s^2 (thrust residual / m), points: 35}
    thrust_curve_n: {rms: 6.52201, max: 15.7284, unit: N (the table between its speeds vs JSBSim's engine), points: 11}
    idle_thrust_curve_n: {rms: 5.37948, max: 12.2112, unit: N (the table between its speeds vs JSBSim's engine),
      points: 11}
    thrust_map_throttle: {rms: 0.00626979, max: 0.0263963, unit: '- (throttle the map gives for a trim''s thrust
        vs JSBSim''s trimmed throttle)', points: 94}
