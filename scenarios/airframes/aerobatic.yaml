# Aerobatic ("3D") variant of the default airframe: the airframe `formation launch --plant
# mavlink` flies unless --airframe says otherwise. It can realise the whole acceleration box
# the shipped scenarios command (|u| <= u_max = 20 m/s^2 in every direction at the speeds they
# fly), which is the paper's premise for eqs. 1-4 (the flight system realises the planned
# acceleration), so a MAVLink run measures the chain (bridge, MAVLink, latency), not the
# airframe. Same aerodynamics and mass as the default airframe (comments below), but:
#   thrust_max 600 N, T/W 2.4: (600 - 57) N / 25 kg = 21.7 m/s^2 along track at 45 m/s
#     (16.8 m/s^2 at v_max = 80 m/s); 3D aerobatic electric models fly at T/W 1.5-2.5;
#   thrust_min -500 N: the reversed symmetric 3D propeller (reversible ESC) gives most of its
#     forward thrust, (500 + 57) N / 25 kg = 22.3 m/s^2 of braking at 45 m/s;
#   bank_max 70 deg and n_max 4.5: lateral g tan(70 deg) = 27 m/s^2 >= u_max.
# The agile airframe (300 N / -150 N: 9.7 m/s^2 forward, 8.3 m/s^2 braking) costs phase3
# 4.5 points on the ideal plant already (benchmarks/airframe_envelope.py, docs/mavlink.md).

# Default airframe of the point-mass model (paper eqs. 1-2, drag D = q S (CD0 + k CL^2)).
#
# A generic 25 kg, 3.5 m span small fixed-wing UAV (piston or electric, tractor
# propeller), sized from textbook relations rather than copied from one product;
# every number says where it comes from.  Derived figures (sea-level ISA):
#   aspect ratio AR = b^2 / S = 3.5^2 / 1.5 = 8.17
#   CL_max = cl0 + cl_alpha * alpha_max = 1.33  ->  stall speed 14.2 m/s (16.4 m/s at 3 km)
#   max L/D = 1 / (2 sqrt(cd0 k)) = 13.1 at 18.4 m/s
#   level-flight drag: 28 N at 30 m/s, 57 N at 45 m/s, 70 N at 50 m/s (53 N at 50 m/s, 3 km)
# so cruise is 30-45 m/s and thrust_max (below) holds 50 m/s with margin and climbs.
# Units: SI, angles in radians.  Loaded by formation_core.flight.default_airframe().

name: aerobatic-25kg-fixed-wing

# [kg] Take-off mass of the 25 kg class (design point of the formation stack).
mass: 25.0

# [m^2] Wing reference area; with a 3.5 m span gives AR = 8.17 and a wing
# loading of 16.7 kg/m^2, typical of small long-endurance UAVs.
wing_area: 1.5

# [-] Zero-lift (parasite) drag coefficient.  Raymer, "Aircraft Design: A
# Conceptual Approach", ch. 12: CD0 ~ 0.02-0.03 for clean light aircraft; the
# upper end is taken for an exposed fuselage, payload turret and fixed gear.
cd0: 0.030

# [-] Induced-drag factor k = 1 / (pi e AR) with Oswald efficiency e = 0.8
# (Raymer ch. 12 estimate for a straight, moderate-AR wing): 1 / (pi 0.8 8.17).
k_induced: 0.0487

# [1/rad] Finite-wing lift-curve slope from the Helmbold relation
# a = 2 pi AR / (2 + sqrt(AR^2 + 4)) with AR = 8.17.
cl_alpha: 4.93

# [-] Lift coefficient at zero angle of attack of a cambered low-speed airfoil
# (zero-lift angle about -3.5 deg, e.g. NACA 4412-like sections).
cl0: 0.30

# [rad] Stall angle of attack, 12 deg (typical clean-wing value of such airfoils
# at UAV Reynolds numbers); gives CL_max = 1.33 and CL_min = -0.73.
alpha_max: 0.2094

# [N] Maximum (static) thrust, T/W = 2.4 (see the header; the default airframe's
# 100 N, T/W 0.41, only holds 50 m/s with a 6 m/s climb to spare).
thrust_max: 600.0

# [N] Reverse thrust of the reversible propeller (5/6 of the forward static thrust).
thrust_min: -500.0

# [rad] Bank limit, 70 deg (the default airframe's 45 deg is ArduPlane's default
# roll limit); a level turn at 70 deg needs n = 2.92.
bank_max: 1.2217

# [-] Limit load factors: +4.5 (aerobatic category +6.0, derated; the default
# airframe has the FAR 23.337 normal category's +3.8) and -0.4 * 3.8.
n_max: 4.5
n_min: -1.52
