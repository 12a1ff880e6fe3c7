# One keyframe of a maneuver: at time t the formation should be A r + b.

float64 t                    # keyframe time [s] (absolute maneuver time, or relative to now, see SetManeuver)
float64[] a                  # A, d*d entries, row-major [-]
float64[] b                  # b, d entries [m]
