"""MAVLink 2 bridge between the formation stack and fixed-wing autopilots (paper eqs. 1-4).

* :mod:`mavlink_bridge.frames` — world (x east, y north, z up) <-> MAVLink NED, the attitude
  quaternion, pitch <-> load factor through the lift curve, thrust normalisation (ROS-free).
* :mod:`mavlink_bridge.link` — a MAVLink 2 UDP link (pymavlink codec, optional signing,
  robust datagram parsing with drop counters) and the client used by the bridge (ROS-free).
* :mod:`mavlink_bridge.bridge` — commanded acceleration -> limited controls -> attitude
  setpoint, and the GUIDED / arm start-up sequence (ROS-free).
* :mod:`mavlink_bridge.vehicle_model` / :mod:`mavlink_bridge.vehicle` — a point-mass
  fixed-wing vehicle (eqs. 1-2) that speaks MAVLink 2 like ArduPilot Plane in GUIDED.
* :mod:`mavlink_bridge.node` — the ROS 2 node, one per UAV.
"""
