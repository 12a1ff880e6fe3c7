"""How well each agent predicts its own aircraft, from a bag of a MAVLink flight (docs/mavlink.md).

    formation launch scenarios/phase3.yaml --plant mavlink --mode realtime --record /tmp/flight
    python benchmarks/mavlink_prediction.py /tmp/flight

An agent with ``plant: external`` publishes on ``/uav<i>/state`` its one-step plan: where its
aircraft will be one step (dt = 0.1 s) after the tick. The bridge publishes on
``/uav<i>/vehicle_state`` where the aircraft is, as telemetry arrives. This compares each plan
with the aircraft's position 0.1 s after the plan was recorded (interpolated by the bag's
log time) and prints the error's median, p95, p99 and maximum over all agents.
"""

from __future__ import annotations

import sys

import numpy as np
from formation_bringup.bag_reader import open_bag
from rclpy.serialization import deserialize_message

from formation_msgs.msg import AgentState

DT = 0.1


def prediction_errors(path: str, agents: int) -> np.ndarray:
    bag = open_bag(path)
    planned: dict[int, list] = {i: [] for i in range(1, agents + 1)}
    flown: dict[int, list] = {i: [] for i in range(1, agents + 1)}
    topics = [f"/uav{i}/{kind}" for i in planned for kind in ("state", "vehicle_state")]
    for topic, t_ns, raw in bag.messages(topics):
        m = deserialize_message(raw, AgentState)
        i = int(topic.split("/")[1][3:])
        stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        (flown if topic.endswith("vehicle_state") else planned)[i].append(
            (t_ns * 1e-9, stamp, m.position.x, m.position.y)
        )
    errors = []
    for i in planned:
        s, v = np.array(planned[i]), np.array(flown[i])
        if s.size == 0 or v.size == 0:
            continue
        when = s[:, 0] + DT
        ok = (when > v[0, 0]) & (when < v[-1, 0]) & (s[:, 1] > 0.5)  # flying, inside the telemetry
        x, y = np.interp(when[ok], v[:, 0], v[:, 2]), np.interp(when[ok], v[:, 0], v[:, 3])
        errors.append(np.hypot(s[ok, 2] - x, s[ok, 3] - y))
    return np.concatenate(errors) if errors else np.array([])


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    e = prediction_errors(argv[0], int(argv[1]) if len(argv) > 1 else 7)
    if e.size == 0:
        print(f"{argv[0]}: no /uav<i>/state with /uav<i>/vehicle_state in this bag", file=sys.stderr)
        return 1
    print(
        f"{argv[0]}: |one-step plan - aircraft {DT:g} s later| median {np.median(e):.2f} m, "
        f"p95 {np.percentile(e, 95):.2f} m, p99 {np.percentile(e, 99):.2f} m, max {e.max():.2f} m ({e.size} states)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
