"""Pure numeric core of the affine formation maneuver stack (no ROS imports).

Modules map to the paper "Affine Formation Maneuver Control for Multi-Agent
Based on Optimal Flight System" (Appl. Sci. 2024, 14, 2292); see
``docs/algorithm.md`` for the equation-by-equation mapping and deviations.
"""

__version__ = "0.1.0"
