"""S1 (basket retrieval) planned from the env's reset state, subtask by subtask (paper Sec. V; issue 11, in progress).

The scenario's subtasks, in order (:data:`SUBTASKS`): walk to the box on the floor (``approach``), pick it up from the
floor and stand up with it (``pickup``, ``primitives.FLOOR_PICKUP``), carry it to the stance in front of the shelf
(``carry``), set it down there (``place``), step onto it (``step_up``) and take the basket off the shelf's top
(``basket``). Each subtask is a problem of the one builder solved from where the previous one ended (at rest), as
``trolley_scenario`` does for S2; :func:`trolley_scenario.chain` joins them. Perception's keyframes
(``perception/defaults/basket_retrieval.json``, or a ``locoman perceive`` file) guide it as :data:`S1_KEYFRAMES`
maps them. Not yet: the paper's collision forms (the hard rows of eq. (11) throughout), a holistic solve (eq. 14)
and execution in physics.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from locoman.envs import constants as c
from locoman.planner_agent.collision import Obstacle
from locoman.planner_agent.keyframes import (
    CONTACT_TOLERANCE,
    KeyframeGuide,
    KeyframeTerms,
    ScenePose,
    apply_guides,
    check_keyframe,
    keyframe_in_scene,
    perceived_pose,
)
from locoman.planner_agent.model import G1Symbolic
from locoman.planner_agent.phases import ObjectSupport, Pose2D, Schedule, double_support
from locoman.planner_agent.plan import Plan
from locoman.planner_agent.primitives import (
    FLOOR_PICKUP,
    pickup_from_scenario,
    sole_footsteps,
    sole_midpoint,
    standing_q0,
    step_up_problem,
    walk_to,
)
from locoman.planner_agent.problem import ARMS, SCENARIO_RESTARTS, TrajectoryOptimizer, WholeBodyProblem
from locoman.planner_agent.trolley_scenario import (
    CARRY,
    CARRY_WEIGHTS,
    PLACE_LOWER_NODE_S,
    PLACE_WEIGHTS,
    RELEASE_SLIP,
    REST_DEPTH,
    SubtaskResult,
    _box_state,
    _yaw,
)
from locoman.tasks.spec import BasketObject, ShelfObject

SUBTASKS = ("approach", "pickup", "carry", "place", "step_up", "basket")

# The pick-up lifts the box this far [m] (its bottom from the floor to 0.8 m, near the S2 box's 0.92 m in its carry)
# while the robot stands up from the squat, over 14 nodes of the lift (2.8 s): with FLOOR_PICKUP's 0.2 m the robot
# ends the pick-up in its squat, torso bowed 0.95 rad, no posture to walk in; carried at 0.45 m (diagnostic runs) the
# box's top edge pressed 3.7 cm into the left hip's roll link, which no keep-out sphere covers, in the carry's steps.
FLOOR_LIFT = 0.8
FLOOR_PICKUP_NODES = (8, 3, 14, 3)
# The pick-up's iteration limit: the 0.8 m lift converged in 291 iterations in a diagnostic run.
PICKUP_MAX_ITER = 600
# The place: the box lowered from its carried height to the floor over this long [s] (one node per
# trolley_scenario.PLACE_LOWER_NODE_S), set down (3 nodes, 0.6 s), let go (0.1 s nodes, RELEASE_S) and the robot
# standing up beside it (STAND_S, 0.25 s nodes).
PLACE_LOWER_S = 3.0
RELEASE_S = 0.8
STAND_S = 2.0
# The step-up onto the placed box: the sole centres land this far past its near face [m], and the swing feet and
# shins keep out of it grown by STEP_UP_MARGIN (primitives.step_up_from_scenario's settings).
STEP_UP_ONTO = 0.13
STEP_UP_MARGIN = 0.03
# The placed box turned from the robot's heading by at most this much [rad] (half S1's target tolerance is 0.15).
STEP_UP_MAX_YAW = 0.2
# A keyframe's footholds on the box land at most this far past its near face [m] (the top's middle): perception's
# on_box soles, 0.22 m past it, left the step-up infeasible (the toes 2 cm from the shelf's keep-out, the arms
# against the shelf's front); from 0.16 and 0.18 it and the basket converged (diagnostic runs, 5 kg +0.6 rad).
STEP_UP_MAX_ONTO = 0.18
# The basket: each palm on the outer face of a side wall this far below its rim [m], lifted this far [m] (the env's
# basket_lifted asks for lift_height, 5 cm), the shelf kept out of the arms, palms and torso grown by
# BASKET_SHELF_MARGIN, checked at the quarters of each interval too (the arm spheres do not reach the wrist and elbow
# meshes' edges: with 1.5 cm and the half-way points only, a wrist went 1 cm into the shelf's side panel at the nodes
# and swept 5 cm into it between two; with the palms left out, a hand rising from the standing posture went 5 cm into
# the side panel; diagnostic runs). The basket stands on the shelf's top, above that box, where the palms grip it.
BASKET_BELOW_RIM = 0.02
BASKET_LIFT = 0.08
BASKET_SHELF_MARGIN = 0.03
# The step-up keeps the arms, torso and palms out of the basket grown by this much [m]: swinging freely as the robot
# stepped up, a palm ended inside the basket, which the basket's pick-up starts from (IPOPT: infeasible, in two of
# the grid's cells).
BASKET_CLEARANCE = 0.05
# The box on the floor kept out of the walking robot's feet and shins, grown by this much [m].
FLOOR_BOX_CLEARANCE = 0.03

# Perception's S1 keyframes on the chain: subtask -> (the planner subtask and its phase and node for eq. (9) and the
# warm start, the walk whose final stance takes eq. (10): "" for none, see below). The box's two keyframes hold it on
# the floor (the pick-up's grasp, the place's set-down at the scenario's target); ``on_box`` is the step-up's end,
# both soles on the placed box. The keyframes' stances are the walks' goals instead of eq. (10)'s cost on free
# footsteps: with the footsteps free, the approach from the 5 kg, +0.6 rad reset ended its final stance 20 cm from
# eq. (10)'s target even with the footstep plan (their initial guess) ending on it, with or without the box's
# keep-out (diagnostic runs), and the floor pick-up from there stopped at its iteration limit.
S1_KEYFRAMES = {
    "box_picked": ("pickup", "grasp", "first", ""),
    "box_placed": ("place", "set_down", "first", ""),
    "on_box": ("step_up", "on_box", "last", ""),
    "basket_lifted": ("basket", "grasp", "first", ""),
}
# Subtasks whose keyframe is not their warm start: with the on_box keyframe (straight knees, the pelvis 1.0 m up,
# yawed -0.09 rad) over the step-up's last phase and eq. (9) together, the step-up stopped at its 300-iteration
# limit in the 2.5 kg, +0.6 and +1.2 rad cells; with either alone it converged (diagnostic runs, +0.6 rad).
NO_KEYFRAME_WARM_START = ("step_up",)
# A keyframe's stance (eq. (10)'s feet) for a box on the floor is moved back to at least this far behind the box's
# grasp line [m] along its heading: nearer, the toes stand in the box's keep-out (perception put box_picked's soles
# 8 cm nearer than the demonstrator's, 0.30 m: the approach's free footsteps then ended 17 cm to the side of it; the
# floor pick-up converged from 0.33 m and 0.38 m and was infeasible from 0.28 m, in diagnostic runs).
MIN_FLOOR_STANDOFF = 0.33
# A keyframe's palm contact is moved onto its side face at least this far [m] inside the face's edges: the palm
# sphere presses a face (the G1's hands cannot hook over a rim), and the basket's contacts are its rims' centres, on
# the top edge (the pick-up's palms sit 2 cm under it without keyframes too, BASKET_BELOW_RIM).
GRIP_EDGE_MARGIN = 0.02


def _shelf_obstacles(env, margin: float = 0.03) -> tuple[Obstacle, ...]:
    """Each shelf of the scenario as an eq. (11) obstacle for every robot part, grown by ``margin`` [m]."""
    out = []
    for obj in env.scenario.objects:
        if isinstance(obj, ShelfObject):
            half = tuple(float(s) / 2 + margin for s in obj.size)
            out.append(Obstacle(obj.name, (*obj.pos, obj.size[2] / 2), half, yaw=float(obj.yaw)))
    return tuple(out)


def plan_basket_scenario(
    env,
    optimizer: TrajectoryOptimizer | None = None,
    subtasks: tuple[str, ...] = SUBTASKS,
    progress: Callable[[str, Plan], None] | None = None,
    max_iter: int = 300,
    walking: dict | None = None,
    keyframes=None,
    terms: KeyframeTerms | None = None,
    restarts: int = SCENARIO_RESTARTS,
) -> list[SubtaskResult]:
    """Plan S1 from ``env``'s current (reset) state (a ``G1BasketRetrieval-v0`` env): the subtasks ``subtasks``, a
    prefix of :data:`SUBTASKS`, each solved from where the previous one ended; ``progress(name, plan)`` is called
    after each subtask. A subtask that does not converge ends the chain (its plan, with the solver's status, is the
    last one returned), after ``restarts`` restarts from its last iterate (``TrajectoryOptimizer.solve``).
    ``walking``: ``primitives.walk_to`` settings for the approach (e.g. ``step_duration``).

    ``keyframes`` (``perception.keyframes.KeyframeSet`` of S1; None: the IK keyframes only) guide the subtasks as
    :data:`S1_KEYFRAMES` maps them (:func:`_s1_guides`): their contacts always (the paper's naive baseline keeps
    them): the palms' are the pick-up's grasp points on the box and the basket's on the basket, the soles' on the
    box set where the step-up lands (at most :data:`STEP_UP_MAX_ONTO` past its near face); with the ``terms``
    switched on (None: all), eq. (9) at the keyframe's node and the keyframe as the warm start of its phase (not the
    step-up's: :data:`NO_KEYFRAME_WARM_START`), as ``trolley_scenario`` does for S2, and (``foot``) the keyframes'
    stances on the floor as the approach's and the carry's goals (:data:`S1_KEYFRAMES` says why not eq. (10)). A
    keyframe that is infeasible, or whose contacts are off its object (or, for the soles, off the box's top), raises
    ``ValueError`` naming its subtask.

    ``approach``: to the pick-up stance, ``FLOOR_PICKUP["standoff"]`` behind the box's grasp line along its heading,
    the box kept out of the feet and shins (:data:`FLOOR_BOX_CLEARANCE`); ``pickup``: ``FLOOR_PICKUP`` with the lift
    :data:`FLOOR_LIFT`; ``carry``: the box held as lifted to the placing stance, the same standoff behind the
    scenario's box target (``Subtask("box_placed").target``) facing the shelf, with S2's carry settings; ``place``:
    :func:`_floor_place`; ``step_up``: :func:`_step_up`; ``basket``: :func:`_basket`."""
    unknown = [s for s in subtasks if s not in SUBTASKS]
    if unknown:
        raise ValueError(f"unknown S1 subtasks {unknown}; valid, in order: {list(SUBTASKS)}")
    if list(subtasks) != list(SUBTASKS[: len(subtasks)]):
        raise ValueError(f"subtasks must be a prefix of {list(SUBTASKS)}, got {list(subtasks)}")
    opt = optimizer or TrajectoryOptimizer()
    model: G1Symbolic = opt.model
    walking = dict(walking or {})
    box_spec = env.scenario.object(env.scenario.manipulated_box)
    box_pos = env.data.xpos[env.model.body(box_spec.name).id].copy()
    box_yaw = _yaw(env, box_spec.name)
    standoff = FLOOR_PICKUP["standoff"]
    shelves = _shelf_obstacles(env)
    out: list[SubtaskResult] = []
    q = G1Symbolic.from_mujoco(env.data.qpos[: c.NQ_ROBOT].copy())
    guides = _s1_guides(env, keyframes) if keyframes is not None else {}
    terms = terms or KeyframeTerms()

    def solve(name: str, problem: WholeBodyProblem, limit: int) -> bool:
        nonlocal q
        guided = dataclasses.replace(terms, warm_start=False) if name in NO_KEYFRAME_WARM_START else terms
        problem = apply_guides(problem, name, guides, guided)
        plan = opt.solve(problem, max_iter=limit, restarts=restarts)
        plan.scenario = env.scenario.name
        out.append(SubtaskResult(name, problem, plan))
        if progress is not None:
            progress(name, plan)
        q = plan.q[-1]
        return plan.solver.success

    heading = np.array([math.cos(box_yaw), math.sin(box_yaw)])
    if "approach" in subtasks:
        xy = box_pos[:2] - standoff * heading
        if "box_picked" in guides and terms.foot and guides["box_picked"].feet_xy is not None:
            xy = np.asarray(guides["box_picked"].feet_xy)  # the keyframe's stance, the walk's goal
        grown = tuple(float(s) / 2 + FLOOR_BOX_CLEARANCE for s in box_spec.size)
        on_floor = Obstacle(f"{box_spec.name}_on_floor", (*box_pos[:2], box_spec.size[2] / 2), grown, ("feet", "shins"))
        problem = walk_to(model, q, Pose2D(*xy, box_yaw), obstacles=(on_floor, *shelves), name="approach", **walking)
        if not solve("approach", problem, max_iter):
            return out
    if "pickup" not in subtasks:
        return out
    settings = {**FLOOR_PICKUP, "lift": FLOOR_LIFT, "nodes": FLOOR_PICKUP_NODES}
    if "box_picked" in guides:  # the keyframe's contacts
        settings |= {"grasp_points": guides["box_picked"].contacts, "grasp_height": 0.0}
    pickup = pickup_from_scenario(env, model, q0=q, **settings)
    # The held box keeps the arms out by ARM_SPHERES too, as in S2 (the wrists went 2.9 cm into it in the lift).
    arms = tuple(
        dataclasses.replace(o, parts=(*o.parts, "arms")) if o.attached_to == box_spec.name and "palms" in o.parts else o
        for o in pickup.obstacles
    )
    if not solve("pickup", dataclasses.replace(pickup, obstacles=arms), max(max_iter, PICKUP_MAX_ITER)):
        return out
    if "carry" not in subtasks:
        return out
    box = _box_state(out[-1].plan, out[-1].problem.objects[0])
    grips = tuple(s for s in out[-1].problem.schedule.phases[-1].contacts if s.obj == box.name)
    keep_out = tuple(o for o in out[-1].problem.obstacles if o.attached_to == box.name)  # the box, moving with it
    target = next(s.target for s in env.scenario.subtasks if s.name == "box_placed")
    facing = float(target.yaw)
    stance = np.asarray(target.pos[:2], float) - standoff * np.array([math.cos(facing), math.sin(facing)])
    if "box_placed" in guides and terms.foot and guides["box_placed"].feet_xy is not None:
        stance = np.asarray(guides["box_placed"].feet_xy)
    problem = walk_to(
        model,
        q,
        Pose2D(*stance, facing),
        hands=grips,
        supports=(ObjectSupport(box.name, "carried", box.centre[2]),),
        objects=(box,),
        obstacles=(*keep_out, *shelves),
        name="carry",
        weights=CARRY_WEIGHTS,
        arm_range=None,
        mu=0.4,
        **CARRY,
    )
    if not solve("carry", problem, max_iter) or "place" not in subtasks:
        return out
    box = _box_state(out[-1].plan, box)
    guide = guides.get("box_placed") if terms.warm_start else None
    place = _floor_place(env, model, q, box, grips, target, shelves, None if guide is None else guide.q)
    if not solve("place", place, max(max_iter, PICKUP_MAX_ITER)):
        return out
    if "step_up" not in subtasks:
        return out
    box = _box_state(out[-1].plan, box)
    basket = next(o for o in env.scenario.objects if isinstance(o, BasketObject))
    b = env.data.xpos[env.model.body(basket.name).id]
    grown = tuple(float(v) / 2 + BASKET_CLEARANCE for v in basket.size)
    clear = Obstacle(
        f"{basket.name}_clear", (b[0], b[1], b[2] + basket.size[2] / 2), grown, ("upper_body", "arms", "palms")
    )
    onto = STEP_UP_ONTO  # the soles' centres past the box's near face [m]: the keyframe's, or the default
    if "on_box" in guides:
        onto = float(np.mean([p[0] for p in guides["on_box"].contacts.values()])) + box.size[0] / 2
        onto = min(onto, STEP_UP_MAX_ONTO)
    step_up = _step_up(model, q, box, (*shelves, clear), onto)
    if not solve("step_up", step_up, max_iter) or "basket" not in subtasks:
        return out
    grasp = guides["basket_lifted"].contacts if "basket_lifted" in guides else None
    solve("basket", _basket(env, model, q, grasp), max(max_iter, PICKUP_MAX_ITER))
    return out


def _s1_guides(env, keyframes) -> dict[str, KeyframeGuide]:
    """:data:`S1_KEYFRAMES` of ``keyframes`` in ``env``'s scene: each keyframe moved with its object to where its
    subtask finds it (the box where it rests now for ``box_picked``, at the scenario's target for ``box_placed`` and
    ``on_box``; the basket on its shelf) and checked (``keyframes.check_keyframe``: feasible, its contacts on the
    object); the palms' contacts (object frame) moved onto their side faces :data:`GRIP_EDGE_MARGIN` inside the
    edges, the soles' checked to be on the box's top; a stance on the floor at least :data:`MIN_FLOOR_STANDOFF`
    behind the box."""
    from locoman.perception.surfaces import ObjectSurface

    if keyframes.scenario != env.scenario.name:
        raise ValueError(f"keyframes are for {keyframes.scenario!r}, the env is {env.scenario.name!r}")
    target = next(s.target for s in env.scenario.subtasks if s.name == "box_placed")
    out = {}
    for kf in keyframes.keyframes:
        if kf.subtask not in S1_KEYFRAMES:
            raise ValueError(f"keyframe {kf.subtask!r}: S1's planner has none; mapped: {list(S1_KEYFRAMES)}")
        name = next(s for s in env.scenario.subtasks if s.name == kf.subtask).obj
        size = np.asarray(env.scenario.object(name).size, float)
        here = ScenePose(*map(float, env.data.xpos[env.model.body(name).id]), _yaw(env, name))
        check_keyframe(kf, ObjectSurface(env.model, env.data, name), here)
        if kf.subtask in ("box_placed", "on_box"):
            here = ScenePose(float(target.pos[0]), float(target.pos[1]), float(target.pos[2]), float(target.yaw))
        local = {x.end_effector: perceived_pose(kf).to_local(x.position) for x in kf.contacts}
        contacts = {}
        for ee, p in local.items():
            if ee.endswith("_hand"):
                p = _on_side_face(p, size)
            elif abs(p[2] - size[2]) > CONTACT_TOLERANCE or np.any(np.abs(p[:2]) > size[:2] / 2):
                raise ValueError(
                    f"keyframe {kf.subtask!r}: the {ee} contact is not on the top of {name!r} ({p.round(3).tolist()} "
                    f"in its frame; the top is {size[2]:.2f} m up, {size[0]:.2f} x {size[1]:.2f} m)"
                )
            contacts[ee] = tuple(map(float, p))
        q, feet = keyframe_in_scene(kf, here)
        if feet is not None and kf.subtask in ("box_picked", "box_placed"):
            feet = _behind(feet, here, MIN_FLOOR_STANDOFF)
        out[kf.subtask] = KeyframeGuide(*S1_KEYFRAMES[kf.subtask], q, feet, contacts)
    return out


def _behind(xy, box: ScenePose, standoff: float) -> tuple[float, float]:
    """The point ``xy`` moved back along ``box``'s heading (x axis) until it is at least ``standoff`` [m] behind the
    box's centre."""
    heading = np.array([math.cos(box.yaw), math.sin(box.yaw)])
    ahead = float((np.asarray(xy) - [box.x, box.y]) @ heading)
    out = np.asarray(xy, float) - max(0.0, ahead + standoff) * heading
    return float(out[0]), float(out[1])


def _on_side_face(point: np.ndarray, size: np.ndarray) -> np.ndarray:
    """A palm's contact ``point`` (a box's body frame: origin at its bottom's centre) on the nearest side (+-y) face,
    :data:`GRIP_EDGE_MARGIN` inside its edges."""
    m = GRIP_EDGE_MARGIN
    x = float(np.clip(point[0], -size[0] / 2 + m, size[0] / 2 - m))
    z = float(np.clip(point[2], m, size[2] - m))
    return np.array([x, math.copysign(size[1] / 2, point[1]), z])


def _basket(env, model: G1Symbolic, q: np.ndarray, grasp: dict | None = None) -> WholeBodyProblem:
    """The basket taken off the shelf's top from ``q`` (standing on the box, facing the shelf):
    ``primitives.pickup_from_scenario`` on the basket, the palms at ``grasp`` (hand -> point in its body frame; None:
    on its side walls :data:`BASKET_BELOW_RIM` under the rim), lifted :data:`BASKET_LIFT`; the shelf (its bounding
    box) kept out of the upper body, arms and palms."""
    basket = next(o for o in env.scenario.objects if isinstance(o, BasketObject))
    if grasp is None:
        x, y, z = 0.0, basket.size[1] / 2, basket.size[2] - BASKET_BELOW_RIM
        grasp = {"left_hand": (x, y, z), "right_hand": (x, -y, z)}
    problem = pickup_from_scenario(env, model, q0=q, obj=basket.name, grasp_points=grasp, lift=BASKET_LIFT)
    held = tuple(  # the arms out of the basket too (the elbows went 1.4 cm into its walls without)
        dataclasses.replace(o, parts=(*o.parts, "arms")) if o.attached_to == basket.name else o
        for o in problem.obstacles
    )
    shelf = tuple(
        dataclasses.replace(o, parts=("upper_body", "arms", "palms"))
        for o in _shelf_obstacles(env, margin=BASKET_SHELF_MARGIN)
    )
    return dataclasses.replace(problem, obstacles=held + shelf, keep_out_midpoints=3, name="basket")


def _step_up(model: G1Symbolic, q: np.ndarray, box, shelves, onto: float = STEP_UP_ONTO) -> WholeBodyProblem:
    """Onto the placed ``box`` (``ObjectSpec`` at rest) from ``q`` (the place's end, facing the box along +x):
    ``primitives.step_up_problem`` from that configuration, ending with both soles on the box's top, their centres
    ``onto`` [m] past its near face. The arms' posture reference is the standing one and their range free: the place
    can end with the arms still raised forward as they held the box, and kept within ``arm_range`` of that posture
    (the walks' default) the step-up of the 2.5 kg, +0.6 rad cell was infeasible (the raised arms against the basket's
    clearance; 641 iterations), with the standing reference it converged in 55 (diagnostic runs). The box may stand
    turned by up to :data:`STEP_UP_MAX_YAW` (``set_down_pose``): each sole then lands at least ``onto`` past the near
    face where it crosses it."""
    mid = sole_midpoint(model, q)
    if abs(box.yaw) > STEP_UP_MAX_YAW or abs(mid.yaw) > 0.05:
        raise ValueError(
            f"the step-up needs the box within {STEP_UP_MAX_YAW} rad of axis-aligned and the robot facing +x (box yaw "
            f"{box.yaw:.3f}, robot {mid.yaw:.3f} rad)"
        )
    cy, sy = math.cos(box.yaw), math.sin(box.yaw)
    near = max(  # where each sole's line along +x meets the near face, the farther one [m]
        box.centre[0] + (-box.size[0] / 2 - (s.pos[1] - box.centre[1]) * sy) / cy for s in sole_footsteps(model, q)
    )
    grown = tuple(float(v) / 2 + STEP_UP_MARGIN for v in box.size)
    centre = (box.centre[0], box.centre[1], box.size[2] / 2)
    keep_out = Obstacle(box.name, centre, grown, ("feet", "shins"), yaw=float(box.yaw))
    top = box.centre[2] + box.size[2] / 2  # the box rests REST_DEPTH deep in the floor
    problem = step_up_problem(
        model,
        height=float(top - REST_DEPTH),  # the soles as deep in its top, where the env's replay sees them touch it
        box_x=float(near - mid.x),
        depth=box.size[0],
        onto=onto,
        q0=q,
        down=False,
        obstacles=(keep_out, *shelves),
        arm_range=None,
    )
    arms = tuple(map(float, standing_q0(model, 0.0, 0.0)[ARMS]))
    phases = tuple(dataclasses.replace(ph, arm_posture=arms) for ph in problem.schedule.phases)
    return dataclasses.replace(problem, schedule=Schedule(phases))


def set_down_pose(box, target) -> tuple[float, tuple[float, float, float]]:
    """Where the place sets the carried ``box`` (``ObjectSpec``) down for ``target`` (``Placement``): (yaw [rad], its
    centre [m]): at the target's position and yaw, but with the box's offset across the target's heading and its yaw
    relative to the target's kept, each within half the target's tolerance. The carry lets the box turn and slide in
    the grip (-0.095 rad and 3 cm in the 5 kg, 0 rad cell); turned back to the target's yaw in the hands while it is
    lowered, that place stopped at its 600-iteration limit, set down as held it converged (diagnostic runs)."""
    lateral = np.array([-math.sin(target.yaw), math.cos(target.yaw)])
    half = target.pos_tolerance / 2
    side = float(np.clip((np.asarray(box.centre[:2]) - target.pos[:2]) @ lateral, -half, half))
    turn = float(
        np.clip(math.remainder(box.yaw - target.yaw, math.pi), -target.yaw_tolerance / 2, target.yaw_tolerance / 2)
    )
    xy = np.asarray(target.pos[:2], float) + side * lateral
    return float(target.yaw) + turn, (float(xy[0]), float(xy[1]), box.size[2] / 2 - REST_DEPTH)


def _sole_mid_xy(model: G1Symbolic, q: np.ndarray) -> np.ndarray:
    mid = sole_midpoint(model, q)
    return np.array([mid.x, mid.y])


def _floor_place(
    env, model: G1Symbolic, q: np.ndarray, box, grips, target, shelves, q_keyframe: np.ndarray | None = None
) -> WholeBodyProblem:
    """The place of the carried ``box`` (``ObjectSpec`` where the carry left it) on the floor at ``target`` (the
    scenario's ``Placement``), from ``q`` (the carry's end, at rest): ``lower`` (carried, its reference height the
    floor's), ``set_down`` (resting at the target, the palms still on it), ``release`` (the palms let go, each
    leaving its face and sliding at most ``RELEASE_SLIP`` along it) and ``stand``. The rows and the legs' keep-out of
    the floor pick-up (``FLOOR_PICKUP``), S2's place weights; warm start: the IK of the pick-up's grasp at the target
    (torso bowed from the hips), or the configuration ``q_keyframe`` (perception's ``box_placed``, moved onto this
    stance), blended from and back to standing. The box is set down at :func:`set_down_pose`."""
    from locoman.perception.retarget import Retargeter, RetargetTargets

    left, right = sole_footsteps(model, q)
    yaw, rest = set_down_pose(box, target)
    on_floor = (ObjectSupport(box.name, "resting", pos=rest, yaw=yaw),)
    lower_n = max(1, round(PLACE_LOWER_S / PLACE_LOWER_NODE_S))
    release_n, stand_n = round(RELEASE_S / 0.1), round(STAND_S / 0.25)
    sched = Schedule(
        (
            double_support(
                PLACE_LOWER_S, lower_n, left, right, "lower", grips, (ObjectSupport(box.name, "carried", rest[2]),)
            ),
            double_support(0.6, 3, left, right, "set_down", grips, on_floor),
            double_support(RELEASE_S, release_n, left, right, "release", (), on_floor),
            double_support(STAND_S, stand_n, left, right, "stand", (), on_floor),
        )
    )
    # Warm start: the grasp at the target, and the palms 8 cm out of the faces (the pick-up's pre-grasp).
    ik = Retargeter(FLOOR_PICKUP["retarget"])
    R = np.array(
        [
            [math.cos(yaw), -math.sin(yaw), 0.0],
            [math.sin(yaw), math.cos(yaw), 0.0],
            [0, 0, 1.0],
        ]
    )
    soles = {"left_foot": np.asarray(left.pos), "right_foot": np.asarray(right.pos)}

    def keyframe(out: float, initial=None):
        palms = {}
        for g in grips:
            local = np.asarray(g.pos, float)
            n = np.array([0.0, math.copysign(1.0, local[1]), 0.0])
            surface = local - c.HAND_SPHERE_RADIUS * n
            palms[g.frame] = (np.asarray(rest) + R @ (surface + out * n), R @ n)
        targets = RetargetTargets(
            palms, soles, {k: v[:2] for k, v in soles.items()}, {k: 0.0 for k in soles}, float(target.yaw), {}
        )
        return ik.solve(targets, initial_qpos=initial).qpos

    mid = sole_midpoint(model, q)
    if q_keyframe is None:
        qpos_set = keyframe(0.0)
        q_set = G1Symbolic.from_mujoco(qpos_set)
    else:  # the keyframe over this stance (its soles' midpoint moved onto the stance's)
        q_set = np.array(q_keyframe, float)
        q_set[:2] += np.array([mid.x, mid.y]) - _sole_mid_xy(model, q_set)
        qpos_set = G1Symbolic.to_mujoco(q_set)[0]
    q_out = G1Symbolic.from_mujoco(keyframe(0.08, qpos_set))
    q_stand = standing_q0(model, mid.x, mid.y, mid.yaw, float(left.pos[2]))

    def blend(a, b, n):
        return [(1 - s) * a + s * b for s in np.arange(1, n + 1) / n]

    guess = [q, *blend(q, q_set, lower_n - 1), *[q_set] * 3, *blend(q_set, q_out, release_n)]
    guess += blend(q_out, q_stand, stand_n)
    half = tuple(float(v) / 2 for v in box.size)
    legs = tuple(float(v) / 2 + FLOOR_PICKUP["leg_clearance"] for v in box.size)
    obstacles = (
        Obstacle(box.name, box.centre, half, ("upper_body", "arms", "palms"), box.name),
        Obstacle(f"{box.name}_legs", box.centre, legs, ("feet", "shins", "thighs"), box.name),
        *shelves,
    )
    rows = {k: FLOOR_PICKUP[k] for k in ("waist_torque_max", "leg_torque_ratio", "arm_torque_ratio", "upright")}
    rows |= {k: FLOOR_PICKUP[k] for k in ("wrist_thigh_collision", "thigh_torso_collision", "grip_spin", "grip_patch")}
    return WholeBodyProblem(
        sched,
        q,
        objects=(box,),
        obstacles=obstacles,
        q_guess=np.array(guess),
        keep_out_midpoints=3,
        release_slip=RELEASE_SLIP,
        cop_margin=0.6,
        base_rate=5.0,
        weights=PLACE_WEIGHTS,
        arm_range=None,
        mu=0.4,
        grip_mu=CARRY["grip_mu"],
        wrist_torque_max=CARRY["wrist_torque_max"],
        name="place",
        **rows,
    )
