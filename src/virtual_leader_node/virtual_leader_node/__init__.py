"""Virtual leader (eq. 12): the maneuver clock, slowed as the agents' potential forces grow; owns /clock in lockstep."""
