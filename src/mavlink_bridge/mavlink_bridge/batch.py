"""The lockstep MAVLink chain in one process: agents, bridges, MAVLink frames and vehicles, no ROS, no sockets.

``formation simulate SCENARIO --plant jsbsim --aircraft c172x`` (and ``--plant point-mass``) flies
this. Every piece is the code the distributed run uses, called in the order the lockstep
protocol calls it (docs/architecture.md, "Time"; docs/mavlink.md, "Lockstep"):

1. the virtual leader (eq. 12, :class:`formation_core.virtual_leader.VirtualLeader`) and the
   planner's affine sample (eq. 22) at step k;
2. each agent (:class:`formation_core.agent.LocalAgent`, as ``agent_node`` runs it with
   ``plant: external``) plans step k from the measured states k and commands
   ``(v_{k+1} - v_k) / dt`` (deviation D18 of docs/algorithm.md);
3. each bridge flies the step in substeps (:class:`mavlink_bridge.bridge.LockstepStepper`): at
   each substep's telemetry the :class:`~mavlink_bridge.bridge.SetpointSolver` solves eq. 4 (with
   the mismatch correction), the SET_ATTITUDE_TARGET and SYSTEM_TIME frames are encoded and
   decoded by pymavlink exactly as on the wire (float32 fields, millimetre altitudes), and the
   vehicle (:class:`mavlink_bridge.vehicle.VehicleServer` with its flight model: the point-mass
   model or JSBSim with its autopilot) integrates up to the SYSTEM_TIME and answers with its
   telemetry, decoded by the bridge's :class:`~mavlink_bridge.bridge.StateEstimator`;
4. the telemetry at ``(k + 1) dt`` is each agent's measured state k + 1.

So a lockstep ``formation launch --plant mavlink`` run and this batch run compute the same
numbers in the same order: ``tests/mavlink/test_jsbsim_swarm.py`` checks the tracks agree.

Agents do not emulate crashes (an aircraft reports its own: JSBSim's ground contact, stall or
upset); the record's collision count is geometric, as the launcher's report.

Equations are those of "Affine Formation Maneuver Control for Multi-Agent Based on Optimal
Flight System" (Appl. Sci. 2024, 14(6), 2292, DOI 10.3390/app14062292).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from formation_core.agent import LocalAgent, NeighbourSample
from formation_core.flight import Airframe
from formation_core.measured_separation import MeasuredSeparation
from formation_core.obstacles import ObstacleField
from formation_core.result import FlightRecord
from formation_core.simulator import affine_targets, flight_record, make_plan
from formation_core.tracking import PlanTracking
from formation_core.virtual_leader import VirtualLeader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge import vehicle as vehicle_mod
from mavlink_bridge.airframe_id import load_bridge_airframe
from mavlink_bridge.bridge import (
    Limits,
    LockstepStepper,
    MismatchCorrector,
    SetpointSolver,
    StateEstimator,
    VehicleSample,
)
from mavlink_bridge.energy import EnergySplit
from mavlink_bridge.link import ATTITUDE_THRUST_MASK, MavCodec
from mavlink_bridge.vehicle_model import GUIDED

#: The altitude the planar scenarios are flown at [m AMSL] (formation launch --plant mavlink).
FLIGHT_ALTITUDE = 300.0


@dataclass(frozen=True)
class PlantSpec:
    """What flies the agents' commands, as ``formation launch --plant mavlink`` configures it.

    Attributes:
        fdm: "point-mass" (eqs. 1-2 with ``airframe``) or "jsbsim" (``aircraft`` with its autopilot).
        airframe: the bridge's airframe YAML (eq. 4's model; the point-mass vehicle's too).
        aircraft: JSBSim aircraft; ``autopilot``: its gains YAML (None: the shipped default).
        physics_rate: the vehicle's integration rate [Hz]; ``substep_rate``: the bridge's [Hz].
        mismatch_ki, mismatch_limit, estimate_wind: the bridge's mismatch correction.
        track_kp, track_kv, track_limit: plan tracking (deviation D20,
            :class:`formation_core.tracking.PlanTracking`): the agents fly their plans as on the
            ideal plant and command the aircraft the plan's acceleration plus a bounded PD pull
            onto it; 0, 0: off (the agents re-plan from the measured state). ``track_clip_along``:
            the command's along-track part clipped to the scenario's ``limits.u_along`` too.
        track_sep_distance, track_sep_lag: with plan tracking, the separation between the
            aircraft on their measured states (deviation D21,
            :class:`formation_core.measured_separation.MeasuredSeparation`): the distance it
            starts to act at [m] (0: off) and the aircraft lag it allows for [s]; it stops pairs
            at two agent radii and is bounded by the scenario's u_max.
        environment: scenario file whose ``environment`` section sets wind and turbulence (None: still air).
        environment_from_scenario: batch only (:func:`simulate_plant`): the vehicles fly the
            ``environment`` and ``sensors`` of the scenario being flown (a sweep's seeded
            variant, ``formation simulate --seed K``) instead of the ``environment`` file's.
        seed: the vehicles' random seed base (vehicle i gets ``seed + i``).
        energy_split: the bridges fly the altitude hold of planar scenarios by pitch on a
            demanded path angle, the climb paid by thrust (:class:`mavlink_bridge.energy.EnergySplit`,
            deviation D25), instead of eq. 4 at the measured path angle.
    """

    fdm: str = "point-mass"
    airframe: str = ""
    aircraft: str = "c172x"
    autopilot: str | None = None
    physics_rate: float = 100.0
    substep_rate: float = 50.0
    mismatch_ki: float = 0.0
    mismatch_ki_along: float = -1.0
    mismatch_ki_vertical: float = -1.0
    mismatch_limit: float = 3.0
    estimate_wind: bool = False
    environment: str | None = None
    environment_from_scenario: bool = False
    seed: int = 1
    altitude: float = FLIGHT_ALTITUDE
    track_kp: float = 0.0
    track_kv: float = 0.0
    track_limit: float = 3.0
    track_clip_along: bool = False
    track_sep_distance: float = 0.0
    track_sep_lag: float = 0.0
    energy_split: bool = False

    @property
    def tracking(self) -> PlanTracking:
        """The agents' plan tracking (D20) of this plant."""
        return PlanTracking(self.track_kp, self.track_kv, self.track_limit)

    def separation(
        self, agent_radius: float, u_max: float, u_along: tuple[float, float] | None = None
    ) -> MeasuredSeparation:
        """The aircraft-on-aircraft separation (D21) of this plant for a scenario's agent radius,
        eq. 18's ``u_max`` and D19's along-track envelope ``u_along`` (its push turned sideways
        beyond it; off unless plan tracking is on and ``track_sep_distance`` > 0)."""
        on = self.tracking.active and self.track_sep_distance > 0.0
        distance = self.track_sep_distance if on else 0.0
        return MeasuredSeparation(distance, 2.0 * agent_radius, self.track_sep_lag, u_max, u_along)

    def agent_parameters(self) -> dict[str, object]:
        """The agent nodes' parameters for this plant: plan tracking when it is on, else none."""
        if not self.tracking.active:
            return {}
        return {
            "track_kp": self.track_kp,
            "track_kv": self.track_kv,
            "track_limit": self.track_limit,
            "track_clip_along": self.track_clip_along,
            **(
                {"track_sep_distance": self.track_sep_distance, "track_sep_lag": self.track_sep_lag}
                if self.track_sep_distance > 0.0
                else {}
            ),
        }

    @staticmethod
    def vertical(dim: int) -> str:
        """The bridges' ``vertical`` mode for a scenario of dimension ``dim``: "hold" (the start
        altitude) for the planar ones, "command" (fly u_h, the climb of eq. 4) for 3-D ones."""
        return "command" if dim == 3 else "hold"

    def vehicle_options(self, i: int, p0: Sequence[float], v0: Sequence[float], lockstep: bool = True) -> list[str]:
        """``formation vehicle`` options of aircraft ``i`` (1-based), as the launcher passes them
        (lockstep; real time: frozen until the first setpoint, telemetry at 20 Hz). A planar
        scenario's aircraft start at :attr:`altitude`, a 3-D one's at its own z (the scenario's
        z is the altitude); all start level (the vehicle's ``--initial`` has no climb angle)."""
        x, y = (float(c) for c in p0[:2])
        h = float(p0[2]) if len(p0) == 3 else self.altitude
        vx, vy = (float(c) for c in v0[:2])
        speed, chi = math.hypot(vx, vy), math.atan2(vy, vx)
        options = ["--sysid", str(i), f"--initial={x},{y},{h},{speed},{chi}", "--fdm", self.fdm]
        if lockstep:
            options += ["--lockstep", "--physics-rate", str(self.physics_rate)]
        else:
            rate = self.physics_rate if self.fdm == "jsbsim" else 50.0
            options += ["--freeze-until-setpoint", "--rate", "20", "--physics-rate", str(rate)]
        if self.fdm == "jsbsim":
            options += ["--aircraft", self.aircraft, "--seed", str(self.seed + i)]
            if self.autopilot:
                options += ["--autopilot", self.autopilot]
            if self.environment:
                options += ["--environment", self.environment]
        elif self.airframe:
            options += ["--airframe", self.airframe]
        return options

    def bridge_parameters(self, dim: int = 2) -> dict[str, object]:
        """The bridge node's parameters (``-p name:=value``) for this plant and a scenario of
        dimension ``dim`` (:meth:`vertical`), lockstep excluded."""
        return {
            "airframe": self.airframe,
            "vertical": self.vertical(dim),
            "mismatch_ki": self.mismatch_ki,
            "mismatch_ki_along": self.mismatch_ki_along,
            "mismatch_ki_vertical": self.mismatch_ki_vertical,
            "mismatch_limit": self.mismatch_limit,
            "estimate_wind": self.estimate_wind,
            "energy_split": self.energy_split,
        }


@dataclass
class PlantReport:
    """How well the aircraft realised what they were told, over a whole flight.

    ``accel_error``: |commanded - realised| acceleration per agent step, the realised one being
    ``(v_{k+1} - v_k) / dt`` of the measured states [m/s^2]; ``attitude_error``: the angle between
    each substep's roll/pitch setpoint and the attitude the next telemetry reports [rad]; crashes
    as the vehicles reported them."""

    accel_error: list[float] = field(default_factory=list)
    attitude_error: list[float] = field(default_factory=list)
    crashes: list[str] = field(default_factory=list)

    def metrics(self) -> dict[str, float]:
        """``accel_realisation_rms_mps2``, ``..._p99_mps2``, ``attitude_error_rms_deg``, ``..._p99_deg``."""
        acc = np.asarray(self.accel_error) if self.accel_error else np.zeros(1)
        att = np.degrees(np.asarray(self.attitude_error)) if self.attitude_error else np.zeros(1)
        return {
            "accel_realisation_rms_mps2": float(np.sqrt(np.mean(acc**2))),
            "accel_realisation_p99_mps2": float(np.percentile(acc, 99)),
            "attitude_error_rms_deg": float(np.sqrt(np.mean(att**2))),
            "attitude_error_p99_deg": float(np.percentile(att, 99)),
            "aircraft_crashes": len(self.crashes),
        }


class _CapturedVehicle(vehicle_mod.VehicleServer):
    """A :class:`~mavlink_bridge.vehicle.VehicleServer` whose datagrams go to a list, not a socket."""

    def __init__(self, args: argparse.Namespace, conditions=None) -> None:
        super().__init__(args, out=_Discard(), conditions=conditions)
        self.sock.close()
        self.outbox: list[bytes] = []

    def send(self, msg, to=None) -> None:
        self.outbox.append(self.codec.encode(msg))


class _Discard:
    def write(self, _text: str) -> int:
        return 0

    def flush(self) -> None:
        pass


PEER = ("batch", 0)


class _Aircraft:
    """One bridge + vehicle pair of the chain (step 3 of the module docstring)."""

    def __init__(
        self,
        i: int,
        spec: PlantSpec,
        p0,
        v0,
        airframe: Airframe,
        throttle_map,
        substeps: int,
        period_ms: int,
        conditions=None,
    ) -> None:
        parser = vehicle_mod.build_parser()
        args = parser.parse_args([*spec.vehicle_options(i, p0, v0), "--listen", "udp:127.0.0.1:0"])
        self.vehicle = _CapturedVehicle(args, conditions)
        self.vehicle.model.set_mode(GUIDED)  # the bridge's start-up: GUIDED, then armed (COMMAND_ACK'd)
        self.vehicle.model.set_armed(True)
        self.vehicle.model._take_events()
        self.codec = MavCodec(i, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, key=None, link_id=i & 0xFF)
        self.sysid = i
        self.estimator = StateEstimator()
        self.stepper = LockstepStepper(period_ms, substeps)
        corrector = MismatchCorrector(
            spec.mismatch_ki,
            spec.mismatch_limit,
            estimate_wind=spec.estimate_wind,
            ki_along=None if spec.mismatch_ki_along < 0.0 else spec.mismatch_ki_along,
            ki_vertical=None if spec.mismatch_ki_vertical < 0.0 else spec.mismatch_ki_vertical,
        )
        self.solver = SetpointSolver(
            airframe,
            Limits.from_airframe(airframe),
            spec.vertical(len(p0)),
            corrector,
            throttle_map=throttle_map,
            energy=EnergySplit() if spec.energy_split else None,
        )
        self.latest: dict[str, object] = {}
        self.sample: VehicleSample | None = None
        self._last_ms: int | None = None
        self.pending_attitude: tuple[float, float] | None = None
        self.vehicle.handle(self.codec.mav.heartbeat_encode(18, 8, 0, 0, 0), PEER, 0.0)  # the first contact
        self._deliver(0.0)

    def _to_vehicle(self, msg, now: float) -> None:
        for decoded in self.vehicle.codec.decode_datagram(self.codec.encode(msg)):
            self.vehicle.handle(decoded, PEER, now)

    def _deliver(self, now: float) -> None:
        out, self.vehicle.outbox = self.vehicle.outbox, []
        for buf in out:
            for msg in self.codec.decode_datagram(buf):
                mtype = msg.get_type()
                self.latest[mtype] = msg
                sample = self.estimator.update(msg, now)
                if sample is not None:
                    self._observe(sample)

    def _observe(self, sample: VehicleSample) -> None:
        last, self._last_ms = self._last_ms, sample.time_boot_ms
        hud, att = self.latest.get("VFR_HUD"), self.latest.get("ATTITUDE")
        dt = 0.0 if last is None else (sample.time_boot_ms - last) / 1000.0
        rpy = (float(att.roll), float(att.pitch), float(att.yaw)) if att is not None else None
        self.solver.corrector.observe(sample, float(hud.airspeed) if hud is not None else None, rpy, dt)
        if self.pending_attitude is not None and rpy is not None and self.report is not None:
            roll_sp, pitch_sp = self.pending_attitude
            self.report.attitude_error.append(math.hypot(rpy[0] - roll_sp, rpy[1] - pitch_sp))
        self.pending_attitude = None
        self.sample = sample

    report: PlantReport | None = None

    def fly(self, k: int, u: np.ndarray) -> VehicleSample:
        """Fly step ``k`` with the commanded acceleration ``u`` (3-D); the telemetry sample at its end."""
        st = self.stepper
        verdict = st.request(k, u, None if self.sample is None else self.sample.time_boot_ms)
        if verdict != "queued":
            raise RuntimeError(f"lockstep batch: step {k} of aircraft {self.sysid} was {verdict}")
        while True:
            sample = self.sample
            target, finished = st.advance(None if sample is None else sample.time_boot_ms, 0.0)
            if finished is not None:
                assert sample is not None
                return sample
            if target is None:
                raise RuntimeError(f"lockstep batch: aircraft {self.sysid} has no telemetry to step from")
            assert sample is not None and st.job is not None
            result = self.solver.solve(sample, st.job[1])
            if result is not None:
                self._to_vehicle(
                    self.codec.mav.set_attitude_target_encode(
                        sample.time_boot_ms & 0xFFFFFFFF,
                        self.sysid,
                        1,
                        ATTITUDE_THRUST_MASK,
                        [float(c) for c in result.command.q],
                        0.0,
                        0.0,
                        0.0,
                        float(result.command.thrust),
                    ),
                    0.0,
                )
                self.pending_attitude = (float(result.command.roll), float(result.command.pitch))
            self._to_vehicle(self.codec.mav.system_time_encode(0, int(target) & 0xFFFFFFFF), 0.0)
            self._deliver(0.0)
            st.inflight = None  # answered at once: nothing to re-send

    @property
    def crashed(self) -> str | None:
        return self.vehicle.model.crashed


REPORT_KEYS: tuple[str, ...] = (
    "accel_realisation_rms_mps2",
    "accel_realisation_p99_mps2",
    "attitude_error_rms_deg",
    "attitude_error_p99_deg",
    "aircraft_crashes",
)
"""The keys of :meth:`PlantReport.metrics`, which :func:`simulate_plant` also puts in the record's ``meta``."""


@dataclass(frozen=True)
class BatchFlight:
    """:func:`simulate_plant` with a fixed :class:`PlantSpec` as a picklable ``(scenario, method) -> FlightRecord``.

    What ``formation sweep --plant jsbsim|point-mass`` injects into ``formation_core.sweep`` (a
    ``Plant``'s ``fly``): each worker process (local or Dask) unpickles it and flies its variant
    through the whole lockstep chain; the :class:`PlantReport` metrics travel in
    ``record.meta`` (:data:`REPORT_KEYS`).
    """

    spec: PlantSpec

    def __call__(self, scenario, method: str) -> FlightRecord:
        record, _ = simulate_plant(scenario, method, self.spec)
        return record


def simulate_plant(
    scenario,
    method: str = "proposed",
    plant: PlantSpec | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[FlightRecord, PlantReport]:
    """Fly ``scenario`` through the lockstep MAVLink chain of ``plant`` (see the module docstring).

    Returns the flight record (the aircraft's measured track, as the launcher's report sees
    it) and the :class:`PlantReport`.

    Raises:
        ValueError: a plant that cannot be built (unknown aircraft, a trim failure, bad gains),
            naming the option; formation_core errors for an infeasible scenario.
    """
    spec = plant or PlantSpec()
    if spec.airframe:
        airframe, throttle_map = load_bridge_airframe(spec.airframe)
    else:
        airframe, throttle_map = vehicle_mod.default_airframe(), None
    plan = make_plan(scenario, method)
    law, nominal = plan.law, plan.nominal
    n, d = nominal.shape
    dt, steps = float(scenario.dt), int(scenario.steps)
    period_ms = round(dt * 1000.0)
    substeps = max(1, round(dt * spec.substep_rate))
    field_ = ObstacleField(scenario.obstacles)
    vl = VirtualLeader(
        plan.maneuver,
        nominal,
        scenario.gains,
        start_centroid=scenario.p0[plan.leaders].mean(axis=0),
        adaptive=law.proposed and scenario.virtual_leader,
    )
    report = PlantReport()
    conditions = None
    if spec.environment_from_scenario:
        conditions = (getattr(scenario, "environment", None), getattr(scenario, "sensors", None))
    aircraft = []
    for i in range(n):
        ac = _Aircraft(
            i + 1, spec, scenario.p0[i], scenario.v0[i], airframe, throttle_map, substeps, period_ms, conditions
        )
        ac.report = report
        aircraft.append(ac)
    agents = []
    for i in range(n):
        agent = LocalAgent(i, nominal, scenario.p0[i], scenario.v0[i], scenario.agent_radius)
        agent.simulate_crashes = False  # state 0 is the scenario's, as an agent node publishes it
        agents.append(agent)

    k_total = steps + 1
    rec_t = np.arange(k_total) * dt
    rec_p = np.empty((k_total, n, d))
    rec_v = np.empty((k_total, n, d))
    rec_u = np.zeros((k_total, n, d))
    rec_ps = np.empty((k_total, n, d))
    rec_vs = np.empty((k_total, n, d))
    rec_crashed = np.zeros((k_total, n), dtype=bool)
    rec_vl_p = np.empty((k_total, d))
    rec_vl_v = np.empty((k_total, d))
    rec_scale = np.empty(k_total)
    tracking = spec.tracking
    separation = spec.separation(float(scenario.agent_radius), float(law.u_max), law.u_along)
    # The aircraft's measured states, from their first telemetry on (with plan tracking the
    # agents' own states are their plans; without, the scenario's start is state 0, as an agent
    # node publishes it).
    first = [ac.sample for ac in aircraft]
    if tracking.active and any(s is None for s in first):
        raise RuntimeError("lockstep batch: an aircraft sent no telemetry at the start")
    meas_p = [np.array(first[i].p[:d]) if tracking.active else np.array(scenario.p0[i], dtype=float) for i in range(n)]
    meas_v = [np.array(first[i].v[:d]) if tracking.active else np.array(scenario.v0[i], dtype=float) for i in range(n)]
    wall0 = time.perf_counter()
    for k in range(k_total):
        t = float(rec_t[k])
        alive = np.array([not a.crashed for a in agents])
        forces = np.array([a.apf_force for a in agents])
        vls = vl.tick(t, dt, forces[alive])
        affine = plan.maneuver.time_warped(vls.tau, vls.speed_scale)
        p_star, v_star, _ = affine_targets(nominal, affine)
        rec_p[k] = meas_p if tracking.active else [a.p for a in agents]
        rec_v[k] = meas_v if tracking.active else [a.v for a in agents]
        rec_ps[k], rec_vs[k] = p_star, v_star
        rec_crashed[k] = ~alive
        rec_vl_p[k], rec_vl_v[k], rec_scale[k] = vls.p, vls.v, vls.speed_scale
        if k == steps:
            break
        samples = [NeighbourSample(p=a.p.copy(), v=a.v.copy(), a=a.a.copy(), crashed=a.crashed) for a in agents]
        # D21: the aircraft's measured states at the step's start, as each agent hears its
        # neighbours' vehicle_state k (the loop below replaces meas_* by the states at k + 1)
        measured = list(zip(meas_p, meas_v, strict=True)) if separation.active else []
        for i, agent in enumerate(agents):
            if agent.crashed:
                continue
            others = {j: s for j, s in enumerate(samples) if j != i and alive[j]}
            p_k, v_k = agent.p.copy(), agent.v.copy()
            agent.step(law, others, affine, vls.p, vls.v, vls.a, field_, t, dt)
            u = (agent.v - v_k) / dt
            if tracking.active:
                u_sep = None
                if separation.active:
                    u_sep = separation.command(meas_p[i], meas_v[i], (measured[j] for j in others), field_, t)
                along = law.u_along if spec.track_clip_along else None
                u = tracking.command(u, p_k, v_k, meas_p[i], meas_v[i], along, u_sep, law.u_max)
            rec_u[k, i] = u
            end = aircraft[i].fly(k, np.concatenate((u, np.zeros(3 - d))))
            v_before = meas_v[i]
            meas_p[i], meas_v[i] = np.array(end.p[:d]), np.array(end.v[:d])
            if not tracking.active:
                agent.p, agent.v = meas_p[i], meas_v[i]
            report.accel_error.append(float(np.linalg.norm((meas_v[i] - v_before) / dt - u)))
            if aircraft[i].crashed is not None and not agent.crashed:
                report.crashes.append(f"uav{i + 1} at t = {t + dt:.1f} s: {aircraft[i].crashed}")
                agent.crash()
        if progress is not None:
            progress(1)
    rec_u[-1] = rec_u[-2] if k_total > 1 else rec_u[-1]
    wall = time.perf_counter() - wall0
    meta = {
        "scenario": scenario.name,
        "method": method,
        "agents": n,
        "wall_time_s": wall,
        "backend": f"mavlink-lockstep:{spec.fdm}" + (f":{spec.aircraft}" if spec.fdm == "jsbsim" else ""),
        **report.metrics(),
    }
    rec = (rec_p, rec_v, rec_u, rec_ps, rec_vs, rec_crashed, rec_vl_p, rec_vl_v, rec_scale)
    record = flight_record(scenario, plan.leaders, nominal, rec_t, rec, meta)
    return record, report
