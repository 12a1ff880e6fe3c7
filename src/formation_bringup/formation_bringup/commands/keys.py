"""``formation keys create DIR``: the swarm's key pairs and roster (formation_ros.keys).

One Ed25519 key pair per node ``formation launch`` starts for the scenario (planner, virtual
leader, obstacle server, one agent per UAV and, with ``--plant mavlink``, one bridge per UAV),
private keys 0600 in ``DIR/private``, and ``DIR/roster.yaml`` with every node's public key,
role and topics. ``formation launch --keys DIR`` flies with it (by default the launcher makes
a fresh one per run); ``formation keys show DIR`` lists a roster.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from formation_core.scenario import load_scenario
from formation_ros.keys import KeystoreError, create_keystore, load_roster, swarm_members


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("keys", help="create or show a swarm keystore (signed messages, formation launch --keys)")
    ks = p.add_subparsers(dest="keys_command", required=True, metavar="ACTION")
    c = ks.add_parser("create", help="one key pair per node of a scenario's swarm, and the roster")
    c.add_argument("dir", help="directory to write (must not hold a keystore yet)")
    who = c.add_mutually_exclusive_group(required=True)
    who.add_argument("--scenario", help="scenario YAML: its number of agents")
    who.add_argument("--agents", type=int, help="number of agents")
    c.add_argument("--plant", choices=("ideal", "mavlink"), default="ideal", help="mavlink: also one key per bridge")
    c.add_argument(
        "--sros2",
        action="store_true",
        help="also write an SROS2 keystore in DIR/sros2 (CA, one enclave per node, signed governance and "
        "permissions) for full ROS 2 installs with DDS Security (formation launch --sros2 DIR/sros2)",
    )
    c.set_defaults(func=run_create)
    s = ks.add_parser("show", help="list a keystore's roster")
    s.add_argument("dir", help="keystore directory or roster.yaml")
    s.set_defaults(func=run_show)


def run_create(args: argparse.Namespace) -> int:
    if args.scenario:
        scenario = load_scenario(args.scenario)
        n, name = scenario.num_agents, scenario.name
    else:
        if args.agents < 1:
            print(f"formation keys: error: --agents: need at least 1, got {args.agents}", file=sys.stderr)
            return 2
        n, name = args.agents, ""
    try:
        roster = create_keystore(args.dir, swarm_members(n, bridges=args.plant == "mavlink"), scenario=name)
    except KeystoreError as exc:
        print(f"formation keys: error: {exc}", file=sys.stderr)
        return 2
    print(f"formation keys: {len(roster.members)} key pairs and roster.yaml written to {args.dir}")
    if args.sros2:
        from formation_bringup.sros2 import write_sros2_keystore

        path = write_sros2_keystore(Path(args.dir) / "sros2", list(roster.members.values()))
        print(f"formation keys: SROS2 keystore with {len(roster.members)} enclaves written to {path}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    try:
        roster = load_roster(args.dir)
    except KeystoreError as exc:
        print(f"formation keys: error: {exc}", file=sys.stderr)
        return 2
    for m in roster.members.values():
        print(f"{m.name:16s} {m.role:16s} {m.node:24s} publishes {', '.join(m.publishes)}")
    return 0
