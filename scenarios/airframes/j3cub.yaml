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
# u_max 9.81 m/s^2 (sustained level turn at full throttle at cruise: n = 2.113,
# g sqrt(n^2 - 1) = 18.26 m/s^2, or a level turn at bank_max where less).
name: jsbsim-J3Cub
mass: 438.724
wing_area: 16.5832
cd0: 0.0251963
k_induced: 0.0516265
cl_alpha: 6.13793
cl0: 0.605189
alpha_max: 0.132317
thrust_max: 676.039
thrust_min: -127.443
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
    thrust_n: [681.278, 707.16, 734.6, 746.868, 743.946, 729.942, 710.274, 684.063, 653.911, 625.874, 604.279, 581.901]
  idle_thrust_curve:
    airspeed_mps: [17.5391, 20.7819, 24.0247, 27.2675, 30.5103, 33.7531, 36.9959, 40.2387, 43.4815, 46.7243, 49.9672,
      53.21]
    thrust_n: [74.9037, 58.0717, 42.0431, 14.2506, -27.3327, -90.1468, -112.407, -129.666, -121.31, -125.082, -125.801,
      -126.288]
  sustained_turn:
    airspeed_mps: [17.5391, 20.7819, 24.0247, 27.2675, 30.5103, 33.7531, 36.9959, 40.2387, 43.4815, 46.7243, 49.9672,
      53.21]
    load_factor: [1.0, 1.40397, 1.8763, 2.0772, 2.21951, 2.29233, 2.28666, 2.16939, 1.89444, 1.36842, 0.0, 0.0]
  thrust_map:
    airspeed_mps: [17.5391, 20.7819, 24.0247, 27.2675, 30.5103, 33.7531, 36.9959, 40.2387, 43.4815, 46.7243, 49.9672,
      53.21]
    throttle: [0.0, 0.25, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
    thrust_n:
    - [74.9037, 58.0717, 42.0431, 14.2506, -27.3327, -90.1468, -112.407, -129.666, -121.31, -125.082, -125.801,
      -126.288]
    - [168.988, 147.958, 126.216, 107.411, 90.4141, 72.9684, 44.3439, -13.3479, -104.571, -178.67, -192.875, -201.613]
    - [317.996, 310.221, 291.777, 265.8, 240.688, 217.089, 198.612, 180.904, 162.969, 144.736, 126.077, 71.9166]
    - [394.466, 395.729, 385.158, 365.654, 337.643, 310.765, 286.759, 265.351, 248.035, 230.119, 212.185, 193.926]
    - [479.576, 497.06, 492.149, 479.275, 459.163, 430.306, 401.08, 377.293, 352.589, 334.629, 317.517, 299.93]
    - [571.076, 592.096, 606.466, 601.748, 586.955, 566.679, 537.768, 507.062, 482.614, 458.735, 435.978, 420.414]
    - [648.902, 673.34, 699.276, 703.539, 700.041, 680.99, 660.763, 630.965, 600.267, 576.079, 553.42, 529.955]
    - [681.278, 707.16, 734.6, 746.868, 743.946, 729.942, 710.274, 684.063, 653.911, 625.874, 604.279, 581.901]
  limits: {stall_speed_mps: 17.5391, v_min_mps: 22.8008, v_max_mps: 46.2695, v_max_thrust_mps: 48.0599, v_max_trim_mps: 46.2695,
    cruise_speed_mps: 41.1017, sustained_load_factor: 2.11325, u_max_sustained_mps2: 18.2568, u_max_mps2: 9.80665,
    along_track_accel_max_mps2: 0.452866, along_track_brake_mps2: -1.37854}
  residuals:
    fit_alpha_deg: {rms: 0.344645, max: 1.05709, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 44}
    fit_thrust_n: {rms: 23.4338, max: 56.8215, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 44}
    fit_thrust_accel_mps2: {rms: 0.0534135, max: 0.129515, unit: m/s^2 (thrust residual / m), points: 44}
    validation_alpha_deg: {rms: 0.30663, max: 0.694758, unit: deg (model alpha at the trim's n vs JSBSim's alpha),
      points: 40}
    validation_thrust_n: {rms: 21.0847, max: 48.402, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 40}
    validation_thrust_accel_mps2: {rms: 0.0480593, max: 0.110325, unit: m/s^2 (thrust residual / m), points: 40}
    turn_alpha_deg: {rms: 0.366888, max: 1.05709, unit: deg (model alpha at the trim's n vs JSBSim's alpha), points: 29}
    turn_thrust_n: {rms: 17.3377, max: 37.0694, unit: N (model D + m g sin(gamma) vs JSBSim's thrust), points: 29}
    turn_thrust_accel_mps2: {rms: 0.0395186, max: 0.0844937, unit: m/s^2 (thrust residual / m), points: 29}
    thrust_curve_n: {rms: 2.52199, max: 7.62047, unit: N (the table between its speeds vs JSBSim's engine), points: 11}
    idle_thrust_curve_n: {rms: 4.07027, max: 7.43719, unit: N (the table between its speeds vs JSBSim's engine),
      points: 11}
    thrust_map_throttle: {rms: 0.00593708, max: 0.0252796, unit: '- (throttle the map gives for a trim''s thrust
        vs JSBSim''s trimmed throttle)', points: 84}
