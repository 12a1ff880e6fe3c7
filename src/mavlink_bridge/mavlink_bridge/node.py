"""``bridge``: one UAV's MAVLink bridge, namespace ``/uav<id>`` (plant: external).

Subscribes the agent's commanded acceleration ``/uav<id>/cmd_accel`` (u = (u_x, u_y, u_h),
world frame x east, y north, z up), turns it into bank / load factor / thrust by feedback
linearisation (corrected eq. 4) at the vehicle's current (V, gamma, chi) from telemetry, limits
it, and sends SET_ATTITUDE_TARGET at ``rate`` Hz (:mod:`mavlink_bridge.bridge`); publishes the
same as ``/uav<id>/attitude_setpoint`` (formation_msgs/AttitudeSetpoint) and the vehicle's
measured state as ``/uav<id>/vehicle_state`` (formation_msgs/AgentState).

The MAVLink I/O (receive, 1 Hz heartbeat, GUIDED + arm start-up with COMMAND_ACK) runs in a
background thread around :class:`mavlink_bridge.link.MavlinkLink`, which also publishes each
new telemetry sample as ``vehicle_state`` the moment it arrives. A setpoint goes out when a new
``cmd_accel`` arrives and at the steady ``rate`` (re-linearised at the latest telemetry); both
only read the latest sample and send one datagram, so the executor never blocks.  When
``cmd_accel`` is older than ``setpoint_timeout`` the bridge stops sending setpoints and the
vehicle's own failsafe (hold heading and altitude) takes over.

Lockstep (``lockstep_period`` > 0, ``formation launch --plant mavlink`` by default): the
vehicle runs ``--lockstep``, and the bridge flies each agent step, commanded by a ``cmd_accel``
stamped k * period, in substeps of SET_ATTITUDE_TARGET + SYSTEM_TIME. It publishes the
aircraft's state at the step's end as ``vehicle_state`` step k + 1
(:class:`mavlink_bridge.bridge.LockstepStepper`; no steady-rate setpoints, no setpoint
timeout). Before the first step, once the vehicle is armed in GUIDED, it publishes the start
state twice a second, which tells the agent it may join the swarm's clock.

AttitudeSetpoint.bank_angle is the MAVLink roll, positive right wing down as the message
says; in this x-east / y-north frame that is ``-phi`` of eq. 2 (see mavlink_bridge.frames).

Equation numbers are those of "Affine Formation Maneuver Control for Multi-Agent Based on
Optimal Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from formation_core.flight import default_airframe
from formation_ros.convert import STAMP_MAX_AGE, STAMP_MAX_AHEAD, agent_state_to_msg, to_time
from formation_ros.params import declare_all, reject_changes
from formation_ros.run import spin_node
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from rclpy.node import Node

from formation_msgs.msg import AccelCommand, AgentState, AttitudeSetpoint, VirtualLeaderState
from formation_ros import auth, names, qos
from mavlink_bridge.bridge import (
    LockstepStepper,
    MismatchCorrector,
    SetpointResult,
    SetpointSolver,
    Startup,
    StateEstimator,
    VehicleSample,
    guided_and_armed,
)
from mavlink_bridge.clock_start import ClockStart
from mavlink_bridge.energy import EnergySplit
from mavlink_bridge.link import MavlinkLink, load_signing_key
from mavlink_bridge.parameters import BridgeParameters, LimitParameters

#: Telemetry older than this makes the vehicle state DEGRADED and stops the setpoints [s].
TELEMETRY_TIMEOUT = 0.5
#: Lockstep: before the first step, the vehicle's state (armed in GUIDED: ready) is published this often [s].
READY_PERIOD = 0.5
#: Longest wait of the MAVLink thread for a datagram [s]. Telemetry and COMMAND_ACKs end the wait
#: as they arrive and a lockstep command through :meth:`MavlinkLink.wake`, so this only paces the
#: timed work: the 1 Hz heartbeat, the start-up's 2 s ACK timeouts, the lockstep re-send after
#: 0.2 s and the 0.5 s ready state. (It was 10 ms: 100 idle wake-ups a second per bridge, seven
#: threads contending for one interpreter's lock in a bridge host.)
IO_WAIT = 0.05


@dataclass
class RateGate:
    """At most ``rate`` events a second on average, each at the first chance at or after its
    due time (``rate`` 0: every chance). Real time: the bridge publishes ``vehicle_state`` on
    the first telemetry sample after each due time, so the sample published is always the one
    just received. Every agent with separation on the measured aircraft (deviation D21)
    subscribes to every neighbour's stream, so at the vehicle's 50 Hz telemetry seven
    aircraft cost each agent 350 receptions (deserialise, verify, a callback) a second; at
    the agents' 10 Hz control rate, 70. A late chance (a starved thread) restarts the schedule
    from then, so no burst follows."""

    rate: float
    _due: float = -math.inf

    def due(self, now: float) -> bool:
        if self.rate <= 0.0:
            return True
        if now < self._due:
            return False
        period = 1.0 / self.rate
        self._due = self._due + period if now - self._due < period else now + period
        return True


class BridgeNode(Node):
    """cmd_accel -> SET_ATTITUDE_TARGET; telemetry -> vehicle_state."""

    def __init__(self, clock_subscription: bool = True, **node_args: Any) -> None:
        """``clock_subscription`` False: the caller hands this bridge the clock's start (the
        bridge host's one :class:`mavlink_bridge.clock_start.ClockStart` for all its bridges)."""
        super().__init__(names.BRIDGE_NODE, **node_args)
        p = self.params = declare_all(self, BridgeParameters)
        self.agent_id = p.agent_id
        self.sysid = p.sysid or self.agent_id
        if self.sysid > 255:
            raise ValueError(f"parameter sysid: agent_id {self.agent_id} > 255; set sysid explicitly")
        self.connection = p.connection or f"udpout:127.0.0.1:{14550 + self.agent_id}"
        self.rate = p.rate
        self.state_gate = RateGate(p.state_rate)
        self.throttle_map = None
        if p.airframe:
            from mavlink_bridge.airframe_id import load_bridge_airframe

            self.airframe, self.throttle_map = load_bridge_airframe(p.airframe)
        else:
            self.airframe = default_airframe()
        self.limits = declare_all(self, LimitParameters, context=self.airframe).limits()
        key_path = p.signing_key
        self.setpoint_timeout, self.ack_timeout = p.setpoint_timeout, p.ack_timeout
        self.vertical, self.accel_source = p.vertical, p.acceleration_source
        self.arm_on_mission, self.setpoints_on_mission = p.arm_on_mission, p.setpoints_on_mission
        self._mission = not self.arm_on_mission
        self._flying = False  # a cmd_accel stamped > 0 arrived: the swarm's clock runs
        self.lockstep_period = p.lockstep_period
        self.stepper: LockstepStepper | None = None
        if self.lockstep_period > 0.0:
            period_ms = round(self.lockstep_period * 1000.0)
            if abs(period_ms - self.lockstep_period * 1000.0) > 1e-6:
                raise ValueError(f"parameter lockstep_period: {self.lockstep_period} s is not a whole number of ms")
            try:
                self.stepper = LockstepStepper(period_ms, max(1, round(self.lockstep_period * self.rate)))
            except ValueError as exc:
                raise ValueError(f"parameters lockstep_period and rate: {exc}") from None
        self._republish = False  # lockstep: the agent asked again for a step flown already
        self._finished: tuple[int, VehicleSample] | None = None  # lockstep: the last step flown, its end state
        self._ready_sent = -math.inf  # lockstep: when the ready state (before the first step) was last published
        self.mismatch_ki, self.mismatch_ki_along = p.mismatch_ki, p.mismatch_ki_along
        self.mismatch_ki_vertical = p.mismatch_ki_vertical
        self.mismatch_limit, self.estimate_wind = p.mismatch_limit, p.estimate_wind
        self.energy_split = p.energy_split
        self.role = AgentState.ROLE_LEADER if p.role == "leader" else AgentState.ROLE_FOLLOWER
        reject_changes(self)

        key = load_signing_key(key_path) if key_path else None
        self.link = MavlinkLink(
            self.connection,
            sysid=self.sysid,
            vehicle_sysid=self.sysid,
            key=key,
            link_id=self.agent_id & 0xFF,
            log=self._mav_log,
        )
        self.startup = Startup(self.link, ack_timeout=self.ack_timeout, log=self._mav_log)
        self.estimator = StateEstimator()
        self._lock = threading.Lock()
        self._sample: VehicleSample | None = None
        self._cmd: tuple[np.ndarray, float] | None = None
        self.solver = SetpointSolver(
            self.airframe,
            self.limits,
            self.vertical,
            MismatchCorrector(
                ki=self.mismatch_ki,
                limit=self.mismatch_limit,
                estimate_wind=self.estimate_wind,
                ki_along=None if self.mismatch_ki_along < 0.0 else self.mismatch_ki_along,
                ki_vertical=None if self.mismatch_ki_vertical < 0.0 else self.mismatch_ki_vertical,
            ),
            log=lambda text: self.get_logger().warning(text, throttle_duration_sec=5.0),
            throttle_map=self.throttle_map,
            energy=EnergySplit() if self.energy_split else None,
        )
        self._last_obs_ms: int | None = None
        self.sent = 0

        self.pub_setpoint = self.create_publisher(AttitudeSetpoint, names.attitude_setpoint(self.agent_id), qos.STREAM)
        self.pub_state = auth.publisher(self, AgentState, names.vehicle_state(self.agent_id), qos.STREAM)
        # the agent's signed command: a forged or unsigned one never reaches the aircraft
        auth.subscription(self, AccelCommand, names.agent_command(self.agent_id), self.on_command, qos.STREAM_FRESHEST)
        self._sp_msg = AttitudeSetpoint()
        self._state_msg = AgentState()
        self.create_timer(1.0 / self.rate, self.tick)
        # Real time: the aircraft leave their start points when the swarm's clock starts (the
        # virtual leader's first sample), all of them together, not each when its agent's first
        # command has made it through a loaded machine (measured: 0-130 ms apart, 0-6 m along
        # track at a c172x's 45 m/s, which its along-track authority takes ~15 s to work off).
        # A bridge host hears the clock once for all its bridges (mavlink_bridge.clock_start).
        self.clock_start: ClockStart | None = None
        if self.hears_clock_start and clock_subscription:
            self.clock_start = ClockStart(self, [self.on_clock_start])
        timing = (
            f"lockstep {self.lockstep_period:g} s in {self.lockstep_period * 1000 / self.stepper.sub_ms:g} substeps"
            if self.stepper is not None
            else f"{self.rate:g} Hz"
        )
        self.get_logger().info(
            f"uav{self.agent_id}: MAVLink {self.connection} as system {self.sysid} component "
            f"{mavlink.MAV_COMP_ID_ONBOARD_COMPUTER}, {timing}, signing {'on' if key else 'off'}, "
            f"airframe {self.airframe.name}, vertical {self.vertical}"
        )
        self._running = True
        self._thread = threading.Thread(target=self._io_loop, name=f"mavlink-uav{self.agent_id}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ MAVLink thread
    def _mav_log(self, text: str) -> None:
        self.get_logger().info(text)

    def _io_loop(self) -> None:
        while self._running:
            try:
                for msg in self.link.poll(IO_WAIT):
                    sample = self.estimator.update(msg, time.monotonic())
                    if sample is not None:
                        self._observe(sample)
                        with self._lock:
                            self._sample = sample
                        if self.stepper is None and self.state_gate.due(time.monotonic()):
                            self.publish_vehicle_state(sample)
                if self._mission:
                    self.startup.tick(time.monotonic())
                if self.stepper is not None:
                    self.lockstep_service(time.monotonic())
            except Exception as exc:  # never let the I/O thread die
                self.get_logger().error(f"MAVLink I/O: {type(exc).__name__}: {exc}", throttle_duration_sec=5.0)
                time.sleep(0.05)

    def _observe(self, sample: VehicleSample) -> None:
        """The mismatch corrector sees each telemetry sample (MAVLink thread, before any setpoint at it)."""
        last, self._last_obs_ms = self._last_obs_ms, sample.time_boot_ms
        hud, att = self.link.get("VFR_HUD"), self.link.get("ATTITUDE")
        dt = 0.0 if last is None else (sample.time_boot_ms - last) / 1000.0
        airspeed = float(hud.airspeed) if hud is not None else None
        rpy = (float(att.roll), float(att.pitch), float(att.yaw)) if att is not None else None
        with self._lock:
            self.solver.corrector.observe(sample, airspeed, rpy, dt)

    def _armed_in_guided(self) -> bool:
        return self.startup.active and all(guided_and_armed(self.link.get("HEARTBEAT")))

    def lockstep_service(self, now: float) -> None:
        """Lockstep (MAVLink thread): the next substep of the step being flown (:class:`LockstepStepper`).

        Steps wait until the vehicle is armed in GUIDED. A finished step's end state goes to ROS
        as ``vehicle_state`` step k + 1, stamped with the simulation time; before the first step,
        the vehicle's state at its start (status OK once armed in GUIDED) tells the agent it may join."""
        assert self.stepper is not None
        with self._lock:
            sample = self._sample
            republish, self._republish = self._republish, False
            if not self._armed_in_guided():
                return
            job = self.stepper.job
            target, finished = self.stepper.advance(None if sample is None else sample.time_boot_ms, now)
        if job is None and self._finished is None and sample is not None:
            # Armed in GUIDED, no step flown yet: say so (the agent joins the swarm's clock only
            # then, so no step waits on a vehicle still arming), twice a second.
            if now - self._ready_sent >= READY_PERIOD:
                self._ready_sent = now
                self.publish_vehicle_state(sample, step=sample.time_boot_ms // self.stepper.period_ms)
            return
        if finished is not None and sample is not None:
            self._finished = (finished, sample)
        if (finished is not None or republish) and self._finished is not None:
            self.publish_vehicle_state(self._finished[1], step=self._finished[0])
        if target is None or sample is None or job is None:
            return
        result = self._setpoint_at(sample, job[1])
        if result is not None:  # else the vehicle flies its last setpoint (or its failsafe) through the substep
            if self.link.send_attitude_target(result.command.q, result.command.thrust, sample.time_boot_ms):
                self.sent += 1
            self._publish_setpoint(result, sample.time_boot_ms / 1000.0)
        self.link.send_system_time(target)

    # ------------------------------------------------------------------ ROS side
    def on_command(self, msg: AccelCommand) -> None:
        a = msg.acceleration
        u = np.array((a.x, a.y, a.z), dtype=float)
        if not np.all(np.isfinite(u)) or float(np.max(np.abs(u))) > 1e3:
            self.get_logger().warning(
                f"dropped cmd_accel {u.tolist()}: not finite or absurd", throttle_duration_sec=5.0
            )
            return
        if self.stepper is not None:
            self.on_lockstep_command(u, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            return
        with self._lock:
            self._cmd = (u, time.monotonic())
            if msg.header.stamp.sec > 0 or msg.header.stamp.nanosec > 0:
                self._flying = True
                self._mission = True  # the swarm's clock runs: arm and fly
        # A new command goes out at once (not at the next tick: up to 1 / rate less latency).
        self.send_setpoint(time.monotonic())

    @property
    def hears_clock_start(self) -> bool:
        """Whether this bridge releases its aircraft on the clock's first sample (real time,
        ``setpoints_on_mission``; lockstep bridges step on their agent's commands)."""
        return self.stepper is None and self.setpoints_on_mission

    def on_clock_start(self, msg: VirtualLeaderState) -> Callable[[], None] | None:
        """Real time: the first virtual-leader sample heard (the swarm's clock runs): fly now, on a
        zero-acceleration setpoint until the agent's first command arrives (eq. 4 at u = 0: the
        trimmed straight flight the vehicle holds at its start), so every aircraft leaves its
        start point at t = 0 as the ideal plant's do. Called once, by this bridge's
        :class:`mavlink_bridge.clock_start.ClockStart` or its host's.

        Only the release itself is done here (eq. 4 and SET_ATTITUDE_TARGET); the rest (the
        AttitudeSetpoint publication, the log line) is returned, for the caller to run once
        every aircraft of the process is released (None: released already)."""
        now = time.monotonic()
        with self._lock:
            if self._flying:
                return None
            self._flying = self._mission = True
            if self._cmd is None:
                self._cmd = (np.zeros(3), now)
        result = self._send_attitude(now)

        def report() -> None:
            if result is not None:
                self._publish_setpoint(result, self.get_clock().now().nanoseconds * 1e-9)
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self.get_logger().info(f"uav{self.agent_id}: the swarm's clock runs (virtual-leader t = {t:.2f} s): flying")

        return report

    def on_lockstep_command(self, u: np.ndarray, stamp: float) -> None:
        """Lockstep: the agent's command for the step its stamp names, handed to the MAVLink thread."""
        assert self.stepper is not None
        try:
            k = self.stepper.step_of(stamp)
        except ValueError as exc:
            self.get_logger().warning(f"dropped cmd_accel: {exc}", throttle_duration_sec=5.0)
            return
        with self._lock:
            sample = self._sample
            verdict = self.stepper.request(k, u, None if sample is None else sample.time_boot_ms)
            if verdict == "flown":
                self._republish = True
        if verdict == "ahead":
            self.get_logger().warning(
                f"dropped cmd_accel for step {k}: the vehicle is at {sample.time_boot_ms} ms, before that step",
                throttle_duration_sec=5.0,
            )
        self.link.wake()

    def _status(self, sample: VehicleSample | None, now: float) -> int:
        hb = self.link.get("HEARTBEAT")
        if hb is not None and hb.system_status == mavlink.MAV_STATE_EMERGENCY:
            return AgentState.STATUS_CRASHED
        if self.stepper is not None:  # lockstep: telemetry comes when the swarm steps; the link must live
            fresh = sample is not None and self.link.connected()
        else:
            fresh = sample is not None and now - sample.received <= TELEMETRY_TIMEOUT
        ok = fresh and all(guided_and_armed(hb)) and hb.system_status != mavlink.MAV_STATE_CRITICAL
        return AgentState.STATUS_OK if ok else AgentState.STATUS_DEGRADED

    def tick(self) -> None:
        """The steady-rate work: the setpoint re-linearised at the latest telemetry, to MAVLink
        (real time; in lockstep the steps pace the setpoints)."""
        if self.stepper is None:
            self.send_setpoint(time.monotonic())

    def publish_vehicle_state(self, sample: VehicleSample, step: int | None = None) -> None:
        """The aircraft's measured state to ROS as soon as its telemetry arrives (MAVLink I/O
        thread, the only one that touches ``_state_msg`` and ``pub_state``): an agent
        dead-reckons it from its arrival, so every ms it waited here would be a ms of position
        error in the agent's command. Lockstep: ``step`` k + 1 of a flown step, stamped with
        the simulation time of the sample."""
        if not self.context.ok():
            return
        now = time.monotonic()
        with self._lock:
            cmd = self._cmd
        a = sample.a if self.accel_source == "telemetry" or cmd is None else cmd[0]
        agent_state_to_msg(
            self._state_msg,
            agent_id=self.agent_id,
            role=self.role,
            status=self._status(sample, now),
            step=sample.seq if step is None else step,
            t=self._measured_at(sample) if step is None else sample.time_boot_ms / 1000.0,
            p=sample.p,
            v=sample.v,
            a=a,
            apf_force=0.0,
        )
        self.pub_state.publish(self._state_msg)

    def _measured_at(self, sample: VehicleSample) -> float:
        """Real time: the ROS (system) time ``sample`` was measured at, the header's stamp by ROS
        convention: its time_boot_ms on the vehicle's clock as its SYSTEM_TIME maps it
        (StateEstimator.unix_time), so that receivers dead-reckon from the measurement, not from
        its arrival (on the loaded two-core machine telemetry reached the agents 30-140 ms after
        it was sent: 1.5-6 m at 45 m/s). Now, when the vehicle sent no SYSTEM_TIME or its clock
        disagrees with this computer's by more than :data:`STAMP_MAX_AGE` (said at most every 10 s)."""
        now = self.get_clock().now().nanoseconds * 1e-9
        at = self.estimator.unix_time(sample.time_boot_ms)
        if at is None:
            return now
        age = now - at
        if -STAMP_MAX_AHEAD <= age <= STAMP_MAX_AGE:  # (ahead: the model integrates up to a step ahead)
            return at
        self.get_logger().warning(
            f"vehicle clock: telemetry dated {age:+.3f} s from this computer's clock by the vehicle's SYSTEM_TIME "
            f"(accepted {-STAMP_MAX_AHEAD:g}..{STAMP_MAX_AGE:g} s): vehicle_state stamped on arrival",
            throttle_duration_sec=10.0,
        )
        return now

    def send_setpoint(self, now: float) -> None:
        """Eq. 4 at the latest telemetry for the latest command -> SET_ATTITUDE_TARGET and AttitudeSetpoint."""
        result = self._send_attitude(now)
        if result is not None:
            self._publish_setpoint(result, self.get_clock().now().nanoseconds * 1e-9)

    def _send_attitude(self, now: float) -> SetpointResult | None:
        """Eq. 4 at the latest telemetry for the latest command -> SET_ATTITUDE_TARGET; the
        setpoint (None: none sent: no fresh command or telemetry, or eq. 4 gave none)."""
        with self._lock:
            sample, cmd = self._sample, self._cmd
        if sample is None or cmd is None or (self.setpoints_on_mission and not self._flying):
            return None
        if now - cmd[1] > self.setpoint_timeout or now - sample.received > TELEMETRY_TIMEOUT:
            return None  # no fresh command or telemetry: let the vehicle's failsafe hold
        result = self._setpoint_at(sample, cmd[0])
        if result is None:
            return None
        if self.link.send_attitude_target(result.command.q, result.command.thrust):
            self.sent += 1
        return result

    def _setpoint_at(self, sample: VehicleSample, u_cmd: np.ndarray) -> SetpointResult | None:
        """Eq. 4 for the commanded acceleration at one telemetry sample (None: no setpoint, logged)."""
        return self.solver.solve(sample, u_cmd)

    def _publish_setpoint(self, r: SetpointResult, stamp: float) -> None:
        m = self._sp_msg
        m.header.stamp = to_time(stamp)
        m.header.frame_id = "map"
        m.agent_id = self.agent_id
        m.bank_angle = float(r.command.roll)
        m.load_factor = float(r.controls.n)
        m.pitch = float(r.command.pitch)
        m.thrust = float(r.controls.thrust)
        m.thrust_normalized = float(r.command.thrust)
        m.heading = float(r.chi)
        m.flight_path_angle = float(r.gamma)
        m.airspeed = float(r.V)
        m.commanded_acceleration.x, m.commanded_acceleration.y, m.commanded_acceleration.z = (float(c) for c in r.u)
        m.saturated = bool(r.saturated)
        self.pub_setpoint.publish(m)

    def destroy_node(self) -> None:
        self._running = False
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        summary = f"MAVLink link: sent {self.sent} setpoints; {self.link.stats.summary()}"
        if self.context.ok():
            self.get_logger().info(summary)
        else:  # after a signal the context is gone: rosout cannot take it any more
            print(f"[{names.BRIDGE_NODE} uav{self.agent_id}] {summary}", file=sys.stderr, flush=True)
        self.link.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return spin_node(BridgeNode, "bridge", args)


if __name__ == "__main__":
    sys.exit(main())
