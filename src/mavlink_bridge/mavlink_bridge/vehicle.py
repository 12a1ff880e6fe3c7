"""``formation vehicle`` / ``python -m mavlink_bridge.vehicle``: a point-mass fixed-wing that speaks MAVLink 2.

The aircraft is :class:`mavlink_bridge.vehicle_model.VehicleModel` (eqs. 1-2, RK4 at
``--physics-rate``, drag polar, ISA).  On the wire it looks like ArduPilot Plane:
HEARTBEAT as MAV_TYPE_FIXED_WING / MAV_AUTOPILOT_ARDUPILOTMEGA (component 1) with the custom
mode and the armed flag; COMMAND_LONG MAV_CMD_DO_SET_MODE (custom modes, GUIDED = 15) and
MAV_CMD_COMPONENT_ARM_DISARM answered with COMMAND_ACK; SET_ATTITUDE_TARGET (attitude +
thrust) flown in GUIDED; ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT (flat earth around
``--home``), VFR_HUD at ``--rate``; SYS_STATUS, HEARTBEAT and its counters (NAMED_VALUE_INT)
at 1 Hz; STATUSTEXT and a stdout line for every event (mode, arming, failsafe, crash, drops).

Peers: it listens on one UDP port (``--listen udp:HOST:PORT``; port 0 picks a free one, the
first stdout line names it) and answers every peer that talks to it — a bridge and a GCS
(MAVSDK, MAVProxy) on the same port both get telemetry, each command's ACK goes to its
sender — plus fixed ``--out udpout:HOST:PORT`` destinations.  Garbage, truncated frames,
unsigned or wrongly signed frames (``--signing-key``) and messages from systems outside
``--accept-sysid`` are dropped and counted (:class:`mavlink_bridge.link.MavCodec`).

``--lockstep``: the model's clock follows the companion's SYSTEM_TIME.time_boot_ms instead of
the wall clock. Each SYSTEM_TIME makes it integrate up to that time and answer with its
telemetry; it never moves on its own, and the 1 Hz status carries the current telemetry too
(``formation launch --plant mavlink`` in lockstep; docs/mavlink.md, "Lockstep").

Positions: model altitude ``h`` is AMSL (it drives the ISA density) and is the world frame's
``z``; LOCAL_POSITION_NED is relative to home (``z = -(h - home_alt)``),
GLOBAL_POSITION_INT.alt is ``h`` and relative_alt is ``h - home_alt``.

Equations and lemmas are those of the seed paper, "Affine Formation Maneuver Control for
Multi-Agent Based on Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292,
DOI 10.3390/app14062292).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import select
import signal
import socket
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from formation_core.flight import Airframe, default_airframe
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from formation_core import priority
from mavlink_bridge import frames
from mavlink_bridge.link import MavCodec, load_signing_key, parse_url, source_of, target_of
from mavlink_bridge.vehicle_model import CRUISE, GUIDED, MODES, VehicleModel

#: A peer silent for this long stops getting telemetry [s].
PEER_TIMEOUT = 10.0
#: Counters reported as NAMED_VALUE_INT (names of at most 10 characters).
COUNTER_NAMES = {
    "setpoints": "setpoints",
    "ignored": "ignored",
    "garbage": "garbage",
    "bad_crc": "bad_crc",
    "truncated": "truncated",
    "unsigned": "unsigned",
    "bad_signature": "bad_sig",
    "unknown": "unknown",
    "foreign": "foreign",
    "invalid": "invalid",
    "error": "error",
    "failsafe": "failsafe",
}
STREAMED = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD", "HIGHRES_IMU")
#: --lockstep: the telemetry of each advance, LOCAL_POSITION_NED last (a bridge's state sample is
#: complete when it arrives: GLOBAL_POSITION_INT's altitude and VFR_HUD's airspeed of the same
#: instant came before it).
LOCKSTEP_TELEMETRY = ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "HIGHRES_IMU", "LOCAL_POSITION_NED")
#: Flight dynamics models of ``--fdm``.
FDMS = ("point-mass", "jsbsim")
#: --lockstep: a SYSTEM_TIME further ahead of the model than this is refused [ms].
LOCKSTEP_MAX_ADVANCE_MS = 10_000
#: Scheduling priority (nice) a real-time vehicle asks for by default (``--nice``): it stands for
#: an aircraft and its flight controller, hardware with a CPU of its own, so the flight software
#: it shares an emulating machine with must not starve its physics (a starved real-time vehicle
#: skips physics time: its aircraft then flies the wrong distance, docs/mavlink.md, "kept"). As
#: the netemu switch's (formation_bringup.netemu.SWITCH_NICE); without the privilege it keeps its own.
REALTIME_NICE = -10
#: The COMMAND_LONG parameters each executed command reads: NaN or inf there is refused (MAV_RESULT_DENIED).
COMMAND_PARAMS = {
    mavlink.MAV_CMD_DO_SET_MODE: ("param1", "param2"),
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: ("param1", "param2"),
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: ("param1", "param2"),
    mavlink.MAV_CMD_REQUEST_MESSAGE: ("param1",),
}
FORCE_DISARM = 21196


# --------------------------------------------------------------------------- command line


def _fields(text: str, count: int, what: str) -> list[str]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != count:
        raise argparse.ArgumentTypeError(f"{what}: expected {count} comma-separated numbers, got {text!r}")
    return parts


def parse_initial(text: str) -> np.ndarray:
    """``x,y,h,V,chi`` (m, m, m, m/s, rad; ``chi`` may end in ``deg``) -> state ``[x, y, h, V, 0, chi]``."""
    parts = _fields(text, 5, "--initial x,y,h,V,chi")
    chi_text = parts[4]
    try:
        x, y, h, V = (float(p) for p in parts[:4])
        chi = math.radians(float(chi_text[:-3])) if chi_text.endswith("deg") else float(chi_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--initial: not numbers: {text!r}") from None
    values = (x, y, h, V, chi)
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"--initial: must be finite, got {text!r}")
    if V <= 0.0:
        raise argparse.ArgumentTypeError(f"--initial: airspeed V must be > 0, got {V}")
    return np.array((x, y, h, V, 0.0, chi))


def parse_home(text: str) -> tuple[float, float, float]:
    """``lat,lon,alt`` (deg, deg, m AMSL of the world origin)."""
    parts = _fields(text, 3, "--home lat,lon,alt")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home: not numbers: {text!r}") from None
    if not (-89.0 <= lat <= 89.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"--home: latitude/longitude out of range: {text!r}")
    return lat, lon, alt


def parse_wind(text: str) -> tuple[float, float, float]:
    """``east,north,up`` [m/s]: finite, at most 50 m/s."""
    parts = _fields(text, 3, "--wind east,north,up")
    try:
        wind = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--wind: not numbers: {text!r}") from None
    if not all(math.isfinite(w) for w in wind) or math.hypot(*wind) > 50.0:
        raise argparse.ArgumentTypeError(f"--wind: must be finite and at most 50 m/s, got {text!r}")
    return wind  # type: ignore[return-value]


def _positive(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _mode(text: str) -> int:
    names = {v: k for k, v in MODES.items()}
    key = text.strip().upper()
    if key in names:
        return names[key]
    if key.isdigit() and int(key) in MODES:
        return int(key)
    raise argparse.ArgumentTypeError(f"unknown mode {text!r}; known: {', '.join(MODES.values())}")


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The vehicle's options (shared by ``formation vehicle`` and ``python -m mavlink_bridge.vehicle``)."""
    parser.add_argument(
        "--listen",
        default=None,
        metavar="udp:HOST:PORT",
        help="UDP address to listen on (default udp:127.0.0.1:<14550 + sysid>, the bridge's default); port 0 = free",
    )
    parser.add_argument(
        "--out",
        action="append",
        default=[],
        metavar="udpout:HOST:PORT",
        help="also stream telemetry to this address (repeatable), e.g. a GCS listening with udpin",
    )
    parser.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1); component is 1")
    parser.add_argument(
        "--accept-sysid",
        type=int,
        action="append",
        default=[],
        metavar="N",
        help="accept commands/setpoints only from these system ids (repeatable; default: any)",
    )
    parser.add_argument("--airframe", type=Path, default=None, help="airframe YAML (default formation_core's default)")
    parser.add_argument(
        "--fdm",
        choices=FDMS,
        default="point-mass",
        help="flight dynamics: point-mass (eqs. 1-2 with --airframe, default) or jsbsim (JSBSim 6-DOF --aircraft "
        "flown by an ArduPlane-style attitude autopilot)",
    )
    parser.add_argument(
        "--aircraft", default="c172x", help="--fdm jsbsim: JSBSim aircraft (default c172x; an unknown name lists them)"
    )
    parser.add_argument(
        "--autopilot",
        type=Path,
        default=None,
        help="--fdm jsbsim: autopilot gains YAML (default: scenarios/airframes/<aircraft>_autopilot.yaml)",
    )
    parser.add_argument(
        "--wind",
        type=parse_wind,
        default=(0.0, 0.0, 0.0),
        metavar="east,north,up",
        help="--fdm jsbsim: steady wind [m/s] (default 0,0,0)",
    )
    parser.add_argument(
        "--environment",
        type=Path,
        default=None,
        metavar="SCENARIO",
        help="--fdm jsbsim: take wind, gusts and turbulence from this scenario file's environment section",
    )
    parser.add_argument("--seed", type=int, default=1, help="--fdm jsbsim: random seed of the turbulence (default 1)")
    parser.add_argument(
        "--initial",
        type=parse_initial,
        default=parse_initial("0,0,300,40,0"),
        metavar="x,y,h,V,chi",
        help="initial state: position (x east, y north, h up) [m], airspeed [m/s], heading chi from +x "
        "towards +y [rad, or e.g. 90deg] (default 0,0,300,40,0)",
    )
    parser.add_argument("--rate", type=_positive, default=50.0, help="telemetry rate [Hz] (default 50)")
    parser.add_argument("--physics-rate", type=_positive, default=100.0, help="RK4 integration rate [Hz] (default 100)")
    parser.add_argument(
        "--setpoint-timeout",
        type=_positive,
        default=0.5,
        help="GUIDED: setpoints older than this engage the failsafe hold [s] (default 0.5)",
    )
    parser.add_argument(
        "--signing-key", type=Path, default=None, help="MAVLink 2 signing key file (32 raw bytes or 64 hex digits)"
    )
    parser.add_argument(
        "--home",
        type=parse_home,
        default=parse_home("-35.363262,149.165237,0"),
        metavar="lat,lon,alt",
        help="geodetic position of the world origin (default -35.363262,149.165237,0)",
    )
    parser.add_argument("--ground-alt", type=float, default=0.0, help="ground altitude [m]: below it the flight ends")
    parser.add_argument("--mode", type=_mode, default=CRUISE, help="initial mode (default CRUISE: hold)")
    parser.add_argument("--armed", action="store_true", help="start armed (default: disarmed, no thrust)")
    parser.add_argument(
        "--freeze-until-armed",
        action="store_true",
        help="hold the initial state (no physics) until the first arming, as a SITL waiting at its start point",
    )
    parser.add_argument(
        "--freeze-until-setpoint",
        action="store_true",
        help="hold the initial state until armed and flying its first GUIDED setpoint (a swarm whose aircraft "
        "are armed before its clock starts leaves the start points on its first commands)",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="simulation time follows the companion's SYSTEM_TIME.time_boot_ms instead of the wall clock: the "
        "model integrates up to each SYSTEM_TIME it receives, then streams its telemetry (a SITL in lockstep)",
    )
    parser.add_argument(
        "--duration", type=float, default=0.0, help="exit after this many seconds (0 = run until killed)"
    )
    parser.add_argument(
        "--nice",
        type=_nice,
        default=None,
        help=f"scheduling priority to ask for, -20..19 (default {REALTIME_NICE} in real time: the aircraft's own "
        "hardware must not be starved by the flight software on the same machine; unchanged with --lockstep)",
    )
    return parser


def _nice(text: str) -> int:
    """``--nice``: an integer in -20..19."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--nice: an integer in -20..19, got {text!r}") from None
    if not -20 <= value <= 19:
        raise argparse.ArgumentTypeError(f"--nice: must be in -20..19, got {value}")
    return value


def requested_nice(args: argparse.Namespace) -> int | None:
    """The priority a vehicle's options ask for: ``--nice``, by default :data:`REALTIME_NICE`
    without ``--lockstep`` and none in lockstep (the vehicle waits for the companion's clock)."""
    nice = getattr(args, "nice", None)
    if nice is None and not getattr(args, "lockstep", False):
        nice = REALTIME_NICE
    return nice


def claim_priority(nice: int | None, out: Any = sys.stdout) -> None:
    """Set this process's priority to ``nice`` (:func:`requested_nice`; None: leave it), its
    session's autogroup nice with it (:func:`formation_core.priority.claim_priority`: on a
    kernel with autogroups the process nice alone orders it only inside its session). A refusal
    is one line on ``out``: the vehicle keeps its priority and serves on."""
    if nice is None:
        return
    why = priority.claim_priority(nice, "vehicle")
    if why is not None:
        print(why, file=out, flush=True)


def build_parser(prog: str = "python -m mavlink_bridge.vehicle") -> argparse.ArgumentParser:
    """The vehicle's argument parser (:func:`add_arguments` under ``prog``)."""
    parser = argparse.ArgumentParser(
        prog=prog, description="Point-mass fixed-wing MAVLink 2 vehicle (paper eqs. 1-2), ArduPilot Plane style."
    )
    return add_arguments(parser)


# --------------------------------------------------------------------------- the server


def default_autopilot_gains(aircraft: str) -> Path:
    """``scenarios/airframes/<aircraft>_autopilot.yaml`` of the checkout (``FORMATION_ROOT``, else
    the source tree this module lives in)."""
    root = os.environ.get("FORMATION_ROOT")
    base = Path(root) if root else Path(__file__).resolve().parents[3]
    return base / "scenarios" / "airframes" / f"{aircraft.lower()}_autopilot.yaml"


def build_model(args: argparse.Namespace, conditions=None):
    """The vehicle's flight model from its options: :class:`VehicleModel` (``--fdm point-mass``)
    or :class:`mavlink_bridge.jsbsim_vehicle.JsbsimVehicleModel` (``--fdm jsbsim``).

    ``conditions``: ``(environment, sensors)`` (``formation_core.environment.Environment`` /
    ``formation_core.sensors.SensorSpec``, either None) flown instead of ``--environment``'s;
    the batch chain passes those of the scenario it flies (a sweep's seeded variant).

    Raises:
        ValueError: an unknown aircraft (listing those available), a gains file that is missing or
            malformed, an aircraft that does not trim at the initial state (each naming the option).
    """
    fdm = getattr(args, "fdm", "point-mass")
    if fdm == "point-mass":
        airframe = Airframe.from_yaml(args.airframe) if args.airframe else default_airframe()
        return VehicleModel(
            airframe,
            args.initial,
            setpoint_timeout=args.setpoint_timeout,
            ground_alt=args.ground_alt,
            armed=args.armed,
            mode=args.mode,
        )
    from mavlink_bridge.autopilot import AutopilotGains
    from mavlink_bridge.jsbsim_fdm import check_aircraft
    from mavlink_bridge.jsbsim_vehicle import JsbsimVehicleModel

    aircraft = check_aircraft(args.aircraft)
    path = args.autopilot or default_autopilot_gains(aircraft)
    if not Path(path).is_file():
        raise ValueError(f"--autopilot: no gains file {path} for aircraft {aircraft} (write one, see docs/jsbsim.md)")
    gains = AutopilotGains.from_yaml(path)
    environment = sensors = None
    if conditions is not None:
        environment, sensors = conditions
    elif getattr(args, "environment", None) is not None:
        environment, sensors = environment_of(args.environment)
    return JsbsimVehicleModel(
        aircraft,
        gains,
        args.initial,
        rate_hz=float(args.physics_rate),
        origin=args.home,
        setpoint_timeout=args.setpoint_timeout,
        ground_alt=args.ground_alt,
        armed=args.armed,
        mode=args.mode,
        wind=tuple(args.wind),
        seed=int(args.seed),
        environment=environment,
        sensors=sensors,
        agent_id=int(args.sysid),
    )


def environment_of(path: Path):
    """(environment, sensors) of a scenario file (formation_core.environment / .sensors; None when absent).

    Raises:
        ValueError: the file does not load, naming the field (``--environment FILE: <field>: <reason>``).
    """
    from formation_core.errors import ScenarioError
    from formation_core.scenario import load_scenario

    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        raise ValueError(f"--environment {path}: {exc}") from None
    return getattr(scenario, "environment", None), getattr(scenario, "sensors", None)


class VehicleServer:
    """UDP MAVLink 2 front end of one flight model (:class:`VehicleModel` or the JSBSim one)."""

    def __init__(self, args: argparse.Namespace, out=None, conditions=None) -> None:
        """``conditions``: ``(environment, sensors)`` instead of ``--environment``'s (:func:`build_model`)."""
        self.out = out or sys.stdout
        self.sysid = int(args.sysid)
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"--sysid: must be in 1..255, got {self.sysid}")
        key = load_signing_key(args.signing_key) if args.signing_key else None
        self.model = build_model(args, conditions)
        self.codec = MavCodec(self.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, key=key, link_id=0, log=self.log)
        self.mav = self.codec.mav
        self.accept = set(args.accept_sysid)
        self.home = args.home
        self.rate = float(args.rate)
        self.dt = 1.0 / float(args.physics_rate)
        self.release_on_setpoint = bool(getattr(args, "freeze_until_setpoint", False))
        self.frozen = bool(getattr(args, "freeze_until_armed", False)) or self.release_on_setpoint
        self.duration = float(args.duration)
        self.lockstep = bool(getattr(args, "lockstep", False))
        self.dt_ms = round(1000.0 * self.dt)
        if self.lockstep and (self.dt_ms < 1 or abs(self.dt_ms - 1000.0 * self.dt) > 1e-9):
            raise ValueError(f"--physics-rate {args.physics_rate:g}: --lockstep needs a whole number of ms per step")
        self.sim_ms = 0  # --lockstep: the model's time [ms], set by SYSTEM_TIME
        listen = args.listen or f"udp:127.0.0.1:{14550 + self.sysid}"
        mode, host, port = parse_url(listen)
        if mode != "udpin":
            raise ValueError(f"--listen {listen!r}: must be udp:HOST:PORT (the vehicle listens); use --out to send")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.outs = []
        for url in args.out:
            omode, ohost, oport = parse_url(url)
            if omode != "udpout":
                raise ValueError(f"--out {url!r}: must be udpout:HOST:PORT")
            try:  # once: a host name left in the address is looked up again for every datagram
                oaddr = socket.gethostbyname(ohost)
            except OSError as exc:
                raise ValueError(f"--out {url!r}: cannot resolve {ohost!r} ({exc})") from None
            self.outs.append((oaddr, oport))
        self.peers: dict[tuple[str, int], float] = {}
        self.t0 = time.monotonic()
        self.counters = {"setpoints": 0, "ignored": 0}
        self.periods = {name: 1.0 / self.rate for name in STREAMED}
        self.next_due = dict.fromkeys(STREAMED, 0.0)
        self._last_stats = ""
        self._last_ignored_log = -math.inf
        self.running = True

    # ---------------------------------------------------------------- logging
    @property
    def address(self) -> str:
        """``udp:HOST:PORT`` the vehicle listens on (the real port when bound to port 0)."""
        host, port = self.sock.getsockname()
        return f"udp:{host}:{port}"

    def log(self, text: str) -> None:
        """One log line, prefixed with the vehicle's system id and the seconds since it started."""
        t = time.monotonic() - self.t0
        print(f"[vehicle {self.sysid}] t={t:8.3f} {text}", file=self.out, flush=True)

    def stats(self) -> dict[str, int]:
        """The vehicle's counters (setpoints, ignored, ...), the codec's drop counts and the failsafe flag."""
        s = self.codec.stats.counts
        return {**self.counters, **s, "failsafe": int(self.model.failsafe)}

    def stats_line(self) -> str:
        """``stats: key=value ...`` of :meth:`stats`, for the log."""
        return "stats: " + " ".join(f"{k}={v}" for k, v in self.stats().items())

    # ---------------------------------------------------------------- sending
    def time_boot_ms(self) -> int:
        """Milliseconds since the vehicle started, wrapped to 32 bits (MAVLink ``time_boot_ms``)."""
        return int((time.monotonic() - self.t0) * 1000.0) & 0xFFFFFFFF

    def destinations(self, now: float) -> list[tuple[str, int]]:
        """Where broadcasts go at ``now``: the peers heard within PEER_TIMEOUT s (older ones are
        forgotten) and the ``--out`` addresses.
        """
        for addr in [a for a, seen in self.peers.items() if now - seen > PEER_TIMEOUT]:
            del self.peers[addr]
        dests = list(self.peers)
        dests.extend(a for a in self.outs if a not in self.peers)
        return dests

    def send(self, msg: Any, to: Sequence[tuple[str, int]] | None = None) -> None:
        """Encode ``msg`` once and send it to ``to`` (default: :meth:`destinations`); a failed send is logged."""
        buf = self.codec.encode(msg)
        for addr in self.destinations(time.monotonic()) if to is None else to:
            try:
                self.sock.sendto(buf, addr)
            except OSError as exc:
                self.log(f"send to {addr[0]}:{addr[1]} failed: {exc}")

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT (50 characters): the text before its first " (" detail, else truncated."""
        short = text.split(" (", 1)[0][:50]
        self.send(self.mav.statustext_encode(severity, short.encode("ascii", "replace")))

    def heartbeat(self) -> Any:
        """The vehicle's HEARTBEAT (fixed wing, ArduPilot): mode flags and a system status from
        armed / failsafe / crashed.
        """
        m = self.model
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if m.mode != 0:
            base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if m.mode == GUIDED:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if m.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if m.crashed is not None:
            status = mavlink.MAV_STATE_EMERGENCY
        elif m.failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        elif m.armed:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, m.mode, status
        )

    def telemetry(self, name: str) -> Any:
        """The streamed message ``name`` (ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD)
        of the model's current state, stamped with the model time; KeyError for other names.
        """
        m = self.model
        x, y, h = (float(c) for c in m.position_world())
        chi = float(m.state[5])
        v = m.velocity_world()
        vn, ve, vd = (float(c) for c in frames.enu_to_ned(v))
        # stamped with the model time of the state (not the send time), so that consumers can
        # difference successive samples; the model runs in real time from boot
        t_ms = round(m.t * 1000.0) & 0xFFFFFFFF
        if name == "ATTITUDE":
            return self.mav.attitude_encode(t_ms, *m.attitude())
        if name == "LOCAL_POSITION_NED":
            return self.mav.local_position_ned_encode(t_ms, y, x, -(h - self.home[2]), vn, ve, vd)
        if name == "GLOBAL_POSITION_INT":
            lat, lon = frames.local_to_geodetic(y, x, self.home[0], self.home[1])
            hdg = round(math.degrees(frames.heading_to_yaw(chi))) % 360
            return self.mav.global_position_int_encode(
                t_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                round(h * 1000.0),
                round((h - self.home[2]) * 1000.0),
                _int16(vn * 100.0),
                _int16(ve * 100.0),
                _int16(vd * 100.0),
                hdg * 100,
            )
        if name == "VFR_HUD":
            heading = round(math.degrees(frames.heading_to_yaw(chi))) % 360
            ground = math.hypot(float(v[0]), float(v[1]))
            return self.mav.vfr_hud_encode(m.airspeed(), ground, heading, m.throttle_pct(), h, float(v[2]))
        if name == "HIGHRES_IMU":
            acc, gyro = m.imu()
            return self.mav.highres_imu_encode(
                round(m.t * 1e6),
                *(float(c) for c in acc),
                *(float(c) for c in gyro),
                0.0,
                0.0,
                0.0,  # no magnetometer
                0.0,
                0.0,  # no pressures
                h,  # pressure altitude: the ISA altitude
                15.0,
                0x83F,  # fields updated: acceleration, gyro, pressure altitude
            )
        raise KeyError(name)

    def system_time(self) -> Any:
        """SYSTEM_TIME: the model time and the Unix time of the instant it stands for, as an
        autopilot sends its clock (ArduPilot at 1 Hz). The telemetry is stamped with the model
        time, so the companion can date each sample on its own clock: when it was measured, not
        when it arrived (:meth:`mavlink_bridge.bridge.StateEstimator.unix_time`). In real time
        the model has integrated up to the wall instant of its next due step (``next_physics``,
        up to one step ahead of now; after a dropped backlog the two clocks part, and the next
        SYSTEM_TIME says so)."""
        lead = 0.0 if self.lockstep else self.next_physics - time.monotonic()
        return self.mav.system_time_encode(int((time.time() + lead) * 1e6), round(self.model.t * 1000.0) & 0xFFFFFFFF)

    def send_counters(self) -> None:
        """Broadcast each of :meth:`stats` as a NAMED_VALUE_INT (names cut to 10 characters)."""
        t_ms = self.time_boot_ms()
        for key, value in self.stats().items():
            name = COUNTER_NAMES.get(key, key)[:10]
            self.send(self.mav.named_value_int_encode(t_ms, name.encode("ascii"), int(value) & 0x7FFFFFFF))

    def send_sys_status(self) -> None:
        """Broadcast a SYS_STATUS with no sensor or battery information."""
        self.send(self.mav.sys_status_encode(0, 0, 0, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0))

    def autopilot_version(self) -> Any:
        """AUTOPILOT_VERSION: MAVLink 2 and SET_ATTITUDE_TARGET capabilities, firmware 4.5.255."""
        caps = mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        return self.mav.autopilot_version_encode(
            caps, (4 << 24) | (5 << 16) | 255, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid
        )

    # ---------------------------------------------------------------- receiving
    def receive(self, now: float) -> None:
        """Read and handle every datagram waiting on the socket (at most 1000 per call); a message
        that raises is counted as an ``error`` drop, never stops the vehicle.
        """
        for _ in range(1000):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.log(f"receive failed: {exc}")
                return
            for msg in self.codec.decode_datagram(data):
                try:
                    self.handle(msg, addr, now)
                except Exception as exc:  # a bug guard: one bad message must not stop the vehicle
                    self.codec.drop("error", f"{msg.get_type()}: {type(exc).__name__}: {exc}")

    def handle(self, msg: Any, addr: tuple[str, int], now: float) -> None:
        """One decoded message from ``addr``: drops looped-back, foreign and misaddressed frames,
        answers a new peer at once (HEARTBEAT, and in lockstep its state), then dispatches
        setpoints, commands, mode changes and (lockstep) the companion's SYSTEM_TIME.
        """
        sysid, compid = source_of(msg)
        mtype = msg.get_type()
        if sysid == self.sysid and compid == mavlink.MAV_COMP_ID_AUTOPILOT1:
            return  # our own frame looped back (e.g. by a router)
        if self.accept and sysid not in self.accept:
            self.codec.drop("foreign", f"{mtype} from system {sysid} (accepting {sorted(self.accept)})")
            return
        target = target_of(msg)
        if target not in (None, 0, self.sysid):
            self.codec.drop("foreign", f"{mtype} from system {sysid} addressed to system {target}")
            return
        if addr not in self.peers and addr not in self.outs:
            self.peers[addr] = now
            self.log(f"new peer {addr[0]}:{addr[1]} (system {sysid}, component {compid})")
            self.send(self.heartbeat(), to=[addr])  # answer at once, not at the next 1 Hz tick
            if self.lockstep:  # and its state: a lockstep bridge needs it for the first step
                for name in LOCKSTEP_TELEMETRY:
                    self.send(self.telemetry(name), to=[addr])
        self.peers[addr] = now
        if mtype == "SET_ATTITUDE_TARGET":
            self.on_setpoint(msg, self.model.t if self.lockstep else now)
        elif mtype == "SYSTEM_TIME" and self.lockstep:
            self.on_system_time(int(msg.time_boot_ms))
        elif mtype == "COMMAND_LONG":
            if msg.target_component in (0, mavlink.MAV_COMP_ID_AUTOPILOT1):
                self.on_command(msg, addr, sysid, compid)
        elif mtype == "COMMAND_INT":
            if msg.target_component in (0, mavlink.MAV_COMP_ID_AUTOPILOT1):
                self.ack(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, addr, sysid, compid)
        elif mtype == "SET_MODE":
            ok = self.model.set_mode(int(msg.custom_mode))
            result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED
            self.ack(mavlink.MAV_CMD_DO_SET_MODE, result, addr, sysid, compid)

    def on_setpoint(self, msg: Any, now: float) -> None:
        """SET_ATTITUDE_TARGET: hand the attitude (and throttle unless ignored) to the model; an
        attitude-ignoring or invalid setpoint is dropped and counted.
        """
        mask = int(msg.type_mask)
        if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            self.codec.drop("invalid", "SET_ATTITUDE_TARGET ignores the attitude: this vehicle flies attitude only")
            return
        throttle = None if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE else float(msg.thrust)
        try:
            accepted = self.model.set_setpoint(tuple(float(c) for c in msg.q), throttle, now)
        except ValueError as exc:
            self.codec.drop("invalid", f"SET_ATTITUDE_TARGET: {exc}")
            return
        if accepted:
            self.counters["setpoints"] += 1
            return
        self.counters["ignored"] += 1
        if now - self._last_ignored_log >= 5.0:
            self._last_ignored_log = now
            self.log(f"setpoint ignored: mode {self.model.mode_name}, not GUIDED ({self.counters['ignored']} so far)")

    def on_system_time(self, target_ms: int) -> None:
        """--lockstep: integrate up to the companion's clock ``target_ms``, then stream the telemetry.

        A time the model has reached already (a repeat after a lost datagram) only re-sends the
        telemetry, to every peer, so the exchange is idempotent. The model's time is kept in whole
        milliseconds (no drift of summed float steps); its last physics step ends exactly at
        ``target_ms``. Setpoint ages (the failsafe) are measured on this clock too."""
        ahead = target_ms - self.sim_ms
        if ahead > LOCKSTEP_MAX_ADVANCE_MS:
            self.codec.drop(
                "invalid",
                f"SYSTEM_TIME: time_boot_ms {target_ms} is {ahead / 1000:.3f} s ahead of the model "
                f"(at most {LOCKSTEP_MAX_ADVANCE_MS / 1000:g} s per advance)",
            )
            return
        while self.sim_ms < target_ms:
            h_ms = min(self.dt_ms, target_ms - self.sim_ms)
            self.physics_step(h_ms / 1000.0, self.model.t)
            self.sim_ms += h_ms
            self.model.t = self.sim_ms / 1000.0
        for name in LOCKSTEP_TELEMETRY:
            self.send(self.telemetry(name))

    def physics_step(self, dt: float, now: float) -> None:
        """One physics step of ``dt`` at time ``now`` (the model's clock runs while frozen)."""
        m = self.model
        if self.frozen and m.armed and (not self.release_on_setpoint or m.setpoint is not None):
            self.frozen = False
            self.log("released from the start point: flying")
        if not self.frozen:
            self.report(m.step(dt, now))
        else:
            m.t += dt  # frozen in place, but the clock (telemetry stamps) runs on

    def ack(self, command: int, result: int, addr: tuple[str, int], sysid: int, compid: int) -> None:
        """COMMAND_ACK of ``command`` with ``result`` to the sender only."""
        self.send(self.mav.command_ack_encode(command, result, 0, 0, sysid, compid), to=[addr])

    def on_command(self, msg: Any, addr: tuple[str, int], sysid: int, compid: int) -> None:
        """COMMAND_LONG: mode, arm/disarm, message requests and intervals; non-finite parameters
        are refused; always acknowledged.
        """
        cmd = int(msg.command)
        bad = [name for name in COMMAND_PARAMS.get(cmd, ()) if not math.isfinite(getattr(msg, name))]
        if bad:
            self.codec.drop("invalid", f"COMMAND_LONG {cmd}: {', '.join(bad)} not finite")
            self.ack(cmd, mavlink.MAV_RESULT_DENIED, addr, sysid, compid)
            return
        result = mavlink.MAV_RESULT_UNSUPPORTED
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = mavlink.MAV_RESULT_DENIED
            elif self.model.set_mode(int(msg.param2)):
                result = mavlink.MAV_RESULT_ACCEPTED
            else:
                result = mavlink.MAV_RESULT_FAILED
                self.log(f"mode {msg.param2:g} refused: unknown custom mode")
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1.0:
                self.model.set_armed(True)
                result = mavlink.MAV_RESULT_ACCEPTED
            elif msg.param1 == 0.0 and (not self.model.armed or round(msg.param2) == FORCE_DISARM):
                self.model.set_armed(False)
                result = mavlink.MAV_RESULT_ACCEPTED
            elif msg.param1 == 0.0:
                result = mavlink.MAV_RESULT_DENIED
                self.statustext(mavlink.MAV_SEVERITY_WARNING, "disarm refused in flight (param2=21196 forces)")
            else:
                result = mavlink.MAV_RESULT_DENIED
        elif cmd in (mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, mavlink.MAV_CMD_REQUEST_MESSAGE):
            result = self.on_request(cmd, msg, addr)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self.on_interval(int(msg.param1), float(msg.param2))
        self.ack(cmd, result, addr, sysid, compid)

    def on_request(self, cmd: int, msg: Any, addr: tuple[str, int]) -> int:
        """A request for one message (AUTOPILOT_VERSION by default, or REQUEST_MESSAGE's param1):
        sent at once to the requester (NAMED_VALUE_INT: the counters, broadcast); the MAV_RESULT
        for the acknowledgement (UNSUPPORTED for any other message).
        """
        wanted = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION if cmd != mavlink.MAV_CMD_REQUEST_MESSAGE else int(msg.param1)
        cls = mavlink.mavlink_map.get(wanted)
        name = cls.msgname if cls is not None else ""
        if name == "AUTOPILOT_VERSION":
            self.send(self.autopilot_version(), to=[addr])
        elif name == "HEARTBEAT":
            self.send(self.heartbeat(), to=[addr])
        elif name in STREAMED:
            self.send(self.telemetry(name), to=[addr])
        elif name == "NAMED_VALUE_INT":
            self.send_counters()
        else:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return mavlink.MAV_RESULT_ACCEPTED

    def on_interval(self, msgid: int, interval_us: float) -> int:
        """SET_MESSAGE_INTERVAL of a streamed message: negative stops it, 0 restores ``--rate``,
        else every ``interval_us`` (at least 5 ms); MAV_RESULT (UNSUPPORTED if not streamed).
        """
        cls = mavlink.mavlink_map.get(msgid)
        name = cls.msgname if cls is not None else ""
        if name not in STREAMED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.periods[name] = math.inf
        elif interval_us == 0:
            self.periods[name] = 1.0 / self.rate
        else:
            self.periods[name] = max(interval_us * 1e-6, 0.005)
        self.next_due[name] = time.monotonic()
        return mavlink.MAV_RESULT_ACCEPTED

    # ---------------------------------------------------------------- main loop
    def report(self, events: list[str]) -> None:
        """Log the model's events (mode changes, failsafe, crash) and send each as a STATUSTEXT."""
        for text in events:
            if text.startswith("CRASH"):
                severity = mavlink.MAV_SEVERITY_CRITICAL
            elif text.startswith("FAILSAFE"):
                severity = mavlink.MAV_SEVERITY_WARNING
            else:
                severity = mavlink.MAV_SEVERITY_INFO
            self.log(text)
            self.statustext(severity, text)

    def begin(self, now: float | None = None) -> None:
        """Log the start line and start the clocks (physics, telemetry, 1 Hz status)."""
        m = self.model
        x, y, h, V, _, chi = m.state
        self.log(
            f"listening on {self.address} (MAVLink 2, fixed wing, ArduPilot Plane modes, "
            f"signing {'on' if self.codec.signing else 'off'}); {type(m).__name__} {m.af.name}; "
            f"initial x={x:.1f} y={y:.1f} h={h:.1f} V={V:.1f} chi={math.degrees(chi):.1f}deg; mode {m.mode_name}, "
            f"{'armed' if m.armed else 'disarmed'}{'; lockstep on SYSTEM_TIME' if self.lockstep else ''}"
        )
        self.started = time.monotonic() if now is None else now
        self.next_physics = self.started
        self.next_slow = self.started
        self.lagged = 0

    def next_wake(self) -> float:
        """Monotonic time of this vehicle's next scheduled work (physics, telemetry, status)."""
        return min(self.next_physics, self.next_slow, *self.next_due.values())

    def service(self, now: float) -> None:
        """Everything due at ``now``: received datagrams, physics steps, telemetry, 1 Hz status.

        Physics catches up in ``dt`` steps (at most 50 per call, then the backlog is dropped
        rather than spiral), so the model's time stays the wall clock's even when the process
        is scheduled late. ``--lockstep``: no physics here (:meth:`on_system_time`), and the
        telemetry goes out with the 1 Hz status."""
        if self.duration > 0 and now - self.started >= self.duration:
            if self.running:
                self.log(f"duration {self.duration:g} s reached")
            self.running = False
            return
        self.receive(now)
        if self.lockstep:  # physics and telemetry on SYSTEM_TIME (on_system_time); the 1 Hz status below
            self.next_physics = self.next_slow
            for name in STREAMED:
                self.next_due[name] = self.next_slow
        else:
            self.catch_up_physics(now)
        for name in LOCKSTEP_TELEMETRY if self.lockstep else STREAMED:
            if now >= self.next_due[name]:
                self.send(self.telemetry(name))
                period = self.periods[name]
                self.next_due[name] = max(self.next_due[name] + period, now) if math.isfinite(period) else math.inf
        if now >= self.next_slow:
            self.next_slow = now + 1.0
            self.send(self.heartbeat())
            self.send_sys_status()
            if not self.lockstep:  # lockstep: the companion's SYSTEM_TIME sets the model's clock
                self.send(self.system_time())
            self.send_counters()
            line = self.stats_line()
            if line != self._last_stats:
                self._last_stats = line
                self.log(line)

    def catch_up_physics(self, now: float) -> None:
        """Real time: the physics steps due by ``now`` (at most 50; a longer backlog is dropped)."""
        steps = 0
        while self.next_physics <= now and steps < 50:
            self.physics_step(self.dt, self.next_physics)
            self.next_physics += self.dt
            steps += 1
        if self.next_physics <= now:
            self.lagged += 1
            behind = now - self.next_physics
            self.log(f"physics lagging behind real time ({self.lagged} times); skipping {behind:.3f} s")
            self.next_physics = now + self.dt

    def finish(self) -> None:
        """Log the final counters and close the socket."""
        self.log("exit; " + self.stats_line())
        self.sock.close()

    def run(self) -> int:
        """Serve this one vehicle until stopped or ``--duration`` ends (see :func:`run_fleet`)."""
        return run_fleet([self])

    def stop(self, *_: Any) -> None:
        """Signal handler: end the serving loop after the current iteration."""
        self.running = False


def _int16(value: float) -> int:
    return int(max(-32768, min(32767, round(value))))


def run_fleet(servers: Sequence[VehicleServer]) -> int:
    """Serve several vehicles from one loop (one ``select`` over their sockets).

    Each keeps its own socket, system id, model and clocks, so on the wire they are separate
    aircraft; in one process they cost one interpreter instead of one each (``formation launch
    --plant mavlink`` runs the swarm's vehicles this way, :mod:`mavlink_bridge.fleet`)."""
    now = time.monotonic()
    for server in servers:
        server.begin(now)
    live = list(servers)
    while live:
        now = time.monotonic()
        wake = min(server.next_wake() for server in live)
        readable: list[socket.socket] = []
        with contextlib.suppress(InterruptedError, OSError, ValueError):
            readable, _, _ = select.select([server.sock for server in live], [], [], max(0.0, min(wake - now, 0.05)))
        now = time.monotonic()
        for server in live:  # only those with work: each wake of one vehicle must not cost all of them
            if not server.running or server.sock in readable or server.next_wake() <= now:
                server.service(now)
        for server in [server for server in live if not server.running]:
            server.finish()
            live.remove(server)
    return 0


# --------------------------------------------------------------------------- entry points


def run(args: argparse.Namespace) -> int:
    """Run a vehicle from parsed :func:`add_arguments` options until killed or ``--duration`` ends."""
    try:
        server = VehicleServer(args)
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"vehicle: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, server.stop)
    signal.signal(signal.SIGINT, server.stop)
    claim_priority(requested_nice(args))
    return server.run()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mavlink_bridge.vehicle``: parse ``argv`` and :func:`run` the vehicle."""
    args = build_parser().parse_args(argv)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
