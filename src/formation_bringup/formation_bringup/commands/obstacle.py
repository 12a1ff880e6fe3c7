"""``formation obstacle add | remove | list``: edit the obstacles of a flying swarm.

Calls the obstacle server's services (``/formation/add_obstacle``, ``remove_obstacle``,
``list_obstacles``) on the swarm's ROS domain. A signed swarm serves add and remove only for
calls the roster's operator signed (``formation_ros.signed_services``): ``--keys DIR`` loads the
operator key from the keystore the run flies with (``formation keys create DIR``, ``formation
launch --keys DIR``); ``--insecure`` calls unsigned, for a ``formation launch --insecure`` run.
A refused call prints the server's reason (the field, or "refused (<reason>): ...") and exits 1.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Any

from formation_bringup.isolation import add_domain_option

#: The CLI's node name: the operator's in the roster (formation_ros.keys.OPERATOR_NODE).
NODE_NAME = "formation_operator"


def add_parser(sub: argparse._SubParsersAction) -> None:
    common = argparse.ArgumentParser(add_help=False)
    add_domain_option(common, "call the obstacle server on")
    common.add_argument("--wait", type=float, default=10.0, help="seconds to wait for the server and its answer")
    who = common.add_mutually_exclusive_group(required=True)
    who.add_argument("--keys", metavar="DIR", help="keystore of the run: sign as its operator (private/operator.pem)")
    who.add_argument("--insecure", action="store_true", help="call unsigned (a formation launch --insecure run)")

    p = sub.add_parser("obstacle", help="add, remove or list the obstacles of a flying swarm (signed calls)")
    ops = p.add_subparsers(dest="obstacle_command", required=True, metavar="ACTION")
    a = ops.add_parser("add", parents=[common], help="add an obstacle (or replace the one with the same id)")
    a.add_argument("--id", default="", help="obstacle id (default: generated, sudden<k>)")
    shape = a.add_mutually_exclusive_group(required=True)
    shape.add_argument("--circle", nargs=3, type=float, metavar=("X", "Y", "R"), help="disc: centre and radius [m]")
    shape.add_argument("--rect", nargs=4, type=float, metavar=("X", "Y", "W", "H"), help="rectangle: corner, size [m]")
    shape.add_argument("--polygon", nargs="+", type=float, metavar="XY", help="polygon: x1 y1 x2 y2 ... [m]")
    a.add_argument("--appear-at", type=float, default=-math.inf, help="run time it appears [s] (default: now)")
    a.add_argument("--vanish-at", type=float, default=math.inf, help="run time it vanishes [s] (default: never)")
    a.set_defaults(func=run_add)
    r = ops.add_parser("remove", parents=[common], help="remove an obstacle by id")
    r.add_argument("id")
    r.set_defaults(func=run_remove)
    s = ops.add_parser("list", parents=[common], help="list the server's obstacles")
    s.set_defaults(func=run_list)


def _signer(args: argparse.Namespace) -> Any:
    """The operator's signer (None with --insecure). A missing or unprotected key file is a
    KeystoreError naming it, which the CLI reports with exit status 2."""
    if args.insecure:
        return None
    from formation_ros.signed_services import operator_signer

    return operator_signer(args.keys)


def call(args: argparse.Namespace, srv_type: type, service: str, request: Any) -> Any:
    """Sign ``request`` (unless --insecure), call ``service`` and return the response, or None
    (printed why) when no server answered within --wait."""
    import rclpy
    from formation_ros.signed_services import sign_request
    from rclpy.executors import SingleThreadedExecutor

    from formation_bringup.isolation import isolate_this_process

    signer = _signer(args) if hasattr(request, "auth") else None
    isolate_this_process(args.domain)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node(NODE_NAME, context=context)
        client = node.create_client(srv_type, service)
        deadline = time.monotonic() + args.wait
        if not client.wait_for_service(timeout_sec=args.wait):
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            print(f"formation obstacle: no {service} on ROS_DOMAIN_ID={domain} within {args.wait:g} s", file=sys.stderr)
            return None
        if signer is not None:
            sign_request(request, service, signer)  # signed last: the stamp starts the server's age window
        future = client.call_async(request)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        while not future.done() and time.monotonic() < deadline + 1.0:
            executor.spin_once(timeout_sec=0.05)
        if not future.done():
            print(f"formation obstacle: {service} did not answer within {args.wait:g} s", file=sys.stderr)
            return None
        return future.result()
    finally:
        rclpy.try_shutdown(context=context)


def _answer(response: Any) -> int:
    if response is None:
        return 1
    print(response.message)
    return 0 if response.success else 1


def run_add(args: argparse.Namespace) -> int:
    from formation_msgs.msg import Obstacle
    from formation_msgs.srv import AddObstacle
    from formation_ros import names

    if args.polygon is not None and (len(args.polygon) < 6 or len(args.polygon) % 2):
        print("formation obstacle: error: --polygon: need at least 3 vertices as x y pairs", file=sys.stderr)
        return 2
    req = AddObstacle.Request()
    req.obstacle.id = args.id
    if args.circle is not None:
        req.obstacle.shape, geometry = Obstacle.SHAPE_CIRCLE, args.circle
    elif args.rect is not None:
        req.obstacle.shape, geometry = Obstacle.SHAPE_RECTANGLE, args.rect
    else:
        req.obstacle.shape, geometry = Obstacle.SHAPE_POLYGON, args.polygon
    req.obstacle.geometry = [float(g) for g in geometry]
    req.obstacle.appear_at, req.obstacle.vanish_at = float(args.appear_at), float(args.vanish_at)
    return _answer(call(args, AddObstacle, names.ADD_OBSTACLE, req))


def run_remove(args: argparse.Namespace) -> int:
    from formation_msgs.srv import RemoveObstacle
    from formation_ros import names

    return _answer(call(args, RemoveObstacle, names.REMOVE_OBSTACLE, RemoveObstacle.Request(id=args.id)))


def run_list(args: argparse.Namespace) -> int:
    from formation_msgs.srv import ListObstacles
    from formation_ros import names

    response = call(args, ListObstacles, names.LIST_OBSTACLES, ListObstacles.Request())
    if response is None:
        return 1
    for o in response.obstacles:
        window = f"appear_at {o.appear_at:g} vanish_at {o.vanish_at:g}"
        print(f"{o.id:16s} shape {o.shape} geometry {[round(float(g), 3) for g in o.geometry]} {window}")
    return 0
