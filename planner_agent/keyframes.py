"""Keyframe guidance of the trajectory optimization (paper Sec. IV-C): what a keyframe asks of a schedule.

A :class:`KeyframeTarget` pins one keyframe to a phase of a :class:`phases.Schedule`:

* eq. (9), the base cost at the keyframe's node (the phase's first or last node):
  ``L_kf^b = W_b [(r_base,z - r^kf_base,z)^2, ||Theta - Theta^kf||^2]``, ``W_b = [100, 10]`` (the paper's,
  :class:`problem.WholeBodyWeights` ``keyframe_base_height`` / ``keyframe_base_orientation``); ``Theta`` is the
  base roll, pitch, yaw of the 35-D configuration [rad];
* eq. (10), the foot cost on every node of that phase, which must be a double support:
  ``L_kf^f = W_f ||(r_lf,xy + r_rf,xy) / 2 - r_f^des||^2``, ``W_f = 5e2`` (``keyframe_foot``). It needs the
  footsteps as decision variables (``WholeBodyProblem.free_footsteps``); the footstep plan is their initial guess.

The subtask-like warm start (Sec. IV-C-2) is the problem's ``q_guess``, which the primitives build from keyframes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

KEYFRAME_NODES = ("first", "last")


@dataclass(frozen=True)
class KeyframeTerms:
    """Which uses of keyframes are on (the paper's ablation, Sec. V-C): the base cost eq. (9), the foot cost
    eq. (10) and the subtask-like warm start (Sec. IV-C-2). All on: AllKeyframe; all off: NoKeyframe."""

    base: bool = True
    foot: bool = True
    warm_start: bool = True

    NAMES = ("base", "foot", "warm_start")

    @classmethod
    def parse(cls, text: str) -> KeyframeTerms:
        """From a comma list of :attr:`NAMES` (or ``all``, ``none``), as the CLI takes it."""
        words = {w.strip() for w in text.split(",") if w.strip()}
        if words == {"all"}:
            return cls()
        if words == {"none"}:
            return cls(False, False, False)
        unknown = words - set(cls.NAMES)
        if unknown or not words:
            raise ValueError(f"unknown keyframe terms {sorted(unknown)}; valid: {list(cls.NAMES)}, all, none")
        return cls(*(n in words for n in cls.NAMES))


@dataclass(frozen=True)
class KeyframeTarget:
    """One keyframe on phase ``phase``: at its ``at`` node (:data:`KEYFRAME_NODES`) the base height ``base_z`` [m]
    and orientation ``base_rpy`` (roll, pitch, yaw) [rad] (eq. 9; None: no base term); over the whole phase the
    soles' midpoint at ``feet_xy`` (world) [m] (eq. 10; None: no foot term)."""

    phase: str
    base_z: float | None = None
    base_rpy: tuple[float, float, float] | None = None
    feet_xy: tuple[float, float] | None = None
    at: str = "last"

    def __post_init__(self):
        if self.at not in KEYFRAME_NODES:
            raise ValueError(f"keyframe on {self.phase!r}: at must be one of {list(KEYFRAME_NODES)}, got {self.at!r}")
        if (self.base_z is None) != (self.base_rpy is None):
            raise ValueError(f"keyframe on {self.phase!r}: eq. (9) needs both base_z and base_rpy, or neither")
        if self.base_rpy is not None and len(self.base_rpy) != 3:
            raise ValueError(f"keyframe on {self.phase!r}: base_rpy is (roll, pitch, yaw), got {self.base_rpy}")
        if self.feet_xy is not None and len(self.feet_xy) != 2:
            raise ValueError(f"keyframe on {self.phase!r}: feet_xy is (x, y), got {self.feet_xy}")
        values = [*(self.base_rpy or ()), *(self.feet_xy or ()), *(() if self.base_z is None else (self.base_z,))]
        if not np.all(np.isfinite(values)):
            raise ValueError(f"keyframe on {self.phase!r}: non-finite values {values}")

    @classmethod
    def from_configuration(cls, phase: str, q, feet_xy=None, at: str = "last") -> KeyframeTarget:
        """The keyframe of a 35-D configuration ``q`` (base xyz, roll pitch yaw, joints), as eq. (9) reads it."""
        q = np.asarray(q, float)
        return cls(phase, float(q[2]), tuple(float(v) for v in q[3:6]), None if feet_xy is None else tuple(feet_xy), at)


# ------------------------------------------------------------------------------------------------------------------
# Perception's keyframes (``perception.keyframes.KeyframeSet``, world frame of the scene they were perceived in)
# in the scene being planned: everything relative to the subtask's object, which may stand elsewhere now.

CONTACT_TOLERANCE = 0.03  # [m] a keyframe contact farther than this from its object's surface is rejected
RETARGET_TOLERANCE = 0.05  # [m] a keyframe whose IK missed a target by more is infeasible


class ScenePose(NamedTuple):
    """An object's body frame in a scene: position (x, y, z) [m], yaw [rad] (objects stand upright)."""

    x: float
    y: float
    z: float
    yaw: float

    @property
    def rotation(self) -> np.ndarray:
        """The frame's axes in the world (3, 3): a turn by ``yaw`` about the vertical."""
        c_, s_ = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c_, -s_, 0.0], [s_, c_, 0.0], [0.0, 0.0, 1.0]])

    def to_world(self, local) -> np.ndarray:
        """Points (..., 3) from this frame to the world."""
        return np.asarray(local, float) @ self.rotation.T + [self.x, self.y, self.z]

    def to_local(self, world) -> np.ndarray:
        """Points (..., 3) from the world to this frame."""
        return (np.asarray(world, float) - [self.x, self.y, self.z]) @ self.rotation


def perceived_pose(kf) -> ScenePose:
    """The pose of ``kf``'s object in the scene it was perceived in (its provenance ``object_pose``)."""
    pose = kf.provenance.get("object_pose")
    if pose is None or len(pose) != 4:
        raise ValueError(
            f"keyframe {kf.subtask!r}: its provenance has no object_pose (x, y, z, yaw); files written before it "
            "was recorded need `locoman perceive` again"
        )
    return ScenePose(*map(float, pose))


def check_keyframe(kf, surface=None, now: ScenePose | None = None) -> None:
    """Raise ``ValueError`` naming the subtask where perception's keyframe ``kf`` is infeasible (its retargeting
    missed a target by more than :data:`RETARGET_TOLERANCE`) or, given its object's ``surface``
    (``perception.surfaces.ObjectSurface``) with the object at ``now``, where a contact lies farther than
    :data:`CONTACT_TOLERANCE` from it."""
    misses = kf.provenance.get("retarget_errors_m", {})
    worst = max(misses.items(), key=lambda item: item[1], default=(None, 0.0))
    if worst[1] > RETARGET_TOLERANCE:
        raise ValueError(
            f"keyframe {kf.subtask!r} is infeasible: its configuration misses the {worst[0]} target by "
            f"{100 * worst[1]:.1f} cm (tolerance {100 * RETARGET_TOLERANCE:.0f} cm)"
        )
    if surface is None:
        return
    then = perceived_pose(kf)
    for contact in kf.contacts:
        point = now.to_world(then.to_local(contact.position))
        d = float(surface.closest(point[None])[1][0])
        if d > CONTACT_TOLERANCE:
            raise ValueError(
                f"keyframe {kf.subtask!r}: the {contact.end_effector} contact is {100 * d:.1f} cm off the surface of "
                f"{contact.object!r} (tolerance {100 * CONTACT_TOLERANCE:.0f} cm)"
            )


def keyframe_in_scene(kf, now: ScenePose) -> tuple[np.ndarray, tuple[float, float] | None]:
    """Perception's keyframe ``kf`` moved with its object from where it was perceived to ``now``: (the 35-D
    configuration: base position and yaw moved rigidly, roll, pitch and joints as perceived; the soles' desired
    midpoint (x, y) [m] from its ``foot_positions_in_object``, None without them)."""
    then = perceived_pose(kf)
    q = np.array(kf.q, float)
    q[:3] = now.to_world(then.to_local(q[:3]))
    q[5] += now.yaw - then.yaw
    feet = kf.foot_positions_in_object
    if not all(f in feet for f in ("left_foot", "right_foot")):
        return q, None
    mid = now.to_world(0.5 * (np.asarray(feet["left_foot"]) + np.asarray(feet["right_foot"])))
    return q, (float(mid[0]), float(mid[1]))


class KeyframeGuide(NamedTuple):
    """A perceived keyframe on a scenario's chain: the planner subtask, its phase and node (``at``) for eq. (9) and
    the warm start, the walk whose final stance takes eq. (10) ("" for none), and the keyframe in the scene being
    planned."""

    subtask: str
    phase: str
    at: str
    walk: str
    q: np.ndarray  # the keyframe's configuration in this scene
    feet_xy: tuple[float, float] | None
    contacts: dict[str, tuple[float, float, float]]  # end effector -> contact point in its object's body frame


def apply_guides(problem, name: str, guides: dict[str, KeyframeGuide], terms: KeyframeTerms):
    """``problem`` (a ``problem.WholeBodyProblem``, subtask ``name``) with the keyframe terms its guides ask for."""
    targets, free, q_guess = list(problem.keyframes), problem.free_footsteps, problem.q_guess
    for g in guides.values():
        if g.walk == name and terms.foot and g.feet_xy is not None:  # eq. (10) on the walk's final stance
            targets.append(KeyframeTarget(problem.schedule.phases[-1].name, feet_xy=g.feet_xy))
            free = True
        if g.subtask != name:
            continue
        if terms.base:
            targets.append(KeyframeTarget.from_configuration(g.phase, g.q, at=g.at))
        if terms.warm_start:  # the keyframe over the phase's stance (the soles' midpoint of its first node)
            nodes = problem.phase_nodes(g.phase)
            soles = problem.schedule.sole_targets()
            mid = 0.5 * sum(np.asarray(soles[f][nodes[0]][0].pos[:2]) for f in ("left_sole", "right_sole"))
            q = np.array(g.q, float)
            if g.feet_xy is not None:
                q[:2] += mid - np.asarray(g.feet_xy)
            q_guess = np.array(
                problem.q_guess if problem.q_guess is not None else np.tile(problem.q0, (problem.n_nodes, 1))
            )
            q_guess[nodes[nodes > 0]] = q
    return dataclasses.replace(problem, keyframes=tuple(targets), free_footsteps=free, q_guess=q_guess)
