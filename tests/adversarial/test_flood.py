"""Load is not loss: a signed lockstep swarm under a 20 s flood on one agent's state topic.

One rogue rclpy participant (``tests/adversarial/rogue.py``) floods ``/uav4/state`` from step 10
on with both floods of the issues at once, each at 1 kHz (2 kHz on the topic):

* ``flood``: unsigned uav4 states 50 m off ("a 1 kHz flood of unsigned states");
* ``flood_copies``: copies of uav4's latest genuine signed message, signature intact (the ground-replicas flood,
  "1 kHz copies of one agent's state on its topic from another process").

Every subscriber of the topic (the other agents, the virtual leader, the planner, the launcher's
monitor) shares one keyless reader history among the genuine writer and the rogue's; the genuine
samples must still reach them all, and the flood must cost no agent its place in the swarm.

The independent observer is the batch simulator, as in test_attacks.py: a lockstep flight
reproduces it to 1e-6 m only if no forged sample reached any control law and no agent was
dropped (a dropped agent changes the virtual leader's forces and the planner's plan), so the
flight's accuracy is the no-flood oracle's exactly (the issues ask for 5 points) with 0 collisions.

**Opt-in** (``FORMATION_FLOOD_TEST=1``): on the shared two-core machine (load average 4-44,
another developer's real-time flight at nice 0 beside these nice-19 processes at times) the swarm
met every criterion in 5 runs of 5 (docs/reliability.md, "Denial of service"), but the rogue
processes reached the 800 messages a second per flood this test asserts in the quietest run only
(893 / 895), and a flight took 70-150 s, above this suite's budget. It is the measurement's
command, not a test of the suite.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(
        os.environ.get("FORMATION_FLOOD_TEST") != "1",
        reason="opt-in (FORMATION_FLOOD_TEST=1): not met on the shared loaded machine, docs/reliability.md",
    ),
]

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from test_attacks import _fly  # noqa: E402

#: the flood must last at least this long [s] (wall clock: the issues' 20 s) ...
FLOOD_SECONDS = 20.0
#: ... at this rate per flood, each [messages / s]
FLOOD_RATE = 1000.0


def test_a_flood_of_unsigned_states_and_of_genuine_copies_loses_no_agent(tmp_path: Path, ros_domain: int) -> None:
    # 25 s of scenario at 12 steps a second: the flood runs from step 10 to step 250, 20 s of wall
    # clock, longer if the flood slows the swarm down
    sent, metrics, _ = _fly(
        tmp_path,
        ros_domain,
        ["flood", "flood_copies"],
        FLOOD_RATE,
        duration=25.0,
        max_rate=12.0,
        split=True,  # one rogue process per flood (two per flood, 500/s each, did no better: more load)
    )
    log = (tmp_path / "launch.log").read_text()
    print("sent:", json.dumps(sent))
    for attack in ("flood", "flood_copies"):
        entry = sent[attack]
        lasted = entry["last_wall"] - entry["first_wall"]
        # the rogue's timer sends FLOOD_RATE / 100 messages every 10 ms; a loaded machine may
        # delay its timer: the rate actually sent is asserted, not assumed
        assert lasted >= FLOOD_SECONDS - 0.5, (attack, lasted)
        assert entry["sent"] / lasted >= 0.8 * FLOOD_RATE, (attack, entry, lasted)
    # no agent declared lost by the virtual leader (lockstep timeout) or the planner
    lost = re.findall(r".*(?:dropped; flying on|silent for more than|stopped reporting).*", log)
    assert not lost, lost
    # the unsigned flood was refused (and alarmed); the copies, genuine bytes, were not taken twice
    unsigned = [a for a in metrics["alarms"] if a["topic"] == "/uav4/state" and a["reason"] == "unsigned"]
    assert unsigned, metrics["alarms"]
