"""The ``bridge`` node's parameters (namespace ``/uav<id>``), declared in
:class:`mavlink_bridge.node.BridgeNode` by two :func:`formation_ros.params.declare_all` calls:
:class:`BridgeParameters` first, then :class:`LimitParameters`, whose defaults and bounds are the
airframe's (the ``airframe`` parameter picks it), resolved with the airframe as the context.

docs/architecture.md shows both as one table (``python benchmarks/param_tables.py`` regenerates
it, the airframe-derived values for formation_core's default airframe). "Eq. 4" is the
(corrected) feedback linearisation of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

from formation_ros.params import Derived, node_parameters, param

from mavlink_bridge import frames
from mavlink_bridge.bridge import PITCH_MAX_DEFAULT, PITCH_MIN_DEFAULT, Limits


@node_parameters
class BridgeParameters:
    """What ``formation launch --plant mavlink`` (or ``--ros-args -p name:=value``) sets on one bridge."""

    agent_id: int = param(1, "1-based id of this UAV (namespace /uav<id>)", min_value=1)
    sysid: int = param(
        0, "MAVLink system id of the vehicle and this companion; 0 = agent_id", min_value=0, max_value=255
    )
    connection: str = param("", "MAVLink URL: udpout:HOST:PORT or udpin:HOST:PORT; '' = udpout:127.0.0.1:<14550+id>")
    rate: float = param(50.0, "SET_ATTITUDE_TARGET / AttitudeSetpoint rate [Hz]", min_value=1.0, max_value=500.0)
    state_rate: float = param(
        0.0,
        "real time: publish vehicle_state at most at this rate, the newest telemetry sample each time [Hz]; "
        "0 = every telemetry sample (formation launch passes the agents' control rate)",
        min_value=0.0,
        max_value=500.0,
    )
    airframe: str = param(
        "",
        "airframe YAML; '' = formation_core's default airframe; an identified one (formation airframe identify) "
        "also gives the engine's throttle map",
    )
    signing_key: str = param("", "MAVLink 2 signing key file (32 bytes or 64 hex); '' = no signing")
    setpoint_timeout: float = param(
        0.5, "cmd_accel older than this: stop sending setpoints (vehicle failsafe) [s]", min_value=0.01
    )
    ack_timeout: float = param(2.0, "wait this long for each COMMAND_ACK [s]", min_value=0.1)
    vertical: str = param(
        "command", "command: fly u_h; hold: hold the start altitude (2-D scenarios)", choices=("command", "hold")
    )
    acceleration_source: str = param(
        "telemetry",
        "vehicle_state.acceleration: telemetry (difference of velocity samples) or command (last cmd_accel)",
        choices=("telemetry", "command"),
    )
    arm_on_mission: bool = param(
        False,
        "request GUIDED and arm only once the agent commands its first flight step (cmd_accel stamp > 0): "
        "with a vehicle frozen until armed, the aircraft leave their start points when the swarm's clock starts",
    )
    setpoints_on_mission: bool = param(
        False,
        "send no setpoint before the swarm's clock starts (real time: the first /formation/virtual_leader "
        "sample, flown at zero acceleration until the agent's first command; lockstep: the agent's first flight "
        "step, cmd_accel stamp > 0): with a vehicle frozen until its first setpoint, the armed aircraft leave "
        "their start points together at t = 0",
    )
    lockstep_period: float = param(
        0.0,
        "> 0: fly in lockstep with the swarm's steps of this period [s] (the vehicle runs --lockstep); each "
        "step in round(period * rate) substeps, each re-linearised at its telemetry; 0: real time",
        min_value=0.0,
    )
    mismatch_ki: float = param(
        0.0,
        "integrator gain on (commanded - realised) acceleration, per axis [1/s]; 0 = off (a point-mass "
        "vehicle realises eq. 4 exactly); also estimates the wind from airspeed and attitude",
        min_value=0.0,
        max_value=20.0,
    )
    mismatch_ki_along: float = param(
        -1.0,
        "integrator gain along the velocity (thrust) [1/s]; < 0 = mismatch_ki",
        min_value=-1.0,
        max_value=20.0,
    )
    mismatch_ki_vertical: float = param(
        -1.0,
        "integrator gain of the across-track error's vertical part (load factor) [1/s]; < 0 = mismatch_ki",
        min_value=-1.0,
        max_value=20.0,
    )
    mismatch_limit: float = param(3.0, "clamp of the mismatch integrators [m/s^2]", min_value=0.0, max_value=50.0)
    estimate_wind: bool = param(
        False,
        "solve eq. 4 for the air-relative velocity, the wind estimated from VFR_HUD airspeed and ATTITUDE yaw",
    )
    energy_split: bool = param(
        False,
        "vertical hold: fly the altitude by pitch on a demanded path angle, the climb paid by thrust "
        "(mavlink_bridge.energy, deviation D25; a real aircraft, e.g. --fdm jsbsim), not eq. 4 at the measured one",
    )
    role: str = param("follower", "role written into vehicle_state", choices=("follower", "leader"))


#: The airframe's limits, as the Derived defaults and bounds of :class:`LimitParameters` name them.
BANK_MAX = Derived("airframe bank_max", lambda af: af.bank_max)
N_MAX = Derived("airframe n_max", lambda af: af.n_max)
N_MIN = Derived("airframe n_min", lambda af: af.n_min)
THROTTLE_FLOOR = Derived("airframe thrust_min / thrust_max", frames.throttle_floor)


@node_parameters
class LimitParameters:
    """The setpoint limits of one bridge (:class:`mavlink_bridge.bridge.Limits`); declare them
    with the bridge's airframe as the context: their defaults and bounds are its limits."""

    bank_max: float = param(BANK_MAX, "bank limit [rad] (<= the airframe's)", min_value=0.01, max_value=BANK_MAX)
    load_factor_max: float = param(N_MAX, "load factor upper limit [-]", min_value=0.0, max_value=N_MAX)
    load_factor_min: float = param(N_MIN, "load factor lower limit [-]", min_value=N_MIN, max_value=1.0)
    pitch_max: float = param(PITCH_MAX_DEFAULT, "pitch limit, nose up [rad]", min_value=0.0, max_value=1.5)
    pitch_min: float = param(PITCH_MIN_DEFAULT, "pitch limit, nose down [rad]", min_value=-1.5, max_value=0.0)
    throttle_max: float = param(1.0, "throttle upper limit [0..1]", min_value=0.0, max_value=1.0)
    throttle_min: float = param(
        THROTTLE_FLOOR,
        "throttle lower limit [-1..1] (< 0: reverse thrust; default: the airframe's thrust_min / thrust_max)",
        min_value=THROTTLE_FLOOR,
        max_value=1.0,
    )

    def limits(self) -> Limits:
        """These limits as the setpoint solver takes them (checked: :meth:`Limits.validate`)."""
        limits = Limits(
            bank_max=self.bank_max,
            n_max=self.load_factor_max,
            n_min=self.load_factor_min,
            pitch_max=self.pitch_max,
            pitch_min=self.pitch_min,
            throttle_max=self.throttle_max,
            throttle_min=self.throttle_min,
        )
        limits.validate()
        return limits
