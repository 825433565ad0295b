"""Contact schedules: composable phases from which the trajectory optimization is built, and footstep plans.

A :class:`Phase` lasts ``n_nodes`` shooting nodes and lists the active contacts (:class:`ContactSpec`: which
frame, what kind, where) and the swinging feet (:class:`Swing`). A :class:`Schedule` is a list of phases;
``schedule + other`` concatenates them. Helpers build the usual phases (double support, one step, a walk from
a footstep plan); :func:`plan_footsteps` plans footsteps to a target base pose (position + yaw).

Contact kinds (paper Sec. IV-A): ``"patch"`` (a sole on a surface: 6-D wrench, friction cone and CoP limits),
``"grip"`` (a palm pressing a face of an object, eqs. 4 and 6: the G1's fingerless hands hold by friction, the
force in a friction pyramid about the face normal, a bounded moment), ``"prehensile"`` (a grasp: any wrench, no
friction constraints, the paper's handle grasp) and ``"point"`` (a palm sphere pushing on a trolley's handle bar:
force only, in a friction pyramid about the bar's normal, torsion). A hand contact on an object names it (``obj``)
and the grasp point relative to the object's centre (``pos``, world-aligned: the objects keep their orientation;
on a trolley, in its chassis frame).

Objects (:class:`ObjectSupport`): per phase, how each object of the problem is supported: ``"resting"`` on its
support (a support force, no motion; a trolley parked), ``"carried"`` by the hands that hold it (free, its weight
on the palms), optionally held at a height ``target_z``, or ``"rolling"`` (a trolley on its chassis, eq. 7),
optionally pushed at least ``push`` [m] along its start heading by the phase's end.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

ContactKind = Literal["patch", "grip", "point", "prehensile"]
CONTACT_KINDS = ("patch", "grip", "point", "prehensile")
SupportMode = Literal["resting", "carried", "rolling"]
SUPPORT_MODES = ("resting", "carried", "rolling")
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
    phase); ``obj``: the object of an interactive contact (None: the environment), then ``pos`` is the grasp
    point relative to the object's centre [m]."""

    frame: str
    kind: ContactKind = "patch"
    pos: tuple[float, float, float] | None = None
    yaw: float | None = None
    obj: str | None = None

    def __post_init__(self):
        if self.frame not in FRAMES:
            raise ValueError(f"unknown contact frame {self.frame!r}; valid: {list(FRAMES)}")
        if self.kind not in CONTACT_KINDS:
            raise ValueError(f"unknown contact kind {self.kind!r}; valid: {list(CONTACT_KINDS)}")
        if self.obj is not None and self.pos is None:
            raise ValueError(f"contact {self.frame} on {self.obj!r} needs its grasp point pos (object frame)")


@dataclass(frozen=True)
class ObjectSupport:
    """How object ``obj`` is supported during a phase: ``"resting"`` (on its support: a support force at its
    centre, no motion; a trolley parked), ``"carried"`` (by the hands in contact with it) or ``"rolling"`` (a
    trolley on its wheels); ``target_z``: hold a carried object's centre at this height [m] (a cost over the
    phase, and ``>=`` at the phase's last node); ``push``: a rolling trolley's displacement along its start
    heading at the phase's last node is at least this [m]; ``pos`` (centre, world [m]) and ``yaw`` [rad]: where a
    resting object rests (None: its start pose), e.g. placed on a trolley. ``ramp``: the cost's reference height
    moves from where the object was at the phase's start (the previous phase's ``target_z``, or its start pose) to
    ``target_z`` over the phase by a minimum-jerk profile (:func:`min_jerk`) instead of being ``target_z`` at every
    node: with the fixed reference the S2 place dropped the box 0.2 m in the lowering's first 0.25 s interval, faster
    than the tracker follows (its waist then saturated). ``drag`` [N]: a resting object's support holds it
    horizontally with at most this force along each world axis (None: unbounded, a fixed support such as a table;
    a box on a trolley's deck, which rolls under a push, takes hardly any: the robot cannot lean on it)."""

    obj: str
    mode: SupportMode = "resting"
    target_z: float | None = None
    push: float | None = None
    pos: tuple[float, float, float] | None = None
    yaw: float | None = None
    ramp: bool = False
    drag: float | None = None

    def __post_init__(self):
        if self.mode not in SUPPORT_MODES:
            raise ValueError(f"object {self.obj!r}: unknown support mode {self.mode!r}; valid: {list(SUPPORT_MODES)}")
        if self.drag is not None and (self.mode != "resting" or self.drag < 0):
            raise ValueError(f"object {self.obj!r}: drag is a resting support's bound >= 0 [N], got {self.drag!r}")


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
    bounded around ``duration / n_nodes``); ``objects``: the support of each object of the problem (objects not
    listed keep the support of the previous phase, resting at first); ``arm_posture``: the arm joints'
    reference (14,) [rad] of Table I's posture term in this phase (None: the start configuration's)."""

    name: str
    duration: float
    n_nodes: int
    contacts: tuple[ContactSpec, ...] = ()
    swings: tuple[Swing, ...] = ()
    objects: tuple[ObjectSupport, ...] = ()
    arm_posture: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.n_nodes < 1 or self.duration <= 0:
            raise ValueError(f"phase {self.name!r}: needs n_nodes >= 1 and duration > 0")
        frames = [c.frame for c in self.contacts] + [s.frame for s in self.swings]
        if len(frames) != len(set(frames)):
            raise ValueError(f"phase {self.name!r}: a frame is both in contact and swinging, or listed twice")

    def contact(self, frame: str) -> ContactSpec | None:
        return next((c for c in self.contacts if c.frame == frame), None)

    def support(self, obj: str) -> ObjectSupport | None:
        return next((o for o in self.objects if o.obj == obj), None)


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

    def phase_starts(self) -> np.ndarray:
        """(n_phases + 1,) the first node of every phase, then ``n_nodes``."""
        return np.cumsum([0] + [p.n_nodes for p in self.phases])

    def frames(self) -> tuple[str, ...]:
        """The contact frames in contact in some phase, in :data:`FRAMES` order."""
        return tuple(f for f in FRAMES if any(p.contact(f) for p in self.phases))

    def grasps(self) -> tuple[tuple[str, str], ...]:
        """The (hand frame, object) pairs in contact in some phase."""
        pairs = {(c.frame, c.obj) for p in self.phases for c in p.contacts if c.obj is not None}
        return tuple(sorted(pairs))

    def supports(self, objects: tuple[str, ...]) -> list[dict[str, ObjectSupport]]:
        """Per phase, the support of every object in ``objects`` (carried over from the previous phase when a
        phase does not list it; resting at first)."""
        current = {o: ObjectSupport(o) for o in objects}
        out = []
        for p in self.phases:
            for s in p.objects:
                if s.obj not in current:
                    raise ValueError(f"phase {p.name!r} supports unknown object {s.obj!r}; valid: {list(objects)}")
                current[s.obj] = s
            out.append(dict(current))
        return out

    def sole_targets(self) -> dict[str, list[tuple[Footstep, np.ndarray | None]]]:
        """Per sole and node: the footstep it stands on and None, or (swinging) the footstep it is heading to
        and its swing reference (x, y, z, z_lb) of :func:`swing_reference`."""
        out: dict[str, list] = {f: [] for f in FOOT_OF.values()}
        starts = self.phase_starts()
        for k, i in enumerate(self.node_phases()):
            ph = self.phases[i]
            for side, f in FOOT_OF.items():
                spec = ph.contact(f)
                if spec is not None:
                    out[f].append((Footstep(side, spec.pos, spec.yaw), None))
                    continue
                sw = next((s for s in ph.swings if s.frame == f), None)
                if sw is None:
                    raise ValueError(f"phase {ph.name!r}: sole {f} is neither in contact nor swinging")
                out[f].append((sw.end, swing_reference(sw, (k - starts[i] + 1) / (ph.n_nodes + 1))))
        return out


def min_jerk(s: float) -> float:
    """The minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 at phase fraction ``s`` in [0, 1] (zero velocity and
    acceleration at both ends)."""
    s = float(np.clip(s, 0.0, 1.0))
    return s**3 * (10 - 15 * s + 6 * s * s)


def swing_progress(s: float) -> float:
    """The horizontal progress of a swing at phase fraction ``s`` in (0, 1): a smoothstep from 0 at s = 0.2 to 1 at
    s = 0.8."""
    u = float(np.clip((s - 0.2) / 0.6, 0.0, 1.0))
    return u * u * (3 - 2 * u)


def swing_reference(swing: Swing, s: float) -> np.ndarray:
    """The swing profile at phase fraction ``s`` in (0, 1): (x, y, z, z_lb). The foot first rises (horizontal
    progress follows a smoothstep between s = 0.2 and 0.8), peaks ``clearance`` above the higher footstep at
    mid-swing and descends; ``z_lb`` is the higher footstep plus half the clearance for s in [0.3, 0.7] (else no
    bound)."""
    a, b = np.asarray(swing.start.pos, float), np.asarray(swing.end.pos, float)
    u = swing_progress(s)
    xy = a[:2] + u * (b[:2] - a[:2])
    top = max(a[2], b[2]) + swing.clearance
    z = (a[2] if s <= 0.5 else b[2]) + (top - (a[2] if s <= 0.5 else b[2])) * np.sin(np.pi * s)
    z_lb = max(a[2], b[2]) + 0.5 * swing.clearance if 0.3 <= s <= 0.7 else -1e3
    return np.array([xy[0], xy[1], z, z_lb])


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
    hands: tuple[ContactSpec, ...] = (),
    objects: tuple[ObjectSupport, ...] = (),
    arm_posture: tuple[float, ...] | None = None,
) -> Phase:
    """Both soles on their footsteps, and ``hands`` (contacts on objects) if any."""
    return Phase(
        name,
        duration,
        n_nodes,
        (
            ContactSpec("left_sole", "patch", left.pos if left else None, left.yaw if left else None),
            ContactSpec("right_sole", "patch", right.pos if right else None, right.yaw if right else None),
            *hands,
        ),
        objects=objects,
        arm_posture=arm_posture,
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


def with_contacts(
    schedule: Schedule, hands: tuple[ContactSpec, ...], objects: tuple[ObjectSupport, ...] = ()
) -> Schedule:
    """``schedule`` with the contacts ``hands`` (e.g. palms on a handle) and the object supports ``objects``
    added to every phase: walking while holding something."""
    return Schedule(
        tuple(dataclasses.replace(p, contacts=p.contacts + hands, objects=p.objects + objects) for p in schedule.phases)
    )
