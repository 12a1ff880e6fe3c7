"""The environment of an isolated run: its own ROS domain, loopback-only discovery, UDP only.

Why not simply ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` + ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``:
with the ``LOCALHOST`` range, rmw_fastrtps (Jazzy) replaces the participant's transports by its
own pair — UDPv4 restricted to 127.0.0.1 *and shared memory* — so the UDPv4-only setting is
ignored, every participant maps ``/dev/shm/fastrtps_*`` segments, and every process killed by
SIGKILL (``--kill``, the stop escalation, a crashed test) leaves them behind. The same isolation
without shared memory is the ``SUBNET`` range (rmw leaves the transports alone) with a Fast DDS
default profile whose only transport is UDPv4 on the loopback interface (:data:`LOOPBACK_PROFILE`).

A caller that chose its own discovery (``ROS_STATIC_PEERS``, a discovery server, the
``SUBNET``/``OFF``/``SYSTEM_DEFAULT`` range for several hosts, its own
``FASTRTPS_DEFAULT_PROFILES_FILE``) keeps it; only the transports are UDPv4 then.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

#: Fast DDS XML: the default participant profile, UDPv4 on 127.0.0.1 only, no built-in transports.
LOOPBACK_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- formation_bringup.isolation: loopback-only UDPv4, no shared-memory transport -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>formation_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <!-- 4 MB (the kernel caps it at net.core.rmem_max): see the note after the profile -->
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="formation_loopback_udp" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- announce by multicast on the loopback interface and by unicast to 127.0.0.1 -->
          <initialPeersList>
            <locator><udpv4><address>239.255.0.1</address></udpv4></locator>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports><transport_id>formation_loopback_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <!-- reliable writers announce what they sent every 0.5 s, not 3 s: see the note after the profile -->
    <data_writer profile_name="formation_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>500000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
"""

PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"

# Why the profile sets the participants' UDP receive buffer and the writers' heartbeat period
# (docs/reliability.md, "Denial of service"): every topic of a participant arrives on its one
# unicast socket, so a flood on one topic (a rogue's 2 kHz on ``/uav4/state``) filled the
# kernel's default 208 KB buffer whenever the process was not scheduled for a fraction of a
# second, and the kernel dropped datagrams of every topic (``RcvbufErrors``). A reliable reader
# delivers a writer's samples in order, so one lost datagram of the virtual leader held all its
# later samples back until the writer's next heartbeat let the reader ask again: Fast DDS's
# default heartbeat period is 3 s, and agents waiting 3.1 s for a virtual-leader sample
# declared it lost. A 4 MB buffer holds seconds of such a flood; a 0.5 s heartbeat repairs a
# loss within the lockstep re-send scale.


def loopback_profile() -> Path:
    """The file of :data:`LOOPBACK_PROFILE` (written once into the temporary directory; named by
    its content, so runs of another version of this module on the machine keep their own)."""
    digest = hashlib.sha256(LOOPBACK_PROFILE.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / "formation-fastdds" / f"loopback_udp-{digest}.xml"
    if not path.exists() or path.read_text() != LOOPBACK_PROFILE:
        path.parent.mkdir(mode=0o1777, parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(LOOPBACK_PROFILE)
        tmp.replace(path)  # atomic: a process starting meanwhile reads the old or the new file
    return path


def isolated(base: Mapping[str, str], domain: int | None = None) -> dict[str, str]:
    """``base`` with the run's domain, UDP transport only and, unless ``base`` chose its own
    discovery, loopback-only discovery without shared memory (see the module docstring)."""
    env = dict(base)
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"  # never shared memory: SIGKILL must leave nothing behind
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    own_profile = env.get(PROFILE_ENV) not in (None, "", str(loopback_profile()))
    own_discovery = env.get("ROS_STATIC_PEERS") or env.get("ROS_DISCOVERY_SERVER") or own_profile
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST") == "LOCALHOST" and not own_discovery:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # with the profile: loopback only
        env[PROFILE_ENV] = str(loopback_profile())
    return env


def isolate_this_process(domain: int | None = None) -> None:
    """:func:`isolated` applied to ``os.environ`` (before ``rclpy.init``)."""
    os.environ.update(isolated(os.environ, domain))


def add_domain_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--domain N`` of the commands that join a running swarm (record, play, topics, ...)."""
    parser.add_argument(
        "--domain",
        type=int,
        default=None,
        metavar="N",
        help=f"ROS_DOMAIN_ID to {what} (default: $ROS_DOMAIN_ID, else 0; `formation launch` prints its run's "
        "domain: pass it here or export ROS_DOMAIN_ID=N)",
    )
