"""The nodes' parameter tables: docs/architecture.md shows them as they are in the code, every
table is listed there, no node declares a parameter beside its table, and each table declares
on a node as written (defaults inside their ranges, the bridge's limits for its airframe)."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy", reason="needs the sourced ROS workspace (source ros2_ws/activate.sh)")

from formation_ros.params import declare_all, specs
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]


def _generator():
    spec = importlib.util.spec_from_file_location("param_tables", ROOT / "benchmarks" / "param_tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("param_tables", module)
    spec.loader.exec_module(module)
    return module


gen = _generator()


def test_the_docs_tables_are_current() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert gen.current(text) is not None, f"docs/architecture.md lost its {gen.BEGIN} / {gen.END} markers"
    assert gen.current(text) == gen.render(), (
        f"docs/architecture.md: the parameter tables are out of date; run `{gen.COMMAND}` and commit the result"
    )


def test_every_parameter_table_is_in_the_docs() -> None:
    listed = {ref for entry in gen.NODES for ref in entry.classes}
    found = set()
    for path in sorted(ROOT.glob("src/*/*/parameters.py")):
        package = path.parent.name
        for name in re.findall(r"^@node_parameters\nclass (\w+)", path.read_text(encoding="utf-8"), re.MULTILINE):
            found.add(f"{package}.parameters:{name}")
    assert found and found == listed


def test_no_node_declares_a_parameter_beside_its_table() -> None:
    direct = [
        f"{p.relative_to(ROOT)}: {m.group(0)}"
        for p in sorted(ROOT.glob("src/*/*/*.py"))
        if "/test/" not in str(p) and p.name != "params.py"
        for m in re.finditer(r"\b(?:declare_parameters?|declare)\(", p.read_text(encoding="utf-8"))
    ]
    assert direct == []


def test_the_generator_says_when_the_docs_are_stale(tmp_path, capsys) -> None:
    doc = tmp_path / "architecture.md"
    doc.write_text(f"# A\n\n{gen.BEGIN}\nold\n{gen.END}\n\nafter\n", encoding="utf-8")
    assert gen.main(["--check", "--doc", str(doc)]) == 1
    assert f"out of date; run `{gen.COMMAND}`" in capsys.readouterr().err
    assert gen.main(["--doc", str(doc)]) == 0
    text = doc.read_text(encoding="utf-8")
    assert text.startswith("# A\n\n") and text.endswith("\n\nafter\n") and "| `agent_id` | integer | 1 |" in text
    assert gen.main(["--check", "--doc", str(doc)]) == 0


def test_a_file_without_markers_is_refused_with_exit_status_2(tmp_path, capsys) -> None:
    doc = tmp_path / "architecture.md"
    doc.write_text("# no markers\n", encoding="utf-8")
    with pytest.raises(SystemExit) as exc:
        gen.main(["--check", "--doc", str(doc)])
    assert exc.value.code == 2 and "has no <!-- param-tables:begin -->" in capsys.readouterr().err


@pytest.fixture
def probe():
    """probe(name, **overrides): a node with these (undeclared) parameter overrides."""
    import rclpy

    rclpy.init()
    nodes = []

    def make(name: str, **overrides):
        node = rclpy.create_node(
            f"{name}_table_probe",
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
            automatically_declare_parameters_from_overrides=False,
        )
        nodes.append(node)
        return node

    try:
        yield make
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.parametrize("entry", gen.NODES, ids=[e.node for e in gen.NODES])
def test_each_table_declares_its_defaults(probe, entry) -> None:
    from formation_core.flight import default_airframe

    node = probe(entry.node)
    airframe = default_airframe()
    for ref in entry.classes:
        cls = gen.load(ref)
        values = declare_all(node, cls, context=airframe)
        want = {s.name: s.resolve(airframe).default for s in specs(cls)}
        assert {name: getattr(values, name) for name in want} == want
        assert all(d.read_only for d in node.describe_parameters(list(want)))


def test_the_bridge_limits_follow_its_airframe(probe) -> None:
    import dataclasses

    from formation_core.flight import default_airframe
    from mavlink_bridge.bridge import PITCH_MAX_DEFAULT, PITCH_MIN_DEFAULT, Limits
    from mavlink_bridge.parameters import LimitParameters
    from rclpy.exceptions import ParameterException

    tight = dataclasses.replace(default_airframe(), bank_max=0.5)
    node = probe("bridge")
    values = declare_all(node, LimitParameters, context=tight)
    assert values.limits() == Limits(
        bank_max=0.5,
        n_max=tight.n_max,
        n_min=tight.n_min,
        pitch_max=PITCH_MAX_DEFAULT,
        pitch_min=PITCH_MIN_DEFAULT,
        throttle_max=1.0,
        throttle_min=tight.thrust_min / tight.thrust_max,
    )
    (bank,) = node.describe_parameters(["bank_max"])
    assert (bank.floating_point_range[0].from_value, bank.floating_point_range[0].to_value) == (0.01, 0.5)
    with pytest.raises(ParameterException, match="Parameter bank_max out of range"):
        declare_all(probe("bridge_wide", bank_max=0.6), LimitParameters, context=tight)


def test_contradictory_bridge_limits_are_refused_naming_them(probe) -> None:
    from formation_core.flight import default_airframe
    from mavlink_bridge.parameters import LimitParameters

    node = probe("bridge_crossed", load_factor_max=0.5, load_factor_min=0.8)
    values = declare_all(node, LimitParameters, context=default_airframe())
    with pytest.raises(ValueError, match=r"load_factor_min \(0.8\) must be < load_factor_max \(0.5\)"):
        values.limits()
