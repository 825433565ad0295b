"""Success predicates of the subtasks, evaluated on a :class:`SceneSnapshot` of world quantities.

The predicates only see positions, orientations and which named entities touch, so they do not depend on
the simulator: the envs build the snapshot from MuJoCo, a planner can build it from a plan.

Contact entities are the object names, ``"floor"``, ``"left_hand"``, ``"right_hand"``, ``"left_foot"``,
``"right_foot"`` and ``"robot"`` (any other robot geom).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from locoman.tasks.spec import BasketObject, BoxObject, Placement, Scenario, TrolleyObject

HAND_REACH = 0.06  # a hand "holds" an object when its palm centre is within this distance of the surface [m]
REST_HEIGHT_TOLERANCE = 0.02  # an object rests on a surface when within this height of its rest height [m]
HANDS = ("left_hand", "right_hand")
FEET = ("left_foot", "right_foot")


class SceneSnapshot(NamedTuple):
    """World-frame quantities the predicates use.

    object_pos: body-frame origin of each movable object [m], (3,) each;
    object_rot: rotation matrix world_R_object, (3, 3) each;
    initial_object_pos / initial_object_rot: the same at reset;
    hand_pos: palm centres (left, right) [m], (2, 3); foot_pos: foot sites (left, right) [m], (2, 3);
    contact_codes: entity pairs in contact, each as ``min(i, j) * K + max(i, j)`` with i, j the positions of
    the two entities in ``entity_index`` (K entries); use :meth:`touching`.
    """

    object_pos: dict[str, np.ndarray]
    object_rot: dict[str, np.ndarray]
    initial_object_pos: dict[str, np.ndarray]
    initial_object_rot: dict[str, np.ndarray]
    hand_pos: np.ndarray
    foot_pos: np.ndarray
    contact_codes: frozenset[int]
    entity_index: dict[str, int]

    def touching(self, a: str, b: str) -> bool:
        """Whether entities ``a`` and ``b`` are in contact."""
        i, j = self.entity_index[a], self.entity_index[b]
        k = len(self.entity_index)
        return (i * k + j if i < j else j * k + i) in self.contact_codes

    def touches_any(self, a: str, others: tuple[str, ...] | set[str]) -> bool:
        return any(self.touching(a, o) for o in others)

    @property
    def contacts(self) -> set[tuple[str, str]]:
        """Entity pairs in contact (sorted by entity index), for inspection."""
        names = list(self.entity_index)
        k = len(names)
        return {(names[code // k], names[code % k]) for code in self.contact_codes}


# ------------------------------------------------------------------------------------------------------------
# Geometry helpers.
# ------------------------------------------------------------------------------------------------------------
def box_surface_distance(points_local: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """Unsigned distance of points (N, 3), given in a box's frame, to the box surface [m], shape (N,)."""
    q = np.abs(points_local) - half_extents
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return np.abs(outside + inside)


class GraspSurface:
    """What a hand grasps on an object, in the object frame: boxes (centres (K, 3), half extents (K, 3)) or a
    capsule (segment end points a, b (3,) and radius [m])."""

    __slots__ = (
        "box_centres",
        "box_halves",
        "seg_a",
        "seg_ab",
        "seg_inv_len2",
        "radius",
        "bound_centre",
        "bound_radius",
    )

    def __init__(self, box_centres=None, box_halves=None, seg_a=None, seg_b=None, radius: float = 0.0):
        self.box_centres, self.box_halves, self.radius = box_centres, box_halves, float(radius)
        self.seg_a = seg_a
        self.seg_ab = None if seg_a is None else np.asarray(seg_b) - np.asarray(seg_a)
        self.seg_inv_len2 = None if seg_a is None else 1.0 / float(self.seg_ab @ self.seg_ab)
        # Bounding sphere (object frame) for a cheap "far away" test before the exact distance.
        if box_centres is not None:
            corners = np.concatenate([box_centres - box_halves, box_centres + box_halves])
        else:
            corners = np.stack([seg_a, seg_b])
        self.bound_centre = corners.mean(axis=0)
        self.bound_radius = float(np.max(np.linalg.norm(corners - self.bound_centre, axis=1))) + self.radius

    def distance(self, points_local: np.ndarray) -> np.ndarray:
        """Distance of points (N, 3) in the object frame to the surface [m], shape (N,)."""
        if self.box_centres is not None:
            q = np.abs(points_local[:, None, :] - self.box_centres[None]) - self.box_halves[None]  # (N, K, 3)
            outside = np.sqrt(np.square(np.maximum(q, 0.0)).sum(axis=-1))
            inside = np.minimum(q.max(axis=-1), 0.0)
            return np.abs(outside + inside).min(axis=1)
        rel = points_local - self.seg_a
        t = np.minimum(np.maximum((rel @ self.seg_ab) * self.seg_inv_len2, 0.0), 1.0)
        return np.sqrt(np.square(rel - t[:, None] * self.seg_ab).sum(axis=-1)) - self.radius


def grasp_surface(obj) -> GraspSurface:
    """The :class:`GraspSurface` of a box (its outer faces), a basket (its plates) or a trolley (its handle)."""
    if isinstance(obj, BoxObject):
        half = np.asarray(obj.size, float) / 2
        return GraspSurface(box_centres=np.array([[0.0, 0.0, half[2]]]), box_halves=half[None])
    if isinstance(obj, BasketObject):
        plates = obj.plates()
        return GraspSurface(box_centres=np.array([p[0] for p in plates]), box_halves=np.array([p[1] for p in plates]))
    if isinstance(obj, TrolleyObject):
        x, z = obj.handle_grasp_points()[0, [0, 2]]
        y = obj.handle_width / 2
        return GraspSurface(seg_a=np.array([x, y, z]), seg_b=np.array([x, -y, z]), radius=obj.handle_radius)
    raise TypeError(f"{type(obj).__name__} has no grasp surface; graspable: BoxObject, BasketObject, TrolleyObject")


def yaw_of(rot: np.ndarray) -> float:
    """Yaw of a rotation matrix about world z [rad]."""
    return math.atan2(float(rot[1, 0]), float(rot[0, 0]))


def wrap_angle(a: float, period: float = 2 * np.pi) -> float:
    """``a`` wrapped to [-period/2, period/2)."""
    return float((a + period / 2) % period - period / 2)


# ------------------------------------------------------------------------------------------------------------
# Predicates shared by the scenarios.
# ------------------------------------------------------------------------------------------------------------
def hands_on(scenario: Scenario, snap: SceneSnapshot, name: str) -> bool:
    """Both palms within :data:`HAND_REACH` of the object's grasp surface, or touching it."""
    surface = _grasp_surface_cached(scenario, name)
    rot, pos = snap.object_rot[name], snap.object_pos[name]
    # Cheap rejection first: a palm outside the surface's bounding sphere (+ reach) is not holding it.
    centre = (pos + rot @ surface.bound_centre).tolist()
    reach = surface.bound_radius + HAND_REACH
    for hand, hand_pos in zip(HANDS, snap.hand_pos.tolist(), strict=True):
        if math.dist(hand_pos, centre) > reach and not snap.touching(hand, name):
            return False
    near = surface.distance((snap.hand_pos - pos) @ rot) <= HAND_REACH  # palm centres in the object frame
    return bool((near[0] or snap.touching(HANDS[0], name)) and (near[1] or snap.touching(HANDS[1], name)))


_SURFACES: dict[tuple[int, str], GraspSurface] = {}


def _grasp_surface_cached(scenario: Scenario, name: str) -> GraspSurface:
    key = (id(scenario), name)
    if key not in _SURFACES:
        _SURFACES[key] = grasp_surface(scenario.object(name))
    return _SURFACES[key]


def lifted(scenario: Scenario, snap: SceneSnapshot, name: str, support: str) -> bool:
    """Raised by ``scenario.extras['lift_height']`` above its rest pose, clear of its support, held by hands."""
    raised = float(snap.object_pos[name][2] - snap.initial_object_pos[name][2]) >= scenario.extras["lift_height"]
    return raised and not snap.touching(name, support) and hands_on(scenario, snap, name)


def resting_on(snap: SceneSnapshot, name: str, support: str) -> bool:
    return snap.touching(name, support)


def feet_on(snap: SceneSnapshot, name: str) -> bool:
    """Both feet touch ``name`` and neither touches the floor."""
    return all(snap.touching(f, name) for f in FEET) and not snap.touches_any("floor", FEET)


def placed_at(snap: SceneSnapshot, target: Placement, symmetric_yaw: bool = True) -> bool:
    """The target's object is within its position and yaw tolerances (yaw modulo pi for a box)."""
    pos = snap.object_pos[target.object]
    x, y, z = pos.tolist()
    if math.hypot(x - target.pos[0], y - target.pos[1]) > target.pos_tolerance:
        return False
    if abs(z - target.pos[2]) > REST_HEIGHT_TOLERANCE:
        return False
    period = math.pi if symmetric_yaw else 2 * math.pi
    dyaw = abs(wrap_angle(yaw_of(snap.object_rot[target.object]) - target.yaw, period))
    return dyaw <= target.yaw_tolerance


def pushed_distance(snap: SceneSnapshot, name: str) -> float:
    """Displacement of ``name`` along its initial heading (x axis) since reset [m]."""
    heading = snap.initial_object_rot[name][:, 0]
    return float((snap.object_pos[name] - snap.initial_object_pos[name]) @ heading)


def on_platform(scenario: Scenario, snap: SceneSnapshot, name: str, trolley: str) -> bool:
    """``name`` rests on the trolley platform (touching it, centre above the platform, off the floor)."""
    if not snap.touching(name, trolley) or snap.touching(name, "floor"):
        return False
    px, py = scenario.object(trolley).platform_size[:2]
    lx, ly, _ = ((snap.object_pos[name] - snap.object_pos[trolley]) @ snap.object_rot[trolley]).tolist()
    return abs(lx) <= px / 2 and abs(ly) <= py / 2


# ------------------------------------------------------------------------------------------------------------
# Per-scenario predicate tables: subtask name -> f(snapshot) -> float (booleans as 0/1, distances in metres).
# ------------------------------------------------------------------------------------------------------------
Predicate = Callable[[SceneSnapshot], float]


def subtask_predicates(scenario: Scenario) -> dict[str, Predicate]:
    """The predicates of ``scenario``'s subtasks, keyed by subtask name, in subtask order."""
    s = scenario
    if s.name == "basket_retrieval":
        box_target = next(t.target for t in s.subtasks if t.name == "box_placed")
        return {
            "box_picked": lambda snap: float(lifted(s, snap, "box", "floor")),
            "box_placed": lambda snap: float(resting_on(snap, "box", "floor") and placed_at(snap, box_target)),
            "on_box": lambda snap: float(feet_on(snap, "box")),
            "basket_lifted": lambda snap: float(lifted(s, snap, "basket", "shelf")),
        }
    if s.name == "trolley":
        return {
            "box_picked": lambda snap: float(lifted(s, snap, "box", "table")),
            "box_on_trolley": lambda snap: float(on_platform(s, snap, "box", "trolley")),
            "trolley_grasped": lambda snap: float(hands_on(s, snap, "trolley")),
            "trolley_pushed": lambda snap: pushed_distance(snap, "trolley"),
        }
    raise KeyError(f"no predicates for scenario {s.name!r}; valid: ['basket_retrieval', 'trolley']")


FAILURES: tuple[str, ...] = ("fallen", "box_dropped", "trolley_tipped", "trolley_stuck")
TIP_ANGLE = 0.5  # [rad] an object whose z axis leans further from the world's has tipped over
STUCK_DISTANCE = 0.01  # [m] a grasped trolley that advances less than this for EnvConfig.stuck_s is stuck


def tilt(snap: SceneSnapshot, name: str) -> float:
    """Angle between ``name``'s z axis and the world's [rad]."""
    return math.acos(max(-1.0, min(1.0, float(snap.object_rot[name][2, 2]))))


def box_dropped(scenario: Scenario, snap: SceneSnapshot, picked: bool) -> bool:
    """The manipulated box, once picked up (``picked``: the latched ``box_picked`` flag), touches the floor with
    neither palm on it, away from any floor placement target (S1 places it on the floor in front of the shelf;
    S2 never puts it on the floor), or has tipped over (:data:`TIP_ANGLE`)."""
    name = scenario.manipulated_box
    if not picked:
        return False
    if tilt(snap, name) > TIP_ANGLE:
        return True
    if not snap.touching(name, "floor") or snap.touches_any(name, HANDS):
        return False
    return not any(t.target is not None and placed_at(snap, t.target) for t in scenario.subtasks)


def done_threshold(scenario: Scenario, name: str) -> float:
    """The predicate value from which subtask ``name`` counts as achieved (distances use the scenario's
    targets, booleans 0.5)."""
    if name == "trolley_pushed":
        return float(scenario.extras["push_distance"])
    return 0.5


def subtask_done(scenario: Scenario, name: str, value: float) -> bool:
    """Whether a predicate value means done."""
    return value >= done_threshold(scenario, name)


def success(scenario: Scenario, flags: dict[str, float]) -> bool:
    """Task success from the current predicate values.

    S1: the basket is lifted off the shelf and held. S2: the box is on the trolley and the trolley has been
    pushed ``extras['push_distance']`` along its initial heading.
    """
    if scenario.name == "basket_retrieval":
        return subtask_done(scenario, "basket_lifted", flags["basket_lifted"])
    return subtask_done(scenario, "box_on_trolley", flags["box_on_trolley"]) and subtask_done(
        scenario, "trolley_pushed", flags["trolley_pushed"]
    )
