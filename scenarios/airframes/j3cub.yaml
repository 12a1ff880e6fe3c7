# Point-mass airframe of the JSBSim J3Cub (paper eqs. 1-2), identified from JSBSim
# 1.3.3's own trims at 300 m AMSL (ISA) by
#   formation airframe identify --aircraft J3Cub -o scenarios/airframes/j3cub.yaml
# (mavlink_bridge.airframe_id; docs/jsbsim.md explains the method and shows the residuals).
# Fitted: cd0, k_induced, cl_alpha, cl0 (least squares over level/climb/descent/turn trims),
# alpha_max (reproduces JSBSim's stall speed), thrust_max / thrust_min (full-throttle / idle
# thrust at the cruise speed 41.1 m/s). mass and wing_area are JSBSim's.
# Not identified: bank_max 45 deg (ArduPlane's default roll limit 45 deg unless --bank-max-deg),
# n_max 3.8 / n_min -1.52 (FAR 23.337 normal category).
# Scenario limits (identified.limits): v_min 22.8 m/s, v_max 46.3 m/s,
# u_max 9.81 m/s^2 (sustained level turn at full throttle at cruise: n = 2.116,
# g sqrt(n^2 - 1) = 18.29 m/s^2, or a level turn at bank_max where less).
name: jsbsim-J3Cub
mass: 438.724
wing_area: 16.5832
cd0: 0.025339
k_induced: 0.0510451
cl_alpha: 5.96507
cl0: 0.599695
alpha_max: 0.137073
thrust_max: 676.319
thrust_min: -127.37
bank_max: 0.785398
n_max: 3.8
n_min: -1.52
identified:
  aircraft: J3Cub
  altitude_m: 300.0
  jsbsim_version: 1.3.3
  thrust_curve:
    airspeed_mps: [17.5391, 20.7819, 24.0247, 27.2675, 30.5103, 33.7531, 36.9959, 40.2387, 43.4815, 46.7243, 49.9672,
      53.21]
    thrust_n: [681.266, 707.145, 734.581, 746.893, 743.986, 730.08, 710.46, 684.408, 654.345, 626.385, 604.882,
      582.607]
  idle_thrust_curve:
    airspeed_mps: [17.5391, 20.7819, 24.0247, 27.2675, 30.5103, 33.7531, 36.9959, 40.2387, 43.4815, 46.7243, 49.9672,
      53.21]
    thrust_n: [74.9172, 58.0879, 42.0685, 14.3387, -27.2624, -90.0369, -112.333, -129.608, -121.289, -125.076, -125.799,
      -126.287]
  sustained_turn:
    airspeed_mps: [17.5391, 20.7819, 24.0247, 27.2675, 30.5103, 33.7531, 36.9959, 40.2387, 43.4815, 46.7243, 49.9672,
      53.21]
    load_factor: [1.0, 1.40397, 1.8763, 2.0871, 2.22934, 2.30155, 2.29422, 2.17419, 1.89361, 1.35478, 0.0, 0.0]
  limits: {stall_speed_mps: 17.5391, v_min_mps: 22.8008, v_max_mps: 46.2695, v_max_thrust_mps: 47.9831, v_max_trim_mps: 46.2695,
    cruise_speed_mps: 41.1112, sustained_load_factor: 2.1162, u_max_sustained_mps2: 18.2896, u_max_mps2: 9.80665,
    along_track_accel_max_mps2: 0.449169, along_track_brake_mps2: -1.38271}
  residuals:
    fit_alpha_deg: {rms: 0.309647, max: 0.986266, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 43}
    fit_thrust_n: {rms: 23.9799, max: 55.6182, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 43}
    fit_thrust_accel_mps2: {rms: 0.0546584, max: 0.126773, unit: m/s^2 (thrust residual / m), points: 43}
    validation_alpha_deg: {rms: 0.306187, max: 0.854588, unit: deg (model alpha at the trim's n vs JSBSim's alpha),
      points: 39}
    validation_thrust_n: {rms: 21.8623, max: 48.4244, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 39}
    validation_thrust_accel_mps2: {rms: 0.0498317, max: 0.110376, unit: m/s^2 (thrust residual / m), points: 39}
    turn_alpha_deg: {rms: 0.365463, max: 0.986266, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 28}
    turn_thrust_n: {rms: 20.9547, max: 45.3465, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 28}
    turn_thrust_accel_mps2: {rms: 0.047763, max: 0.10336, unit: m/s^2 (thrust residual / m), points: 28}
    thrust_curve_n: {rms: 2.53286, max: 7.63892, unit: N (the table between its speeds vs JSBSim's engine), points: 11}
    idle_thrust_curve_n: {rms: 4.04812, max: 7.37144, unit: N (the table between its speeds vs JSBSim's engine),
      points: 11}
