"""formation_ros.params tables: a node_parameters class, declare_all on an in-process node, the
table checks at import time, and the markdown the docs are generated from."""

from __future__ import annotations

import dataclasses

import pytest
from formation_ros.params import (
    Derived,
    ParameterError,
    declare_all,
    markdown_table,
    node_parameters,
    param,
    specs,
)
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter


@node_parameters
class Probe:
    """A table with one parameter of each kind."""

    mode: str = param("lockstep", "time mode", choices=("lockstep", "realtime"))
    period: float = param(0.25, "resend period [s]", min_value=0.01, max_value=5.0)
    count: int = param(3, "how many", min_value=0)
    verbose: bool = param(False, "say more")
    path: str = param("", "a file; '' = none")


#: Stand-in for the bridge's airframe: Derived defaults and bounds read it.
@dataclasses.dataclass(frozen=True)
class Limits:
    top: float


TOP = Derived("the context's top", lambda c: c.top)


@node_parameters
class DerivedProbe:
    ceiling: float = param(TOP, "at most the context's top", min_value=0.0, max_value=TOP)


@pytest.fixture
def make_node():
    """make_node(**overrides): an rclpy node with these parameter overrides (not declared)."""
    import rclpy

    rclpy.init()
    nodes = []

    def make(**overrides):
        node = rclpy.create_node(
            f"param_tables_probe_{len(nodes)}",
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


# ------------------------------------------------------------------------------ declare_all
def test_declare_all_returns_the_values_as_a_frozen_instance(make_node) -> None:
    values = declare_all(make_node(mode="realtime", count=7), Probe)
    assert values == Probe(mode="realtime", period=0.25, count=7, verbose=False, path="")
    with pytest.raises(dataclasses.FrozenInstanceError):
        values.mode = "lockstep"  # type: ignore[misc]


def test_every_parameter_is_described_as_its_table_says(make_node) -> None:
    node = make_node()
    declare_all(node, Probe)
    mode, period, count, verbose, path = node.describe_parameters(["mode", "period", "count", "verbose", "path"])
    assert all(d.read_only for d in (mode, period, count, verbose, path))
    assert (mode.type, mode.description, mode.additional_constraints) == (
        ParameterType.PARAMETER_STRING,
        "time mode",
        "one of: lockstep, realtime",
    )
    assert period.type == ParameterType.PARAMETER_DOUBLE
    assert [(r.from_value, r.to_value) for r in period.floating_point_range] == [(0.01, 5.0)]
    assert count.type == ParameterType.PARAMETER_INTEGER
    assert [(r.from_value, r.to_value) for r in count.integer_range] == [(0, 2**31 - 1)]
    assert verbose.type == ParameterType.PARAMETER_BOOL and not verbose.integer_range
    assert path.description == "a file; '' = none" and not path.additional_constraints


def test_a_value_outside_its_choices_is_a_parameter_error_naming_it(make_node) -> None:
    with pytest.raises(ParameterError, match=r"parameter mode: must be one of \['lockstep', 'realtime'\], got 'x'"):
        declare_all(make_node(mode="x"), Probe)


@pytest.mark.parametrize(("name", "value"), [("period", 9.0), ("period", 0.0), ("count", -1)])
def test_a_value_out_of_range_is_refused_naming_it(make_node, name, value) -> None:
    # the range is in the descriptor: rclpy refuses the value itself (formation_ros.run: exit 2, one line)
    with pytest.raises(ParameterException, match=rf"Parameter {name} out of range"):
        declare_all(make_node(**{name: value}), Probe)


def test_a_value_of_the_wrong_type_is_refused_naming_it(make_node) -> None:
    with pytest.raises(ParameterException, match=r"'period' to '1' of type 'INTEGER', expecting type 'DOUBLE'"):
        declare_all(make_node(period=1), Probe)


def test_a_derived_default_and_range_come_from_the_context(make_node) -> None:
    node = make_node()
    assert declare_all(node, DerivedProbe, context=Limits(top=2.5)).ceiling == 2.5
    (d,) = node.describe_parameters(["ceiling"])
    assert [(r.from_value, r.to_value) for r in d.floating_point_range] == [(0.0, 2.5)]
    with pytest.raises(ParameterException, match=r"Parameter ceiling out of range"):
        declare_all(make_node(ceiling=3.0), DerivedProbe, context=Limits(top=2.5))


def test_a_derived_parameter_without_a_context_is_refused(make_node) -> None:
    with pytest.raises(TypeError, match=r"parameter ceiling: its default or range depends on a context"):
        declare_all(make_node(), DerivedProbe)


def test_a_context_that_puts_a_default_outside_its_range_is_a_parameter_error(make_node) -> None:
    @node_parameters
    class Floor:
        floor: float = param(TOP, "at least 1", min_value=1.0)

    with pytest.raises(ParameterError, match=r"parameter floor: default 0.5 is outside \[1.0, None\]"):
        declare_all(make_node(), Floor, context=Limits(top=0.5))


def test_an_integral_context_value_is_a_double_for_a_float_parameter(make_node) -> None:
    node = make_node()
    value = declare_all(node, DerivedProbe, context=Limits(top=2)).ceiling  # type: ignore[arg-type]
    assert isinstance(value, float) and value == 2.0
    assert node.describe_parameters(["ceiling"])[0].type == ParameterType.PARAMETER_DOUBLE


# ------------------------------------------------------------------------------ the table itself
def test_specs_list_the_fields_in_order_with_their_types() -> None:
    got = [(s.name, s.type, s.default, s.choices, s.min_value, s.max_value) for s in specs(Probe)]
    assert got == [
        ("mode", str, "lockstep", ("lockstep", "realtime"), None, None),
        ("period", float, 0.25, None, 0.01, 5.0),
        ("count", int, 3, None, 0, None),
        ("verbose", bool, False, None, None, None),
        ("path", str, "", None, None, None),
    ]


def _define(annotation: str, field_text: str) -> type:
    namespace: dict = {"param": param, "node_parameters": node_parameters}
    exec(f"@node_parameters\nclass Bad:\n    x: {annotation} = {field_text}\n", namespace)
    return namespace["Bad"]


@pytest.mark.parametrize(
    ("annotation", "field_text", "why"),
    [
        ("float", "param(-1.0, 'd', min_value=0.0)", r"parameter x: default -1.0 is outside \[0.0, None\]"),
        ("int", "param(5, 'd', max_value=3)", r"parameter x: default 5 is outside \[None, 3\]"),
        ("str", "param('c', 'd', choices=('a', 'b'))", r"parameter x: default 'c' is not one of \['a', 'b'\]"),
        ("int", "param(1.5, 'd')", r"parameter x: default 1.5 is not of type int"),
        ("bool", "param(0, 'd')", r"parameter x: default 0 is not of type bool"),
        ("int", "param(True, 'd')", r"parameter x: default True is not of type int"),
        ("float", "param(1.0, 'd', choices=('a',))", r"parameter x: choices need a str parameter"),
        ("str", "param('a', 'd', min_value=0)", r"parameter x: a range needs an int or float parameter"),
        ("list", "param('a', 'd')", r"parameter x: type must be one of bool, int, float, str"),
        ("str", "param('a', '')", r"parameter x: a description is required"),
        ("str", "'a'", r"Bad.x: not a parameter \(make the field with param"),
    ],
)
def test_a_bad_table_fails_when_it_is_defined(annotation: str, field_text: str, why: str) -> None:
    with pytest.raises(TypeError, match=why):
        _define(annotation, field_text)


def test_the_markdown_table_lists_every_parameter() -> None:
    assert markdown_table(Probe).splitlines() == [
        "| parameter | type | default | range / choices | description |",
        "|---|---|---|---|---|",
        "| `mode` | string | `lockstep` | `lockstep`, `realtime` | time mode |",
        "| `period` | double | 0.25 | 0.01 .. 5.0 | resend period [s] |",
        "| `count` | integer | 3 | >= 0 | how many |",
        "| `verbose` | bool | false |  | say more |",
        "| `path` | string | `''` |  | a file; '' = none |",
    ]


def test_the_markdown_table_shows_derived_values_for_a_context() -> None:
    row = markdown_table(DerivedProbe, context=Limits(top=2.0), context_label="test limits").splitlines()[2]
    assert row == (
        "| `ceiling` | double | the context's top (2.0 for the test limits) | "
        "0.0 .. the context's top (2.0 for the test limits) | at most the context's top |"
    )
    assert markdown_table(DerivedProbe).splitlines()[2].startswith("| `ceiling` | double | the context's top | 0.0 ..")


def test_markdown_cells_escape_column_breaks_and_tags() -> None:
    @node_parameters
    class Odd:
        ns: str = param("", "namespace /uav<id> | other")

    assert markdown_table(Odd).splitlines()[2] == "| `ns` | string | `''` |  | namespace /uav&lt;id> \\| other |"
