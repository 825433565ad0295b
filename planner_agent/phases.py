"""Contact schedules: composable phases from which the trajectory optimization is built, and footstep plans.

A :class:`Phase` lasts ``n_nodes`` shooting nodes and lists the active contacts (:class:`ContactSpec`: which
frame, what kind, where) and the swinging feet (:class:`Swing`). A :class:`Schedule` is a list of phases;
``schedule + other`` concatenates them. Helpers build the usual phases (double support, one step, a walk from
a footstep plan); :func:`plan_footsteps` plans footsteps to a target base pose (position + yaw).

Contact kinds (paper Sec. IV-A): ``"patch"`` (a sole on a surface: 6-D wrench, friction cone and CoP limits),
``"prehensile"`` (a grasp: any wrench, no friction constraints) and ``"point"`` (a hand pushing on a surface:
force only, friction cone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

ContactKind = Literal["patch", "point", "prehensile"]
FRAMES = ("left_sole", "right_sole", "left_hand", "right_hand")
FOOT_OF = {"left": "left_sole", "right": "right_sole"}


class Pose2D(NamedTuple):
    """A planar pose: position (x, y) [m] and yaw [rad], world frame."""

    x: float
    y: float
    yaw: float


class Footstep(NamedTuple):
    """Where a sole lands: ``side`` ("left"/"right"), sole-centre position (x, y, z) [m] and yaw [rad]."""

    side: str
    pos: tuple[float, float, float]
    yaw: float


@dataclass(frozen=True)
class ContactSpec:
    """An active contact. ``pos``/``yaw``: where a patch contact is held (None: free, but fixed during the
    phase); ``obj``: the object of an interactive contact (None: the environment)."""

    frame: str
    kind: ContactKind = "patch"
    pos: tuple[float, float, float] | None = None
    yaw: float | None = None
    obj: str | None = None

    def __post_init__(self):
        if self.frame not in FRAMES:
            raise ValueError(f"unknown contact frame {self.frame!r}; valid: {list(FRAMES)}")
        if self.kind not in ("patch", "point", "prehensile"):
            raise ValueError(f"unknown contact kind {self.kind!r}; valid: patch, point, prehensile")


@dataclass(frozen=True)
class Swing:
    """A foot in the air, from ``start`` to ``end`` (footsteps), rising ``clearance`` [m] above the higher of
    the two at mid-phase."""

    frame: str
    start: Footstep
    end: Footstep
    clearance: float = 0.08


@dataclass(frozen=True)
class Phase:
    """``duration`` [s] over ``n_nodes`` shooting nodes (the time step of each node is a decision variable,
    bounded around ``duration / n_nodes``)."""

    name: str
    duration: float
    n_nodes: int
    contacts: tuple[ContactSpec, ...] = ()
    swings: tuple[Swing, ...] = ()

    def __post_init__(self):
        if self.n_nodes < 1 or self.duration <= 0:
            raise ValueError(f"phase {self.name!r}: needs n_nodes >= 1 and duration > 0")
        frames = [c.frame for c in self.contacts] + [s.frame for s in self.swings]
        if len(frames) != len(set(frames)):
            raise ValueError(f"phase {self.name!r}: a frame is both in contact and swinging, or listed twice")

    def contact(self, frame: str) -> ContactSpec | None:
        return next((c for c in self.contacts if c.frame == frame), None)


@dataclass(frozen=True)
class Schedule:
    phases: tuple[Phase, ...] = field(default_factory=tuple)

    def __add__(self, other: Schedule | Phase) -> Schedule:
        extra = (other,) if isinstance(other, Phase) else other.phases
        return Schedule(self.phases + extra)

    @property
    def n_nodes(self) -> int:
        return sum(p.n_nodes for p in self.phases)

    @property
    def duration(self) -> float:
        return sum(p.duration for p in self.phases)

    def node_phases(self) -> list[int]:
        """Phase index of every node."""
        return [i for i, p in enumerate(self.phases) for _ in range(p.n_nodes)]

    def active(self, frame: str) -> np.ndarray:
        """(n_nodes,) bool: whether ``frame`` is in contact at each node."""
        return np.array([self.phases[i].contact(frame) is not None for i in self.node_phases()])


def sole_pose(base: Pose2D, side: str, width: float, z: float = 0.0) -> Footstep:
    """The sole of ``side`` under a base pose, ``width`` [m] apart."""
    s = 1.0 if side == "left" else -1.0
    return Footstep(
        side, (base.x - s * width / 2 * math.sin(base.yaw), base.y + s * width / 2 * math.cos(base.yaw), z), base.yaw
    )


def plan_footsteps(
    start: Pose2D,
    goal: Pose2D,
    max_step: float = 0.25,
    max_turn: float = 0.3,
    width: float = 0.24,
    first: str = "left",
    z: float = 0.0,
) -> list[Footstep]:
    """Footsteps walking the base from ``start`` to ``goal``: the base advances in equal increments of at most
    ``max_step`` [m] and ``max_turn`` [rad]; each increment moves one foot (alternating, starting with
    ``first``) to its place under the new base pose; a last step brings the other foot alongside."""
    if first not in FOOT_OF:
        raise ValueError(f"first foot must be 'left' or 'right', got {first!r}")
    dist = math.hypot(goal.x - start.x, goal.y - start.y)
    dyaw = (goal.yaw - start.yaw + math.pi) % (2 * math.pi) - math.pi
    n = max(1, math.ceil(dist / max_step - 1e-9), math.ceil(abs(dyaw) / max_turn - 1e-9))
    steps, side = [], first
    for k in range(1, n + 1):
        a = k / n
        base = Pose2D(start.x + a * (goal.x - start.x), start.y + a * (goal.y - start.y), start.yaw + a * dyaw)
        steps.append(sole_pose(base, side, width, z))
        side = "right" if side == "left" else "left"
    steps.append(sole_pose(Pose2D(goal.x, goal.y, start.yaw + dyaw), side, width, z))
    return steps


def double_support(
    duration: float,
    n_nodes: int,
    left: Footstep | None = None,
    right: Footstep | None = None,
    name: str = "double_support",
) -> Phase:
    return Phase(
        name,
        duration,
        n_nodes,
        (
            ContactSpec("left_sole", "patch", left.pos if left else None, left.yaw if left else None),
            ContactSpec("right_sole", "patch", right.pos if right else None, right.yaw if right else None),
        ),
    )


def single_support(
    name: str, duration: float, n_nodes: int, stance: Footstep, start: Footstep, end: Footstep, clearance: float
) -> Phase:
    """One step: the sole of ``stance`` holds its footstep while the other swings from ``start`` to ``end``."""
    if start.side != end.side or start.side == stance.side:
        raise ValueError(
            f"phase {name!r}: the swing must move the other foot than {stance.side!r} between its own steps"
        )
    return Phase(
        name,
        duration,
        n_nodes,
        (ContactSpec(FOOT_OF[stance.side], "patch", stance.pos, stance.yaw),),
        (Swing(FOOT_OF[start.side], start, end, clearance),),
    )


def walk(
    start_left: Footstep,
    start_right: Footstep,
    footsteps: list[Footstep],
    step_duration: float = 0.5,
    nodes_per_step: int = 8,
    double_support_duration: float = 0.2,
    nodes_per_double_support: int = 3,
    clearance: float = 0.08,
) -> Schedule:
    """Alternating single-support (one swing) and double-support phases through ``footsteps``."""
    current = {"left": start_left, "right": start_right}
    sched = Schedule()
    for i, step in enumerate(footsteps):
        stance = current["right" if step.side == "left" else "left"]
        sched = sched + single_support(
            f"step{i}_{step.side}", step_duration, nodes_per_step, stance, current[step.side], step, clearance
        )
        current[step.side] = step
        sched = sched + double_support(
            double_support_duration, nodes_per_double_support, current["left"], current["right"], name=f"ds{i}"
        )
    return sched
