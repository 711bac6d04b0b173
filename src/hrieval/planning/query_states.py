"""Start and goal states of an OMPL problem, as the Python planners (SPARS, PRM, PRMstar) read them.

Starts come from ``getPlannerInputStates().nextStart()``: ``ProblemDefinition.getStartState(i)`` returns a
state that dies with its Python handle in the nanobind bindings (a crash). Goals: every state of a
``GoalStates``, the state of a ``GoalState``, or up to ``max_samples`` samples of a sampleable goal region.
"""

from __future__ import annotations

from typing import Any

from ompl import base as ob

OmplStatus = Any
"""An ``ompl.base.PlannerStatus.StatusType`` value (OMPL ships no types)."""


def query_states(
    planner: ob.Planner, pdef: ob.ProblemDefinition, si: ob.SpaceInformation, *, max_samples: int = 100
) -> tuple[list[Any], list[Any]] | None:
    """(start states, goal states) of ``pdef``, or None when the goal type is not one of the above."""
    pis = planner.getPlannerInputStates()
    pis.update()
    pis.restart()
    starts: list[Any] = []  # ompl.base.State
    while (st := pis.nextStart()) is not None:
        starts.append(st)
    goal = pdef.getGoal()
    if hasattr(goal, "getStateCount"):  # GoalStates
        return starts, [goal.getState(i) for i in range(goal.getStateCount())]
    if isinstance(goal, ob.GoalState):
        return starts, [goal.getState()]
    if hasattr(goal, "sampleGoal") and hasattr(goal, "maxSampleCount"):
        goals = []
        for _ in range(min(int(goal.maxSampleCount()), max_samples)):
            st = si.allocState()
            goal.sampleGoal(st)
            goals.append(st)
        return starts, goals
    return None
