"""CPU of ``formation view``'s own per-message path, offline: a recorded bag fed as the live callback feeds it.

    python benchmarks/view_path.py BAG [layout|everything] [--profile]

The bag's messages (any bag of ``formation record`` / ``formation launch --record``) go through
``ViewServer.forward``, ``SwarmModel.ingest`` and ``ViewServer.publish_frame`` -- what
``view/ros_source.py``'s subscription callback does per message -- into a server with one
WebSocket client connected (the benchmark's ``layout`` or ``everything`` client); topics the live
view would not subscribe to (on-demand topics no client watches) are skipped, as live. One frame
per step (the rate cap off, as a 10 Hz real-time flight). Printed: CPU seconds of the calling thread
(``time.thread_time``: the view's own code, as the live view's main thread runs it; not the SDK's
serving threads nor the test client's, which run in threads of their own) per pass over the bag,
median and minimum of ``--repeats`` (on a loaded machine CPU time per operation grows too: the
minimum is the least disturbed);
``--profile`` adds a cProfile (timer ``time.process_time``) of the passes. What rclpy and Fast DDS
cost to receive the topics is not in it (``benchmarks/view_cost.py`` measures the live process).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "view"))  # the tests' Foxglove client


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="a bag of formation record")
    ap.add_argument("client", nargs="?", default="layout", choices=("layout", "everything"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)

    from formation_bringup.bag_reader import BagError
    from formation_bringup.view.bag_source import load_bag
    from formation_bringup.view.channels import LATCHED_TYPES, ViewServer
    from formation_bringup.view.model import SwarmModel
    from foxglove_client import FoxgloveClient
    from view_cost import CLIENTS

    try:
        messages, types, _ = load_bag(args.bag, warn=lambda text: print(f"warning: {text}", file=sys.stderr))
    except BagError as exc:
        print(f"view_path.py: error: {exc}", file=sys.stderr)
        return 2
    view = ViewServer("127.0.0.1", 0, max_frame_rate=0.0)
    for topic, msgtype in types.items():
        view.add_topic(topic, msgtype)
    client = FoxgloveClient(f"ws://127.0.0.1:{view.port}", CLIENTS[args.client])
    client.connect()
    time.sleep(1.0)  # the client's subscriptions
    lockstep = "/clock" in types

    def one_pass() -> SwarmModel:
        model = SwarmModel(trail_seconds=5.0, lockstep=lockstep)
        view.reset_derived(messages[0][1])
        for topic, _, raw in messages:
            decoded = model.wants(topic)
            if not (decoded or view.watched(topic) or types[topic] in LATCHED_TYPES):
                continue  # the live view does not subscribe to it
            now = time.time_ns()
            view.forward(topic, types[topic], raw, now)
            if decoded:
                for frame in model.ingest(topic, raw):
                    view.publish_frame(frame, now)
        return model

    one_pass()  # warm-up: imports, codecs
    profile = cProfile.Profile(time.process_time) if args.profile else None
    cpu = []  # this thread's CPU: the view's own code, as the live main thread runs it
    for _ in range(args.repeats):
        if profile:
            profile.enable()
        c0 = time.thread_time()
        model = one_pass()
        cpu.append(time.thread_time() - c0)
        if profile:
            profile.disable()
    time.sleep(0.5)
    steps = model.last_frame_step + 1
    print(
        f"{args.bag} ({len(messages)} messages, {steps} steps), {args.client} client: "
        f"{statistics.median(cpu):.4f} s CPU per pass (median of {args.repeats}; "
        f"{1e3 * statistics.median(cpu) / max(steps, 1):.2f} ms per step; least disturbed pass "
        f"{1e3 * min(cpu) / max(steps, 1):.2f} ms per step); client received {len(client.messages)}"
    )
    client.close()
    view.stop()
    if profile:
        pstats.Stats(profile).sort_stats("cumulative").print_stats(30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
