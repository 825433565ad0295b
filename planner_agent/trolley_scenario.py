"""S2, trolley pushing, planned from the env's reset state as a chain of subtask problems of the one builder.

Subtasks (paper Sec. V, the scenario's subtask list), each a :class:`problem.WholeBodyProblem` that starts where
the previous one ended (its last configuration, the objects' last poses, at rest):

1. ``approach``: walk from the reset pose (position and ``robot_yaw``) to the pick-up stance in front of the box;
2. ``pickup``: reach, grasp, lift, hold (:func:`primitives.pickup_from_scenario`);
3. ``carry``: walk with the box in the hands to the placing stance beside the trolley, turning to face it;
4. ``place``: lower the box onto the trolley's platform, let go of it;
5. ``to_handle``: walk round to the handle;
6. ``push``: grasp the handle and push the trolley >= 1 m (:func:`primitives.push_from_scenario`).

Each subtask is solved on its own, from IK keyframes (the paper's subtask warm start, Sec. IV-C-2); the plans
chain into one plan of the whole scenario (the junction nodes are shared: each subtask starts at rest in the
state the previous one ended in, so eq. (1) holds across the junctions). :func:`solve_holistic` then solves the
whole scenario as one TO (eq. (14)) from those plans, the stops at the junctions released.

Choices where the paper is silent (documented with the reason): the box is placed from the trolley's right side
(its -y side: the handle is at the rear and the G1 cannot reach over it), turned with the robot by a quarter
turn, its near face 3 cm inside the platform's edge (the G1's reach when squatting); the robot walks round the
trolley's rear corner through a waypoint beside the handle.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from locoman.envs import constants as c
from locoman.planner_agent.collision import SHAPES, Obstacle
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
from locoman.planner_agent.plan import Plan, SolverStats
from locoman.planner_agent.primitives import (
    EXECUTABLE_PUSH,
    PICKUP_WEIGHTS,
    POINT_PUSH,
    pickup_from_scenario,
    push_from_scenario,
    sole_footsteps,
    sole_midpoint,
    table_obstacles,
    walk_to,
)
from locoman.planner_agent.problem import (
    HANDS,
    SCENARIO_RESTARTS,
    ObjectSpec,
    TrajectoryOptimizer,
    WholeBodyProblem,
    WholeBodyWeights,
)
from locoman.planner_agent.transcription import Iteration
from locoman.tasks.spec import TrolleyObject

SUBTASKS = ("approach", "pickup", "carry", "place", "to_handle", "push")
# The push's palms on the handle (plan_trolley_scenario's push_contact): the paper's prehensile grasp, the palm
# spheres' points (primitives.POINT_PUSH), the prehensile push made for execution (primitives.EXECUTABLE_PUSH).
PUSH_CONTACTS = ("prehensile", "point", "executable")
# Walking with the box: slower steps and turns than empty-handed (measured: with the walk's 0.6 s steps, 0.3 rad
# turns and the pick-up's grip (0.5) and wrist limit (2.5 N m) IPOPT stalled at 300 iterations, violation 0.4,
# on the grip and wrist rows of the turn), the grip at 0.7 (the palms have 1.2) and the wrists at 4 of their 5 N m.
CARRY = {
    "step_duration": 0.8,
    "double_support_duration": 0.2,
    "nodes_per_double_support": 2,
    "max_turn": 0.2,
    "grip_mu": 0.7,
    "wrist_torque_max": 4.0,
}

# The palms as the paper's interactive patch contacts (``plan_trolley_scenario(grip=PATCH_GRIP)``; not the default,
# under which the shipped figures were made): eq. (3) for each palm's patch on its face, 1 cm half side
# (``WholeBodyProblem.grip_patch``; the shipped plans hold the box with palm moments 7 times what such a patch
# applies, tests/test_planner_pickup.py), the hold's grip (0.5) through the carry and the place, the wrists at 3 N m
# and the waist's roll and pitch at 45 N m. ``benchmarks/execution.py --cases carry_grip`` measures the carry with it.
# What the subtask problems set themselves (not ``grip`` settings): their schedules, objects, costs and walk settings.
_SCENARIO_SETTINGS = frozenset(
    {"schedule", "q0", "objects", "trolleys", "obstacles", "weights", "arm_range", "mu", "cop_margin", "name"}
    | {
        "q_guess",
        "keep_out_midpoints",
        "midpoint_phases",
        "leg_torque_phases",
        "release_slip",
        "base_rate",
        "base_height",
        "keyframes",
        "free_footsteps",
    }
)
PATCH_GRIP = {
    "grip_patch": 0.01,
    "grip_mu": 0.5,
    "wrist_torque_max": 3.0,
    "waist_torque_max": 45.0,
}
# The palms as what the G1 model's hands are, spheres (``grip=POINT_GRIP``): a point contact on each face (no
# moment about the face's tangents, torsion within the sphere's torsional friction) that does not spin on the face
# (eq. (5b) about the normal), so the plan's static wrist torques are what the physics' palms load the wrists with;
# the waist's roll and pitch within 45 N m as in PATCH_GRIP (without, the pick-up's waist pitch needed 1.02 times
# its 50 N m limit by inverse dynamics).
POINT_GRIP = {"grip_patch": 0.0, "grip_spin": True, "waist_torque_max": 45.0}


# Where the box is set down by default: its near face this far inside the deck's edge [m]
# (``plan_trolley_scenario(deck_inset=)``).
DECK_EDGE_INSET = 0.03

# Carrying keeps the waist near its neutral posture (Table I's posture term; the pick-up frees it to bend): without
# it the carry twisted the waist to its limits and lifted the box through the head (found in the kinematic replay).
CARRY_WEIGHTS = dataclasses.replace(PICKUP_WEIGHTS, waist_posture=WholeBodyWeights().waist_posture)
# ``plan_trolley_scenario(carry_momentum=True)``: the carry with the walks' angular-momentum and CoM-acceleration
# terms (the pick-up zeroes them). Without them the carry plans swing the robot's centroidal angular momentum by
# ~1.5 kg m^2/s at every touchdown and ask the robot and box for lateral accelerations that need a CoP beyond the
# soles (in session 21's hand runs, tracked with the held box in the QP, the CoM of robot and box then stayed
# within 2.6 cm of the plan's; benchmarks/execution.py --cases carry_point uses it).
CARRY_MOMENTUM_WEIGHTS = dataclasses.replace(
    CARRY_WEIGHTS,
    angular_momentum=WholeBodyWeights().angular_momentum,
    com_acceleration=WholeBodyWeights().com_acceleration,
)
# ``plan_trolley_scenario(carry_turn=True)``: the box turns with the robot in the carry. With the pick-up's weights
# (the arms' posture term 1e-2, the box's velocity terms 1e3, which penalize its yaw rate too) the carry keeps the
# box's world yaw while the robot turns by about 1 rad to face the trolley at the carry's end: the arms end twisted,
# the box off to the right, and tracked, the box tips in the palms over those last seconds (19.3 deg at most against
# 3.3 deg with these; benchmarks/execution.py --cases carry_brisk carry_turn).
CARRY_TURN = {"arm_posture": 1.0, "object_velocity": 10.0}
# Placing: the carry's weights with 10 times the base and arm velocity terms. With the carry's, the robot stood up
# from its bow in the release's first interval (0.3 s), and the right palm swept 7.7 cm deep through the box's top
# edge between the nodes (the 100 Hz replay); 5.5 cm with these and the keep-out at the intervals' quarters.
PLACE_WEIGHTS = dataclasses.replace(CARRY_WEIGHTS, base_lin_vel=1.0, base_ang_vel=1e1, arm_vel=1e1)
# The place bounds the waist's static roll and pitch torques (WholeBodyProblem.waist_torque_max; the G1's limit is
# 50 N m): bowing over the deck without it, the set-down's waist pitch needed 1.25 times its limit by inverse
# dynamics; with it, 0.94.
PLACE_WAIST_TORQUE = 45.0  # [N m]
# The push bounds the arms' static torques on the handle (WholeBodyProblem.arm_torque_ratio): without it the 5 kg,
# +0.6 rad cell's push asked 1.002 times the left shoulder pitch's 25 N m by inverse dynamics.
PUSH_ARM_TORQUE = 0.95  # [fraction of the motors' limits]
# The place's lowering of the box to the deck: its duration [s] (``plan_trolley_scenario(place_lower_s=)``), one
# node per PLACE_LOWER_NODE_S.
PLACE_LOWER_S = 2.0
PLACE_LOWER_NODE_S = 0.25
# The place bounds each stance leg's static joint torques too (WholeBodyProblem.leg_torque_ratio): lowering the 5 kg
# box to the deck, three cells of the grid asked 1.02 times the left hip pitch's 88 N m by inverse dynamics.
PLACE_LEG_TORQUE = 0.95  # [fraction of the motors' limits]
# ... in the lowering and the set-down only (WholeBodyProblem.leg_torque_phases): bounded in the release as well,
# the 2.5 kg, +0.6 rad cell's place stopped at its iteration limit (it converges in 142 without the bound).
PLACE_LEG_TORQUE_PHASES = ("lower", "set_down")
# The release's duration [s] (``plan_trolley_scenario(place_release_s=)``), one node per 0.1 s (see the schedule).
PLACE_RELEASE_S = 0.8
# [m] the shins' keep-out around where the box comes to rest, beyond its faces.
PLACE_SHIN_CLEARANCE = 0.02
# The deck's horizontal hold on the box set down on it [N per world axis] (ObjectSupport.drag): the trolley rolls
# almost freely, so the robot cannot lean on the box there (the tracker's deck holds the box by 0.05 of its load:
# tracking.TrackingGains.box_support_mu). Unbounded (as a table holds it), the 2.5 kg +0.6 rad cell's plan pulled
# itself forward on the box by 10 N through the set-down (its palm forces' sum), its own CoM 2.8 cm behind its soles'
# CoP bound, and tracked it drifted back and fell as it stood up (traced per 20 ms); with 2 N the same cell's place
# converges and is tracked through the release.
DECK_DRAG = 2.0
# The phases whose nodes ``place_own_com`` holds.
PLACE_OWN_COM_PHASES = ("release",)
# Letting go of the box, the palms leave its faces and slide at most this far along them over the first interval
# (WholeBodyProblem.release_slip): without it a palm swept 5.5 cm deep through its top edge there.
RELEASE_SLIP = 0.03  # [m]
# A box resting on a surface sits this deep in it, about as deep as MuJoCo's soft contact holds the 5 kg S2 box at
# rest (under a millimetre in a settling rollout); at exactly zero distance a kinematic replay has no contact, and
# the env's box_on_trolley (the box touching the platform) is false.
REST_DEPTH = 0.001  # [m]
# [m] straight back from the table before turning, short of walk_to's turn_to_walk (0.3 m), which it had equalled:
# rounding then decided whether the robot turned around to walk it (a 445-node carry instead of 173).
CARRY_BACK_OFF = 0.28
# The push is planned this far beyond the env's ``push_distance``: IPOPT meets its ``push >= distance`` row only to
# its constraint tolerance (0.99999999 m was replayed for 1 m), and the env's predicate is a strict ``>=``.
PUSH_MARGIN = 0.01  # [m]


class SubtaskResult(NamedTuple):
    name: str
    problem: WholeBodyProblem
    plan: Plan


def _trolley_pose(env) -> tuple[TrolleyObject, np.ndarray, float, np.ndarray]:
    """The S2 trolley's spec, its body origin's position (2,) [m] and yaw [rad] in ``env``, and that yaw's rotation
    (2, 2)."""
    trolley = next(o for o in env.scenario.objects if isinstance(o, TrolleyObject))
    t_yaw = _yaw(env, trolley.name)
    R_t = np.array([[math.cos(t_yaw), -math.sin(t_yaw)], [math.sin(t_yaw), math.cos(t_yaw)]])
    return trolley, env.data.xpos[env.model.body(trolley.name).id][:2].copy(), t_yaw, R_t


def _yaw(env, body: str) -> float:
    R = env.data.xmat[env.model.body(body).id].reshape(3, 3)
    return float(math.atan2(R[1, 0], R[0, 0]))


def _box_state(plan: Plan, box: ObjectSpec) -> ObjectSpec:
    """``box`` where ``plan`` left it (centre and yaw at its last node)."""
    x = plan.objects[box.name][-1]
    return ObjectSpec(box.name, box.mass, (x[0], x[1], x[2] + box.origin_below), box.origin_below, box.size, x[5])


def plan_trolley_scenario(
    env,
    optimizer: TrajectoryOptimizer | None = None,
    distance: float | None = None,
    standoff: float = 0.35,
    subtasks: tuple[str, ...] = SUBTASKS,
    progress: Callable[[str, Plan], None] | None = None,
    max_iter: int = 300,
    on_iteration: Callable[[Iteration], None] | None = None,
    walking: dict | None = None,
    keyframes=None,
    terms: KeyframeTerms | None = None,
    collisions: str = "hard",
    grip: dict | None = None,
    grasp_height: float = 0.0,
    carry_momentum: bool = False,
    held_keep_out: str = "superellipsoid",
    carry_max_step: float | None = None,
    carry_step_duration: float | None = None,
    carry_turn: bool = False,
    place_waist_torque: float | None = None,
    place_upright: bool = False,
    place_tilt_margin: float | None = None,
    place_thighs: bool = False,
    place_standoff: float | None = None,
    deck_inset: float = DECK_EDGE_INSET,
    legs_under_deck: bool = False,
    place_lower_s: float | None = None,
    place_release_s: float | None = None,
    place_ramp: bool = False,
    place_own_com: float | None = None,
    push_contact: str = "prehensile",
    restarts: int = SCENARIO_RESTARTS,
) -> list[SubtaskResult]:
    """Plan S2 from ``env``'s current (reset) state: the subtasks ``subtasks`` (a prefix of :data:`SUBTASKS`),
    each solved from where the previous one ended; ``distance`` [m] the trolley is pushed (None: the env's
    ``push_distance`` plus :data:`PUSH_MARGIN`); ``progress(name,
    plan)`` is called after each subtask, ``on_iteration`` after each IPOPT iteration. A subtask that does not
    converge, after ``restarts`` restarts from its last iterate (``TrajectoryOptimizer.solve``), ends the chain (its
    plan, with the solver's status, is the last one returned). ``walking``: settings
    of ``primitives.walk_to`` (e.g. ``step_duration``, ``max_step``, ``cop_margin``) for the empty-handed walks
    (approach, to_handle); its ``cop_margin`` also for the carry (whose steps are :data:`CARRY`'s).

    ``keyframes`` (``perception.keyframes.KeyframeSet`` of the trolley scenario; None: the IK keyframes only) guide
    the subtasks as :data:`S2_KEYFRAMES` maps them: their hand contacts are the pick-up's grasp points on the box
    and the push's on the handle (always: the paper's naive baseline keeps the contacts), and with the ``terms``
    switched on (None: all), eq. (9) at the keyframe's node, eq. (10) on the final stance of the walk before it
    (whose footsteps become free), the warm start of the keyframe's phase (its configuration, moved with its
    object, over the phase's stance). A keyframe
    that is infeasible, or whose contacts are off its object, raises ``ValueError`` naming its subtask.

    ``collisions`` (:data:`COLLISION_SETS`): ``"hard"``, every obstacle by eq. (11); ``"paper"``, the paper's S2
    forms (Sec. V-A): the hands (and arms) vs the box by the penalty eq. (12), the legs vs the trolley's platform
    by the homotopy eq. (13), the knees apart by eq. (11); the tables stay eq. (11).

    ``grip``: ``WholeBodyProblem`` settings of the box's grip for the pick-up, the carry and the place (e.g.
    :data:`PATCH_GRIP`, :data:`POINT_GRIP`; None: the pick-up's defaults and :data:`CARRY`'s ``grip_mu`` and
    ``wrist_torque_max``); ``grasp_height`` [m]: the palms this far above the side faces' centres
    (``pickup_from_scenario``; not with a keyframe's contacts); ``carry_momentum``: the carry's weights
    :data:`CARRY_MOMENTUM_WEIGHTS` instead of :data:`CARRY_WEIGHTS`; ``held_keep_out`` (``collision.SHAPES``): the
    shape of the box's keep-out while the robot handles it (pick-up, carry, place): the order-8 superellipsoid, or
    the exact ``"rounded_box"`` (on the 5 kg, +0.6 rad cell the holistic plan's elbow then stays 5.5 mm out of the
    box's corner instead of 11.2 mm; ``benchmarks/scenarios.py --held-keep-out``); ``carry_max_step`` [m]: the
    carry's longest step (None: ``walk_to``'s 0.25 m; tracked, the carry falls in its first long strides, in
    single supports of 1.15 s: ``benchmarks/execution.py --cases carry_short``); ``carry_step_duration`` [s]: the
    carry's nominal step duration (None: :data:`CARRY`'s 0.8 s); ``carry_turn``: the carry's weights changed by
    :data:`CARRY_TURN` (the box turns with the robot); ``place_waist_torque`` [N m]: the place's bound on the waist's
    static torques (None: :data:`PLACE_WAIST_TORQUE`, or the grip's ``waist_torque_max`` where smaller);
    ``place_upright``: the place out of the envs' fall predicate (``WholeBodyProblem.upright``; off, the shipped
    plans' place bows the torso beyond 1 rad or squats the pelvis to 0.26 m, which the env terminates as a fall
    however well it is tracked; on, the shipped place stops at its iteration limit, while with the point grip,
    ``grip_roll`` and ``arm_torque_ratio`` it converges: ``benchmarks/execution.py --cases s2_upright``);
    ``place_tilt_margin`` [rad]: with ``place_upright``, the place's torso this far within the env's fall tilt (None:
    ``problem.UPRIGHT_TILT_MARGIN``; a wider margin trades the bow for a squat: ``benchmarks/execution.py --cases
    s2_squat``); ``place_thighs``: the place keeps the thighs' tops out of the torso
    (``WholeBodyProblem.thigh_torso_collision``; the deepest squat pressed a thigh into it: ``--cases s2_thighs``);
    ``place_standoff`` [m]: the placing stance's sole midpoint this far from the box's centre on the deck (None:
    ``standoff``, the pick-up's); ``deck_inset`` [m]: the box's near face this far inside the deck's edge. A nearer
    box and stance shorten the lever of the box about the waist as it is set down (the waist pitch motor is what
    saturates there). ``legs_under_deck``: the legs kept out of the trolley's deck slab and its wheels
    (:func:`_platform_obstacles`) instead of the platform's whole volume down to the floor, so the toes may stand
    under the deck's edge and the stance come nearer the box. ``place_lower_s`` [s]: the lowering's duration (None:
    :data:`PLACE_LOWER_S`); ``place_ramp``: the box's reference height moves to the deck by a minimum-jerk profile over
    the lowering (``ObjectSupport.ramp``) instead of being the deck's height at every node (the plan then drops the
    box 0.2 m in the first 0.25 s; tracked, the waist saturates: ``benchmarks/execution.py --cases s2_lowered``).
    ``place_own_com``: in the release (:data:`PLACE_OWN_COM_PHASES`) the robot's own CoM (the box not counted) within
    this fraction of the soles' half length along the heading from their midpoint (``WholeBodyProblem.own_com_margin``;
    None: off, and the squat whose box counterweights the robot lets go with its own CoM 6.4 cm behind the soles'
    midpoint (forward kinematics of ``benchmarks/execution.py --cases s2_squat``'s plan), beyond the tracker's CoP
    margin of 5.1 cm; held in the set-down too, the place stopped at its iteration limit; ``--cases s2_handhold``);
    ``place_release_s`` [s]: the release's duration, from letting go to standing (None: :data:`PLACE_RELEASE_S`).
    ``push_contact``: the push's palms on the handle, ``"prehensile"`` (the paper's grasp) or ``"point"`` (the palm
    spheres on top of the bar, ``primitives.POINT_PUSH``'s contact settings; the walk to the handle stands the soles
    0.355 m behind them, as that standoff does) or ``"executable"`` (the prehensile grasp with
    ``primitives.EXECUTABLE_PUSH``'s settings: what the tracker executes with the env's prehensile handle grip)."""
    if collisions not in COLLISION_SETS:
        raise ValueError(f"collisions must be one of {list(COLLISION_SETS)}, got {collisions!r}")
    if held_keep_out not in SHAPES:
        raise ValueError(f"held_keep_out must be one of {list(SHAPES)}, got {held_keep_out!r}")
    walking = dict(walking or {})
    grip = dict(grip or {})
    if distance is None:
        distance = float(env.scenario.extras["push_distance"]) + PUSH_MARGIN
    unknown_grip = sorted(set(grip) - {f.name for f in dataclasses.fields(WholeBodyProblem)})
    if unknown_grip:
        raise ValueError(f"grip: {unknown_grip} are not WholeBodyProblem settings (e.g. {sorted(PATCH_GRIP)})")
    scenario_set = sorted(set(grip) & _SCENARIO_SETTINGS)
    if scenario_set:
        raise ValueError(
            f"grip: {scenario_set} are set by the scenario itself; grip settings are e.g. {sorted(PATCH_GRIP)}"
        )
    held = {"grip_mu": CARRY["grip_mu"], "wrist_torque_max": CARRY["wrist_torque_max"]} | grip  # carry and place
    carrying = {"cop_margin": walking["cop_margin"]} if "cop_margin" in walking else {}
    if carry_max_step is not None:
        if carry_max_step <= 0:
            raise ValueError(f"carry_max_step must be a positive step length [m], got {carry_max_step}")
        carrying["max_step"] = float(carry_max_step)
    if carry_step_duration is not None:
        if carry_step_duration <= 0:
            raise ValueError(f"carry_step_duration must be a positive duration [s], got {carry_step_duration}")
        carrying["step_duration"] = float(carry_step_duration)
    if place_standoff is not None and not 0.2 <= place_standoff <= 0.5:
        raise ValueError(f"place_standoff must be in [0.2, 0.5] m, got {place_standoff}")
    if not 0.0 <= deck_inset <= 0.1:
        raise ValueError(f"deck_inset must be in [0, 0.1] m, got {deck_inset}")
    if place_lower_s is not None and not 1.0 <= place_lower_s <= 6.0:
        raise ValueError(f"place_lower_s must be in [1, 6] s, got {place_lower_s}")
    if place_release_s is not None and not 0.5 <= place_release_s <= 4.0:
        raise ValueError(f"place_release_s must be in [0.5, 4] s, got {place_release_s}")
    if place_tilt_margin is not None and not (place_upright and 0.0 <= place_tilt_margin < c.MAX_TORSO_TILT):
        raise ValueError(
            f"place_tilt_margin needs place_upright and a margin in [0, {c.MAX_TORSO_TILT}) rad, "
            f"got {place_tilt_margin}"
        )
    if push_contact not in PUSH_CONTACTS:
        raise ValueError(f"push_contact must be one of {list(PUSH_CONTACTS)}, got {push_contact!r}")
    if place_own_com is not None and not 0 < place_own_com <= 1:
        raise ValueError(f"place_own_com must be in (0, 1] (of the sole's half length), got {place_own_com}")
    if place_waist_torque is not None and not 0 < place_waist_torque <= PLACE_WAIST_TORQUE:
        raise ValueError(f"place_waist_torque must be in (0, {PLACE_WAIST_TORQUE}] N m, got {place_waist_torque}")
    unknown = [s for s in subtasks if s not in SUBTASKS]
    if unknown or list(subtasks) != list(SUBTASKS[: len(subtasks)]):
        raise ValueError(f"subtasks must be a prefix of {list(SUBTASKS)}, got {list(subtasks)}")
    opt = optimizer or TrajectoryOptimizer()
    model: G1Symbolic = opt.model
    trolley, t_pos, t_yaw, R_t = _trolley_pose(env)
    box_body = env.scenario.object(env.scenario.manipulated_box)
    box_pos = env.data.xpos[env.model.body(box_body.name).id]
    out: list[SubtaskResult] = []
    q = G1Symbolic.from_mujoco(env.data.qpos[: c.NQ_ROBOT].copy())

    guides = _keyframe_guides(env, keyframes, distance) if keyframes is not None else {}
    terms = terms or KeyframeTerms()

    def solve(name: str, problem: WholeBodyProblem) -> bool:
        nonlocal q
        problem = apply_guides(problem, name, guides, terms)
        if collisions == "paper":
            problem = _paper_collisions(problem, box_body.name, platform.name)
        plan = opt.solve(problem, max_iter=max_iter, progress=on_iteration, restarts=restarts)
        plan.scenario = env.scenario.name
        out.append(SubtaskResult(name, problem, plan))
        if progress is not None:
            progress(name, plan)
        q = plan.q[-1]
        return plan.solver.success

    platform_legs = _platform_obstacles(trolley, t_pos, t_yaw, legs_under_deck)
    platform = platform_legs[0]
    tables = table_obstacles(env)  # tops for the arms and torso, volumes for the legs
    if "approach" in subtasks:
        goal = Pose2D(float(box_pos[0] - standoff), float(box_pos[1]), _yaw(env, box_body.name))
        if not solve("approach", walk_to(model, q, goal, obstacles=tables, name="approach", **walking)):
            return out
    if "pickup" not in subtasks:
        return out
    grasp = {"grasp_points": guides["box_picked"].contacts} if "box_picked" in guides else {}  # the keyframe's contacts
    if grasp_height:
        if grasp:
            raise ValueError("grasp_height moves the default grasp points; the keyframes give their own contacts")
        grasp = {"grasp_height": grasp_height}
    pickup = pickup_from_scenario(env, model, q0=q, standoff=standoff, held_keep_out=held_keep_out, **grasp, **grip)
    # The held box keeps the arms out by ARM_SPHERES too, from the pick-up on (the carry starts where it ends).
    arms = tuple(
        dataclasses.replace(o, parts=(*o.parts, "arms")) if o.attached_to == box_body.name else o
        for o in pickup.obstacles
    )
    if not solve("pickup", dataclasses.replace(pickup, obstacles=arms)):
        return out
    box = _box_state(out[-1].plan, out[-1].problem.objects[0])
    grips = tuple(s for s in out[-1].problem.schedule.phases[-1].contacts if s.obj == box.name)
    keep_out = out[-1].problem.obstacles  # the box (moving with it) and the table top, for the arms and torso
    carried = (ObjectSupport(box.name, "carried", box.centre[2]),)  # at the height it was lifted to
    common = {"weights": PICKUP_WEIGHTS, "arm_range": None, "mu": 0.4}
    # Placing stance: beside the trolley's right side, facing it (a quarter turn left from the pick-up).
    place_yaw = t_yaw + math.pi / 2
    box_local_y = -trolley.platform_size[1] / 2 + box.size[0] / 2 + deck_inset  # the turned box's near face inside
    place_xy = t_pos + R_t @ [0.0, box_local_y]
    stance = place_xy + R_t @ [0.0, -(place_standoff or standoff)]
    if "carry" in subtasks:
        carry_weights = CARRY_MOMENTUM_WEIGHTS if carry_momentum else CARRY_WEIGHTS
        if carry_turn:
            carry_weights = dataclasses.replace(carry_weights, **CARRY_TURN)
        # Back away from the table first (straight back, CARRY_BACK_OFF), then turn to the trolley: a turn at the
        # pick-up stance swept the box over the table and the path to the trolley clipped the table's corner leg.
        here = sole_midpoint(model, q)
        back_xy = np.array([here.x, here.y]) - CARRY_BACK_OFF * np.array([math.cos(here.yaw), math.sin(here.yaw)])
        back = Pose2D(*back_xy, here.yaw)
        problem = walk_to(
            model,
            q,
            Pose2D(*stance, place_yaw),
            via=(back,),
            hands=grips,
            supports=carried,
            objects=(box,),
            obstacles=(*keep_out, *(t for t in tables if "feet" in t.parts), *platform_legs),
            name="carry",
            **(CARRY | held | carrying),
            **{**common, "weights": carry_weights},
        )
        if not solve("carry", problem):
            return out
        box = _box_state(out[-1].plan, box)
    if "place" not in subtasks:
        return out
    left, right = sole_footsteps(model, q)
    deck = (float(place_xy[0]), float(place_xy[1]), trolley.platform_height + box.size[2] / 2 - REST_DEPTH)
    on_deck = ObjectSupport(box.name, "resting", pos=deck, yaw=box.yaw, drag=DECK_DRAG)
    # The thighs too: the squat that lowers the box brought a hip 6 cm into it (the 100 Hz replay).
    box_obstacle = Obstacle(
        box.name,
        box.centre,
        tuple(np.asarray(box.size) / 2),
        ("upper_body", "arms", "thighs", "palms"),
        box.name,
        shape=held_keep_out,
    )
    # The shins out of where the box comes to rest (a fixed keep-out there, grown by the clearance): a knee in the squat
    # went 1 cm into it.
    deck_box = Obstacle(
        f"{box.name}_on_deck", deck, tuple(np.asarray(box.size) / 2 + PLACE_SHIN_CLEARANCE), ("shins",), yaw=box.yaw
    )
    lower_s = place_lower_s or PLACE_LOWER_S
    release_n = round((place_release_s or PLACE_RELEASE_S) / 0.1)
    lower_n = max(1, round(lower_s / PLACE_LOWER_NODE_S))
    lowered = ObjectSupport(box.name, "carried", deck[2], ramp=place_ramp)
    sched = Schedule(
        (
            double_support(lower_s, lower_n, left, right, "lower", grips, (lowered,)),
            double_support(3 * 0.2, 3, left, right, "set_down", grips, (on_deck,)),
            # 0.1 s intervals: with 0.2 s ones (keep-out at their quarters) the 5 kg, +1.2 rad cell's right palm swept
            # 4.9 cm into the box's top edge between the checked points as the robot stood up (at their eighths
            # instead, the place stopped at its iteration limit in two cells)
            double_support(release_n * 0.1, release_n, left, right, "release", (), (on_deck,)),
        )
    )
    waist = place_waist_torque or min(PLACE_WAIST_TORQUE, held.get("waist_torque_max", math.inf))
    place = WholeBodyProblem(
        sched,
        q,
        objects=(box,),
        # The handle frame too, which the walk to the handle keeps the arms and palms out of from its first node on:
        # without it here, places ended with an arm in its keep-out and that walk was infeasible from their stance
        # (five of session 38's ten cells; each converged in 33-34 iterations with the handle left out of it).
        obstacles=(box_obstacle, deck_box, *platform_legs, _handle_obstacle(trolley, t_pos, t_yaw)),
        q_guess=np.tile(q, (sched.n_nodes, 1)),
        keep_out_midpoints=3,  # at the quarters of each interval: a palm leaving the box sweeps fast
        release_slip=RELEASE_SLIP,
        # the wrists out of the thighs: letting go low beside the legs, the right wrist swept 1.9 cm into its hip
        # between the nodes (the 100 Hz replay; on another CPU the same problem's iterates had kept it out)
        wrist_thigh_collision=True,
        thigh_torso_collision=place_thighs,
        upright=place_upright,
        **({} if place_tilt_margin is None else {"upright_tilt_margin": place_tilt_margin}),
        leg_torque_ratio=PLACE_LEG_TORQUE,
        leg_torque_phases=PLACE_LEG_TORQUE_PHASES,
        cop_margin=0.6,
        own_com_margin=place_own_com,
        own_com_phases=PLACE_OWN_COM_PHASES,
        base_rate=5.0,
        name="place",
        # the carry's grip and wrist limits (it ends at them), the waist's within PLACE_WAIST_TORQUE or lower
        **(held | {"waist_torque_max": waist}),
        **{**common, "weights": PLACE_WEIGHTS},
    )
    if not solve("place", place):
        return out
    box = _box_state(out[-1].plan, box)
    if "to_handle" in subtasks:
        # Round the trolley's rear corner: back away, beside the handle, then behind it.
        handle = -trolley.platform_size[0] / 2 - trolley.handle_offset - trolley.handle_radius - c.HAND_SPHERE_RADIUS
        behind = t_pos + R_t @ [handle - 0.30, 0.0]
        corner = t_pos + R_t @ [handle - 0.35, -trolley.platform_size[1] / 2 - 0.30]
        obstacles = (
            *platform_legs,
            # The legs out of the box grown by 2 cm (the first step back had a knee 2.9 cm and a hip 1.9 cm in it with
            # the feet and shins alone), the arms and palms out of the box itself (they start at its faces, where the
            # place let go).
            Obstacle(
                box.name, box.centre, tuple(np.asarray(box.size) / 2 + 0.02), ("feet", "shins", "thighs"), yaw=box.yaw
            ),
            Obstacle(
                box.name, box.centre, tuple(np.asarray(box.size) / 2), ("upper_body", "arms", "palms"), yaw=box.yaw
            ),
            _handle_obstacle(trolley, t_pos, t_yaw),
        )
        # The corner waypoint faces the next leg (along the trolley's side): one quarter turn there, not a half turn
        # and back (26 footsteps instead of 39 when it faced the trolley's heading).
        corner_pose = Pose2D(*corner, t_yaw + math.pi / 2)
        # First a step back from the platform (the placing stance has the toes at its edge: a turn there cannot
        # place its footsteps clear of it).
        here = sole_midpoint(model, q)
        away = Pose2D(*(np.array([here.x, here.y]) - R_t @ [0.0, 0.15]), here.yaw)
        problem = walk_to(
            model,
            q,
            Pose2D(*behind, t_yaw),
            via=(away, corner_pose),
            obstacles=obstacles,
            # The arms leave the box's faces in the first interval, checked at its quarters (at the nodes only, a
            # palm swept 2.8 cm through the box there in the 100 Hz replay of the 2.5 kg, -0.6 rad cell).
            keep_out_midpoints=3,
            midpoint_phases=("start",),
            # the wrists out of the thighs: leaving the box from the place's crouch, the right wrist swept 1.9 cm into
            # its hip (the 100 Hz replay of the 5 kg, +0.6 rad cell once the place bounded the legs' torques)
            wrist_thigh_collision=True,
            name="to_handle",
            **walking,
        )
        if not solve("to_handle", problem):
            return out
    handle = _push_settings(push_contact)
    if "trolley_grasped" in guides:  # the keyframe's contacts, along the bar
        points = guides["trolley_grasped"].contacts  # on the handle (checked by _keyframe_guides)
        ys = [float(np.clip(points[h][1], -trolley.handle_width / 2, trolley.handle_width / 2)) for h in HANDS]
        handle["grasp_y"] = tuple(ys)
    # The box rides the deck where the place left it: its mass and inertia join the trolley's (rigidly: the chained
    # plan carries it with the deck, :func:`chain`'s riders; its friction use there is reported, not a row).
    load = (box.mass, box.centre[:2], box.yaw_inertia)
    if "push" in subtasks and solve(
        "push",
        push_from_scenario(
            env, model, distance=distance, q_start=q, arm_torque_ratio=PUSH_ARM_TORQUE, load=load, **handle
        ),
    ):
        out[-1].plan.parameters["riders"] = {box.name: trolley.name}
    return out


def replan_push(
    env,
    optimizer: TrajectoryOptimizer | None = None,
    walking: dict | None = None,
    push_contact: str = "prehensile",
    max_iter: int = 300,
    restarts: int = SCENARIO_RESTARTS,
) -> list[SubtaskResult]:
    """S2's end re-planned from ``env``'s current state (the robot standing near the trolley after the walk to the
    handle, the box on the deck, the trolley wherever it rolled): ``to_handle``, a walk straight to the standing pose
    behind the handle where the trolley is now (the same obstacles and standoff as the chain's), then the ``push`` with
    the box's measured pose as the load, far enough along the trolley's present heading that its displacement along its
    heading at reset reaches the env's ``push_distance`` plus :data:`PUSH_MARGIN`. A walk that does not converge (after
    ``restarts`` restarts from its last iterate) ends the list. What the agent's re-planning
    (``AgentConfig.replan_push``) executes when the trolley is off the plan at the push's start: set rolling by the
    set-down (its wheels roll almost freely), the S2 trolley stood 0.36 m and 0.7 rad from its planned pose there
    (``benchmarks/execution.py --cases s2_grip``)."""
    if push_contact not in PUSH_CONTACTS:
        raise ValueError(f"push_contact must be one of {list(PUSH_CONTACTS)}, got {push_contact!r}")
    opt = optimizer or TrajectoryOptimizer()
    model: G1Symbolic = opt.model
    trolley, t_pos, t_yaw, R_t = _trolley_pose(env)
    spec = env.scenario.object(env.scenario.manipulated_box)
    b = env.model.body(spec.name).id
    centre = env.data.xpos[b] + env.data.xmat[b].reshape(3, 3) @ np.array([0.0, 0.0, spec.size[2] / 2])
    # (the box body's origin is its bottom face's centre: its geometric centre half its height above)
    box = ObjectSpec(
        spec.name, float(env.model.body_mass[b]), tuple(centre), spec.size[2] / 2, spec.size, _yaw(env, spec.name)
    )
    snap = env.snapshot()
    start = snap.initial_object_rot[trolley.name][:2, 0]  # the heading at reset, along which the env measures
    done = float((t_pos - snap.initial_object_pos[trolley.name][:2]) @ start)
    goal = float(env.scenario.extras["push_distance"]) + PUSH_MARGIN
    distance = max(goal - done, 0.0) / max(float(R_t[:, 0] @ start), 0.5)
    q = G1Symbolic.from_mujoco(env.data.qpos[: c.NQ_ROBOT].copy())
    handle = -trolley.platform_size[0] / 2 - trolley.handle_offset - trolley.handle_radius - c.HAND_SPHERE_RADIUS
    behind = t_pos + R_t @ [handle - 0.30, 0.0]
    obstacles = (
        *_platform_obstacles(trolley, t_pos, t_yaw, False),
        Obstacle(
            box.name, box.centre, tuple(np.asarray(box.size) / 2 + 0.02), ("feet", "shins", "thighs"), yaw=box.yaw
        ),
        _handle_obstacle(trolley, t_pos, t_yaw),
    )
    results: list[SubtaskResult] = []

    def solve(name: str, problem: WholeBodyProblem) -> bool:
        plan = opt.solve(problem, max_iter=max_iter, restarts=restarts)
        plan.scenario = env.scenario.name
        results.append(SubtaskResult(name, problem, plan))
        return plan.solver.success

    walk = walk_to(model, q, Pose2D(*behind, t_yaw), obstacles=obstacles, name="to_handle", **(walking or {}))
    if not solve("to_handle", walk):
        return results
    load = (box.mass, box.centre[:2], box.yaw_inertia)
    q_walked = results[-1].plan.q[-1]
    settings = _push_settings(push_contact)
    push = push_from_scenario(
        env, model, distance=distance, q_start=q_walked, arm_torque_ratio=PUSH_ARM_TORQUE, load=load, **settings
    )
    if solve("push", push):
        results[-1].plan.parameters["riders"] = {box.name: trolley.name}
    return results


def _push_settings(push_contact: str) -> dict:
    """``push_from_scenario``'s settings of a :data:`PUSH_CONTACTS` name."""
    return {
        "prehensile": {},
        "point": {k: v for k, v in POINT_PUSH.items() if k != "standoff"},
        "executable": dict(EXECUTABLE_PUSH),
    }[push_contact]


# Perception's S2 keyframes on the chain: subtask -> (the planner subtask and its phase and node for eq. (9) and the
# warm start, the walk whose final stance takes eq. (10)). The placing keyframe's object pose is where the box will
# stand on the deck (see plan_trolley_scenario), the pushed one's the trolley pushed by the distance.
S2_KEYFRAMES = {
    "box_picked": ("pickup", "hold", "last", "approach"),
    "box_on_trolley": ("place", "set_down", "first", "carry"),
    "trolley_grasped": ("push", "grasp", "first", "to_handle"),
    "trolley_pushed": ("push", "stop", "last", "push"),
}


COLLISION_SETS = ("hard", "paper")


def _platform_obstacles(trolley: TrolleyObject, t_pos, t_yaw: float, under_deck: bool) -> tuple[Obstacle, ...]:
    """The parked trolley for the legs (the swinging feet and the shins), each box grown by 3 cm (the reset's yaw
    noise, the swing's segments between nodes). ``under_deck`` False: the platform's whole volume, from the floor to
    the deck, axis-aligned. True: the deck slab (the first, named as the platform) and the four wheels (each caster's
    swivel circle), turned with the trolley: the space under the deck between the wheels is free, so the toes can
    stand under the deck's edge (its underside is 0.23 m up; the lowest shin sphere reaches 0.12 m)."""
    px, py, pz = (s / 2 for s in trolley.platform_size)
    grow = 0.03
    name = f"{trolley.name}_platform"
    if not under_deck:
        half = (px + grow, py + grow, trolley.platform_height / 2 + grow)
        return (Obstacle(name, (*t_pos, trolley.platform_height / 2), half, ("feet", "shins")),)
    R = np.array([[math.cos(t_yaw), -math.sin(t_yaw)], [math.sin(t_yaw), math.cos(t_yaw)]])
    slab = (*t_pos, trolley.platform_height - pz)
    out = [Obstacle(name, slab, (px + grow, py + grow, pz + grow), ("feet", "shins"), yaw=t_yaw)]
    r = trolley.wheel_radius
    for tag, x, y, caster in trolley.wheels():  # a caster's wheel trails its swivel axis (at x + trail) any way
        trail = trolley.caster_trail if caster else 0.0
        centre = (*(np.asarray(t_pos) + R @ [x + trail, y]), r)
        half = (r + trail + grow, r + trail + grow, r + grow)  # the tyre is a sphere of radius r
        out.append(Obstacle(f"{trolley.name}_{tag}_wheel", centre, half, ("feet", "shins"), yaw=t_yaw))
    return tuple(out)


def _paper_collisions(problem: WholeBodyProblem, box: str, platform: str) -> WholeBodyProblem:
    """``problem`` with the paper's S2 collision forms: the box kept from the hands and arms by eq. (12), the
    trolley's platform from the legs by eq. (13); the rest (tables, the legs vs the box) as they are."""

    def form(ob: Obstacle) -> Obstacle:
        if ob.name == box and "feet" not in ob.parts:
            return dataclasses.replace(ob, form="penalty")
        if ob.name == platform:
            return dataclasses.replace(ob, form="homotopy")
        return ob

    return dataclasses.replace(problem, obstacles=tuple(form(ob) for ob in problem.obstacles))


def _handle_obstacle(trolley: TrolleyObject, xy, yaw: float) -> Obstacle:
    """The trolley's handle frame (the bar and its two posts, from the platform's rear edge to the bar, grown by
    2 cm) as a box the arms and palms stay out of: rounding the rear corner to the handle, a swinging wrist went
    2.3 cm into a post (the 100 Hz replay). Axis-aligned like the platform's: the reset turns the trolley by a few
    hundredths of a radian at most."""
    px, r = trolley.platform_size[0] / 2, trolley.handle_radius
    x0, x1 = -px - trolley.handle_offset - r, -px + 0.01 + r  # chassis x: the bar to the posts' feet
    z0, z1 = (
        trolley.platform_height - trolley.platform_size[2],
        trolley.handle_height + r,
    )  # the platform's underside up
    centre = np.asarray(xy) + (x0 + x1) / 2 * np.array([math.cos(yaw), math.sin(yaw)])  # on the chassis x axis
    half = np.array([(x1 - x0) / 2, trolley.handle_width / 2 + r, (z1 - z0) / 2]) + 0.02
    return Obstacle(f"{trolley.name}_handle", (*centre, (z0 + z1) / 2), tuple(half), ("upper_body", "arms", "palms"))


def _keyframe_guides(env, keyframes, distance: float) -> dict[str, KeyframeGuide]:
    """:data:`S2_KEYFRAMES` of ``keyframes`` in ``env``'s scene, checked against the objects where they stand now."""
    from locoman.perception.surfaces import ObjectSurface

    if keyframes.scenario != env.scenario.name:
        raise ValueError(f"keyframes are for {keyframes.scenario!r}, the env is {env.scenario.name!r}")
    trolley = next(o for o in env.scenario.objects if isinstance(o, TrolleyObject))
    out = {}
    for kf in keyframes.keyframes:
        if kf.subtask not in S2_KEYFRAMES:
            raise ValueError(f"keyframe {kf.subtask!r}: S2's planner has none; mapped: {list(S2_KEYFRAMES)}")
        name = next(s for s in env.scenario.subtasks if s.name == kf.subtask).obj
        b = env.model.body(name).id
        here = ScenePose(*map(float, env.data.xpos[b]), _yaw(env, name))
        check_keyframe(kf, ObjectSurface(env.model, env.data, name), here)
        if kf.subtask == "box_on_trolley":  # the box on the deck, turned a quarter with the robot
            t_xy, t_yaw = env.data.xpos[env.model.body(trolley.name).id][:2], _yaw(env, trolley.name)
            half_y = trolley.platform_size[1] / 2
            box = env.scenario.object(name)
            xy = t_xy + np.array([[math.cos(t_yaw), -math.sin(t_yaw)], [math.sin(t_yaw), math.cos(t_yaw)]]) @ [
                0.0,
                -half_y + box.size[0] / 2 + 0.03,
            ]
            here = ScenePose(float(xy[0]), float(xy[1]), trolley.platform_height, here.yaw + math.pi / 2)
        elif kf.subtask == "trolley_pushed":
            here = here._replace(x=here.x + distance * math.cos(here.yaw), y=here.y + distance * math.sin(here.yaw))
        local = {x.end_effector: tuple(map(float, perceived_pose(kf).to_local(x.position))) for x in kf.contacts}
        if name == trolley.name:
            _check_handle_contacts(kf.subtask, local, trolley)
        out[kf.subtask] = KeyframeGuide(*S2_KEYFRAMES[kf.subtask], *keyframe_in_scene(kf, here), local)
    return out


def _check_handle_contacts(subtask: str, points: dict, trolley: TrolleyObject) -> None:
    """The hands' contacts (chassis frame) on the trolley's handle bar, left of right, or ``ValueError``."""
    bar = trolley.handle_grasp_points()[0]  # on the bar's axis (x, z)
    for hand, p in points.items():
        off = math.hypot(p[0] - bar[0], p[2] - bar[2]) - trolley.handle_radius
        if off > CONTACT_TOLERANCE or abs(p[1]) > trolley.handle_width / 2 + CONTACT_TOLERANCE:
            raise ValueError(
                f"keyframe {subtask!r}: the {hand} contact is not on the handle ({100 * off:.1f} cm off its bar, "
                f"{p[1]:+.2f} m along it; the bar is {trolley.handle_width:.2f} m wide)"
            )
    if set(HANDS) <= set(points) and points["left_hand"][1] <= points["right_hand"][1]:
        raise ValueError(f"keyframe {subtask!r}: the left hand's contact is not left of the right hand's on the handle")


def solve_holistic(
    results: list[SubtaskResult],
    optimizer: TrajectoryOptimizer | None = None,
    max_iter: int = 300,
    on_iteration: Callable[[Iteration], None] | None = None,
    wrist_thighs: bool = True,
    ipopt: dict | None = None,
    multipliers: bool = False,
) -> list[SubtaskResult]:
    """The whole scenario as one TO (paper eq. (14)) from the subtask plans ``results`` (all converged: the paper's
    subtask-like warm start, Sec. IV-C-2): :meth:`problem.TrajectoryOptimizer.solve_holistic` over their problems,
    the stops between subtasks released. ``wrist_thighs``: the subtasks that hold the box keep the wrists out of the
    thighs (``WholeBodyProblem.wrist_thigh_collision``): released, the place's bow swept the right wrist 2.4 cm into
    the right thigh (the 100 Hz replay), which the subtask chain does not need (with those rows in the subtask
    place, three of the five 5 kg cells asked 1.01-1.02 times a hip pitch limit). The results carry the holistic
    plans (each with the one solve's stats); :func:`chain` joins them as it joins the subtasks'. ``ipopt`` and
    ``multipliers``: the holistic start's settings (``TrajectoryOptimizer.solve_holistic``;
    ``benchmarks/holistic_start.py`` compares them)."""
    if not results or not all(r.plan.solver.success for r in results):
        statuses = [(r.name, r.plan.solver.status) for r in results]
        raise ValueError(f"the holistic solve starts from converged subtasks, got {statuses}")
    opt = optimizer or TrajectoryOptimizer()
    riders = results[-1].plan.parameters.get("riders")
    problems = [
        dataclasses.replace(r.problem, wrist_thigh_collision=True) if wrist_thighs and r.problem.objects else r.problem
        for r in results
    ]
    plans = opt.solve_holistic(
        problems,
        [r.plan for r in results],
        max_iter=max_iter,
        progress=on_iteration,
        ipopt=ipopt,
        multipliers=multipliers,
    )
    for p in plans:
        p.scenario = results[0].plan.scenario
    if riders is not None:
        plans[-1].parameters["riders"] = riders
    return [SubtaskResult(r.name, prob, p) for r, prob, p in zip(results, problems, plans, strict=True)]


def _ride(pose: np.ndarray, carrier: np.ndarray) -> np.ndarray:
    """(N, 6) poses (x, y, z [m], roll, pitch, yaw [rad]) of an object at ``pose`` on ``carrier``'s node 0 that
    moves with the carrier's planar motion ``carrier`` (N, 6): fixed in its frame."""
    rot = lambda a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])  # noqa: E731
    rel = rot(-carrier[0, 5]) @ (pose[:2] - carrier[0, :2])
    out = np.tile(pose, (len(carrier), 1))
    for k, c_ in enumerate(carrier):
        out[k, :2] = c_[:2] + rot(c_[5]) @ rel
        out[k, 5] = pose[5] + c_[5] - carrier[0, 5]
    return out


def chain(results: list[SubtaskResult]) -> Plan:
    """The subtask plans as one plan: times shifted, each later subtask's first node (the previous one's last,
    at rest) dropped; wrenches of frames a subtask does not use are zero; an object a subtask does not plan keeps
    its pose (where the previous subtask left it, else where the first subtask that moves it finds it), unless the
    subtask's plan lists it in ``parameters["riders"]`` (object -> a planned object it rests on, e.g. the box on
    the pushed trolley): then it moves with that one. Plans of one holistic solve (``parameters["holistic"]``) count
    its iterations, time and objective once."""
    frames = sorted({f for r in results for f in r.plan.forces})
    objects = sorted({o for r in results for o in r.plan.objects})
    t, q, v, h, forces, moments, objs, phases = [], [], [], [], {}, {}, {}, []
    t0, n0 = 0.0, 0
    last = {o: next(r.plan.objects[o][0] for r in results if o in r.plan.objects) for o in objects}  # until moved
    for i, r in enumerate(results):
        p, s = r.plan, (0 if i == 0 else 1)
        n = p.n_nodes - s
        t.append(p.t[s:] - p.t[0] + t0)
        q.append(p.q[s:])
        v.append(p.v[s:])
        h.append(p.h[s:])
        for f in frames:
            forces.setdefault(f, []).append(p.forces.get(f, np.zeros((p.n_nodes, 3)))[s:])
            moments.setdefault(f, []).append(p.moments.get(f, np.zeros((p.n_nodes, 3)))[s:])
        riders = p.parameters.get("riders", {})
        for o in objects:
            if o in p.objects:
                last[o] = p.objects[o][-1]
                objs.setdefault(o, []).append(p.objects[o][s:])
            elif o in riders:  # rigidly on a moving object of this subtask
                track = _ride(last[o], p.objects[riders[o]])
                last[o] = track[-1]
                objs.setdefault(o, []).append(track[s:])
            else:
                objs.setdefault(o, []).append(np.tile(last[o], (n, 1)))
        for name, a, b in p.phases:
            phases.append((f"{r.name}/{name}", n0 + max(a - s, 0), n0 + b - s))
        t0, n0 = t[-1][-1], n0 + n
    cat = np.concatenate
    holistic = all(r.plan.parameters.get("holistic", False) for r in results)
    once = (lambda xs: next(iter(xs))) if holistic else sum  # the holistic solve's figures are each subtask's
    return Plan(
        t=cat(t),
        q=cat(q),
        v=cat(v),
        h=cat(h),
        forces={f: cat(x) for f, x in forces.items()},
        moments={f: cat(x) for f, x in moments.items()},
        objects={o: cat(x) for o, x in objs.items()},
        phases=phases,
        scenario=results[0].plan.scenario,
        solver=SolverStats(  # the subtasks' solves together, or the one holistic solve
            results[-1].plan.solver.status,
            all(r.plan.solver.success for r in results),
            once(r.plan.solver.iterations for r in results),
            once(r.plan.solver.wall_s for r in results),
            once(r.plan.solver.objective for r in results),
            max(r.plan.solver.constraint_violation for r in results),
            sum(r.plan.solver.n_variables for r in results),
            sum(r.plan.solver.n_constraints for r in results),
            once(r.plan.solver.build_s for r in results),
            once(r.plan.solver.solve_s for r in results),
            once(r.plan.solver.eval_s for r in results),
            sum(r.plan.solver.restarts for r in results),
        ),
        parameters={
            "subtasks": [
                [r.name, r.plan.solver.status, r.plan.solver.iterations, r.plan.solver.restarts] for r in results
            ],
            "holistic": holistic,
            "in_contact": {
                f: [
                    bool(b)
                    for i, r in enumerate(results)
                    for b in r.plan.parameters["in_contact"].get(f, [False] * r.plan.n_nodes)[(0 if i == 0 else 1) :]
                ]
                for f in frames
            },
        },
    )
