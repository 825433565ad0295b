"""The cells of an evaluation grid: box mass [kg] x initial robot yaw [rad] x reset seed.

``paper`` is the scenario's grid (``Scenario.grid``, the paper's Sec. V), ``wide`` its wider one
(``Scenario.wide_grid``). A cell's seed drives the env's reset randomization (+-2 cm robot and object xy,
+-0.05 rad object yaw: ``EnvConfig``), so seeds of one (mass, yaw) pair are distinct episodes.
"""

from __future__ import annotations

from dataclasses import dataclass

from locoman.tasks.spec import ParameterGrid, Scenario

GRIDS: tuple[str, ...] = ("paper", "wide")


@dataclass(frozen=True, order=True)
class Cell:
    """One episode's reset: ``env.reset(seed=seed, options={"box_mass": ..., "robot_yaw": ...})``."""

    box_mass: float  # [kg]
    robot_yaw: float  # [rad]
    seed: int

    @property
    def options(self) -> dict[str, float]:
        return {"box_mass": self.box_mass, "robot_yaw": self.robot_yaw}

    @property
    def key(self) -> str:
        """A file-name-safe identifier, e.g. ``m5.0_yaw+0.60_s2``."""
        return f"m{self.box_mass:.1f}_yaw{self.robot_yaw:+.2f}_s{self.seed}"


def parameter_grid(scenario: Scenario, grid: str = "paper") -> ParameterGrid:
    """The scenario's ``paper`` or ``wide`` parameter grid."""
    if grid not in GRIDS:
        raise ValueError(f"unknown grid {grid!r}; valid: {list(GRIDS)}")
    if grid == "wide":
        if scenario.wide_grid is None:
            raise ValueError(f"scenario {scenario.name!r} has no wide grid; use grid='paper'")
        return scenario.wide_grid
    return scenario.grid


def grid_cells(scenario: Scenario, grid: str = "paper", seeds: int = 3) -> list[Cell]:
    """Every (box mass, yaw) pair of the grid, each with seeds ``0 .. seeds-1``, mass-major."""
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    return [Cell(float(m), float(y), s) for m, y in parameter_grid(scenario, grid) for s in range(seeds)]
