"""formation_ros.params (declare with descriptors, reject_changes), .ids (id sets on a command
line) and .plan (the agent's control law from the planner's message), tested directly."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from formation_core.affine import check_formation
from formation_core.scenario import load_scenario
from formation_core.simulator import build_law
from formation_ros.convert import nominal_from_msg, nominal_to_msg
from formation_ros.ids import format_ids, parse_ids, uav_cli_args
from formation_ros.params import ParameterError, declare, reject_changes
from formation_ros.plan import law_from_plan
from rclpy.parameter import Parameter

from formation_msgs.msg import NominalFormation

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "phase1.yaml"


# ---------------------------------------------------------------------------------------- ids
@pytest.mark.parametrize(
    ("text", "ids"), [("1-3,7", [1, 2, 3, 7]), ("5", [5]), (" 2 , 4-5 ,", [2, 4, 5]), ("10-12", [10, 11, 12])]
)
def test_id_sets_parse_and_print_back(text: str, ids: list[int]) -> None:
    assert parse_ids(text) == ids
    assert parse_ids(format_ids(ids)) == ids


def test_format_ids_joins_runs() -> None:
    assert format_ids([7, 1, 2, 3, 9, 10]) == "1-3,7,9-10"
    assert format_ids([]) == ""


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("0", "1-based"),
        ("3-1", "ascending"),
        ("1,1", "duplicates"),
        ("1-3,2", "duplicates"),
        ("a", "1-3,7"),
        ("", "at least one"),
    ],
)
def test_bad_id_sets_are_refused_with_the_reason(text: str, why: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=why):
        parse_ids(text)


def test_uav_cli_args_give_namespace_and_id() -> None:
    assert uav_cli_args(4) == ["--ros-args", "-r", "__ns:=/uav4", "-p", "agent_id:=4"]


# ---------------------------------------------------------------------------------------- params
@pytest.fixture
def node():
    import rclpy

    rclpy.init()
    node = rclpy.create_node(
        "params_probe",
        parameter_overrides=[Parameter("mode", value="realtime"), Parameter("rate", value=-1.0)],
        automatically_declare_parameters_from_overrides=False,
    )
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_declare_returns_the_value_and_describes_it(node) -> None:
    assert declare(node, "mode", "lockstep", "time mode", choices=("lockstep", "realtime")) == "realtime"
    assert declare(node, "period", 0.25, "resend period [s]", min_value=0.01, max_value=5.0) == 0.25
    assert declare(node, "count", 3, "how many", min_value=0) == 3
    d = node.describe_parameters(["mode", "period", "count"])
    assert (
        d[0].description == "time mode"
        and d[0].read_only
        and d[0].additional_constraints == "one of: lockstep, realtime"
    )
    assert (d[1].floating_point_range[0].from_value, d[1].floating_point_range[0].to_value) == (0.01, 5.0)
    assert d[2].integer_range[0].from_value == 0


def test_a_value_out_of_range_or_choices_names_the_parameter(node) -> None:
    from rclpy.exceptions import ParameterException

    # a range goes into the descriptor: rclpy refuses the value itself (run.py: exit 2, one line)
    with pytest.raises(ParameterException, match=r"rate out of range Min: 0.0"):
        declare(node, "rate", 20.0, "rate [Hz]", min_value=0.0)
    with pytest.raises(ParameterError, match=r"parameter mode: must be one of \['a', 'b'\], got 'realtime'"):
        declare(node, "mode", "a", "x", choices=("a", "b"))


def test_reject_changes_refuses_with_a_reason_but_lets_use_sim_time_pass(node) -> None:
    declare(node, "period", 0.25, "resend period [s]", read_only=False)
    reject_changes(node)
    result = node.set_parameters([Parameter("period", value=0.5)])[0]
    assert not result.successful and "period: fixed at start-up" in result.reason
    assert node.set_parameters([Parameter("use_sim_time", value=False)])[0].successful
    assert node.get_parameter("period").value == 0.25


# ---------------------------------------------------------------------------------------- plan
def _plan(sc, agent_ids):
    stress = check_formation(sc.nominal, sc.edges, sc.leaders).stress
    msg = nominal_to_msg(
        NominalFormation(), scenario=sc.name, method="proposed", agent_ids=agent_ids, nominal=sc.nominal,
        edges=sc.edges, leaders=sc.leaders, stress=stress, agent_radius=sc.agent_radius,
        tracking_tolerance=sc.tracking_tolerance, dt=sc.dt, t=0.0,
    )  # fmt: skip
    return nominal_from_msg(msg), stress


def test_the_agents_law_is_the_batch_simulators() -> None:
    sc = load_scenario(SCENARIO)
    plan, stress = _plan(sc, range(1, sc.num_agents + 1))
    law = law_from_plan(plan, sc, "proposed")
    want = build_law(sc, stress, list(sc.leaders), "proposed")
    for field in dataclasses.fields(want):
        got, expected = getattr(law, field.name), getattr(want, field.name)
        if isinstance(expected, np.ndarray):
            np.testing.assert_allclose(got, expected, atol=1e-12, err_msg=field.name)
        else:
            assert got == expected, field.name


def test_a_plan_for_other_agents_is_refused() -> None:
    sc = load_scenario(SCENARIO)
    plan, _ = _plan(sc, range(2, sc.num_agents + 2))
    with pytest.raises(ValueError, match=r"agent_ids: the plan lists \[2, .*8\], the scenario has agents 1..7"):
        law_from_plan(plan, sc, "proposed")
