"""Scenario specifications: objects, subtasks, target placements, success predicates, parameter grids."""

from locoman.tasks.scenarios import BASKET_RETRIEVAL, SCENARIOS, TROLLEY_PUSHING, get_scenario
from locoman.tasks.spec import Scenario

__all__ = ["BASKET_RETRIEVAL", "SCENARIOS", "TROLLEY_PUSHING", "Scenario", "get_scenario"]
