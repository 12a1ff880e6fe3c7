"""``formation launch``: fly a scenario as separate ROS 2 processes and report it.

Starts the affine planner, the virtual leader, the obstacle server and one process per agent
(or one per K agents with ``--agents-per-process K``: ``agent_node.host``), each in its own OS
process; streams their logs with a ``[name]`` prefix; watches the flight
through its own subscriber node; stops everything cleanly when the scenario ends or on Ctrl-C
(SIGINT, then SIGTERM and SIGKILL after a grace period); and writes the same ``metrics.json``,
trajectory and figures as ``formation simulate``, computed from what the nodes published.

The report tells the truth about faults (:mod:`formation_bringup.faults`): whether the flight
covered the scenario's whole duration (a flight cut short says when and why, and exits 1), the
window of its metrics and the missing steps, and every fault seen (processes that died, the
virtual leader's or the planner's silence, agents dropped, promotions). ``--kill NAME@T`` kills
any process of the run, the planner and the virtual leader included, without ending the run;
a virtual leader silent for ``--vl-silence`` seconds ends it as cut short. ``--pause NAME@T+D``
stops a process for D seconds (a hung replica that comes back). ``--replicas N`` (lockstep) runs N
planners and N virtual leaders, one active, the others standbys that take over from the last
completed step (docs/reliability.md, "Replicated planner and virtual leader"); ``--respawn``
restarts a dead replica as a standby that takes the current state from the active. With no
virtual leader left the agents fly on by themselves (a bounded dead reckoning, then the
scenario's safe end) and the report says what they flew (``leaderless``).

Every run gets its own ROS domain (``--domain``, default: a free one, leased for the run by
:mod:`formation_bringup.domains`) with
loopback-only discovery and UDP transport, so parallel runs never see each other and a killed
process leaves no shared-memory segment behind.

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import argparse
import os
import random
import shlex
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from formation_core.scenario import Scenario, load_scenario
from formation_ros.ids import uav_cli_args

from formation_bringup import security
from formation_bringup.domains import lease_for_run
from formation_bringup.faults import VL_SILENCE_LIMIT, FaultWatch, coverage, report_lines, truth_report
from formation_bringup.isolation import isolate_this_process, isolated
from formation_bringup.processes import ProcessGroup, ProcessSpec
from formation_bringup.report import write_outputs
from formation_bringup.shm import remove_zombies

#: --respawn: how long after a replica's death it is restarted [s] (ros2 launch's respawn_delay)
RESPAWN_DELAY = 0.5
#: --replicas in real time: a standby takes over after this silence of the active [s] (samples come every dt)
REALTIME_TAKEOVER = 0.3


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("launch", help="fly a scenario as separate ROS 2 processes (one per UAV) and report it")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep", help="time mode (default lockstep)")
    p.add_argument("--method", choices=("proposed", "affine"), default=None, help="control law (default: scenario's)")
    p.add_argument("--out", default=None, help="output directory (default runs/<scenario>-<method>-<mode>)")
    p.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID of the run (default: a free-ish one)")
    p.add_argument("--timeout", type=float, default=None, help="wall-clock limit of the run [s]")
    p.add_argument(
        "--plant",
        choices=("ideal", "mavlink"),
        default="ideal",
        help="ideal: each agent integrates its double integrator; mavlink: one simulated fixed-wing MAVLink "
        "vehicle and one bridge per agent fly the commands (lockstep: the vehicles step on the bridges' "
        "SYSTEM_TIME, deterministic; realtime: as real aircraft)",
    )
    p.add_argument(
        "--airframe",
        default=None,
        help="--plant mavlink: airframe YAML of the vehicles and bridges (default scenarios/airframes/aerobatic.yaml)",
    )
    p.add_argument(
        "--fdm",
        choices=("point-mass", "jsbsim"),
        default="point-mass",
        help="--plant mavlink: the vehicles' flight dynamics: point-mass (eqs. 1-2, default) or jsbsim (a JSBSim "
        "6-DOF --aircraft behind an ArduPlane-style autopilot; docs/jsbsim.md)",
    )
    p.add_argument(
        "--aircraft",
        default="c172x",
        help="--fdm jsbsim: JSBSim aircraft (default c172x); bridges use scenarios/airframes/<aircraft>.yaml",
    )
    p.add_argument(
        "--no-plan-tracking",
        dest="plan_tracking",
        action="store_false",
        help="--plant mavlink --mode realtime: the agents re-plan every tick from their aircraft's measured state "
        "instead of tracking their plans (deviation D20), as before D20 in real time (a comparison)",
    )
    p.add_argument("--signing-key", default=None, help="--plant mavlink: MAVLink 2 signing key file for every link")
    p.add_argument(
        "--vehicles-per-process",
        type=_non_negative_int,
        default=0,
        metavar="K",
        help="--plant mavlink: K simulated vehicles per process (default 0: all in one; 1: one process each)",
    )
    p.add_argument(
        "--bridges-per-process",
        type=_non_negative_int,
        default=0,
        metavar="K",
        help="--plant mavlink: K MAVLink bridges per process (default 0: all in one; 1: one process each, bridge<i>, "
        "as on one companion computer per aircraft)",
    )
    p.add_argument(
        "--max-rate", type=float, default=0.0, help="lockstep: cap the steps per wall second (0 = as fast as possible)"
    )
    p.add_argument(
        "--agents-per-process",
        type=_positive_int,
        default=1,
        metavar="K",
        help="run K agents per OS process (one executor, inputs shared; processes agents<a>-<b>) for swarms "
        "bigger than the core count (default 1: one process per agent, uav<i>)",
    )
    p.add_argument("--record", metavar="BAG", default=None, help="also record the flight into this rosbag2 (MCAP) bag")
    p.add_argument(
        "--view",
        nargs="?",
        type=int,
        const=8765,
        default=None,
        metavar="PORT",
        help="also serve the flight to Foxglove (formation view) on ws://127.0.0.1:PORT (default 8765); the "
        "flight never waits for it",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--verbose", action="store_true", help="echo every node's log lines (default: warnings and up)")
    p.add_argument(
        "--kill",
        action="append",
        default=[],
        metavar="NAME@SECONDS",
        help="kill process NAME (e.g. uav5, planner, virtual_leader) with SIGKILL that many wall seconds after the "
        "flight starts (testing); the flight goes on, and the report lists the death",
    )
    p.add_argument(
        "--kill-at-start",
        action="append",
        default=[],
        metavar="NAME@SECONDS",
        help="kill process NAME with SIGKILL that many wall seconds after the processes were started, before the "
        "flight's first step or during the flight (testing: e.g. a virtual leader dead before its first sample)",
    )
    p.add_argument(
        "--pause",
        action="append",
        default=[],
        metavar="NAME@SECONDS+DURATION",
        help="stop process NAME (SIGSTOP) that many wall seconds after the flight starts and resume it (SIGCONT) "
        "DURATION seconds later (testing: a hung or partitioned process that comes back, e.g. a stale replica)",
    )
    p.add_argument(
        "--replicas",
        type=_positive_int,
        default=1,
        metavar="N",
        help="run N planners and N virtual leaders (planner, planner_b, ...; virtual_leader, virtual_leader_b, "
        "...): the first active, the others standbys that take over when it falls silent, the flight continuing "
        f"from the last completed step (lockstep; in real time after {REALTIME_TAKEOVER:g} s of silence, from the "
        "step that is due; default 1: the single nodes)",
    )
    p.add_argument(
        "--respawn",
        action="store_true",
        help="restart a planner or virtual-leader replica that dies during the flight (as ros2 launch's respawn, "
        f"after {RESPAWN_DELAY:g} s): it comes back as a standby that takes the current state from the active "
        "replica, never the clock or the plan from scratch (needs --replicas >= 2; agents, bridges, vehicles "
        "and the obstacle server are not restarted)",
    )
    p.add_argument(
        "--vl-silence",
        type=_positive_float,
        default=VL_SILENCE_LIMIT,
        metavar="SECONDS",
        help=f"end the flight as cut short (exit status 1) once the virtual leader has been silent this long "
        f"(default {VL_SILENCE_LIMIT:g} s; a lockstep virtual leader re-sends every 0.25 s while it waits); in "
        "lockstep only once the agents, flying on without it to their safe end, have stopped stepping for 1 s",
    )
    p.add_argument(
        "--netns",
        action="append",
        default=[],
        metavar="NAME=NETNS",
        help="start process NAME (e.g. uav3) under `ip netns exec NETNS` (several hosts emulated on one machine; "
        "see docs/reliability.md)",
    )
    p.add_argument(
        "--external",
        action="append",
        default=[],
        metavar="NAME[,NAME...]",
        help="do not start these processes: they run on other machines (see docs/reliability.md)",
    )
    security.add_arguments(p)
    p.set_defaults(func=run)


def place_specs(specs: list[ProcessSpec], netns: list[str], external: list[str]) -> list[ProcessSpec]:
    """``--netns`` / ``--external``: prefix some argvs with ``ip netns exec NETNS``, drop
    the processes that run elsewhere. ``ip netns exec`` execs in place, so the pid (and the
    process group the launcher signals) stays the process's own."""
    names = {s.name for s in specs}
    where = {}
    for item in netns:
        name, sep, ns = item.partition("=")
        if not sep or name not in names or not ns:
            raise ValueError(f"--netns: expected NAME=NETNS with NAME one of {sorted(names)}, got {item!r}")
        where[name] = ns
    skip = {name for item in external for name in item.split(",") if name}
    if skip - names:
        raise ValueError(f"--external: unknown process(es) {sorted(skip - names)}; known: {sorted(names)}")
    return [
        ProcessSpec(s.name, ["ip", "netns", "exec", where[s.name], *s.argv] if s.name in where else s.argv, s.env)
        for s in specs
        if s.name not in skip
    ]


def _int_at_least(low: int):
    """An argparse type: an integer >= ``low``."""

    def parse(text: str) -> int:
        value = int(text)
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)


def _positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    value = float(text)
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def agent_groups(n: int, per_process: int) -> list[list[int]]:
    """Agent ids 1..n in consecutive groups of ``per_process`` (the last one may be smaller)."""
    return [list(range(a, min(a + per_process, n + 1))) for a in range(1, n + 1, per_process)]


def mavlink_groups(n: int, per_process: int) -> list[list[int]]:
    """The aircraft ids of each vehicle or bridge process (:func:`mavlink_specs`): groups of
    ``per_process``, 0 = all ``n`` in one."""
    return agent_groups(n, per_process or n)


def aggregates_states(mode: str, agents_per_process: int) -> bool:
    """Whether the run's agent hosts publish ``/formation/agent_states`` and the swarm-wide nodes
    (planner, virtual leader, obstacle server, the monitor) read it instead of every
    ``/uav<i>/state``: real time with K > 1 agents per process (formation_ros.agent_states)."""
    return mode == "realtime" and agents_per_process > 1


def choose_executor(env: dict[str, str]) -> None:
    """The nodes' executor (``formation_ros.executor``) unless ``env`` names one: the
    EventsExecutor, in both modes.

    Real time: on a quiet machine the EventsExecutor flew better in 8 of 9 alternating pairs
    (c172x_contrast through JSBSim, median 65.8 % against 49.2 %, collision-free 3 of 6 against
    1 of 6; phase3 through MAVLink, median 86.2 % against 80.7 %). Lockstep flies the same track
    to the bit under either, on about 30 % less CPU (81-88 against 117-122 CPU s for phase3):
    the whole suite took 19:10 under it against 23:34, on the same (slowed) machine. A respawned
    standby virtual leader did not rejoin under it once in an earlier suite run; not seen since
    in 9 runs of that test and one suite (docs/architecture.md, "Executors")."""
    from formation_ros.executor import EXECUTOR_ENV

    env.setdefault(EXECUTOR_ENV, "events")


def run_environment(domain: int) -> dict[str, str]:
    """Every process's environment: the run's domain, loopback UDP, no shared memory
    (formation_bringup.isolation)."""
    env = isolated(os.environ, domain)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def node_specs(
    scenario_path: str,
    n: int,
    method: str,
    mode: str,
    max_rate: float = 0.0,
    plant: str = "ideal",
    observers: int = 0,
    agents_per_process: int = 1,
    aggregate: bool | None = None,
    agent_parameters: dict[str, object] | None = None,
    replicas: int = 1,
    bridges_per_process: int = 0,
) -> list[ProcessSpec]:
    """The processes of one swarm: planner, virtual leader, obstacle server, one per agent.

    ``observers`` counts the other subscribers of the virtual leader the clock must wait for
    (the launcher's monitor, a recorder) besides the agents and the planner.
    ``agents_per_process`` > 1: ``agent_node.host`` processes of that many agents each (one
    virtual-leader subscription per process) instead of one ``agent_node.node`` per agent; in
    real time they also publish ``/formation/agent_states``, which the planner, the virtual
    leader and the obstacle server then read (:func:`aggregates_states`). ``agent_parameters``:
    further parameters of every agent (the plant's, :meth:`mavlink_bridge.batch.PlantSpec.agent_parameters`).
    ``replicas`` > 1: that many planners and virtual leaders (``planner``, ``planner_b``, ...; rank 0
    active, the others standbys, see the nodes' docstrings); 1: the single nodes, exactly as before.
    ``bridges_per_process``: as :func:`mavlink_specs`'s (``plant`` mavlink, real time: the clock
    also waits for each bridge process's subscription)."""
    py = sys.executable
    sim_time = "true" if mode == "lockstep" else "false"
    groups = agent_groups(n, agents_per_process) if agents_per_process > 1 else []
    subscribers = len(groups) if groups else n  # of /formation/virtual_leader, one per agent process
    common = ["-p", f"scenario:={scenario_path}", "-p", f"use_sim_time:={sim_time}"]
    aggregate = aggregates_states(mode, agents_per_process) if aggregate is None else aggregate
    swarm = ["-p", "aggregate_states:=true"] if aggregate else []  # the nodes that hear every agent
    mm = ["-p", f"method:={method}", "-p", f"mode:={mode}"]
    # of /formation/virtual_leader besides the agents: every planner, the observers, replicated,
    # every virtual leader (each hears the others) and, real time through MAVLink, every bridge
    # process (it releases its aircraft on the clock's first sample, mavlink_bridge.clock_start: one
    # not yet matched would hear the clock late, and its aircraft would leave late)
    bridges = len(mavlink_groups(n, bridges_per_process)) if plant == "mavlink" and mode == "realtime" else 0
    listeners = subscribers + replicas + observers + (replicas if replicas > 1 else 0) + bridges
    planners, leaders = [], []
    for rank in range(replicas):
        rep = [] if replicas == 1 else ["-p", f"replicas:={replicas}", "-p", f"replica:={rank}"]
        if replicas > 1 and mode == "realtime":  # the takeover <= 0.5 s after the last sample
            rep += ["-p", f"takeover_timeout:={REALTIME_TAKEOVER}"]
        planners.append(
            ProcessSpec(
                replica_name("planner", rank),
                [py, "-m", "affine_planner_node.node", "--ros-args", *common, *mm, *swarm, *rep],
            )
        )
        leaders.append(
            ProcessSpec(
                replica_name("virtual_leader", rank),
                [
                    *(py, "-m", "virtual_leader_node.node", "--ros-args", *common, *mm, *swarm),
                    *("-p", f"max_rate:={float(max_rate)}", "-p", f"wait_for_subscribers:={listeners}", *rep),
                ],
            )
        )
    specs = [
        *planners,
        *leaders,
        ProcessSpec("obstacles", [py, "-m", "obstacle_server.node", "--ros-args", *common, *swarm]),
    ]
    agent_plant = "external" if plant == "mavlink" else "ideal"
    extra = [a for name, value in (agent_parameters or {}).items() for a in ("-p", f"{name}:={_param(value)}")]
    if groups:
        for ids in groups:
            host = [py, "-m", "agent_node.host", "--agents", f"{ids[0]}-{ids[-1]}"]
            host += ["--aggregate-states"] if aggregate else []
            host += ["--ros-args", *common, *mm]
            specs.append(ProcessSpec(f"agents{ids[0]}-{ids[-1]}", [*host, "-p", f"plant:={agent_plant}", *extra]))
        return specs
    for i in range(1, n + 1):
        agent = [py, "-m", "agent_node.node", "--ros-args", "-r", f"__ns:=/uav{i}", *common, *mm]
        agent += ["-p", f"agent_id:={i}", "-p", f"plant:={agent_plant}", *extra]
        specs.append(ProcessSpec(f"uav{i}", agent))
    return specs


def replica_name(process: str, rank: int) -> str:
    """The process name of replica ``rank`` of ``process``: ``planner``, ``planner_b``, ``planner_c``, ..."""
    return process if rank == 0 else f"{process}_{chr(ord('a') + rank)}"


def _param(value: object) -> str:
    """A ROS parameter value on the command line (``-p name:=value``)."""
    return str(value).lower() if isinstance(value, bool) else str(value)


def repo_root() -> Path:
    """The checkout (``FORMATION_ROOT`` from ros2_ws/activate.sh, else the working directory)."""
    return Path(os.environ.get("FORMATION_ROOT", os.getcwd()))


#: --plant mavlink in lockstep: the bridges' substep rate (eq. 4 re-linearised) and the vehicles' physics [Hz].
LOCKSTEP_SUBSTEP_RATE = 50.0
LOCKSTEP_PHYSICS_RATE = 100


def plant_spec(args: argparse.Namespace, scenario_path: str):
    """The vehicles and bridges of ``--plant mavlink`` (:class:`mavlink_bridge.batch.PlantSpec`).

    ``--fdm point-mass`` flies ``--airframe`` (default the aerobatic airframe) on both ends;
    ``--fdm jsbsim`` flies JSBSim's ``--aircraft`` behind its autopilot, the bridges inverting
    eq. 4 with the aircraft's identified airframe (``scenarios/airframes/<aircraft>.yaml``,
    ``formation airframe identify``) with the wind estimated from the telemetry; the agents fly
    their plans and the aircraft track them (plan tracking, deviation D20: ``JSBSIM_TRACK_KP``,
    ``JSBSIM_TRACK_KV``; the bridges' mismatch integrator on the load factor only), the
    aircraft kept apart on their measured states (deviation D21: from ``JSBSIM_SEP_FACTOR`` x 2
    agent radii of the scenario, allowing for ``JSBSIM_SEP_LAG``), in lockstep and in real time
    alike (``args.mode`` "realtime": the agents track from the newest telemetry,
    agent_node.realtime_tracking). The point-mass vehicle tracks its plan in real time only
    (``POINT_MASS_REALTIME_TRACK_KP``, ``POINT_MASS_REALTIME_TRACK_KV``: its lag is the chain's
    latency); in lockstep it re-plans from its measured state, which equals the ideal plant's.
    The scenario's ``environment`` section sets the wind and turbulence."""
    from mavlink_bridge.batch import PlantSpec

    airframes = repo_root() / "scenarios" / "airframes"
    realtime = getattr(args, "mode", "lockstep") == "realtime"
    if args.fdm == "jsbsim":
        airframe = args.airframe or airframes / f"{args.aircraft.lower()}.yaml"
        common = {
            "fdm": "jsbsim",
            "airframe": str(Path(airframe).resolve()),
            "aircraft": args.aircraft,
            "physics_rate": JSBSIM_PHYSICS_RATE,
            "substep_rate": LOCKSTEP_SUBSTEP_RATE,
            "estimate_wind": True,
            "environment": str(Path(scenario_path).resolve()),
        }
        if realtime and not getattr(args, "plan_tracking", True):
            return PlantSpec(**common, mismatch_ki=JSBSIM_REPLAN_MISMATCH_KI)
        return PlantSpec(
            **common,
            mismatch_ki=JSBSIM_MISMATCH_KI,
            mismatch_ki_vertical=JSBSIM_MISMATCH_KI_VERTICAL,
            track_kp=JSBSIM_TRACK_KP,
            track_kv=JSBSIM_TRACK_KV,
            track_limit=JSBSIM_TRACK_LIMIT,
            track_sep_distance=JSBSIM_SEP_FACTOR * 2.0 * _agent_radius(scenario_path),
            track_sep_lag=JSBSIM_SEP_LAG,
            energy_split=True,
        )
    airframe = args.airframe or airframes / "aerobatic.yaml"
    tracking = {}
    if realtime and getattr(args, "plan_tracking", True):
        tracking = {
            "track_kp": POINT_MASS_REALTIME_TRACK_KP,
            "track_kv": POINT_MASS_REALTIME_TRACK_KV,
            "track_limit": POINT_MASS_REALTIME_TRACK_LIMIT,
            "track_sep_distance": JSBSIM_SEP_FACTOR * 2.0 * _agent_radius(scenario_path),
            "track_sep_lag": POINT_MASS_REALTIME_SEP_LAG,
        }
    return PlantSpec(
        fdm="point-mass", airframe=str(Path(airframe).resolve()), physics_rate=LOCKSTEP_PHYSICS_RATE, **tracking
    )


#: --fdm jsbsim: JSBSim's integration rate (divides the 20 ms substep) and the bridges' mismatch integrator.
JSBSIM_PHYSICS_RATE = 100.0
JSBSIM_MISMATCH_KI = 0.0
#: --fdm jsbsim --mode realtime --no-plan-tracking (re-planning from the measured state, as before
#: D20 in real time): the mismatch integrators on every axis.
JSBSIM_REPLAN_MISMATCH_KI = 1.0
#: --fdm jsbsim: the mismatch integrator on the load factor alone (the vertical part): the c172x's
#: lift at idle is below the identified model's, and without it the aircraft dives in weather.
JSBSIM_MISMATCH_KI_VERTICAL = 1.0
#: --fdm jsbsim: plan tracking (deviation D20, formation_core.tracking): kp [1/s^2], kv [1/s], the
#: correction's bound [m/s^2]. kv > tau kp (Routh) with the c172x's along-track lag, dead time
#: included, of 1.3-1.4 s; measured on the JSBSim scenarios (docs/jsbsim.md).
JSBSIM_TRACK_KP = 0.3
JSBSIM_TRACK_KV = 1.0
JSBSIM_TRACK_LIMIT = 3.0
#: --fdm jsbsim, lockstep: the separation between the aircraft on their measured states
#: (deviation D21, formation_core.measured_separation): it acts from this multiple of the
#: collision distance (2 agent radii) in, and allows for the c172x's lateral acceleration lag
#: (63 % of a step after 0.9 s, docs/jsbsim.md) [s]; measured over 20 seeds (docs/jsbsim.md).
JSBSIM_SEP_FACTOR = 2.0
JSBSIM_SEP_LAG = 0.9
#: --fdm point-mass --mode realtime: plan tracking (D20) of the point-mass vehicle, whose attitude
#: follows its setpoint at once: its lag is the chain's latency (telemetry at 20 Hz, the agents'
#: 10 Hz ticks, DDS and UDP hops: 0.1-0.2 s), so the loop can be tighter than the c172x's
#: (kv > tau kp with a factor 8 at tau 0.2 s); measured on phase3 (docs/mavlink.md).
POINT_MASS_REALTIME_TRACK_KP = 4.0
POINT_MASS_REALTIME_TRACK_KV = 4.0
POINT_MASS_REALTIME_TRACK_LIMIT = 10.0
POINT_MASS_REALTIME_SEP_LAG = 0.2


def _agent_radius(scenario_path: str) -> float:
    """The scenario's ``agent_radius`` [m] (its default when the file does not set one)."""
    return float(load_scenario(scenario_path).agent_radius)


def mavlink_specs(
    scenario,
    domain: int,
    plant,
    signing_key: str | None,
    vehicles_per_process: int = 0,
    bridges_per_process: int = 0,
    lockstep: bool = False,
) -> list[ProcessSpec]:
    """One simulated fixed-wing vehicle and one MAVLink bridge per agent.

    ``lockstep`` (the default mode of ``formation launch``): the vehicles run ``--lockstep``
    (physics at 100 Hz, time from the bridge's SYSTEM_TIME) and each bridge flies every agent
    step of ``dt`` in 20 ms substeps, re-linearising eq. 4 at each substep's telemetry
    (:class:`mavlink_bridge.bridge.LockstepStepper`); the swarm waits for its aircraft as a
    PX4 / Gazebo SITL in lockstep does, so the run is deterministic. Real time, below:

    Each vehicle listens on its own loopback UDP port (20000 + 100 (domain mod 100) + id, so
    parallel runs do not collide) and waits frozen at the scenario's initial position and
    velocity (at 300 m, a 3-D scenario's at its own altitude) until it is armed and flies its
    first GUIDED setpoint. Its bridge sets GUIDED and arms it at start-up (the agent reports
    OK, and so lets the virtual leader start the clock, only once its aircraft is armed in
    GUIDED) but sends the first setpoint only on the agent's first flight command, which the
    agent sends as soon as it hears the clock start: the aircraft leave their start points
    within milliseconds of t = 0 and of each other, as the ideal plant's agents do. The bridges
    hold the altitude of a planar scenario and fly the climb a 3-D one commands (``vertical``
    command).

    ``vehicles_per_process`` K: the simulated vehicles of K aircraft share one process
    (``mavlink_bridge.fleet``, named ``vehicles<a>-<b>``; 0 = all in one, 1 = ``vehicle<i>``
    each); ``bridges_per_process`` likewise for the bridges (``mavlink_bridge.host``,
    ``bridges<a>-<b>``, or ``bridge<i>``). On the wire every aircraft is its own MAVLink system
    either way.
    """
    py = sys.executable
    base = 20000 + 100 * (domain % 100)
    n = scenario.num_agents
    bridge = plant.bridge_parameters(scenario.dim)
    params = [arg for key, value in bridge.items() for arg in ("-p", f"{key}:={_param(value)}")]
    if lockstep:
        params += ["-p", f"lockstep_period:={scenario.dt}", "-p", f"rate:={LOCKSTEP_SUBSTEP_RATE}"]
    else:
        # vehicle_state at the agents' control rate, not every 50 Hz telemetry sample (RateGate)
        params += ["-p", "setpoints_on_mission:=true", "-p", "rate:=20.0"]
        params += ["-p", f"state_rate:={_param(1.0 / scenario.dt)}"]
    if signing_key:
        params += ["-p", f"signing_key:={signing_key}"]

    def vehicle_options(i: int) -> list[str]:
        options = plant.vehicle_options(i, scenario.p0[i - 1], scenario.v0[i - 1], lockstep=lockstep)
        options += ["--listen", f"udp:127.0.0.1:{base + i}"]
        return options + (["--signing-key", signing_key] if signing_key else [])

    specs = []
    for ids in mavlink_groups(n, vehicles_per_process):
        if vehicles_per_process == 1:
            specs.append(
                ProcessSpec(f"vehicle{ids[0]}", [py, "-m", "mavlink_bridge.vehicle", *vehicle_options(ids[0])])
            )
            continue
        fleet = [py, "-m", "mavlink_bridge.fleet"]
        for i in ids:
            fleet += ["--vehicle", shlex.join(vehicle_options(i))]
        specs.append(ProcessSpec(f"vehicles{ids[0]}-{ids[-1]}", fleet))
    for ids in mavlink_groups(n, bridges_per_process):
        if bridges_per_process == 1:
            i = ids[0]
            bridge = [py, "-m", "mavlink_bridge.node", *uav_cli_args(i)]
            specs.append(
                ProcessSpec(f"bridge{i}", [*bridge, "-p", f"connection:=udpout:127.0.0.1:{base + i}", *params])
            )
            continue
        span = f"{ids[0]}-{ids[-1]}"
        host = [py, "-m", "mavlink_bridge.host", "--agents", span, "--port-base", str(base), "--ros-args", *params]
        specs.append(ProcessSpec(f"bridges{span}", host))
    return specs


def _interrupt(signum: int, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _parse_pauses(pauses: list[str], known: list[str] | None = None) -> list[tuple[str, float, float]]:
    """``--pause NAME@SECONDS+DURATION`` items: (name, when, how long); NAME one of ``known``."""
    out = []
    for item in pauses:
        name, _, when = item.partition("@")
        start, plus, length = when.partition("+")
        try:
            seconds, duration = float(start), float(length)
        except ValueError:
            raise ValueError(f"--pause: expected NAME@SECONDS+DURATION, got {item!r}") from None
        if not plus or not seconds >= 0.0 or not 0.0 < duration < float("inf"):
            raise ValueError(f"--pause: SECONDS must be >= 0 and DURATION > 0, got {item!r}")
        if known is not None and name not in known:
            raise ValueError(f"--pause: no process {name!r} in this run; known: {', '.join(known)}")
        out.append((name, seconds, duration))
    return out


def signal_events(
    kills: list[tuple[str, float]], pauses: list[tuple[str, float, float]]
) -> list[tuple[str, float, int]]:
    """What the flight loop sends when: SIGKILL for ``--kill``, SIGSTOP then SIGCONT for ``--pause``."""
    events = [(name, when, int(signal.SIGKILL)) for name, when in kills]
    for name, when, duration in pauses:
        events += [(name, when, int(signal.SIGSTOP)), (name, when + duration, int(signal.SIGCONT))]
    return sorted(events, key=lambda e: e[1])


def _parse_kills(kills: list[str], known: list[str] | None = None, option: str = "--kill") -> list[tuple[str, float]]:
    """``--kill NAME@SECONDS`` (or ``option``'s) items; with ``known`` (the run's process names), NAME must be one."""
    out = []
    for item in kills:
        name, _, when = item.partition("@")
        try:
            seconds = float(when)
        except ValueError:
            raise ValueError(f"{option}: expected NAME@SECONDS, got {item!r}") from None
        if not seconds >= 0.0:
            raise ValueError(f"{option}: SECONDS must be >= 0, got {item!r}")
        if known is not None and name not in known:
            raise ValueError(f"{option}: no process {name!r} in this run; known: {', '.join(known)}")
        out.append((name, seconds))
    return out


@dataclass
class LaunchRun:
    """What the phases of one ``formation launch`` share: the scenario, the domain and the keys."""

    args: argparse.Namespace
    scenario_path: str
    scenario: Scenario
    method: str
    domain: int
    domain_lease: object | None  # formation_bringup.domains lease, released at the end
    env: dict[str, str]
    out_dir: Path
    keys: security.RunKeys
    realtime: bool
    timeout: float
    sros2: security.Sros2Run | None = None  # --sros2 on a full install: every process's enclave
    began: float = field(default_factory=time.time)  # wall clock [s]: the run's segments are newer
    respawnable: dict[str, ProcessSpec] = field(default_factory=dict)  # --respawn: name -> how to restart it
    early_kills: list[tuple[str, float]] = field(default_factory=list)  # --kill-at-start: (name, s after the start)

    @property
    def planners(self) -> list[str]:
        """The run's planner processes (``--replicas``)."""
        return [replica_name("planner", r) for r in range(getattr(self.args, "replicas", 1))]

    @property
    def virtual_leaders(self) -> list[str]:
        """The run's virtual-leader processes (``--replicas``)."""
        return [replica_name("virtual_leader", r) for r in range(getattr(self.args, "replicas", 1))]

    def release(self) -> None:
        """The keys, the monitor's rclpy context and the domain lease (after the swarm stopped)."""
        import rclpy

        self.keys.close()
        security.forget(self.keys)
        rclpy.try_shutdown()
        if self.sros2 is not None:
            for name in self.sros2.monitor_environment():
                os.environ.pop(name, None)
        if self.domain_lease is not None:
            self.domain_lease.release()


@dataclass
class Flight:
    """How the flight loop ended: the exit status so far and, for a flight cut short, why."""

    status: int = 0
    started: float = field(default_factory=time.monotonic)  # the processes' start [monotonic s]
    flight_started: float | None = None  # the first step's arrival [monotonic s]
    cut_reason: str | None = None
    watch: FaultWatch = field(default_factory=FaultWatch)
    wall: float = 0.0  # the flight's wall time, from its first step (or the start) to the stop [s]
    reached_end: float | None = None  # real time: when the virtual leader's sample reached the end [monotonic s]
    respawns: list[tuple[str, float, float]] = field(default_factory=list)  # --respawn: (name, due, died) [monotonic s]

    def end(self, status: int, reason: str | None = None) -> None:
        self.status, self.cut_reason = status, reason or self.cut_reason


def run(args: argparse.Namespace) -> int:
    """``formation launch``: prepare the run, start the swarm, fly, stop, report (one phase each)."""
    ctx = _prepare(args)
    if isinstance(ctx, int):
        return ctx
    started = _start_swarm(ctx)
    if isinstance(started, int):
        ctx.release()
        return started
    monitor, group, kills = started
    flight = Flight()
    try:
        _fly(ctx, monitor, group, kills, flight)
    finally:
        codes = _stop(ctx, monitor, group, flight)
    return _report(ctx, monitor, flight, codes)


def _prepare(args: argparse.Namespace) -> LaunchRun | int:
    """The scenario, a leased domain, the isolated environment, the run's keys and the monitor's
    rclpy context with the launcher's signal handling; an exit status on a refused run."""
    import rclpy
    import rclpy.signals

    scenario_path = str(Path(args.scenario).resolve())
    scenario = load_scenario(scenario_path)
    method = args.method or scenario.method_default
    _parse_kills(args.kill)  # the syntax, before anything starts (the names once the specs exist)
    _parse_kills(getattr(args, "kill_at_start", []), option="--kill-at-start")
    _parse_pauses(getattr(args, "pause", []))
    if getattr(args, "respawn", False) and getattr(args, "replicas", 1) < 2:
        why = "--respawn: needs --replicas >= 2 (a restarted replica takes the current state from an active one)"
        print(f"formation launch: error: {why}", file=sys.stderr)
        return 2
    if not getattr(args, "plan_tracking", True) and (args.plant != "mavlink" or args.mode != "realtime"):
        why = "--no-plan-tracking: only with --plant mavlink --mode realtime (lockstep tracks as the batch chain does)"
        print(f"formation launch: error: {why}", file=sys.stderr)
        return 2
    domain_lease = lease_for_run(args.domain, os.getpid() + random.randrange(100))  # one swarm per domain
    domain = args.domain if domain_lease is None else domain_lease.domain
    env = run_environment(domain)
    choose_executor(env)
    isolate_this_process(domain)  # the monitor's participant too
    out_dir = Path(args.out or f"runs/{scenario.name}-{method}-{args.mode}")
    sros2 = None
    if getattr(args, "sros2", None):
        why = security.refuse_sros2(args.sros2)
        if why:
            print(f"formation launch: error: {why}", file=sys.stderr)
            return 2
        try:
            sros2 = security.sros2_run(args.sros2)
            monitor_env = sros2.monitor_environment()
        except ValueError as exc:
            print(f"formation launch: error: {exc}", file=sys.stderr)
            return 2
        env.update(sros2.environment())  # every process; each one's enclave: _start_swarm
        os.environ.update(monitor_env)  # the monitor's participant, before rclpy.init
    try:  # signed messages: a keystore per run unless --insecure / --keys
        keys = security.prepare(args, scenario.num_agents, scenario.name, domain, args.plant)
    except ValueError as exc:
        print(f"formation launch: error: {exc}", file=sys.stderr)
        return 2
    env.update(keys.environment())
    os.environ.update(keys.environment())  # the monitor verifies with the run's roster
    security.reset_context()
    realtime = args.mode == "realtime"
    timeout = (
        args.timeout
        if args.timeout is not None
        else (scenario.duration * 3 + 120 if realtime else 600 + 2 * scenario.steps)
    )
    print(
        f"formation launch: {scenario.name} ({scenario.num_agents} agents, {method}, {args.mode}) "
        f"on ROS_DOMAIN_ID={domain}",
        file=sys.stderr,
    )
    # No rclpy signal handler: Ctrl-C must reach the flight loop as KeyboardInterrupt, so the swarm
    # is stopped in order (SIGINT to every process group, then SIGTERM, then SIGKILL).
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    # SIGINT may arrive ignored (a background job of a script); SIGTERM (a supervisor, CI) stops
    # the swarm the same way.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    return LaunchRun(
        args, scenario_path, scenario, method, domain, domain_lease, env, out_dir, keys, realtime, timeout, sros2=sros2
    )


def _start_swarm(ctx: LaunchRun):
    """The monitor, then the recorder and the view (so they see step 0), then every process of
    the swarm: ``(monitor, group, kills)``, or exit status 2 for a ``--kill`` of no process."""
    from formation_bringup.monitor import FlightMonitor

    args, scenario = ctx.args, ctx.scenario
    # A signed state inside an aggregate is not its signed bytes (formation_ros.auth): signed runs
    # read every /uav<i>/state.
    aggregate = aggregates_states(args.mode, getattr(args, "agents_per_process", 1)) and not ctx.keys.secure
    plant = plant_spec(args, ctx.scenario_path) if args.plant == "mavlink" else None
    # Plan tracking (deviation D20): the agents' states are their plans, the aircraft's measured
    # states are the track
    agent_parameters = plant.agent_parameters() if plant is not None else {}
    monitor = FlightMonitor(scenario.num_agents, scenario.dim, ctx.realtime, aggregate, bool(agent_parameters))
    monitor.replicas = getattr(args, "replicas", 1)

    def echo(line: str) -> bool:
        tags = ("[WARN]", "[ERROR]", "[FATAL]", "Traceback", "Error", "error:")
        return args.verbose or any(tag in line for tag in tags)

    group = ProcessGroup(ctx.env, echo=echo)
    # the monitor, the recorder and the view must see step 0: the clock waits for their subscriptions
    observers = 1 + (1 if args.record else 0) + (1 if getattr(args, "view", None) is not None else 0)
    specs = node_specs(
        ctx.scenario_path,
        scenario.num_agents,
        ctx.method,
        args.mode,
        args.max_rate,
        args.plant,
        observers,
        getattr(args, "agents_per_process", 1),
        aggregate,
        agent_parameters,
        getattr(args, "replicas", 1),
        getattr(args, "bridges_per_process", 0),
    )
    if plant is not None:
        key = str(Path(args.signing_key).resolve()) if args.signing_key else None
        vehicles = mavlink_specs(
            scenario,
            ctx.domain,
            plant,
            key,
            getattr(args, "vehicles_per_process", 0),
            getattr(args, "bridges_per_process", 0),
            lockstep=args.mode == "lockstep",
        )
        specs = vehicles + specs
    specs = ctx.keys.give_keys(place_specs(specs, args.netns, args.external))
    if ctx.sros2 is not None:  # each process its enclave; the recorder and the view too (group.prepare)
        try:
            specs = [ctx.sros2.apply(s) for s in specs]
        except ValueError as exc:
            print(f"formation launch: error: {exc}", file=sys.stderr)
            monitor.destroy_node()
            return 2
        group.prepare = ctx.sros2.apply
    if getattr(args, "respawn", False):
        ctx.respawnable = {s.name: s for s in specs if s.name.startswith(RESPAWNED)}
    try:
        known = [s.name for s in specs]
        kills = signal_events(_parse_kills(args.kill, known), _parse_pauses(getattr(args, "pause", []), known))
        ctx.early_kills = _parse_kills(getattr(args, "kill_at_start", []), known, "--kill-at-start")
    except ValueError as exc:
        print(f"formation launch: error: {exc}", file=sys.stderr)
        monitor.destroy_node()
        return 2
    if args.record:  # formation record: started first, so it is subscribed before the flight
        report = {"mode": args.mode, "processes": len(specs) + 1, "plant": getattr(args, "plant", None)}
        start_recorder(group, args.record, scenario, ctx.method, args.mode, report, ctx.keys.bag_meta())
    if getattr(args, "view", None) is not None:  # formation view: waited for at step 0 only
        start_view(group, args.view, ctx.domain)
    group.start_all(specs)
    return monitor, group, kills


def _fly(ctx: LaunchRun, monitor, group: ProcessGroup, kills: list[tuple[str, float, int]], flight: Flight) -> None:
    """Watch the flight until the scenario's end, a fault that ends it, the wall-clock limit or
    Ctrl-C; ``flight`` says which. Faults that do not end it (a process killed or dead in flight)
    go into ``flight.watch`` for the report."""
    from tqdm import tqdm

    args, scenario = ctx.args, ctx.scenario
    bar = tqdm(
        total=scenario.steps, desc=f"{scenario.name} [{args.mode}]", unit="step", file=sys.stderr, mininterval=1.0
    )
    silence = getattr(args, "vl_silence", VL_SILENCE_LIMIT)
    try:
        while not _fly_one_round(ctx, monitor, group, kills, flight, bar, silence):
            pass
    except KeyboardInterrupt:
        print("formation launch: interrupted, stopping the swarm", file=sys.stderr)
        flight.end(130, "interrupted")
    finally:
        bar.close()


def _fly_one_round(ctx: LaunchRun, monitor, group, kills, flight: Flight, bar, silence: float) -> bool:
    """One 50 ms round of the flight loop; True when the flight has ended."""
    scenario, watch = ctx.scenario, flight.watch
    monitor.spin_for(0.05)
    for name, code in group.poll():
        print(f"formation launch: process {name} exited with status {code}", file=sys.stderr)
        if name == "view" and flight.flight_started is None:
            print("formation launch: --view: the view exited before the flight started", file=sys.stderr)
            flight.status = 2  # the clock would wait for its subscription for ever
            continue
        if name == "view":
            continue  # the view is a spectator: the flight goes on without it
        if flight.flight_started is not None:  # a fault of the flight, in the report; the flight goes on
            watch.process_exited(name, code, monitor.scenario_time(), time.monotonic() - flight.flight_started)
            if name in ctx.respawnable:
                flight.respawns.append((name, time.monotonic() + RESPAWN_DELAY, time.monotonic()))
        elif code not in (0, -9):
            print(f"formation launch: {name} failed to start: stopping", file=sys.stderr)
            flight.status = 2
        else:  # killed before the first step (--kill-at-start, or by hand): a fault all the same
            watch.process_exited(name, code, None, None)
    if flight.status:
        return True
    for event in list(ctx.early_kills):
        name, when = event
        if time.monotonic() - flight.started >= when:
            print(f"formation launch: killing {name} (--kill-at-start)", file=sys.stderr)
            watch.kill(name)
            group.signal(name, signal.SIGKILL)
            ctx.early_kills.remove(event)
    if flight.flight_started is None and all(v in watch.dead() for v in ctx.virtual_leaders) and not flight.respawns:
        # nobody can start the clock: no sample will come (a standby replaces an active that dies
        # before its first sample, virtual_leader_node; with none left the flight never starts)
        reason = "no virtual-leader replica left before the first sample"
        print(f"formation launch: {reason}: ending the flight", file=sys.stderr)
        flight.end(1, reason)
        return True
    _respawn_due(ctx, monitor, group, flight)
    # Signed runs refuse every message not signed with this run's roster, so another swarm (or a
    # rogue) on the domain cannot mix into the log; only an insecure run must stop.
    foreign = None if ctx.keys.secure else monitor.foreign_swarm()
    if foreign:
        print(f"formation launch: ROS_DOMAIN_ID={ctx.domain}: {foreign}; stopping", file=sys.stderr)
        flight.status = 2
        return True
    done_steps = max(monitor.log.vl) if monitor.log.vl else -1
    if done_steps >= 0 and flight.flight_started is None:
        flight.flight_started = time.monotonic()
        bar.reset()  # the rate (and ETA) counts from step 0, not from the processes' start-up
    if done_steps > bar.n:
        bar.update(done_steps - bar.n)
    if flight.flight_started is not None:
        for event in list(kills):
            name, when, sig = event
            if time.monotonic() - flight.flight_started >= when:
                what = {signal.SIGKILL: "killing", signal.SIGSTOP: "pausing", signal.SIGCONT: "resuming"}[sig]
                print(
                    f"formation launch: {what} {name} (--{'kill' if sig == signal.SIGKILL else 'pause'})",
                    file=sys.stderr,
                )
                if sig == signal.SIGKILL:
                    watch.kill(name)
                group.signal(name, sig)
                kills.remove(event)
        # lockstep: agents with no virtual leader left fly on by themselves to the scenario's end
        # (agent_node: the bounded dead reckoning, then the safe end): the report says what they flew
        flying_on = not ctx.realtime and monitor.states_still_for() < LEADERLESS_GRACE
        if monitor.vl_silent_for() > silence and not flying_on:
            reason = f"virtual leader silent for more than {silence:g} s (wall time)"
            print(f"formation launch: {reason}: ending the flight", file=sys.stderr)
            flight.end(1, reason)
            return True
    if ctx.realtime:
        last = max(monitor.log.vl) if monitor.log.vl else None
        if last is not None and monitor.log.vl[last].t >= scenario.duration:
            # the planner answers the last sample a moment later: ended before it, the report
            # would show a planner silent at the end of a flight without fault
            flight.reached_end = flight.reached_end or time.monotonic()
            planners_dead = all(p in watch.dead() for p in ctx.planners)
            # the planner's answer up to the flight's last step (the virtual leader ticks on past it)
            answered = max(monitor.log.affine, default=-1) >= min(last, scenario.steps) or planners_dead
            waited = time.monotonic() - flight.reached_end
            # every flying agent's states up to the end, repaired if lost (END_STATES_GRACE)
            behind = monitor.states_behind(scenario.duration, STATES_SILENT_AFTER) if waited <= END_STATES_GRACE else []
            if (answered or waited > END_GRACE) and not behind:
                return True
    elif monitor.lockstep_done(scenario.steps) and (
        scenario.steps in monitor.log.affine or all(p in watch.dead() for p in ctx.planners)
    ):
        return True
    if not group.running():
        print("formation launch: every process has exited", file=sys.stderr)
        flight.end(flight.status or 1, "every process of the swarm exited")
        return True
    if time.monotonic() - flight.started > ctx.timeout:
        print(f"formation launch: wall-clock limit {ctx.timeout:.0f} s reached", file=sys.stderr)
        flight.end(1, f"wall-clock limit {ctx.timeout:.0f} s reached")
        return True
    return False


def _respawn_due(ctx: LaunchRun, monitor, group: ProcessGroup, flight: Flight) -> None:
    """``--respawn``: restart the dead replicas whose delay has passed, as standbys (``rejoin:=true``)."""
    now = time.monotonic()
    for event in [e for e in flight.respawns if e[1] <= now]:
        flight.respawns.remove(event)
        name, _, died = event
        spec = ctx.respawnable[name]
        print(f"formation launch: respawning {name} as a standby (--respawn)", file=sys.stderr)
        group.start(ProcessSpec(name, [*spec.argv, "-p", "rejoin:=true"], spec.env))
        monitor.replicas += 1  # the dead one's publisher may linger in the graph until its lease ends
        flight.watch.respawned(name, monitor.scenario_time(), now - died)


def _stop(ctx: LaunchRun, monitor, group: ProcessGroup, flight: Flight) -> dict[str, int]:
    """Stop the swarm (the recorder and the view last), keep the roster, release the run; the
    processes' exit codes."""
    flight.wall = time.monotonic() - (flight.flight_started or flight.started)
    if ctx.args.record and flight.status == 0:
        recorder_grace(monitor)
    codes = group.stop(last=SPECTATORS)
    monitor.drain_backlog()  # what the swarm sent and the monitor has not yet taken: alarms, states
    if flight.flight_started is not None:  # the public roster beside the report (not for a run refused at start)
        ctx.keys.keep_roster(ctx.out_dir)
    monitor.destroy_node()
    ctx.release()
    removed = remove_zombies(ctx.domain, ctx.began)  # a caller's own discovery may bring shared memory
    if removed:
        print(
            f"formation launch: removed {len(removed)} shared-memory segment(s) of killed processes "
            f"from /dev/shm ({', '.join(removed[:3])}{', ...' if len(removed) > 3 else ''})",
            file=sys.stderr,
        )
    return codes


def _report(ctx: LaunchRun, monitor, flight: Flight, codes: dict[str, int]) -> int:
    """metrics.json, the trajectory and the figures from what the monitor saw, with the truth
    about faults (formation_bringup.faults); the exit status."""
    from formation_core.centroid_detour import plan_keyframes
    from formation_core.maneuver import Maneuver

    args, scenario, status = ctx.args, ctx.scenario, flight.status
    if args.record and Path(args.record).exists():
        bag = Path(args.record).resolve()
        print(f"formation launch: recorded the flight into {bag} (formation analyze {bag})", file=sys.stderr)
    abnormal = {name: code for name, code in codes.items() if code not in (0, -2, 130)}
    if abnormal:
        print(f"formation launch: processes that did not exit cleanly: {abnormal}", file=sys.stderr)
    if status == 2:
        return 2
    monitor.log.meta.update({"wall_time_s": flight.wall, "mode": args.mode, "domain": ctx.domain})
    flight.watch.faults.extend(monitor.takeovers)  # --replicas: who took over, when, from which step
    truth, filled = truth_report(
        monitor.log,
        monitor.log.vl_agents,
        flight.watch,
        scenario.steps,
        scenario.dt,
        Maneuver(plan_keyframes(scenario, ctx.method)),  # the plan the planner flew (D23)
        flight.cut_reason,
        scenario.agent_radius,
    )
    try:
        record = monitor.log.record()
    except ValueError as exc:
        print(f"formation launch: no report: {exc}", file=sys.stderr)
        for line in report_lines(truth):
            print(f"formation launch: {line}", file=sys.stderr)
        return status or 1
    truth.update(coverage(monitor.log.steps(), scenario.steps, scenario.dt, _accuracy(record), filled))
    if not truth["complete"] and status == 0:
        status = 1  # a flight cut short is never a success
    extra = {"mode": args.mode, "processes": len(codes), "plant": args.plant}
    if flight.flight_started is not None:  # the processes' start to the first step [wall s]
        extra["startup_wall_s"] = flight.flight_started - flight.started
    if args.plant == "mavlink":
        extra["fdm"] = args.fdm
        if args.fdm == "jsbsim":
            extra["aircraft"] = args.aircraft
    extra.update(monitor.alarm_report(ctx.keys.secure))
    if args.plant == "mavlink":
        extra.update(_ideal_comparison(scenario, ctx.method, record))
    write_outputs(record, ctx.out_dir, figures=not args.no_figures, extra=extra, truth=truth)
    if args.plant == "mavlink":
        met = extra["collisions_mavlink"] == 0 and abs(extra["accuracy_gap_pts"]) <= 5.0
        print(
            f"formation launch: through MAVLink {extra['track_accuracy_pct_mavlink']:.2f} % vs ideal plant "
            f"{extra['ideal_track_accuracy_pct']:.2f} % (gap {extra['accuracy_gap_pts']:.2f} points), "
            f"{extra['collisions_mavlink']} collision(s): {'within' if met else 'NOT within'} 5 points without "
            f"collision; the ideal plant itself scores {extra['ideal_spread']}"
        )
    return status


def _accuracy(record) -> float | None:
    from formation_core.metrics import compute_metrics

    return compute_metrics(record)["track_accuracy_pct"]


def _ideal_comparison(scenario, method: str, record) -> dict:
    """The same scenario with the ideal plant (batch simulator), for the MAVLink report."""
    from formation_core.metrics import compute_metrics
    from formation_core.sensitivity import initial_position_spread
    from formation_core.simulator import simulate

    flown = compute_metrics(record)
    ideal = compute_metrics(simulate(scenario, method))
    spread = initial_position_spread(scenario, method, sigma=0.3, runs=20)
    return {
        "track_accuracy_pct_mavlink": flown["track_accuracy_pct"],
        "collisions_mavlink": flown["collisions"],
        "ideal_track_accuracy_pct": ideal["track_accuracy_pct"],
        "accuracy_gap_pts": ideal["track_accuracy_pct"] - flown["track_accuracy_pct"],
        "ideal_spread": spread.describe(),
        "ideal_spread_min_pct": spread.accuracy_min,
        "ideal_spread_median_pct": spread.accuracy_median,
        "ideal_spread_max_pct": spread.accuracy_max,
    }


# ----------------------------------------------------------------------------- --record
RECORDER_READY_TIMEOUT = 60.0  # [s] the recorder imports rosbags and rclpy, opens the bag, makes its node (a deadline)
RECORDER_GRACE = 1.0  # [s] after the last step, for the recorder to receive what the monitor already has


def start_recorder(
    group: ProcessGroup, bag: str, scenario, method: str, mode: str, report: dict, meta_extra: dict | None = None
) -> None:
    """Start ``formation_bringup.recorder`` as the run's first process and wait until it listens.

    ``report``: the metrics.json keys this launch adds that are known before the flight; stored in
    the bag as ``report.<key>`` so that ``formation analyze`` writes them too.
    """
    from formation_bringup.bag_reader import RECORDING_MARKER

    path = Path(bag)
    if path.exists():
        raise ValueError(f"--record: {path} exists already; the recorder never overwrites a bag")
    meta = {"mode": mode, "scenario": scenario.name, "method": method, "duration": scenario.duration, "dt": scenario.dt}
    meta.update({f"report.{k}": v for k, v in report.items() if v is not None})
    meta.update(meta_extra or {})
    argv = [sys.executable, "-m", "formation_bringup.recorder", "-o", str(path)]
    for key, value in meta.items():
        argv += ["--meta", f"{key}={value}"]
    group.start(ProcessSpec("recorder", argv))
    deadline = time.monotonic() + RECORDER_READY_TIMEOUT
    while not (path / RECORDING_MARKER).exists():
        if group.find("recorder").proc.poll() is not None or time.monotonic() > deadline:
            group.stop()
            raise ValueError(f"--record: the recorder did not start (see its output above); no flight for {path}")
        time.sleep(0.05)


def recorder_grace(monitor, seconds: float = RECORDER_GRACE) -> None:
    """Keep the swarm up a moment so the recorder also gets the last step before everyone stops."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        monitor.spin_for(0.05)


# ----------------------------------------------------------------------------- --view
#: Processes stopped after the swarm (ProcessGroup.stop): they record and serve its last messages.
SPECTATORS = ("recorder", "view")
#: [s] real time: how long the flight waits after the virtual leader's last sample for the
#: planner's answer to it
END_GRACE = 1.0
#: [s] real time: how long the flight also waits, after the last sample, for the flying agents'
#: states up to the scenario's end. On a lossy link a lost sample comes back with the writer's
#: next heartbeat, seconds later; a flight stopped before that recorded the agent standing still
#: from its last sample on, lost, and "collided" with a neighbour flying past (30 % loss runs).
END_STATES_GRACE = 5.0
#: [s] an agent whose newest state is older than this at the end is dead or lost: not waited for
STATES_SILENT_AFTER = 3.0
#: --respawn: the processes restarted when they die (replicas: planner, planner_b, virtual_leader, ...)
RESPAWNED = ("planner", "virtual_leader")
#: [s] lockstep, virtual leader silent: the flight ends once no agent has reported a new step for
#: this long (the agents fly on without it to the scenario's end, agent_node's safe end)
LEADERLESS_GRACE = 1.0
VIEW_READY_TIMEOUT = 30.0  # [s] the view imports rclpy and the Foxglove SDK before it listens


def start_view(group: ProcessGroup, port: int, domain: int) -> None:
    """Start ``formation view`` on the run's domain (loopback, ``port``) and print its address.

    The port is checked first (a clear error, exit 2, before any node starts). The view counts
    among the subscribers the virtual leader waits for before step 0 (a lockstep flight of a few
    seconds would otherwise be over before the view matched its topics), never after: it cannot
    slow the flight, and once the flight has started its exit never stops it."""
    import socket

    if not 0 < port < 65536:
        group.stop()
        raise ValueError(f"--view: port must be in 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        # SO_REUSEADDR: as a server binds; the probe fails on a listening socket only, and never
        # keeps the view itself from binding
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(("127.0.0.1", port))
        except OSError as exc:
            group.stop()  # the recorder, if started
            raise ValueError(f"--view: port {port} on 127.0.0.1 is not free ({exc.strerror})") from None
    argv = [sys.executable, "-m", "formation_bringup.cli", "view", "--domain", str(domain), "--port", str(port)]
    argv += ["--no-topics-warning", "60"]  # the swarm starts with it: no early "no formation topics"
    group.start(ProcessSpec("view", argv))
    deadline = time.monotonic() + VIEW_READY_TIMEOUT  # started first, like the recorder: a client can
    while group.find("view").proc.poll() is None and time.monotonic() < deadline:  # connect before step 0
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:  # refused once the view listens (a bind probe, not a connection it would log)
                probe.bind(("127.0.0.1", port))
            except OSError:
                break
        time.sleep(0.1)
    else:
        print(
            "formation launch: warning: the view is not listening (see its output); flying without it", file=sys.stderr
        )
        return
    print(
        f"formation launch: Foxglove view at ws://127.0.0.1:{port} (Open connection -> Foxglove WebSocket; "
        "layout docs/foxglove/formation_layout.json)",
        file=sys.stderr,
        flush=True,
    )
