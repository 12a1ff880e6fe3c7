"""``formation analyze``: the report of a recorded flight, from its bag alone.

    formation analyze BAG [--out DIR] [--no-figures] [--mode lockstep|realtime] [--until T]

Reads the bag with rosbags (a bag whose recorder was killed is read as far as it was written),
decodes each message with the generated rclpy class, feeds a
:class:`formation_ros.flight_log.FlightLog` exactly as ``formation launch``'s monitor does and
writes the same ``metrics.json``, ``trajectory.npz`` and figures through
:func:`formation_bringup.report.write_outputs`. The planner's latched ``/formation/nominal``
carries nominal, graph, stress, agent radius and tolerance: no scenario file is needed.

The time mode comes from ``--mode``, else the bag's metadata (``formation launch --record``
stores ``mode`` and ``processes``), else the presence of ``/clock`` (lockstep only), else the
message order. ``wall_time_s`` is the logged time between the first and last virtual-leader
sample, the span the launcher measures. The launcher's other metrics.json keys known before the
flight (``mode``, ``processes``, ``plant``) come from the bag's ``report.*`` custom data.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="metrics and figures of a flight recorded in a rosbag2 bag")
    p.add_argument("bag", help="bag directory (or its .mcap / .db3 file)")
    p.add_argument("--out", default=None, help="output directory (default runs/<bag name>-analysis)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument(
        "--mode", choices=("lockstep", "realtime"), default=None, help="time mode of the run (default: from the bag)"
    )
    p.add_argument(
        "--until",
        type=float,
        default=None,
        metavar="T",
        help="ignore samples after flight time T [s] (default: a real-time bag's recorded scenario duration)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _value(text: str):
    for cast in (int, float):
        with contextlib.suppress(ValueError):
            return cast(text)
    return text


def extra_from_bag(custom: dict[str, str], mode: str) -> dict:
    """The launcher's extra metrics keys, as far as the bag knows them.

    ``formation launch --record`` stores the keys it adds to metrics.json that are known before
    the flight (mode, processes, plant, ...) as ``report.<key>`` custom data.
    """
    extra: dict = {"mode": mode}
    extra.update({k[len("report.") :]: _value(v) for k, v in custom.items() if k.startswith("report.")})
    extra["mode"] = mode
    return extra


def run(args: argparse.Namespace) -> int:
    from formation_core.metrics import compute_metrics
    from formation_ros.keys import KeystoreError

    from formation_bringup.alarms import alarm_report
    from formation_bringup.bag_auth import BagVerifier, recorded_alarms, roster_from_custom
    from formation_bringup.bag_reader import BagError, flight_log_from_bag, open_bag
    from formation_bringup.faults import FaultWatch, coverage, truth_report
    from formation_bringup.report import write_outputs

    bag = Path(args.bag)
    try:
        opened = open_bag(bag, warn=lambda text: None)
        roster = roster_from_custom(dict(opened.custom))
        alarms, first_heard, first_raised = recorded_alarms(opened)
        verifier = BagVerifier(roster) if roster is not None else None
        log, info = flight_log_from_bag(
            bag,
            mode=args.mode,
            until=args.until,
            progress=not args.no_progress,
            accept=verifier.accept if verifier is not None else None,
        )
        # the truth report (formation_bringup.faults) from the swarm's messages; process deaths
        # are known to the launcher only
        last_step, dt = _scenario_span(opened.custom, log)
        truth, filled = truth_report(log, log.vl_agents, FaultWatch(), last_step, dt, _bag_maneuver(opened, log), None)
        record = log.record()
        truth.update(coverage(log.steps(), last_step, dt, compute_metrics(record)["track_accuracy_pct"], filled))
    except (BagError, KeystoreError, ValueError) as exc:
        print(f"formation analyze: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"formation analyze: {bag}: {info.message_count} messages, mode {info.mode} ({info.mode_source})"
        + (f", {info.bad_messages} malformed messages ignored" if info.bad_messages else "")
        + (", incomplete bag (recorder killed?)" if info.salvaged else ""),
        file=sys.stderr,
    )
    name = bag.name if bag.is_dir() else bag.stem
    out_dir = Path(args.out or f"runs/{name}-analysis")
    extra = extra_from_bag(info.custom, info.mode)
    # signed samples verified with the bag's roster; the swarm's alarms as the launcher reports them
    own = verifier.sink.counts if verifier is not None else {}
    authentication = "ed25519" if verifier is not None else "insecure"
    extra.update(alarm_report(authentication, alarms, first_heard, own, first_raised))
    for a in extra["alarms"]:
        print(
            f"formation analyze: alarm: {a['receiver']} refused {a['count']} {a['reason']} message(s) on "
            f"{a['topic']} from {a['sender'] or '(unsigned)'} ({a['publisher_gid'] or 'publisher unknown'})",
            file=sys.stderr,
        )
    write_outputs(record, out_dir, figures=not args.no_figures, extra=extra, truth=truth)
    return 0  # a flight cut short is reported as such (metrics.json "complete", "cut_short"); the bag was read


def _scenario_span(custom: dict[str, str], log) -> tuple[int, float]:
    """The scenario's last step and dt from the bag's metadata (``formation launch --record``),
    else the plan's dt and the last virtual-leader step recorded."""
    dt = log.plan.dt if log.plan is not None else 0.1
    with contextlib.suppress(KeyError, ValueError):
        dt = float(custom["dt"])
    last = max(log.vl) if log.vl else 0
    with contextlib.suppress(KeyError, ValueError):
        last = round(float(custom["duration"]) / dt)
    return last, dt


def _bag_maneuver(opened, log):
    """The first ``/formation/maneuver`` of the bag (the plan the flight started with), or None."""
    from formation_core.maneuver import Maneuver
    from formation_ros.convert import keyframes_from_msgs
    from rclpy.serialization import deserialize_message

    from formation_msgs.msg import ManeuverPlan
    from formation_ros import names

    if names.MANEUVER not in opened.topics or opened.topics[names.MANEUVER].count == 0 or log.plan is None:
        return None
    raw = next(opened.messages([names.MANEUVER]))[2]
    msg = deserialize_message(raw, ManeuverPlan)
    return Maneuver(keyframes_from_msgs(msg.keyframes, log.plan.nominal.shape[1]))
