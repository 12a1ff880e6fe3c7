"""Build the core's control law from the planner's latched NominalFormation message."""

from __future__ import annotations

from formation_core.control import FormationLaw
from formation_core.simulator import build_law

from formation_ros.convert import NominalPlan


def law_from_plan(plan: NominalPlan, scenario, method: str) -> FormationLaw:
    """The FormationLaw of an agent node: exactly what the batch simulator builds (build_law)."""
    n = scenario.num_agents
    if plan.agent_ids != list(range(1, n + 1)):
        raise ValueError(f"agent_ids: the plan lists {plan.agent_ids}, the scenario has agents 1..{n}")
    return build_law(scenario, plan.stress, plan.leaders, method)
