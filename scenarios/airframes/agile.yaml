# Agile variant of the default airframe for formation flight through MAVLink
# (`formation launch --plant mavlink` uses it unless --airframe says otherwise).
# Same aerodynamics as formation_core's default airframe (comments below), but:
#   thrust_max 300 N (T/W 1.2, an aerobatic electric airframe) so the along-track
#     acceleration the shipped scenarios ask for (a few m/s^2 at 45 m/s) is there;
#   bank_max 70 deg and n_max 4.5 (aerobatic category limit 6.0 derated) so the lateral
#     acceleration reaches g tan(70 deg) = 27 m/s^2 >= the scenarios' u_max = 20 m/s^2;
#   thrust_min -150 N: a reversible propeller (reversible ESC, as on 3D aerobatic electric
#     models and ArduPlane's reverse-thrust landings; MAVLink carries it as a negative
#     normalised thrust). Without it the aircraft can only coast: drag alone decelerates a
#     45 m/s aircraft at 2.3 m/s^2, and phase3 flown with that limit scores 33 % even on the
#     ideal plant (docs/results.md); with it, (57 + 150) N / 25 kg = 8.3 m/s^2.
# The default airframe (45 deg bank, 100 N) tops out near 10 m/s^2 lateral and 1 m/s^2
# along track at 50 m/s: flown with it the swarm saturates and cannot dodge in time.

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

name: agile-25kg-fixed-wing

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

# [N] Maximum (static) thrust, T/W = 0.41.  Level 50 m/s at sea level needs
# 70 N (30 N to spare, i.e. a 6 m/s climb at 50 m/s); at 30 m/s the excess
# thrust gives an 8.8 m/s climb.  About 4-5 kW shaft power at 50 m/s.
thrust_max: 300.0

# [N] Reverse thrust of the reversible propeller (half the forward static thrust).
thrust_min: -150.0

# [rad] Bank limit, 70 deg (the default airframe's 45 deg is ArduPlane's default
# roll limit); a level turn at 70 deg needs n = 2.92.
bank_max: 1.2217

# [-] Limit load factors: +4.5 (aerobatic category +6.0, derated; the default
# airframe has the FAR 23.337 normal category's +3.8) and -0.4 * 3.8.
n_max: 4.5
n_min: -1.52
