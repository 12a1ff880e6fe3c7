"""``formation info``: show that the stack is installed and list its interfaces."""

from __future__ import annotations

import argparse
import importlib
import inspect


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="show the installed stack and its message/service interfaces")
    p.set_defaults(func=run)


def _interfaces(module_name: str) -> list[str]:
    module = importlib.import_module(module_name)
    generated = ("_Event", "_Request", "_Response")  # service parts rosidl generates beside each .srv
    return sorted(
        n
        for n, obj in vars(module).items()
        if inspect.isclass(obj) and not n.startswith("_") and not n.endswith(generated)
    )


def run(args: argparse.Namespace) -> int:
    import rclpy  # noqa: F401  (fails loudly when the environment is not sourced)

    import formation_core

    print(f"formation stack installed: formation_core {formation_core.__version__}, rclpy importable")
    print("messages (formation_msgs/msg):")
    for name in _interfaces("formation_msgs.msg"):
        print(f"  formation_msgs/msg/{name}")
    print("services (formation_msgs/srv):")
    for name in _interfaces("formation_msgs.srv"):
        print(f"  formation_msgs/srv/{name}")
    return 0
