"""The cost of signed messages: section ``auth`` of ``benchmarks/run.py``.

* per message: signing (``formation_ros.auth.Signer.sign``: serialise, Ed25519 sign, splice) and
  verifying (``Guard.admit`` on the wire bytes: signature, role, sequence, age, then
  deserialise as the subscription does), for an AgentState and an AffineTransform; the bare
  Ed25519 sign and verify of the ``cryptography`` package on the same bytes (the floor); a
  lockstep re-send of an unchanged message (``SignedPublisher.publish`` with the key of the one
  before: its bytes again) and a receiver's refusal of that copy; the refusal of an unsigned
  message (what a flood costs a receiver per message);
* per flight: ``formation launch`` of the same scenario signed (default) and ``--insecure`` in
  the same run, lockstep steps per second and (real time) the agent processes' CPU.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path


def _per_call_us(fn, n: int) -> float:
    """Median over 5 batches of ``n`` calls of the per-call CPU time [us]."""
    out = []
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        out.append((time.process_time() - t0) / n * 1e6)
    return statistics.median(out)


def bench_messages(n: int = 2000) -> dict:
    """Sign / verify / refuse-unsigned CPU time per message [us]."""
    from formation_ros.auth import Guard, SignedPublisher, Signer, guarded, signed_part
    from formation_ros.keys import create_keystore, load_private_key, load_roster, private_key_path, swarm_members
    from rclpy.serialization import deserialize_message, serialize_message

    from formation_msgs.msg import AffineTransform, AgentState
    from formation_ros import names

    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        create_keystore(tmp, swarm_members(7))
        roster = load_roster(tmp)
        cases = {
            "AgentState": (AgentState, "uav3", names.agent_state(3)),
            "AffineTransform": (AffineTransform, "affine_planner", names.AFFINE),
        }
        for label, (cls, sender, topic) in cases.items():
            signer = Signer(sender, load_private_key(private_key_path(tmp, sender)))
            msg = cls()
            if cls is AgentState:
                msg.agent_id = 3
            else:
                msg.dimension = 2
                msg.a, msg.b, msg.a_dot, msg.b_dot, msg.a_ddot, msg.b_ddot = (
                    [1.0] * 4,
                    [0.0] * 2,
                    [0.0] * 4,
                    [0.0] * 2,
                    [0.0] * 4,
                    [0.0] * 2,
                )
            wires = [signer.sign(msg) for _ in range(n)]
            # no age limit: on the loaded machine the last wires are verified seconds after signing
            guard = Guard(topic, roster, None, max_age=1e9)
            it = iter(wires * 5)
            key = load_private_key(private_key_path(tmp, sender))  # the bare Ed25519 operations (the floor)
            part = signed_part(wires[0])
            signature = wires[0][len(wires[0]) - 64 - (wires[0][3] & 3) : len(wires[0]) - (wires[0][3] & 3)]
            public = key.public_key()

            class Sink:
                def publish(self, raw: bytes) -> None:
                    pass

            resender = SignedPublisher(Sink(), signer)
            resender.publish(msg, key=1)
            copy_guard = Guard(topic, roster, None, max_age=1e9)
            on_copy = guarded(lambda m: None, copy_guard, cls)
            on_copy(wires[-1], {})  # accepted once; its copies are refused undecoded

            def verify(guard=guard, it=it, cls=cls) -> None:
                wire = next(it)
                guard.admit(deserialize_message(wire, cls), wire)

            plain = serialize_message(msg)
            unsigned = serialize_message(cls())
            out[label] = {
                "bytes_signed": len(wires[0]),
                "serialize_us": _per_call_us(lambda msg=msg: serialize_message(msg), n),
                "deserialize_us": _per_call_us(lambda cls=cls, plain=plain: deserialize_message(plain, cls), n),
                "sign_us": _per_call_us(lambda signer=signer, msg=msg: signer.sign(msg), n),
                "verify_us": _per_call_us(verify, n),
                "ed25519_sign_us": _per_call_us(lambda key=key, part=part: key.sign(part), n),
                "ed25519_verify_us": _per_call_us(
                    lambda public=public, signature=signature, part=part: public.verify(signature, part), n
                ),
                "resend_unchanged_us": _per_call_us(lambda r=resender, msg=msg: r.publish(msg, key=1), n),
                "refuse_copy_us": _per_call_us(lambda on_copy=on_copy, w=wires[-1]: on_copy(w, {}), n),
                "refuse_unsigned_us": _per_call_us(lambda unsigned=unsigned: signed_part(unsigned), n),
            }
    return out


def bench_flights(run_launch, write_scenario, base_domain: int, workdir: Path, duration: float) -> dict:
    """Lockstep and real-time 7-agent flights signed and ``--insecure``, alternating, one run each."""
    out: dict = {}
    path = write_scenario(7, duration, workdir, "auth7")
    k = 0
    for mode in ("lockstep", "realtime"):
        for label, extra in (("signed", []), ("insecure", ["--insecure"])):
            load_before = list(os.getloadavg())
            res = run_launch(path, workdir / f"auth-{mode}-{label}", base_domain + k, mode, timeout=300, extra=extra)
            k += 1
            m = res.get("metrics", {})
            entry = {
                "returncode": res.get("returncode"),
                "load_before": load_before,
                "load_during": res.get("load_during"),
            }
            if m.get("wall_time_s"):
                entry["steps"] = m["steps"]
                entry["steps_per_s"] = m["steps"] / m["wall_time_s"]
                entry["track_accuracy_pct"] = m.get("track_accuracy_pct")
                entry["collisions"] = m.get("collisions")
            if "agent_cpu" in res:
                entry["agent_cores"] = res["agent_cpu"]["cores"]
                entry["agent_cpu_s"] = res["agent_cpu"]["cpu_s"]
            if res.get("tree_cpu_s") is not None:
                entry["all_cpu_s"] = res["tree_cpu_s"]  # every process of the flight, start-up included
            out[f"{mode}_{label}"] = entry
    return out


def report_lines(res: dict) -> list[str]:
    """The ``auth`` section of docs/benchmarks.md."""
    lines = ["## Signed messages", ""]
    add = lines.append
    add(
        "Command: `python benchmarks/run.py --sections auth --domain 150` (`benchmarks/auth_cost.py`, normal priority)."
    )
    add("Per message, CPU time [us], medians of 5 x 2000: `Signer.sign` (serialise with a placeholder, Ed25519")
    add("sign, splice the signature in); a receiver's check (deserialise the wire bytes, `Guard.admit`: signature,")
    add("role, sequence, age); the bare Ed25519 sign / verify of `cryptography` on the same bytes (the floor of")
    add("both); a lockstep re-send of an unchanged message (its bytes again, `auth.REUSE_MAX_AGE`) and a")
    add("receiver's refusal of that copy (undecoded); the refusal of an unsigned message.")
    add("")
    add(
        "| message | signed size [B] | serialise | deserialise | sign | verify | Ed25519 sign | Ed25519 verify "
        "| re-send unchanged | refuse copy | refuse unsigned |"
    )
    add("|---|---|---|---|---|---|---|---|---|---|---|")
    for label, e in res.get("messages", {}).items():
        add(
            f"| {label} | {e['bytes_signed']} | {e['serialize_us']:.1f} | {e['deserialize_us']:.1f} | "
            f"{e['sign_us']:.1f} | {e['verify_us']:.1f} | {e.get('ed25519_sign_us', float('nan')):.1f} | "
            f"{e.get('ed25519_verify_us', float('nan')):.1f} | {e.get('resend_unchanged_us', float('nan')):.1f} | "
            f"{e.get('refuse_copy_us', float('nan')):.2f} | {e['refuse_unsigned_us']:.2f} |"
        )
    flights = res.get("flights")
    if flights:
        add("")
        add("Flights of the same generated 7-agent scenario in the same run, signed (default) and `--insecure`,")
        add("one after the other; measured on the shared, loaded two-core machine (load average, 1 min, before")
        add("and after each flight). CPU: the agent processes' user + system seconds over their lifetime")
        add("(/proc/PID/stat, start-up included; cores = seconds / their span), and every process of the flight.")
        add("")
        add(
            "| run | steps/s | agents' CPU [s] | agents' CPU [cores] | all processes' CPU [s] | accuracy [%] "
            "| collisions | load before / after |"
        )
        add("|---|---|---|---|---|---|---|---|")
        for key, e in flights.items():
            sps = f"{e['steps_per_s']:.1f}" if "steps_per_s" in e else "-"
            cores = f"{e['agent_cores']:.2f}" if "agent_cores" in e else "-"
            agent_s = f"{e['agent_cpu_s']:.1f}" if "agent_cpu_s" in e else "-"
            all_s = f"{e['all_cpu_s']:.1f}" if "all_cpu_s" in e else "-"
            before, after = _load(e.get("load_before")), _load(e.get("load_during"))
            acc = e.get("track_accuracy_pct")
            acc_s = f"{acc:.1f}" if isinstance(acc, (int, float)) else "-"
            add(
                f"| {key} | {sps} | {agent_s} | {cores} | {all_s} | {acc_s} | "
                f"{e.get('collisions', '-')} | {before} / {after} |"
            )
    add("")
    return lines


def _load(load: list[float] | None) -> str:
    return f"{load[0]:.1f}" if load else "-"


#: A real-time flight that stepped slower than this share of its 10 Hz kept no real-time loop:
#: its CPU is no measure of the signing cost (the machine was starved).
REALTIME_KEPT = 0.9
#: Two flights whose 1-min load averages before them differ by more than this factor flew on
#: different machines, in effect: their ratio is not judged.
LOAD_SPREAD = 1.25


def _comparable(a: dict, b: dict) -> bool:
    la, lb = (a.get("load_before") or [0.0])[0], (b.get("load_before") or [0.0])[0]
    return min(la, lb) > 0 and max(la, lb) / min(la, lb) <= LOAD_SPREAD


def targets(res: dict) -> list[tuple[str, str, bool | None]]:
    """The targets of signed messages (the same run's signed and ``--insecure`` flights):
    < 10 % more agent CPU in real time, < 10 % fewer lockstep steps per second. Not judged
    (None) when a real-time flight did not keep its rate or the two flights' loads differ by
    more than LOAD_SPREAD."""
    flights = res.get("flights") or {}
    out: list[tuple[str, str, bool | None]] = []
    rt_s, rt_i = flights.get("realtime_signed", {}), flights.get("realtime_insecure", {})
    if "agent_cores" in rt_s and rt_i.get("agent_cores"):
        more = rt_s["agent_cores"] / rt_i["agent_cores"] - 1.0
        kept = min(rt_s.get("steps_per_s", 0.0), rt_i.get("steps_per_s", 0.0)) >= REALTIME_KEPT * 10.0
        why = (
            ""
            if kept and _comparable(rt_s, rt_i)
            else "; not judged: " + ("a flight did not keep 10 Hz" if not kept else "loads differ")
        )
        out.append(
            (
                "signed real-time 7-agent flight: < 10 % more agent CPU than --insecure, same run",
                f"{100 * more:+.0f} % ({rt_s['agent_cores']:.2f} vs {rt_i['agent_cores']:.2f} cores, "
                f"{rt_s.get('steps_per_s', 0):.1f} vs {rt_i.get('steps_per_s', 0):.1f} steps/s, "
                f"load {_load(rt_s.get('load_before'))} vs {_load(rt_i.get('load_before'))}{why})",
                (more < 0.10) if not why else None,
            )
        )
    ls_s, ls_i = flights.get("lockstep_signed", {}), flights.get("lockstep_insecure", {})
    if "steps_per_s" in ls_s and ls_i.get("steps_per_s"):
        change = ls_s["steps_per_s"] / ls_i["steps_per_s"] - 1.0
        why = "" if _comparable(ls_s, ls_i) else "; not judged: loads differ"
        out.append(
            (
                "signed lockstep 7-agent flight: < 10 % fewer steps/s than --insecure, same run",
                f"{100 * change:+.0f} % steps/s ({ls_s['steps_per_s']:.1f} vs {ls_i['steps_per_s']:.1f}, "
                f"load {_load(ls_s.get('load_before'))} vs {_load(ls_i.get('load_before'))}{why})",
                (change > -0.10) if not why else None,
            )
        )
    return out
