"""Informative path planners: one interface (:class:`Planner`), one registry, one termination.

``get_planner(name, **params).plan(problem, Termination(...), seed)`` returns a
:class:`PlanResult`; :func:`plan_multistart` keeps the best of several restarts by M_K.
"""

from .base import (
    Planner,
    PlanResult,
    Termination,
    default_iterations,
    get_planner,
    plan_multistart,
    planner_names,
)

__all__ = ["PlanResult", "Planner", "Termination", "default_iterations", "get_planner",
           "plan_multistart", "planner_names"]
