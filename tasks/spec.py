"""Scenario specifications as data: objects, subtasks, target placements and parameter grids.

Frames and units: world frame is z up with the floor at z = 0; positions in metres, yaw in radians about
world z, masses in kilograms. An object's ``pos`` is the position of its body frame; for every object the body
frame sits at the centre of the object's footprint on its support surface (so ``pos[2]`` is the height of the
surface it rests on), x forward, y left.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

EndEffector = Literal["left_hand", "right_hand", "left_foot", "right_foot"]


@dataclass(frozen=True)
class BoxObject:
    """A solid movable box (free joint) with uniform density.

    size: full extents (x, y, z) [m]; mass [kg]; friction: sliding friction coefficient [-].
    """

    name: str
    size: tuple[float, float, float]
    mass: float
    pos: tuple[float, float, float]
    yaw: float = 0.0
    friction: float = 0.8
    rgba: tuple[float, float, float, float] = (0.75, 0.55, 0.33, 1.0)

    @property
    def inertia(self) -> np.ndarray:
        """Principal moments of inertia of a solid box about its centre [kg m^2], shape (3,)."""
        x, y, z = self.size
        return self.mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])

    def inertia_for_mass(self, mass: float) -> np.ndarray:
        """Principal moments for the same geometry with another mass [kg m^2], shape (3,)."""
        return self.inertia * (mass / self.mass)


@dataclass(frozen=True)
class BasketObject:
    """An open laundry basket: a floor plate and four walls of thickness ``wall`` [m], uniform density.

    size: outer extents (x, y, z) [m]. The two side walls (+-y) carry the grasp points at their rim centres.
    """

    name: str
    size: tuple[float, float, float]
    mass: float
    pos: tuple[float, float, float]
    yaw: float = 0.0
    wall: float = 0.012
    friction: float = 0.9
    rgba: tuple[float, float, float, float] = (0.25, 0.45, 0.8, 1.0)

    def plates(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(centre in the body frame, half extents) of the five plates [m]."""
        x, y, z = (s / 2 for s in self.size)
        w = self.wall / 2
        return [
            (np.array([0, 0, w]), np.array([x, y, w])),  # floor
            (np.array([x - w, 0, z]), np.array([w, y, z])),  # front wall
            (np.array([-x + w, 0, z]), np.array([w, y, z])),  # back wall
            (np.array([0, y - w, z]), np.array([x - 2 * w, w, z])),  # left wall
            (np.array([0, -y + w, z]), np.array([x - 2 * w, w, z])),  # right wall
        ]

    def grasp_points(self) -> np.ndarray:
        """Rim centres of the left and right walls in the body frame [m], shape (2, 3)."""
        return np.array([[0, self.size[1] / 2, self.size[2]], [0, -self.size[1] / 2, self.size[2]]])


@dataclass(frozen=True)
class TableObject:
    """A fixed table: top plate of ``top_size`` (x, y, thickness) whose upper surface is at ``height``."""

    name: str
    top_size: tuple[float, float, float]
    height: float
    pos: tuple[float, float]
    yaw: float = 0.0
    leg_radius: float = 0.025
    rgba: tuple[float, float, float, float] = (0.55, 0.4, 0.3, 1.0)


@dataclass(frozen=True)
class ShelfObject:
    """A fixed shelf cabinet of outer ``size`` (x depth, y width, z height): two side panels, a back panel and
    boards; its top board's upper surface is at ``size[2]``. The front (+x in the shelf frame) is open."""

    name: str
    size: tuple[float, float, float]
    pos: tuple[float, float]
    yaw: float = 0.0
    board: float = 0.025
    num_boards: int = 4
    rgba: tuple[float, float, float, float] = (0.85, 0.85, 0.8, 1.0)


@dataclass(frozen=True)
class TrolleyObject:
    """A push trolley on four real wheels (free-joint chassis).

    The platform (``platform_size`` x, y, thickness) has its upper surface at ``platform_height``; the handle
    is a horizontal bar of radius ``handle_radius`` at ``handle_height`` behind the platform's rear edge (-x),
    carried by two posts. Rear wheels only spin about a fixed axle; front wheels sit on casters that swivel
    freely about a vertical axis with ``caster_trail`` between the swivel axis and the wheel centre, so the
    chassis rolls along its heading and cannot slide sideways (the nonholonomic chassis of the paper).
    """

    name: str
    platform_size: tuple[float, float, float]
    platform_height: float
    mass: float
    pos: tuple[float, float]
    yaw: float = 0.0
    wheel_radius: float = 0.06
    wheel_width: float = 0.03
    wheel_mass: float = 0.3
    wheel_inset: float = 0.06
    caster_trail: float = 0.035
    handle_height: float = 0.95
    handle_width: float = 0.5
    handle_radius: float = 0.015
    handle_offset: float = 0.06
    friction: float = 0.8
    rgba: tuple[float, float, float, float] = (0.3, 0.3, 0.35, 1.0)

    def wheels(self) -> tuple[tuple[str, float, float, bool], ...]:
        """(name, x, y, caster) of the four wheels: each wheel's centre (a caster's at its neutral swivel, trailing
        its swivel axis at x + ``caster_trail``) in the chassis frame [m], inset from the platform's corners."""
        wx, wy = self.platform_size[0] / 2 - self.wheel_inset, self.platform_size[1] / 2 - self.wheel_inset
        return (
            ("rear_left", -wx, wy, False),
            ("rear_right", -wx, -wy, False),
            ("front_left", wx, wy, True),
            ("front_right", wx, -wy, True),
        )

    def handle_grasp_points(self) -> np.ndarray:
        """Left and right hand grasp points on the handle in the chassis frame [m], shape (2, 3)."""
        x = -self.platform_size[0] / 2 - self.handle_offset
        y = 0.35 * self.handle_width
        return np.array([[x, y, self.handle_height], [x, -y, self.handle_height]])


@dataclass(frozen=True)
class Placement:
    """Target placement of an object: position of its body frame [m] and yaw [rad], with tolerances."""

    object: str
    pos: tuple[float, float, float]
    yaw: float
    pos_tolerance: float = 0.10
    yaw_tolerance: float = 0.30


@dataclass(frozen=True)
class Subtask:
    """One step of the long-horizon plan.

    name: the flag reported in ``info`` when the subtask's predicate holds;
    prompt: the short instruction as the paper phrases it (the first word is the predicate verb);
    contacts: the end effectors in contact with objects or surfaces during the subtask;
    target: where the manipulated object must end up, when the subtask places something.
    """

    name: str
    prompt: str
    obj: str
    contacts: tuple[EndEffector, ...]
    target: Placement | None = None


@dataclass(frozen=True)
class ParameterGrid:
    """The paper's experiment grid: box masses [kg] x initial robot yaws [rad]."""

    box_masses: tuple[float, ...]
    robot_yaws: tuple[float, ...]

    def __iter__(self):
        return ((m, y) for m in self.box_masses for y in self.robot_yaws)

    def __len__(self) -> int:
        return len(self.box_masses) * len(self.robot_yaws)


@dataclass(frozen=True)
class Scenario:
    """A long-horizon loco-manipulation scenario.

    robot_start: initial pelvis (x, y) [m]; the initial yaw comes from the reset options / grid.
    manipulated_box: name of the box whose mass the grid varies.
    grid: the paper's experiment grid; wide_grid: a wider one for evaluation (``locoman eval --grid wide``).
    """

    name: str
    description: str
    objects: tuple[BoxObject | BasketObject | TableObject | ShelfObject | TrolleyObject, ...]
    subtasks: tuple[Subtask, ...]
    grid: ParameterGrid
    manipulated_box: str
    robot_start: tuple[float, float] = (0.0, 0.0)
    scene_camera_pos: tuple[float, float, float] = (2.5, -1.5, 1.8)
    scene_camera_target: tuple[float, float, float] = (1.0, 0.0, 0.5)
    scene_camera_fovy: float = 60.0
    extras: dict = field(default_factory=dict)
    wide_grid: ParameterGrid | None = None

    def object(self, name: str):
        """The object called ``name``; ``KeyError`` lists the valid names."""
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(f"scenario {self.name!r} has no object {name!r}; objects: {[o.name for o in self.objects]}")

    @property
    def movable_objects(self) -> tuple:
        """Objects with a free joint (observed by the envs), in scenario order."""
        return tuple(o for o in self.objects if isinstance(o, BoxObject | BasketObject | TrolleyObject))

    @property
    def subtask_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.subtasks)

    @property
    def prompts(self) -> tuple[str, ...]:
        """The ordered high-level plan P of the paper (one short prompt per subtask)."""
        return tuple(s.prompt for s in self.subtasks)
