"""The agent node and the inputs its process shares: one-way dependency through a Protocol."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import agent_node.node as node_module
from agent_node.node import ProcessInputs
from agent_node.shared_inputs import SharedInputs


def test_the_node_does_not_import_shared_inputs() -> None:
    tree = ast.parse(Path(node_module.__file__).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert "agent_node.shared_inputs" not in imported


def test_shared_inputs_implement_what_the_node_calls() -> None:
    for name, member in inspect.getmembers(ProcessInputs, inspect.isfunction):
        if name.startswith("_"):
            continue
        implementation = getattr(SharedInputs, name)
        assert list(inspect.signature(implementation).parameters) == list(inspect.signature(member).parameters), name
    tree = ast.parse(Path(node_module.__file__).read_text())
    calls = {
        n.attr
        for n in ast.walk(tree)
        if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Attribute) and n.value.attr == "inputs"
    }
    assert calls <= {n for n in dir(ProcessInputs) if not n.startswith("_")}, "the node calls outside the Protocol"
