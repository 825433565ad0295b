"""One whole-body trajectory-optimization problem over a phase schedule (paper Sec. IV, eq. 14).

A :class:`WholeBodyProblem` is a :class:`phases.Schedule` (per phase: the active robot contacts, the swinging
feet, how each object is supported), the start configuration, the objects (:class:`ObjectSpec`), the obstacles
and the settings of the constraints. :class:`TrajectoryOptimizer` transcribes any such problem node by node into
:class:`transcription.SeparableNLP` (the crocoddyl way: one shooting problem, the rows and costs of each node
chosen by the phase it belongs to). Walking, stepping up, picking up and pushing the trolley (:mod:`primitives`),
and the S2 subtasks (:mod:`trolley_scenario`), are schedules of this one builder. A whole scenario solved as one
problem (eq. 14, :meth:`TrajectoryOptimizer.solve_holistic`) is its subtask problems as segments of one
:class:`transcription.ChainedNLP`, each keeping its own node layout and rows, tied at the junctions.

The node layout follows from the schedule: ``q`` (35), ``v`` (35), ``h`` (6), a wrench (6) per contact frame used
in some phase, an eq. (2a) slack per sole, an eq. (4) slack (3) per hand that grasps, per box its centre ``p_o``
and velocity ``v_o`` (3 each), yaw and yaw rate, support force and yaw moment (4), per trolley its planar state
(6), momentum (3) and rear-axle lateral force, and the time step ``dt`` (a variable per node, tied within a
phase). Rows of node ``k`` (nonlinear in node k, linear in node k-1):

* eq. (1): ``h_k = h_{k-1} + dt_k [m g + sum f_i ; sum (r_i - c) x f_i + tau_i]`` (forces, contact points and
  CoM of node k: semi-implicit), ``q_k = q_{k-1} + dt_k v_k`` and ``h_k = A(q_k) v_k`` at every node;
* sole patches, eq. (2): ``(r_z - z_g) + r_dot_z / k_z + s_z = 0`` (slack penalized), the patch held at its
  footstep in x, y, flat (2c) and at the footstep's yaw; eq. (3): linearized friction pyramid, CoP within
  ``cop_margin`` of the patch, torsional friction, in the sole frame;
* swing feet: no wrench, the sole above the swing profile's ``z_lb`` and over its footstep at the last swing
  node (touchdown), its spheres above the ground half-way from the previous node; optionally the capture point
  in the stance patch (``capture_margin``);
* boxes, Newton-Euler discretized like eq. (1), turning about the vertical only:
  ``m_o (v_o,k - v_o,k-1) = dt_k (m_o g + f_o - sum f_hands)``,
  ``I_o (w_k - w_k-1) = dt_k (tau_o + r_b x f_o + sum (r_h - p_o) x (-f_h) - tau_h)_z`` (``f_o``, ``tau_o``: the
  support's wrench at the bottom face's centre, ``r_b`` from the centre to it), positions and yaw integrated with the
  new velocities, the hands' and the support's horizontal moments balancing about the centre; resting (at the
  phase's pose): no motion, an upward support force (its horizontal part within ``ObjectSupport.drag``, where set)
  and a yaw moment at the centre, or with ``support_mu`` the support's wrench at the bottom face's centre within
  eq. (3)'s patch cone (friction pyramid, CoP within ``support_cop_margin`` of the face, torsional friction);
  carried: no support;
* trolleys (:mod:`trolley`): planar pose and velocity, momentum ``h_t`` and the rear axle's lateral force as node
  variables; rolling: eq. (1) for the chassis under the palm forces and eq. (7a) (no lateral velocity of the rear
  axle); parked: at rest; a handle contact puts each palm at its grasp point (eq. 4): ``"prehensile"`` (the
  paper's grasp) with no cone, ``"point"`` (the palm sphere on the bar, what the G1's fingerless hands can do) with
  its force in the friction pyramid of ``grip_mu`` about the bar's normal at the palm, the normal force within
  ``handle_normal_force`` and along the bar within ``handle_side_force``, no moment about the contact point but
  torsion, and the wrist links off the bar (eq. 11 against its cylinder, :data:`collision.WRIST_SPHERES`); the
  trolley at rest at the end unless its :class:`TrolleySpec` lets it coast;
* hands on a box, eq. (4): ``r_hand - (p_o + R_z(yaw_o) offset) + s = 0``; eq. (6), Newton's third law: the robot's
  hand wrenches enter eq. (1) and, negated, the object's dynamics; a ``"grip"`` keeps each palm force in a
  friction pyramid about the face normal (``grip_mu``), with a normal force that builds up over a grasp of a
  resting object and winds down over a set-down (a resting phase after one that carried it), its drag along the
  support (the face's horizontal tangent) within ``RESTING_GRIP_DRAG``; the static wrist torques ``J^T w`` within
  ``wrist_torque_max``;
* collisions (scaled penetration of order-8 superellipsoids): per obstacle the robot parts it names
  (:data:`collision.PARTS`; a box's in its own frame), at the nodes and optionally half-way between them
  (``q - v dt / 2``) or at n points between them (``q - (1 - j / (n + 1)) v dt``), in the obstacle's form:
  eq. (11) ``p >= 0``, eq. (12) a penalty in the cost, or eq. (13)
  ``alpha p~ + (1 - alpha) p >= 0`` with a node variable ``alpha`` in [0, 1] (layout ``a_<obstacle>``) and its
  cost ``w_hom alpha^2``; self-collision proxies (wrists vs hips, arms vs torso, shin vs shin), eq. (11), at every
  node.

Costs: Table I with the paper's weights (:class:`WholeBodyWeights`): stance terms (``c_all``, the CoM of the robot
and the carried objects, over the feet; leg and foot-yaw symmetry; base pitch / yaw) on level double-support
nodes, walking terms otherwise, regularization and slack penalties, plus documented additions.

Initial guess: ``problem.q_guess`` (per node configurations: the subtask keyframes of the paper's warm start,
:mod:`primitives` makes them) or the start configuration; velocities by finite differences, the weight shared
by the stance soles, objects at rest or following the palms that hold them.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as cs
import numpy as np

from locoman.envs import constants as c
from locoman.planner_agent.collision import (
    ARM_SPHERES,
    COLLISION_SPHERES,
    FOOT_SPHERES,
    SHIN_SPHERES,
    THIGH_SPHERES,
    WRIST_SPHERES,
    Obstacle,
    ellipsoid_penetration,
    homotopy_row,
    penetration_penalty,
    self_collision_terms,
)
from locoman.planner_agent.contacts import patch_cone
from locoman.planner_agent.costs import TableIWeights
from locoman.planner_agent.keyframes import KeyframeTarget
from locoman.planner_agent.model import GRAVITY, NQ, NV, SOLE_CENTRE, SOLE_HALF_SIZE, G1Symbolic
from locoman.planner_agent.phases import FOOT_OF, Schedule, min_jerk, swing_progress
from locoman.planner_agent.plan import Iterate, Plan, SolverStats
from locoman.planner_agent.transcription import (
    ChainedNLP,
    Engine,
    Iteration,
    Link,
    SolverCache,
    layout_slices,
    node_times,
    node_timesteps,
)
from locoman.planner_agent.trolley import NODE0_ROWS, TrolleyModel

SOLES = tuple(FOOT_OF.values())
HANDS = ("left_hand", "right_hand")
# A palm gripping a resting object drags it along its support with at most this force [N] (along the gripped face's
# horizontal tangent, in the object's frame: the squeeze along the face normal is free).
RESTING_GRIP_DRAG = 5.0
WAIST_TORQUE_JOINTS = ("waist_roll_joint", "waist_pitch_joint")  # 50 N m motors (the yaw has 88)
# ``WholeBodyProblem.upright``: the env's fall predicate (``constants.MIN_PELVIS_HEIGHT_ABOVE_SUPPORT``,
# ``MAX_TORSO_TILT``) kept this far away at every node, for the tracking errors and the interpolation between nodes.
UPRIGHT_HEIGHT_MARGIN = 0.03  # [m]
UPRIGHT_TILT_MARGIN = 0.1  # [rad]
# The arm joints with 25 N m motors (the wrists' pitch and yaw have 5: ``wrist_torque_max``), per hand.
ARM_TORQUE_JOINTS = {
    hand: tuple(f"{hand.split('_')[0]}_{j}_joint" for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"))
    + (f"{hand.split('_')[0]}_wrist_roll_joint",)
    for hand in ("left_hand", "right_hand")
}
# The leg joints of each sole (hip pitch / yaw 88 N m, hip roll and knee 139, ankle 50), for ``leg_torque_ratio``.
LEG_JOINTS = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
LEG_TORQUE_JOINTS = {sole: tuple(f"{sole.split('_')[0]}_{j}_joint" for j in LEG_JOINTS) for sole in SOLES}
LEG, WAIST, ARMS = slice(6, 18), slice(18, 21), slice(21, 35)
LEG_ROLL = (7, 13)  # q indices of the hip roll joints
WALK_BASE_HEIGHT = 0.742  # pelvis height above the soles in the bent-knee posture [m]
# Free footsteps (eq. 10): the soles' distance across the left sole's heading, at least [m]. Eq. (10) places only
# their midpoint: without it the S2 approach ended a step in a tandem stance (1.4 cm apart across the heading) and the
# swinging ankle cut 12 mm into the stance knee. The footstep plans stand 0.24 m wide.
MIN_STANCE_WIDTH = 0.16
COM_HEIGHT = 0.65  # CoM height above the soles in that posture [m]: sets the capture-point frequency
OMEGA = float(np.sqrt(9.81 / COM_HEIGHT))  # linear-inverted-pendulum frequency [1/s]


@dataclass(frozen=True)
class WholeBodyWeights(TableIWeights):
    """Table I weights (paper defaults) and locoman's documented additions (a zero weight drops its term):

    * ``swing_path``, ``swing_flat``: the swing foot's horizontal path and flatness;
    * ``waist_posture``: Table I names no waist term; without one the optimizer balances the step-down by rolling
      the torso ~0.5 rad into the arms;
    * ``angular_momentum``: without it the walks start single support with the CoM 4 cm outside the stance sole,
      carried by 4 kg m^2/s of angular momentum that a tracking controller cannot reproduce;
    * ``com_acceleration``: the net horizontal contact force, against the step-up plans' lunges onto the box;
    * ``hand_moment``: prefer grasp forces over wrist moments (the G1 wrists hold 5 N m);
    * ``handle_force``: the palms' forces on a trolley's handle (0: off, the paper's; the executable push leans on
      the handle no more than it needs, :data:`primitives.EXECUTABLE_PUSH`);
    * ``object_height``: an object's centre at its ``target_z`` in the phases that set one;
    * ``object_velocity``: a smooth lift (without it the box jumps 9 cm in the first step);
    * ``contact_stiffness``: ``k_z`` of eq. (2a) [1/s];
    * ``keyframe_*``: eqs. (9)-(10), the paper's weights."""

    swing_path: float = 1e2
    swing_flat: float = 1e2
    waist_posture: float = 1e2
    angular_momentum: float = 1e2
    com_acceleration: float = 1e-2  # [N]^-2
    hand_moment: float = 1e-2
    handle_force: float = 0.0  # [N]^-2
    object_height: float = 1e3
    object_velocity: float = 1e3
    contact_stiffness: float = 1000.0
    # The keyframe costs (:mod:`keyframes`), the paper's weights: eq. (9) W_b = [100, 10], eq. (10) W_f = 5e2.
    keyframe_base_height: float = 1e2
    keyframe_base_orientation: float = 1e1
    keyframe_foot: float = 5e2


@dataclass(frozen=True)
class ObjectSpec:
    """A movable box: ``mass`` [kg], its ``centre`` (world) [m] and ``yaw`` [rad] at the start (at rest: on its
    support, or in the hands when the schedule starts carrying it), its ``size`` (x, y, z) [m] (the yaw inertia
    ``m (x^2 + y^2) / 12`` of a uniform box), and ``origin_below`` [m], how far its body origin (what plans store,
    the env's body frame) lies below the centre (half the height)."""

    name: str
    mass: float
    centre: tuple[float, float, float]
    origin_below: float = 0.0
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def yaw_inertia(self) -> float:
        """About the vertical through the centre [kg m^2]."""
        return self.mass * (self.size[0] ** 2 + self.size[1] ** 2) / 12.0


@dataclass(frozen=True)
class TrolleySpec:
    """A trolley: its planar model (:class:`trolley.TrolleyModel`, from the env's MJCF) and start pose ``x0`` =
    (px, py, yaw) world [m, m, rad] (body origin), at rest. Hands grasp it at chassis-frame points (the palm
    centres, ``ContactSpec.pos``), which replace the model's handle points for eqs. (1) and (4). ``at_rest_end``:
    at rest at the schedule's last node (False: it may still roll, e.g. let go of and coasting)."""

    model: TrolleyModel
    x0: tuple[float, float, float]
    at_rest_end: bool = True

    @property
    def name(self) -> str:
        return self.model.name


@dataclass(frozen=True)
class WholeBodyProblem:
    """A schedule from the start configuration ``q0`` (35,) (at rest, its soles on the first footsteps).

    Settings: friction ``mu`` of the soles (the G1 soles have 0.6 in the MJCF; 0.4 leaves the tracker a margin),
    CoP limits at ``cop_margin`` of the sole patch; time steps within ``dt_scale`` of each phase's nominal step;
    eq. (2a) slack within ``slack_bound`` [m]; base rates within ``base_rate`` [m/s, rad/s]; the arm joints within
    ``arm_range`` [rad] of ``q0``'s (None: the joint ranges; arms swinging freely for balance hit the hips and
    torso in replay: 5.5 cm deep on the step-down without it); pelvis height reference ``base_height`` [m] above
    the mean stance-sole height.

    ``capture_margin`` (not in the paper; None: off): in single support the instantaneous capture point
    ``xi = c_xy + c_dot_xy / omega`` (``omega = sqrt(g / COM_HEIGHT)``) stays inside the stance patch shrunk to
    this fraction of its half sizes, and so does the CoM, from the last double-support node before each lift-off
    on. The robot could then stop on the stance foot at any node, which is what lets a tracking controller execute
    the plan despite errors (without it the step-up plan lifts the foot with the CoM 9 cm beside the stance sole).

    Hands: palm wrenches within ``hand_force_max`` [N] and ``hand_moment_max`` [N m] per axis; eq. (4) slack
    within ``grasp_slack_bound`` [m]; ``grip_mu``: friction of a ``"grip"`` contact (the palm spheres have 1.2 in
    the MJCF; tracked, 0.7 and 0.6 lifted the box 15.5 cm at most, 0.5 19.3 cm) and of a ``"point"`` palm on a
    trolley's handle; ``handle_side_force``: such a palm's force along the bar [N] at most (each): a palm on a
    handle that leans on it sideways for balance needs the trolley to stay put under it (in a diagnostic trace of
    the push planned without the bound, tracked, the trolley turned under the palms and the robot fell sideways);
    ``handle_normal_force``: its force along the bar's normal within (min, max) [N]: a
    palm kept pressed does not lose the bar, a bounded load leaves the robot balancing on its own feet;
    ``wrist_torque_max``: static
    wrist pitch / yaw torque of the palm wrenches [N m] (limit 5 N m: half is left to the tracker).
    ``grip_patch``: half side [m] of the palm's patch on a gripped face in eq. (3), which bounds the palm moment
    about the contact point on the face by ``grip_patch * f_n`` about the face's tangents and ``grip_mu *
    grip_patch * f_n`` about its normal. None (the default, under which the shipped plans and figures were made):
    ``hand_moment_max`` per axis only, under which the plans hold a box with opposed palm moments that cancel the
    wrist torques of the palm forces on paper and that no palm applies (7 times what a 1 cm patch applies,
    tests/test_planner_pickup.py); :data:`trolley_scenario.PATCH_GRIP` sets it to 1 cm (the physics' palm is a
    sphere: torsional friction of 2 cm, no rolling friction); 0: a point contact, the palm sphere's: no moment about
    the face's tangents at the contact point, torsion within the sphere's torsional friction
    (``constants.HAND_FRICTION``) times ``f_n`` (:data:`trolley_scenario.POINT_GRIP`). ``grip_spin``: eq. (5b)
    about the face's normal while a palm grips (a sphere pressed on a face rolls but does not spin: its rotation
    relative to the object about the normal stays what it was at the grasp); off (the default), the spin is free,
    and the tracker, which holds each palm's attitude on the box, then departs from the plan's wrists (the shipped
    pick-up turns the palms by tens of degrees on the box, tests/test_planner_pickup.py). ``grip_roll``: eq. (5b)
    about every axis, the palm's whole attitude on the face stays what it was at the grasp: a sphere that turns
    about a tangent of the face rolls along it by its radius times the angle, which a plan holding the palm's centre
    on its grasp point does not model (the S2 place's bow, with ``grip_spin`` only, turned the right palm 1.9 rad
    about the face's horizontal tangent; tracked, the palm sphere rolled 6 cm up the face and off its top edge).
    ``waist_torque_max``: static waist roll / pitch torque [N m] while the hands hold something (the weight above
    the waist and the palm wrenches, base fixed: ``G1Symbolic.gravity_torques`` less ``J^T w``); inf (default):
    unbounded (the G1's limit is 50 N m; in a diagnostic run, the pick-up with the eq. (3) grip and no waist bound
    exceeded it in inverse dynamics). ``arm_torque_ratio``: the same for each holding arm's shoulder, elbow and
    wrist roll (its links' weight and its palm's wrench), as a fraction of their 25 N m motors
    (:data:`ARM_TORQUE_JOINTS`); inf (default): unbounded (the tracker holds the arms within 0.9 of their limits and
    needs room to correct: the S2 carry's shoulder pitch needed 0.88-0.90 by inverse dynamics, and a tracked carry
    sank the box 14 cm while a shoulder stayed at that bound). ``leg_torque_ratio``: the same for each stance leg's
    six joints (the leg's links and its sole's ground wrench, :data:`LEG_TORQUE_JOINTS`), as a fraction of their
    motors; inf (default): unbounded (the S2 place lowering a 5 kg box to the deck asked 1.02 times the left hip
    pitch's 88 N m by inverse dynamics in three cells of the grid); ``leg_torque_phases`` (None: all) the phases
    whose nodes it bounds. ``own_com_margin`` (None: off): in double support the robot's own CoM (the objects it
    holds not counted) stays ahead of or behind the soles' midpoint, along the left footstep's heading, by at most
    this fraction of the sole's half length; ``own_com_phases`` (None: all) the phases whose nodes it holds. The
    CoP limits hold ``c_all`` over the soles; a robot holding a box in front then has its own CoM behind them, and
    when a support takes the box off its hands it must move that CoM forward at once (the S2 squat's, 5 cm behind
    the ankles, hinged the plan forward in the set-down faster than the tracked waist follows). ``upright``: the
    plan never meets the envs' fall predicate: at every node the pelvis at
    least :data:`UPRIGHT_HEIGHT_MARGIN` above ``constants.MIN_PELVIS_HEIGHT_ABOVE_SUPPORT`` over the floor and the
    torso's tilt ``upright_tilt_margin`` [rad] (default :data:`UPRIGHT_TILT_MARGIN`) within
    ``constants.MAX_TORSO_TILT`` (off by default: the walks and the pick-up stay far from it; the S2 place lowering
    the box to the trolley's deck bowed the torso 1.5 rad or squatted the pelvis to 0.26 m, a fall by the env's own
    termination however well it was tracked).

    A resting object's support: None (default, the model of the shipped S2 figures): an upward force and a yaw
    moment at its centre, no friction or tilting limit. ``support_mu`` set: eq. (3) on its bottom face, in the
    object's frame, with this friction pyramid (0.5 is inscribed in the MJCF's elliptic cone of the box on the table
    or the deck, friction 0.8-0.9, whose pyramid's corners are at 0.57-0.64), the CoP within ``support_cop_margin``
    of the face's half sizes (1: the whole face, where a rigid box tips) and torsional friction; the support's
    moments then enter the roll and pitch balance with the palms'. Not yet the default: with it the S2 place
    presses the box onto the deck at its friction and CoP limits, and some places squat through the floor between
    nodes or stop unconverged (``benchmarks/scenarios.py --support-mu 0.5``, README).

    Collisions: ``leg_self_collision``: the two shins apart (:data:`collision.LEG_SPHERE_PAIRS`);
    ``wrist_thigh_collision``: each wrist out of its thigh (:data:`collision.WRIST_THIGH_PAIRS`, off by default);
    ``thigh_torso_collision``: each thigh's top out of the torso (:data:`collision.THIGH_TORSO_KEEP_OUT`, off by
    default; the S2 place's deepest squat pressed the left thigh 3-6 mm into the torso);
    ``obstacles`` (eq. 11 for the parts each names) checked at the nodes and, with
    ``keep_out_midpoints`` (True or a count n), half-way between them or at n evenly spaced points between them
    (the tracker interpolates joint positions: a reach that rounds a table edge between two nodes would otherwise
    cut through it); ``midpoint_phases`` (None: all) the phases whose intervals get those points.
    ``release_slip`` [m] (None: off): over the first interval after a palm lets go of a box, the
    palm moves away from the face it held (never into it) and at most this far along it, relative to the box (the
    S2 place stood up from its bow in that interval and swept a palm 5.5 cm deep through the box's top edge between
    the checked points).

    ``q_guess`` (N, 35): per-node configurations of the initial guess (None: ``q0`` throughout).

    Keyframes (:mod:`keyframes`, paper Sec. IV-C): ``keyframes``, the base cost eq. (9) at each target's node and
    the foot cost eq. (10) over its phase. ``free_footsteps``: the footsteps are decision variables (their plan is
    the initial guess; each sole's yaw and height stay planned). Eq. (2b) holds them in position form: a footstep
    variable ``fs`` (x, y) per sole and node, tied from node to node except at a swing's first node, the stance
    sole at it (eq. 2b's ``r_dot_xy = 0`` integrated exactly, no drift between nodes), a swing landing on it; the
    swing path reference shifts with the free footstep by the swing's progress. Eq. (10) needs them."""

    schedule: Schedule
    q0: np.ndarray
    objects: tuple[ObjectSpec, ...] = ()
    trolleys: tuple[TrolleySpec, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    mu: float = 0.4
    cop_margin: float = 1.0
    dt_scale: tuple[float, float] = (0.5, 1.5)
    slack_bound: float = 5e-4
    base_rate: float = 3.0
    arm_range: float | None = 0.25
    base_height: float = WALK_BASE_HEIGHT
    capture_margin: float | None = None
    hand_force_max: float = 60.0
    hand_moment_max: float = 2.0
    grasp_slack_bound: float = 0.05
    grip_mu: float = 0.5
    grip_patch: float | None = None
    grip_spin: bool = False
    grip_roll: bool = False
    handle_side_force: float = np.inf
    handle_normal_force: tuple[float, float] = (0.0, np.inf)
    wrist_torque_max: float = 2.5
    waist_torque_max: float = np.inf
    arm_torque_ratio: float = np.inf
    leg_torque_ratio: float = np.inf
    leg_torque_phases: tuple[str, ...] | None = None
    own_com_margin: float | None = None
    own_com_phases: tuple[str, ...] | None = None
    support_mu: float | None = None
    support_cop_margin: float = 1.0
    upright: bool = False
    upright_tilt_margin: float = UPRIGHT_TILT_MARGIN
    keep_out_midpoints: bool | int = False
    midpoint_phases: tuple[str, ...] | None = None
    release_slip: float | None = None
    leg_self_collision: bool = True
    wrist_thigh_collision: bool = False
    thigh_torso_collision: bool = False
    q_guess: np.ndarray | None = None
    keyframes: tuple[KeyframeTarget, ...] = ()
    free_footsteps: bool = False
    name: str = "whole_body"
    weights: WholeBodyWeights = field(default_factory=WholeBodyWeights)

    def __post_init__(self):
        if np.shape(self.q0) != (NQ,):
            raise ValueError(f"q0 has shape {np.shape(self.q0)}, expected ({NQ},)")
        if not 0.0 <= self.upright_tilt_margin < c.MAX_TORSO_TILT:
            raise ValueError(
                f"upright_tilt_margin must be in [0, {c.MAX_TORSO_TILT}) rad (the env's fall tilt), "
                f"got {self.upright_tilt_margin}"
            )
        if isinstance(self.keep_out_midpoints, float) or int(self.keep_out_midpoints) < 0:
            raise ValueError(f"keep_out_midpoints is a bool or a count >= 0, got {self.keep_out_midpoints!r}")
        phases = [ph.name for ph in self.schedule.phases]
        for name in ("midpoint_phases", "leg_torque_phases", "own_com_phases"):
            unknown = sorted(set(getattr(self, name) or ()) - set(phases))
            if unknown:
                raise ValueError(f"{name}: {unknown} are not phases of the schedule {phases}")
        if self.own_com_margin is not None and not 0 < self.own_com_margin <= 1:
            raise ValueError(f"own_com_margin is a fraction in (0, 1] of a sole or None, got {self.own_com_margin!r}")
        if self.release_slip is not None and not self.release_slip >= 0:
            raise ValueError(f"release_slip is a distance >= 0 [m] or None, got {self.release_slip!r}")
        if not ((self.support_mu is None or self.support_mu > 0) and 0 < self.support_cop_margin <= 1):
            raise ValueError(
                f"support_mu must be None or > 0 and support_cop_margin in (0, 1], got {self.support_mu!r}, "
                f"{self.support_cop_margin!r}"
            )
        for name in ("arm_torque_ratio", "leg_torque_ratio"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} is a fraction > 0 of the motor limits, got {getattr(self, name)!r}")
        lo, hi = self.handle_normal_force
        if not 0 <= lo < hi:
            raise ValueError(
                f"handle_normal_force is (min, max) [N] with 0 <= min < max, got {self.handle_normal_force!r}"
            )
        if not self.handle_side_force >= 0:
            raise ValueError(f"handle_side_force is a force bound >= 0 [N] (inf: none), got {self.handle_side_force!r}")
        if self.grip_patch is not None and not self.grip_patch >= 0:
            raise ValueError(f"grip_patch is a half side >= 0 [m] (0: a point) or None, got {self.grip_patch!r}")
        names = [o.name for o in self.objects] + [t.name for t in self.trolleys]
        for ph in self.schedule.phases:
            if not any(ph.contact(f) for f in SOLES):
                raise ValueError(f"phase {ph.name!r} has no sole contact (flight phases are not supported)")
            for spec in ph.contacts:
                if spec.frame in SOLES and (spec.kind != "patch" or spec.pos is None or spec.yaw is None):
                    raise ValueError(f"phase {ph.name!r}: sole {spec.frame} needs a patch with its footstep pos, yaw")
                if spec.frame in HANDS:
                    if spec.obj not in names:
                        raise ValueError(f"phase {ph.name!r}: {spec.frame} holds {spec.obj!r}; objects: {names}")
                    on_trolley = spec.obj in {t.name for t in self.trolleys}
                    valid = ("point", "prehensile") if on_trolley else ("grip", "prehensile")
                    if spec.kind not in valid:
                        raise ValueError(
                            f"phase {ph.name!r}: {spec.frame} on {spec.obj!r} is {spec.kind!r}; valid: {list(valid)}"
                        )
        trolleys = {t.name for t in self.trolleys}
        for ph, sup in zip(self.schedule.phases, self.schedule.supports(tuple(names)), strict=True):
            for name, s in sup.items():
                if (s.mode == "rolling") != (name in trolleys) and s.mode != "resting":
                    raise ValueError(f"phase {ph.name!r}: {name!r} cannot be {s.mode!r} (trolleys roll, boxes carry)")
        phases = {ph.name: ph for ph in self.schedule.phases}
        for kf in self.keyframes:
            if kf.phase not in phases:
                raise ValueError(f"keyframe for phase {kf.phase!r}, which the schedule lacks; phases: {list(phases)}")
            if kf.feet_xy is not None:
                if not self.free_footsteps:
                    raise ValueError(f"keyframe on {kf.phase!r}: eq. (10) needs free_footsteps=True")
                if not all(phases[kf.phase].contact(f) for f in SOLES):
                    raise ValueError(f"keyframe on {kf.phase!r}: eq. (10) is a stance cost; the phase is not a stance")
        homotopy = [ob.name for ob in self.obstacles if ob.form == "homotopy"]
        if len(set(homotopy)) != len(homotopy):
            raise ValueError(f"homotopy obstacles need distinct names (each has its own alpha), got {homotopy}")
        if self.q_guess is not None and np.shape(self.q_guess) != (self.schedule.n_nodes, NQ):
            raise ValueError(f"q_guess has shape {np.shape(self.q_guess)}, expected ({self.schedule.n_nodes}, {NQ})")

    @property
    def n_nodes(self) -> int:
        return self.schedule.n_nodes

    def object(self, name: str) -> ObjectSpec:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"unknown object {name!r}; valid: {[o.name for o in self.objects]}")

    def phase_nodes(self, name: str) -> np.ndarray:
        """The node indices of the phase called ``name``."""
        starts = self.schedule.phase_starts()
        for i, ph in enumerate(self.schedule.phases):
            if ph.name == name:
                return np.arange(starts[i], starts[i + 1])
        raise KeyError(f"no phase {name!r}; phases: {[p.name for p in self.schedule.phases]}")


@dataclass(frozen=True)
class _Structure:
    """What the stage functions depend on: the layout (frames, grasps, objects) and the constraint settings."""

    frames: tuple[str, ...]
    grasps: tuple[tuple[str, str, str], ...]  # (hand, object, kind)
    objects: tuple[str, ...]
    trolleys: tuple[TrolleyModel, ...]  # with the palms' grasp points of the schedule
    obstacles: tuple[Obstacle, ...]
    weights: WholeBodyWeights
    mu: float
    cop_margin: float
    capture_margin: float | None
    grip_mu: float
    grip_patch: float | None
    grip_spin: bool
    grip_roll: bool
    handle_side_force: float
    handle_normal_force: tuple[float, float]
    wrist_torque_max: float
    waist_torque_max: float
    arm_torque_ratio: float
    leg_torque_ratio: float
    own_com_margin: float | None
    upright: bool
    upright_tilt_margin: float
    keep_out_midpoints: int
    release_slip: float | None
    leg_self_collision: bool
    wrist_thigh_collision: bool
    thigh_torso_collision: bool
    free_footsteps: bool
    grip_normals: tuple[tuple[str, str, tuple[float, float, float]], ...]  # (hand, box, face normal): off-centre grips
    keyframe_costs: bool  # eqs. (9)-(10) in the cost (only then: a term even at zero weight changes the iterates)

    @classmethod
    def of(cls, prob: WholeBodyProblem) -> _Structure:
        kinds = {(s.frame, s.obj): s.kind for ph in prob.schedule.phases for s in ph.contacts if s.obj is not None}
        return cls(
            prob.schedule.frames(),
            tuple((h, o, kinds[h, o]) for h, o in prob.schedule.grasps()),
            tuple(o.name for o in prob.objects),
            tuple(cls._grasped_model(prob, t) for t in prob.trolleys),
            prob.obstacles,
            prob.weights,
            prob.mu,
            prob.cop_margin,
            prob.capture_margin,
            prob.grip_mu,
            prob.grip_patch,
            prob.grip_spin,
            prob.grip_roll,
            prob.handle_side_force,
            tuple(prob.handle_normal_force),
            prob.wrist_torque_max,
            prob.waist_torque_max,
            prob.arm_torque_ratio,
            prob.leg_torque_ratio,
            prob.own_com_margin,
            prob.upright,
            prob.upright_tilt_margin if prob.upright else UPRIGHT_TILT_MARGIN,
            int(prob.keep_out_midpoints),
            prob.release_slip,
            prob.leg_self_collision,
            prob.wrist_thigh_collision,
            prob.thigh_torso_collision,
            prob.free_footsteps,
            cls._grip_normals(prob),
            bool(prob.keyframes),
        )

    @staticmethod
    def _grip_normals(prob: WholeBodyProblem) -> tuple:
        """The face normal (box frame) of each grip whose palm centre is off its face's centre line (where the
        direction from the box centre, eq. (4)'s offset, is not the normal), e.g. at a keyframe's contact."""
        sizes, out = {o.name: o.size for o in prob.objects}, {}
        for ph in prob.schedule.phases:
            for s in ph.contacts:
                if s.kind == "grip" and s.obj in sizes and (s.frame, s.obj) not in out:
                    off = np.asarray(s.pos, float)
                    n = face_normal(off, sizes[s.obj])
                    out[s.frame, s.obj] = None if n @ off >= (1 - 1e-9) * np.linalg.norm(off) else tuple(n)
        return tuple((h, o, n) for (h, o), n in out.items() if n is not None)

    @staticmethod
    def _grasped_model(prob: WholeBodyProblem, t: TrolleySpec) -> TrolleyModel:
        """The trolley's model with the schedule's palm grasp points (left, right) as its handle points."""
        points = dict(zip(HANDS, t.model.grasp_points, strict=True))
        for ph in prob.schedule.phases:
            for s in ph.contacts:
                if s.obj == t.name:
                    points[s.frame] = tuple(float(v) for v in s.pos)
        return dataclasses.replace(t.model, grasp_points=tuple(points[h] for h in HANDS))

    def layouts(self) -> tuple[dict[str, int], dict[str, int]]:
        """(decision-vector layout, parameter layout) of one node: name -> size."""
        hands = sorted({h for h, _, _ in self.grasps})
        W = {"q": NQ, "v": NV, "h": 6, **{f"w_{f}": 6 for f in self.frames}}
        W.update({f"s_{f}": 1 for f in self.frames if f in SOLES})
        W.update({f"s_{h}": 3 for h in hands})
        W.update({f"a_{ob.name}": 1 for ob in self.obstacles if ob.form == "homotopy"})  # eq. (13)'s alpha
        if self.free_footsteps:
            W.update({f"fs_{f}": 2 for f in SOLES})  # footstep (x, y) of each sole
        for o in self.objects:
            # r: yaw, yaw rate; f: the support's wrench (force, moment) at the bottom face's centre, world frame
            W.update({f"p_{o}": 3, f"v_{o}": 3, f"r_{o}": 2, f"f_{o}": 6})
        for t in self.trolleys:
            W.update({f"x_{t.name}": 6, f"h_{t.name}": 3, f"f_{t.name}": 1})  # planar state, momentum, f_lat
        W["dt"] = 1
        P: dict[str, int] = {}
        for f in SOLES:
            P.update({f"target_{f}": 5, f"ref_{f}": 4, f"swing_{f}": 1, f"floor_{f}": 1, f"progress_{f}": 1})
            # footstep x y z cos sin; swing reference x y z z_lb; the ground under a swing (the lower footstep's
            # height); the swing's horizontal progress (phases.swing_progress)
        P.update({"stance": 1, "dt_nominal": 1, "yaw_ref": 1, "base_height_ref": 1, "arm_ref": 14, "hands_free": 1})
        P.update({"kf_base": 5, "kf_feet": 3})  # eq. (9): on, z, roll, pitch, yaw; eq. (10): on, x, y
        for o in self.objects:
            P.update({f"mass_{o}": 1, f"inertia_{o}": 1, f"carried_{o}": 1, f"target_{o}": 1, f"hold_{o}": 1})
            P[f"support_{o}"] = 4  # eq. (3) on the bottom face: mu, half sizes X, Y (CoP), half height [m]
        for t in self.trolleys:
            P[f"start_{t.name}"] = 5  # start position (x, y), heading (cos, sin), distance to push by [m]
        for h, o, _ in self.grasps:
            P.update({f"on_{h}_{o}": 1, f"offset_{h}_{o}": 3, f"grip_min_{h}_{o}": 1})
        return W, P


def _footsteps(st: _Structure, w, p, WI, PI) -> dict:
    """Each sole's footstep (x, y) at a node: its decision variable with ``free_footsteps``, else the plan's."""
    if st.free_footsteps:
        return {f: w[WI[f"fs_{f}"]] for f in SOLES}
    return {f: p[PI[f"target_{f}"]][:2] for f in SOLES}


def face_normal(offset, size) -> np.ndarray:
    """The outward normal (object frame) of the vertical face of a box of ``size`` [m] that a grasp point at
    ``offset`` from its centre lies on: the horizontal axis along which the point is farthest out, relative to the
    half size (without a size: along the offset's larger horizontal component)."""
    off = np.asarray(offset, float)
    half = np.ones(2) if size is None or not np.all(np.asarray(size)[:2] > 0) else np.asarray(size)[:2] / 2
    i = int(np.argmax(np.abs(off[:2]) / half))
    n = np.zeros(3)
    n[i] = np.sign(off[i]) or 1.0
    return n


def _spin(mdl: G1Symbolic, frame: str, q, q_prev, yaw, yaw_prev):
    """The rotation of ``frame`` relative to an object turning about the vertical, from the previous node to this
    one, as ``sin(angle) * axis`` in the object's frame (the axial vector of the relative rotation's skew part)."""
    R = _rot_z(yaw).T @ mdl.frame_rotation(frame)(q)
    R_prev = _rot_z(yaw_prev).T @ mdl.frame_rotation(frame)(q_prev)
    dR = R @ R_prev.T
    return 0.5 * cs.vertcat(dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1])


def _support_wrench(plan: Plan, name: str) -> np.ndarray:
    """(N, 6) the support wrench of object ``name`` in ``plan`` (force, moment at its bottom face's centre); plans
    made before it had six components stored (N, 4): force and yaw moment."""
    f = np.asarray(plan.parameters.get("support_force", {}).get(name, np.zeros((plan.n_nodes, 6))), float)
    return np.hstack([f[:, :3], np.zeros((len(f), 2)), f[:, 3:]]) if f.shape[1] == 4 else f


def _point_contact(f, tau, n, t1, t2, mu: float) -> tuple[cs.SX, cs.SX]:
    """A palm sphere's point contact on a surface of outward normal ``n`` (unit, tangents ``t1``, ``t2``; world)
    with the wrench ``f``, ``tau`` on the palm at the sphere's centre: (rows ``>= 0``: the normal force, the friction
    pyramid of ``mu`` and the torsional friction ``c.HAND_FRICTION[1]`` about ``n``; rows ``= 0``: no moment about the
    tangents at the contact point ``r_hand - radius n``, where the wrench really acts)."""
    fn = cs.dot(f, n)
    tau_c = tau + c.HAND_SPHERE_RADIUS * cs.cross(n, f)
    tors = c.HAND_FRICTION[1] * fn
    cone = cs.vertcat(
        fn,
        mu * fn - cs.dot(f, t1),
        mu * fn + cs.dot(f, t1),
        mu * fn - cs.dot(f, t2),
        mu * fn + cs.dot(f, t2),
        tors - cs.dot(tau_c, n),
        tors + cs.dot(tau_c, n),
    )
    return cone, cs.vertcat(cs.dot(tau_c, t1), cs.dot(tau_c, t2))


def _rot_z(yaw):
    """The rotation (3, 3) by ``yaw`` [rad] about the vertical (casadi)."""
    c_, s_ = cs.cos(yaw), cs.sin(yaw)
    return cs.vertcat(cs.horzcat(c_, -s_, 0), cs.horzcat(s_, c_, 0), cs.horzcat(0, 0, 1))


#: IPOPT settings of the holistic solve over the engine's: its start is the subtasks' optimum, so IPOPT moves it
#: into the bounds' interior by 1e-8 instead of 1e-2 (``bound_push``, ``bound_frac``; 1e-2 of a time step or a
#: joint range breaks the dynamics rows there) and starts the barrier at 1e-5 instead of 0.1. On the S2 cell of
#: 5 kg, +0.6 rad: 25 IPOPT iterations against 36 with IPOPT's defaults over the approach and pick-up, to the same
#: optimum; 68 against 126 over the whole scenario, to an optimum 1.1 % lower (``benchmarks/holistic_start.py``).
# Restarts from the last iterate of a subtask that did not converge, in the scenario planners
# (``trolley_scenario.plan_trolley_scenario``, ``basket_scenario.plan_basket_scenario``; see
# :meth:`TrajectoryOptimizer.solve`).
SCENARIO_RESTARTS = 1
HOLISTIC_IPOPT = {"bound_push": 1e-8, "bound_frac": 1e-8, "mu_init": 1e-5}
_WARM_PUSHES = ("bound_push", "bound_frac", "mult_bound_push", "slack_bound_push", "slack_bound_frac")


class TrajectoryOptimizer:
    """Transcribes :class:`WholeBodyProblem` s into :class:`transcription.SeparableNLP` and solves them. Stage
    functions depend on the problem's structure only (layout, weights, contact settings, obstacles); a built solver
    is reused for problems with the same structure and active rows per node (footsteps, timing, masses, poses and
    the start configuration are NLP parameters and bounds)."""

    def __init__(self, model: G1Symbolic | None = None, engine: Engine | None = None):
        """``engine``: how the NLP is evaluated and solved (:class:`transcription.Engine`; ``Engine(compiled=True)``
        evaluates the node functions as compiled C, cached on disk: a first build compiles for a minute or more,
        later processes load it)."""
        self.model = model or G1Symbolic()
        self.engine = engine or Engine()
        self._stage: dict = {}
        self._solvers = SolverCache(self.engine)

    # ---------------------------------------------------------------------------------------------------------
    def stage_functions(self, st: _Structure) -> tuple[cs.Function, cs.Function, dict]:
        """(stage cost, stage constraints, {"rows": group -> row indices, "lb", "ub"}) of one node."""
        if st in self._stage:
            return self._stage[st]
        mdl, Wt = self.model, st.weights
        W_, P_ = st.layouts()
        WI, PI = layout_slices(W_), layout_slices(P_)
        w, wp, p = cs.SX.sym("w", sum(W_.values())), cs.SX.sym("wp", sum(W_.values())), cs.SX.sym("p", sum(P_.values()))
        get = lambda name, vec=w: vec[WI[name]]  # noqa: E731
        par = lambda name: p[PI[name]]  # noqa: E731
        q, v, h, dt = get("q"), get("v"), get("h"), get("dt")
        com = mdl.com(q)
        pos = {f: mdl.frame_position(f)(q) for f in dict.fromkeys((*SOLES, *st.frames))}  # each frame once
        rot = {f: mdl.frame_rotation(f)(q) for f in SOLES}
        wrench = {f: get(f"w_{f}") for f in st.frames}
        force, moment = GRAVITY * mdl.mass, cs.SX.zeros(3)
        for f in st.frames:
            force, moment = force + wrench[f][:3], moment + cs.cross(pos[f] - com, wrench[f][:3]) + wrench[f][3:]
        groups: dict[str, np.ndarray] = {}
        rows: list[cs.SX] = []
        lb: list[float] = []
        ub: list[float] = []

        def add(group: str, expr, lo: float = 0.0, hi: float = 0.0) -> None:
            start = sum(r.shape[0] for r in rows)
            groups[group] = np.arange(start, start + expr.shape[0])
            rows.append(expr)
            lb.extend([lo] * expr.shape[0])
            ub.extend([hi] * expr.shape[0])

        penalties: list = []  # eq. (12) terms, each gated like the rows of its group would be

        def in_obstacle(ob: Obstacle, point):
            """``point`` (world) and the centre to test it against, in ``ob``'s axes at node k: an obstacle attached
            to an object follows that object's planned centre and yaw."""
            if ob.attached_to:
                return _rot_z(get(f"r_{ob.attached_to}")[0]).T @ (point - get(f"p_{ob.attached_to}")), np.zeros(3)
            return ob.local(point)

        def collide(ob: Obstacle, point, centre, radius, gate=1.0) -> list:
            """The keep-out of a robot sphere (centre ``point``, ``radius``) from ``ob`` (box centre ``centre``, in the
            box's axes) in ``ob``'s form: a row (eqs. 11, 13a; returned) or a cost term gated by ``gate`` (eq. 12)."""
            p_ = ob.penetration(point, centre, radius)
            if ob.form == "penalty":
                penalties.append(gate * penetration_penalty(p_, ob.cost_weight))
                return []
            if ob.form == "homotopy":
                return [homotopy_row(ellipsoid_penetration(point, centre, ob.half, radius), p_, get(f"a_{ob.name}"))]
            return [p_]

        add("dynamics", cs.vertcat(h - get("h", wp) - dt * cs.vertcat(force, moment), q - get("q", wp) - dt * v))
        add("momentum", h - mdl.momentum(q, v))
        add("dt_tie", dt - get("dt", wp))

        # Sole patches (eqs. 2-3), swing clearance, capture point, swing feet out of the obstacles (eq. 11).
        foot_xy = _footsteps(st, w, p, WI, PI)
        if st.free_footsteps:  # the feet side by side: the left footstep left of the right one, across the heading
            tgt = par("target_left_sole")
            lateral = cs.vertcat(-tgt[4], tgt[3])
            add("stance_width", cs.dot(foot_xy["left_sole"] - foot_xy["right_sole"], lateral), MIN_STANCE_WIDTH, np.inf)
        for f in SOLES:
            if f not in st.frames:
                continue
            tgt, ref, R, r = par(f"target_{f}"), par(f"ref_{f}"), rot[f], pos[f]
            add(f"position_{f}", r[:2] - foot_xy[f])
            if st.free_footsteps:  # eq. (2b) in position form: the footstep kept from node to node
                add(f"footstep_{f}", get(f"fs_{f}") - get(f"fs_{f}", wp))
            r_dot_z = cs.jtimes(r[2], q, v)
            add(f"height_{f}", (r[2] - tgt[2]) + r_dot_z / Wt.contact_stiffness + get(f"s_{f}"))  # eq. (2a)
            add(f"flat_{f}", cs.vertcat(R[0, 2], R[1, 2]))  # eq. (2c)
            add(f"yaw_{f}", -R[0, 0] * tgt[4] + R[1, 0] * tgt[3])  # sole x axis along the footstep yaw
            add(
                f"cone_{f}",
                patch_cone(R, wrench[f][:3], wrench[f][3:], st.mu, st.cop_margin * SOLE_HALF_SIZE),
                0.0,
                np.inf,
            )
            add(f"clearance_{f}", r[2] - ref[3], 0.0, np.inf)
            # The swinging sole's spheres above the ground half-way from node k-1 too (q - v dt / 2: a node-k
            # expression): a tracker interpolates joint positions, and a foot touching down cut 7 mm into the floor
            # between two nodes.
            q_mid = q - 0.5 * dt * v
            R_mid, o_mid = mdl.frame_rotation(f)(q_mid), mdl.frame_position(f)(q_mid)
            o_mid = o_mid - R_mid @ SOLE_CENTRE
            add(
                f"floor_mid_{f}",
                cs.vertcat(
                    *((o_mid + R_mid @ np.asarray(off))[2] - rad - par(f"floor_{f}") for off, rad in FOOT_SPHERES)
                ),
                0.0,
                np.inf,
            )
            if st.capture_margin is not None:
                Rt = cs.vertcat(cs.horzcat(tgt[3], tgt[4]), cs.horzcat(-tgt[4], tgt[3]))  # world xy -> sole xy
                xi = com[:2] + h[:2] / (mdl.mass * OMEGA)  # capture point
                local = cs.vertcat(Rt @ (com[:2] - foot_xy[f]), Rt @ (xi - foot_xy[f])) / np.tile(SOLE_HALF_SIZE, 2)
                add(f"capture_{f}", local, -st.capture_margin, st.capture_margin)
            origin = r - R @ SOLE_CENTRE  # ankle-roll body origin
            feet = [
                row
                for ob in st.obstacles
                if "feet" in ob.parts
                for off, rad in FOOT_SPHERES
                for row in collide(ob, *in_obstacle(ob, origin + R @ np.asarray(off)), rad, par(f"swing_{f}"))
            ]
            if feet:
                add(f"obstacle_{f}", cs.vertcat(*feet), 0.0, np.inf)

        if st.own_com_margin is not None and all(f in st.frames for f in SOLES):
            # The robot's own CoM (objects not counted) over the stance along its heading, so that it stays balanced
            # when a support takes an object's weight off its hands.
            tgt = par("target_left_sole")
            mid = 0.5 * (foot_xy["left_sole"] + foot_xy["right_sole"])
            ahead = (tgt[3] * (com[0] - mid[0]) + tgt[4] * (com[1] - mid[1])) / SOLE_HALF_SIZE[0]
            add("own_com", ahead, -st.own_com_margin, st.own_com_margin)

        def body_pose(name, q=q):
            T = mdl.kd.forward_kinematics(name, mdl.base_transform(q), q[6:])
            return T[:3, :3], T[:3, 3]

        # Objects: their own dynamics, Newton's third law with the hands (eq. 6), grasps (eq. 4), grips.
        g_hand = {}
        trolleys = {t.name: t for t in st.trolleys}
        for hnd, o, kind in st.grasps:
            on, f_h, tau_h = par(f"on_{hnd}_{o}"), wrench[hnd][:3], wrench[hnd][3:]
            g_hand.setdefault(o, []).append((hnd, on, f_h, tau_h, pos[hnd]))
            if o in trolleys:  # the palm at its grasp point on the handle, moving with the chassis
                target = trolleys[o].grasp_points_world_sx(get(f"x_{o}"))[HANDS.index(hnd)]
            else:
                off = _rot_z(get(f"r_{o}")[0]) @ par(f"offset_{hnd}_{o}")  # the grasp point, world axes
                target = get(f"p_{o}") + off
            add(f"grasp_{hnd}_{o}", pos[hnd] - target + get(f"s_{hnd}"))
            if o in trolleys:
                if kind == "point":  # the palm sphere pushing on the bar: a point contact about the bar's normal
                    g = trolleys[o].grasp_points[HANDS.index(hnd)]
                    R_t = _rot_z(get(f"x_{o}")[2])
                    n = R_t @ trolleys[o].handle_normal(g)
                    t1 = R_t @ np.array([0.0, 1.0, 0.0])  # along the bar
                    cone, point = _point_contact(f_h, tau_h, n, t1, cs.cross(n, t1), st.grip_mu)
                    lo, hi = st.handle_normal_force
                    cone = cs.vertcat(cone[0] - lo, cone[1:])  # the normal force, at least lo
                    if np.isfinite(hi):
                        cone = cs.vertcat(cone, hi - cs.dot(f_h, n))
                    if np.isfinite(st.handle_side_force):
                        side = st.handle_side_force
                        cone = cs.vertcat(cone, side - cs.dot(f_h, t1), side + cs.dot(f_h, t1))
                    add(f"cone_{hnd}_{o}", cone, 0.0, np.inf)
                    add(f"point_{hnd}_{o}", point)
                    # eq. (11) for the bar: the wrist links off it, only the palm sphere on it (chassis xz plane)
                    x_o, (ax, az), r_bar = get(f"x_{o}"), trolleys[o].handle_axis, trolleys[o].handle_radius
                    clear = []
                    for body, offset, radius in WRIST_SPHERES[hnd]:
                        R_b, r_b = body_pose(body)
                        p_c = R_t.T @ (r_b + R_b @ np.asarray(offset) - cs.vertcat(x_o[0], x_o[1], 0.0))
                        clear.append((p_c[0] - ax) ** 2 + (p_c[2] - az) ** 2 - (r_bar + radius) ** 2)
                    add(f"bar_clear_{hnd}_{o}", cs.vertcat(*clear), 0.0, np.inf)
                continue
            # The held face's outward normal (the object pushes the palm along it): the palm centre's direction from
            # the box centre for a grasp on the face's centre line, else the face's own normal.
            normal = {(h_, o_): n_ for h_, o_, n_ in st.grip_normals}.get((hnd, o))
            n = off / cs.norm_2(off) if normal is None else _rot_z(get(f"r_{o}")[0]) @ np.asarray(normal)
            if st.release_slip is not None:  # letting go: the palm's step relative to the box over the interval
                p_o = get(f"p_{o}")
                step = (pos[hnd] - p_o) - (mdl.frame_position(hnd)(q - dt * v) - (p_o - dt * get(f"v_{o}")))
                away = cs.dot(step, n)
                slip = st.release_slip**2 - cs.sumsqr(step - away * n)
                add(f"release_{hnd}_{o}", cs.vertcat(away, slip), 0.0, np.inf)
            if kind == "grip":  # the palm force in the friction pyramid about the gripped face's normal
                t1 = cs.cross(np.array([0.0, 0.0, 1.0]), n)  # horizontal tangent (the faces are vertical)
                t2 = cs.cross(n, t1)
                fn = cs.dot(f_h, n)
                mu_g = st.grip_mu
                grip = [fn - par(f"grip_min_{hnd}_{o}")]
                grip += [mu_g * fn - cs.dot(f_h, t1), mu_g * fn + cs.dot(f_h, t1)]
                grip += [mu_g * fn - cs.dot(f_h, t2), mu_g * fn + cs.dot(f_h, t2)]
                if st.grip_patch is not None and st.grip_patch > 0:  # eq. (3) for the palm's patch on the face
                    tau_c = tau_h + c.HAND_SPHERE_RADIUS * cs.cross(n, f_h)  # the moment about the contact point
                    X = st.grip_patch
                    for axis, limit in ((t1, X * fn), (t2, X * fn), (n, mu_g * X * fn)):  # CoP and torsion limits
                        grip += [limit - cs.dot(tau_c, axis), limit + cs.dot(tau_c, axis)]
                elif st.grip_patch is not None:  # a point contact (the palm sphere)
                    cone, point = _point_contact(f_h, tau_h, n, t1, t2, mu_g)
                    grip += [cone[-2:]]  # its torsion rows (the force rows are the pyramid above)
                    add(f"point_{hnd}_{o}", point)
                add(f"grip_{hnd}_{o}", cs.vertcat(*grip), 0.0, np.inf)
                # Gripping a resting object: no drag along its support (the face's horizontal tangent).
                add(f"slide_{hnd}_{o}", cs.dot(f_h, t1), -RESTING_GRIP_DRAG, RESTING_GRIP_DRAG)
                if st.grip_spin or st.grip_roll:  # eq. (5b): the palm's attitude on the face
                    # the previous node by eq. (1)'s integration (rows are linear in the previous node's variables)
                    r_o = get(f"r_{o}")
                    spin = _spin(mdl, hnd, q, q - dt * v, r_o[0], r_o[0] - dt * r_o[1])
                    if st.grip_roll:  # about every axis: the palm neither spins nor rolls on the face
                        add(f"spin_{hnd}_{o}", spin)
                    else:  # about the face's normal only: the palm does not spin on the face
                        offset = par(f"offset_{hnd}_{o}")  # the normal in the box's frame, as ``n`` above
                        n_o = offset / cs.norm_2(offset) if normal is None else np.asarray(normal)
                        add(f"spin_{hnd}_{o}", cs.dot(spin, n_o))
        holding = sorted({h_ for h_, _, _ in st.grasps})

        def static_torques(joints, frames):
            """Static torques at ``joints`` holding the robot's weight and the wrenches on ``frames`` (palms, soles)."""
            tau = mdl.gravity_torques(joints)(q)
            for fr in frames:
                tau -= mdl.static_joint_torques(fr, joints)(q, wrench[fr][:3], wrench[fr][3:])
            return tau

        def motor_limits(joints):
            return np.array([mdl.mj_model.jnt_actfrcrange[mdl.mj_model.joint(j).id, 1] for j in joints])

        if np.isfinite(st.wrist_torque_max):
            for hnd in holding:
                side = hnd.split("_")[0]
                joints = (f"{side}_wrist_pitch_joint", f"{side}_wrist_yaw_joint")
                tau = mdl.static_joint_torques(hnd, joints)(q, wrench[hnd][:3], wrench[hnd][3:])
                add(f"wrist_torque_{hnd}", tau, -st.wrist_torque_max, st.wrist_torque_max)
        if holding and np.isfinite(st.waist_torque_max):  # the waist carries the torso, the arms and the load
            add("waist_torque", static_torques(WAIST_TORQUE_JOINTS, holding), -st.waist_torque_max, st.waist_torque_max)
        if st.upright:  # the torso's tilt out of the envs' fall predicate (the pelvis height is a bound)
            tilt_z = mdl.frame_rotation(c.TORSO_BODY)(q)[2, 2]  # world z of the torso's z axis
            add("upright", tilt_z - np.cos(c.MAX_TORSO_TILT - st.upright_tilt_margin), 0.0, np.inf)
        if np.isfinite(st.arm_torque_ratio):  # each holding arm carries its own weight and its palm's wrench
            for hnd in holding:
                joints = ARM_TORQUE_JOINTS[hnd]
                tau = static_torques(joints, [hnd]) / motor_limits(joints)
                add(f"arm_torque_{hnd}", tau, -st.arm_torque_ratio, st.arm_torque_ratio)
        if np.isfinite(st.leg_torque_ratio):  # each stance leg carries its own links and its sole's ground wrench
            for f in SOLES:
                if f in st.frames:
                    joints = LEG_TORQUE_JOINTS[f]
                    tau = static_torques(joints, [f]) / motor_limits(joints)
                    add(f"leg_torque_{f}", tau, -st.leg_torque_ratio, st.leg_torque_ratio)
        for o in st.objects:  # Newton-Euler, discretized like eq. (1); the object turns about the vertical only
            m_o, (p_o, v_o, r_o, f_o) = par(f"mass_{o}"), (get(f"{k}_{o}") for k in ("p", "v", "r", "f"))
            mu_s, X_s, Y_s, half_z = (par(f"support_{o}")[i] for i in range(4))
            f_s, tau_s = f_o[:3], f_o[3:]  # the support's wrench at the bottom face's centre
            f_net, torque = m_o * GRAVITY + f_s, tau_s + cs.cross(cs.vertcat(0, 0, -half_z), f_s)
            # Eq. (3) for the bottom face on its support (in force at a resting node: the rows are active there)
            add(f"support_{o}", patch_cone(_rot_z(r_o[0]), f_s, tau_s, mu_s, (X_s, Y_s)), 0.0, np.inf)
            for _, on, f_h, tau_h, r_h in g_hand.get(o, []):
                f_net -= on * f_h
                torque += on * (cs.cross(r_h - p_o, -f_h) - tau_h)  # Newton's third law (eq. 6)
            r_p = get(f"r_{o}", wp)
            add(
                f"dynamics_{o}",
                cs.vertcat(
                    m_o * (v_o - get(f"v_{o}", wp)) - dt * f_net,
                    p_o - get(f"p_{o}", wp) - dt * v_o,
                    par(f"inertia_{o}") * (r_o[1] - r_p[1]) - dt * torque[2],
                    r_o[0] - r_p[0] - dt * r_o[1],
                ),
            )
            add(f"moment_{o}", torque[:2])  # no roll or pitch: the hands' and the support's horizontal moments balance
        for t in st.trolleys:  # eq. (1) for the chassis under the palm forces (Newton's third law), eq. (7a)
            o, f_handles, tau_z = t.name, [], 0.0
            on_of = {hnd: (on, f_h, tau_h) for hnd, on, f_h, tau_h, _ in g_hand.get(o, [])}
            for hnd in HANDS:
                on, f_h, tau_h = on_of.get(hnd, (0.0, cs.SX.zeros(3), cs.SX.zeros(3)))
                f_handles.append(-on * f_h)
                tau_z = tau_z - on * tau_h[2]
            x_t, h_t = get(f"x_{o}"), get(f"h_{o}")
            g_t = t.stage_rows(
                x_t, get(f"x_{o}", wp), h_t, get(f"h_{o}", wp), cs.vertcat(*f_handles), get(f"f_{o}"), dt, tau_z
            )
            definition = list(NODE0_ROWS[:3])
            add(f"momentum_{o}", g_t[definition])
            add(f"dynamics_{o}", g_t[[i for i in range(g_t.shape[0]) if i not in definition]])
            start = par(f"start_{o}")
            add(f"push_{o}", cs.dot(x_t[:2] - start[:2], start[2:4]) - start[4], 0.0, np.inf)  # along the heading

        def keep_out(q, objects):
            """Eqs. (11)-(13) for configuration ``q`` and object centres ``objects``: (rows of robot parts vs
            obstacles, rows of palms vs the obstacles that are grasped objects)."""
            out, palms_out = [], []
            palm = {f: mdl.frame_position(f)(q) for f in HANDS}
            for ob in st.obstacles:
                if ob.attached_to:  # a box that moves and turns: the points in its frame
                    centre, yaw = objects[ob.attached_to]
                    Rt = _rot_z(yaw).T
                elif ob.yaw == 0.0:
                    centre, Rt = np.asarray(ob.centre), np.eye(3)
                else:  # a fixed, turned box
                    centre, Rt = np.asarray(ob.centre), _rot_z(ob.yaw).T

                def local(point, centre=centre, Rt=Rt):
                    return Rt @ (point - centre)

                zero = np.zeros(3)
                if "upper_body" in ob.parts:
                    for body, offset, radius in COLLISION_SPHERES:
                        R, r = body_pose(body, q)
                        out += collide(ob, local(r + R @ np.asarray(offset)), zero, radius)
                if "arms" in ob.parts:
                    for body, offset, radius in ARM_SPHERES:
                        R, r = body_pose(body, q)
                        out += collide(ob, local(r + R @ np.asarray(offset)), zero, radius)
                if "thighs" in ob.parts:
                    for side in ("left", "right"):
                        R, r = body_pose(f"{side}_hip_yaw_link", q)
                        for offset, radius in THIGH_SPHERES:
                            out += collide(ob, local(r + R @ np.asarray(offset)), zero, radius)
                if "palms" in ob.parts:  # palms touch an object only grasping it
                    gate = par("hands_free") if ob.attached_to else 1.0
                    radius = c.HAND_SPHERE_RADIUS
                    palms = [row for f in HANDS for row in collide(ob, local(palm[f]), zero, radius, gate)]
                    (palms_out if ob.attached_to else out).extend(palms)
            return out, palms_out

        variants = [("", q, {o: (get(f"p_{o}"), get(f"r_{o}")[0]) for o in st.objects})]
        # By the dynamics rows, the point a fraction a of the way from node k-1 is q - (1 - a) v dt (still node k).
        n_mid = int(st.keep_out_midpoints)
        for j in range(1, n_mid + 1):
            back = (1.0 - j / (n_mid + 1)) * dt
            between = {
                o: (get(f"p_{o}") - back * get(f"v_{o}"), get(f"r_{o}")[0] - back * get(f"r_{o}")[1])
                for o in st.objects
            }
            suffix = "_mid" if 2 * j == n_mid + 1 else f"_mid{j}of{n_mid + 1}"  # half-way: "_mid"
            variants.append((suffix, q - back * v, between))
        for suffix, q_, objs in variants:
            out, palms_out = keep_out(q_, objs)
            if out:
                add("keep_out" + suffix, cs.vertcat(*out), 0.0, np.inf)
            if palms_out:
                add("palms_out" + suffix, cs.vertcat(*palms_out), 0.0, np.inf)
        shins = []
        for side in ("left", "right"):
            Rk, pk = body_pose(f"{side}_knee_link")
            shins += [
                row
                for ob in st.obstacles
                if "shins" in ob.parts
                for off, rad in SHIN_SPHERES
                for row in collide(ob, *in_obstacle(ob, pk + Rk @ np.asarray(off)), rad)
            ]
        if shins:  # a knee bent over the box edge
            add("obstacle_shins", cs.vertcat(*shins), 0.0, np.inf)
        add(
            "self_collision",
            cs.vertcat(
                *self_collision_terms(
                    body_pose, st.leg_self_collision, st.wrist_thigh_collision, st.thigh_torso_collision
                )
            ),
            0.0,
            np.inf,
        )

        L = self._cost(st, w, p, WI, PI, com, pos, rot, force)
        if penalties:
            L += sum(penalties)
        for ob in st.obstacles:  # eq. (13b)
            if ob.form == "homotopy":
                L += ob.cost_weight * get(f"a_{ob.name}") ** 2
        out = (
            cs.Function("whole_body_cost", [w, p], [L]),
            cs.Function("whole_body_constraints", [w, wp, p], [cs.vertcat(*rows)]),
            {"rows": groups, "lb": np.array(lb), "ub": np.array(ub), "W": WI, "P": PI},
        )
        self._stage[st] = out
        return out

    def _cost(self, st: _Structure, w, p, WI, PI, com, pos, rot, force):
        """Table I (eq. 8) and the documented additions of :class:`WholeBodyWeights`."""
        Wt = st.weights
        q, v, h, dt = w[WI["q"]], w[WI["v"]], w[WI["h"]], w[WI["dt"]]
        par = lambda name: p[PI[name]]  # noqa: E731
        mass, weighted = self.model.mass, self.model.mass * com
        for o in st.objects:  # c_all: the CoM of the robot and the objects it carries
            carried = par(f"carried_{o}") * par(f"mass_{o}")
            mass, weighted = mass + carried, weighted + carried * w[WI[f"p_{o}"]]
        c_all = weighted / mass
        foot_xy = _footsteps(st, w, p, WI, PI)
        feet_mid = 0.5 * (foot_xy["left_sole"] + foot_xy["right_sole"])
        lq, rq = q[6:12], q[12:18]
        base_pose = cs.sumsqr(cs.vertcat(q[4], q[5] - par("yaw_ref")))
        L_st = Wt.com_over_feet * cs.sumsqr(c_all[:2] - feet_mid)
        L_st += Wt.leg_symmetry * cs.sumsqr(cs.vertcat(lq[0] - rq[0], lq[1], rq[1], lq[2] + rq[2], lq[3] - rq[3]))
        L_st += Wt.foot_yaw_symmetry * cs.sumsqr(rot["left_sole"][:, 0] - rot["right_sole"][:, 0])
        L_st += Wt.stance_base_pose * base_pose
        L_wk = Wt.leg_roll * (q[LEG_ROLL[0]] ** 2 + q[LEG_ROLL[1]] ** 2) + Wt.walk_base_pose * base_pose
        for f in SOLES:
            ref, swing = par(f"ref_{f}"), par(f"swing_{f}")
            L_wk += swing * Wt.foot_clearance * (pos[f][2] - ref[2]) ** 2
            path = ref[:2]
            if st.free_footsteps:  # the swing path shifted with the free footstep
                path = path + par(f"progress_{f}") * (foot_xy[f] - par(f"target_{f}")[:2])
            L_wk += swing * Wt.swing_path * cs.sumsqr(pos[f][:2] - path)
            L_wk += swing * Wt.swing_flat * (rot[f][0, 2] ** 2 + rot[f][1, 2] ** 2)
        L_reg = Wt.force * cs.sumsqr(cs.vertcat(*(w[WI[f"w_{f}"]] for f in st.frames)))
        L_reg += Wt.base_lin_vel * cs.sumsqr(v[0:3]) + Wt.base_ang_vel * cs.sumsqr(v[3:6])
        L_reg += Wt.leg_vel * cs.sumsqr(v[LEG]) + Wt.arm_vel * (cs.sumsqr(v[ARMS]) + cs.sumsqr(v[WAIST]))
        L_reg += Wt.arm_posture * cs.sumsqr(q[ARMS] - par("arm_ref"))
        L_reg += Wt.base_height * (q[2] - par("base_height_ref")) ** 2
        L_reg += Wt.timestep * (dt - par("dt_nominal")) ** 2
        slacks = [w[WI[k]] for k in WI if k.startswith("s_")]
        L_reg += Wt.slack * cs.sumsqr(cs.vertcat(*slacks)) if slacks else 0
        extras = [
            (Wt.waist_posture, lambda: cs.sumsqr(q[WAIST])),
            (Wt.angular_momentum, lambda: cs.sumsqr(h[3:])),
            (Wt.com_acceleration, lambda: cs.sumsqr(force[:2])),
            (Wt.hand_moment, lambda: sum(cs.sumsqr(w[WI[f"w_{f}"]][3:]) for f in st.frames if f in HANDS)),
            (
                Wt.handle_force,
                lambda: sum(
                    par(f"on_{hnd}_{o}") * cs.sumsqr(w[WI[f"w_{hnd}"]][:3])
                    for hnd, o, _ in st.grasps
                    if o in {t.name for t in st.trolleys}
                ),
            ),
            (
                Wt.object_height,
                lambda: sum(par(f"hold_{o}") * (w[WI[f"p_{o}"]][2] - par(f"target_{o}")) ** 2 for o in st.objects),
            ),
            (
                Wt.object_velocity,
                lambda: (
                    sum(cs.sumsqr(w[WI[f"v_{o}"]]) + w[WI[f"r_{o}"]][1] ** 2 for o in st.objects)
                    + sum(cs.sumsqr(w[WI[f"x_{t.name}"]][3:]) for t in st.trolleys)
                ),
            ),
        ]
        for weight, term in extras:
            if weight:
                L_reg += weight * term()
        stance = par("stance")
        L = stance * L_st + (1 - stance) * L_wk + L_reg
        if st.keyframe_costs:  # eqs. (9) and (10), switched on per node by their parameters
            kf_b, kf_f = par("kf_base"), par("kf_feet")
            L += kf_b[0] * (Wt.keyframe_base_height * (q[2] - kf_b[1]) ** 2)
            L += kf_b[0] * Wt.keyframe_base_orientation * cs.sumsqr(q[3:6] - kf_b[2:5])
            L += kf_f[0] * Wt.keyframe_foot * cs.sumsqr(feet_mid - kf_f[1:3])
        return L

    # ---------------------------------------------------------------------------------------------------------
    def solve(
        self,
        prob: WholeBodyProblem,
        max_iter: int = 300,
        verbose: bool = False,
        warm_start: Plan | None = None,
        threads: int = 2,
        progress: Callable[[Iteration], None] | None = None,
        restarts: int = 0,
    ) -> Plan:
        """Solve ``prob``; returns the plan (IPOPT's last iterate, with its status, if it did not converge).
        ``warm_start``: a plan of the same problem (node count and contact frames) whose trajectories are the
        initial guess instead of the problem's; ``progress``: called after each IPOPT iteration with a
        :class:`transcription.Iteration` (problem name, iteration, objective, violation); ``restarts``: a solve that
        does not converge is started again from its last iterate (a fresh barrier and bound multipliers, up to
        ``max_iter`` iterations each) up to this many times; the plan's stats then add up the tries
        (``SolverStats.restarts``). Why: the S2 place stopped at 300 iterations in three of the four cells of
        ``benchmarks/execution.py --cases s2_replan`` run in session 36, two with the constraint violation stalled
        at 0.03-0.2 (the barrier parameter driven down while infeasible); restarted once from there, those converged
        in 68 and 111 more iterations, and the third (violation 3e-7, the dual still above tolerance) converges
        within 312 iterations of one solve (diagnostic runs; :data:`SCENARIO_RESTARTS`; the grid's rows record the
        restarts)."""
        if restarts < 0:
            raise ValueError(f"restarts must be a count >= 0, got {restarts}")
        plan = self._solve_once(prob, max_iter, verbose, warm_start, threads, progress)
        for _ in range(restarts):
            if plan.solver.success:
                break
            again = self._solve_once(prob, max_iter, verbose, plan, threads, progress)
            again.solver = again.solver.after(plan.solver)
            plan = again
        return plan

    def _solve_once(self, prob, max_iter, verbose, warm_start, threads, progress) -> Plan:
        t0 = time.perf_counter()
        st = _Structure.of(prob)
        stages = self.stage_functions(st)
        node_rows, P, lbw, ubw = self._nodes(prob, stages[2])
        info = stages[2]
        W0 = (
            self._guess_from_plan(prob, info, warm_start, P)
            if warm_start is not None
            else self.initial_guess(prob, info, P)
        )
        res, stats = self._solvers.solve(
            st, stages, node_rows, W0, lbw, ubw, P, t0, prob.name, max_iter, verbose, threads, progress
        )
        plan = self._unpack(prob, info, res.W, stats)
        plan.iterate = self._iterate(info, node_rows, res)
        return plan

    def solve_holistic(
        self,
        problems: Sequence[WholeBodyProblem],
        warm_starts: Sequence[Plan] | None = None,
        max_iter: int = 300,
        verbose: bool = False,
        threads: int = 2,
        progress: Callable[[Iteration], None] | None = None,
        name: str = "holistic",
        ipopt: dict | None = None,
        multipliers: bool = False,
    ) -> list[Plan]:
        """Paper eq. (14): the subtask ``problems`` (each starting where the one before ends) as one NLP. The
        rests between them are released: subtask ``i``'s last node is tied to subtask ``i + 1``'s first (its
        configuration and velocity, and the pose and velocity of every object both plan) instead of each standing
        still there; the scenario still starts at rest in ``problems[0].q0`` and ends at rest. Each subtask keeps
        its own node layout, rows, costs and settings (its stage functions). ``warm_starts``: the subtasks' plans
        (the paper's subtask-like warm start, Sec. IV-C-2; None: each problem's own initial guess). Returns one plan
        per subtask (the solve's stats in each, ``parameters["holistic"]`` True; IPOPT's last iterate whatever its
        status). ``ipopt``: IPOPT options over the engine's and :data:`HOLISTIC_IPOPT` (names without ``ipopt.``);
        IPOPT only. ``multipliers``: also start from the subtasks' multipliers (IPOPT's ``warm_start_init_point``;
        rows matched by node, group and index in the group, so a group that grew, e.g. the self-collision rows with
        the wrist-thigh pairs, maps its later rows approximately; the rows and released bounds the subtasks did not
        have start at 0). Off by default: on the S2 cell of 5 kg, +0.6 rad it takes 20 iterations against 25 over the
        approach and pick-up, but 96 against 68 over the whole scenario, to the same optimum
        (``benchmarks/holistic_start.py``, ``--until pickup`` and ``--until push``)."""
        if self.engine.solver != "ipopt":
            raise ValueError(f"the holistic solve runs on IPOPT; this optimizer's engine uses {self.engine.solver!r}")
        problems = list(problems)
        if len(problems) < 2:
            raise ValueError(f"a holistic solve joins >= 2 subtask problems, got {len(problems)}")
        if warm_starts is not None and len(warm_starts) != len(problems):
            raise ValueError(f"{len(warm_starts)} warm starts for {len(problems)} problems")
        t0 = time.perf_counter()
        parts = []  # (stages, rows, P, lbw, ubw, W0) per subtask
        for i, prob in enumerate(problems):
            st = _Structure.of(prob)
            stages = self.stage_functions(st)
            rows, P, lbw, ubw = self._nodes(prob, stages[2])
            plan, info = (None if warm_starts is None else warm_starts[i]), stages[2]
            W0 = self.initial_guess(prob, info, P) if plan is None else self._guess_from_plan(prob, info, plan, P)
            parts.append((stages, rows, P, lbw, ubw, W0))
        released = [(lbw.copy(), ubw.copy()) for *_, lbw, ubw, _ in parts]  # the subtasks' own bounds
        links = []
        for i in range(len(problems) - 1):
            (s_a, *_, lb_a, ub_a, _), (s_b, *_, lb_b, ub_b, _) = parts[i], parts[i + 1]
            WA, WB = s_a[2]["W"], s_b[2]["W"]
            shared = ["q", "v"] + [
                f"{x}_{o.name}"
                for o in problems[i].objects
                if o.name in {b.name for b in problems[i + 1].objects}
                for x in ("p", "v", "r")
            ]
            for block in shared:  # released: the start's and the end's bounds become the neighbouring nodes'
                if block.startswith("v"):
                    lb_a[WA[block], -1], ub_a[WA[block], -1] = lb_a[WA[block], -2], ub_a[WA[block], -2]
                if block.startswith("r"):  # the yaw rate at the end
                    r = WA[block].start + 1
                    lb_a[r, -1], ub_a[r, -1] = lb_a[r, -2], ub_a[r, -2]
                lb_b[WB[block], 0], ub_b[WB[block], 0] = lb_b[WB[block], 1], ub_b[WB[block], 1]
            pairs = tuple(
                (ia, ib)
                for block in shared
                for ia, ib in zip(
                    range(WA[block].start, WA[block].stop), range(WB[block].start, WB[block].stop), strict=True
                )
            )
            links.append(Link(i, problems[i].n_nodes - 1, i + 1, 0, pairs))
        lbg = np.concatenate([stages[2]["lb"][r] for stages, rows, *_ in parts for r in rows])
        ubg = np.concatenate([stages[2]["ub"][r] for stages, rows, *_ in parts for r in rows])
        duals, options = {}, dict(HOLISTIC_IPOPT)
        if multipliers:
            if warm_starts is None or any(p.iterate is None for p in warm_starts):
                raise ValueError("multipliers=True needs warm starts solved in this process (their plan.iterate)")
            options |= {"warm_start_init_point": "yes"} | {f"warm_start_{k}": 1e-8 for k in _WARM_PUSHES}
            lam_x, lam_g = [], []
            for (stages, rows, _, lbw, ubw, _), (lb0, ub0), plan in zip(parts, released, warm_starts, strict=True):
                it = plan.iterate
                if it.layout != self._layout(stages[2]):
                    raise ValueError(f"warm start {plan.scenario!r}: its iterate's layout is not its problem's")
                kept = (lbw == lb0) & (ubw == ub0)  # a released bound's multiplier starts at 0
                lam_x.append(np.where(kept, it.lam_x, 0.0))
                at = {key: j for j, key in enumerate(it.rows)}  # a row the subtask did not have starts at 0
                lam_g.append([it.lam_g[at[key]] if key in at else 0.0 for key in self._row_keys(stages[2], rows)])
            duals = {"lam_x0": lam_x, "lam_g0": np.concatenate(lam_g)}
        nlp = ChainedNLP(
            [(stages[0], stages[1], rows) for stages, rows, *_ in parts],
            links,
            self.engine.options(max_iter, verbose) | {f"ipopt.{k}": v for k, v in (options | (ipopt or {})).items()},
            name,
            threads,
            self.engine,
        )
        t_solve = time.perf_counter()
        results = nlp.solve(
            [np.clip(W0, lbw, ubw) for *_, lbw, ubw, W0 in parts],
            [lbw for *_, lbw, _, _ in parts],
            [ubw for *_, ubw, _ in parts],
            lbg,
            ubg,
            [P for _, _, P, *_ in parts],
            progress,
            **duals,
        )
        t_end = time.perf_counter()
        plans = []
        for prob, (stages, rows, *_), res in zip(problems, parts, results, strict=True):
            plan = self._unpack(prob, stages[2], res.W, res.solver_stats(t0, t_solve, t_end))
            plan.iterate = self._iterate(stages[2], rows, res)
            plan.parameters["holistic"] = True  # one solve: its stats are each plan's
            plans.append(plan)
        return plans

    @staticmethod
    def _rest_pose(o: ObjectSpec, sup) -> tuple[tuple[float, float, float], float]:
        """(centre, yaw) where ``o`` rests under support ``sup``: its own pose, else the object's start pose."""
        return (o.centre if sup.pos is None else sup.pos), (o.yaw if sup.yaw is None else sup.yaw)

    @staticmethod
    def _names(prob: WholeBodyProblem) -> tuple[str, ...]:
        return tuple(o.name for o in prob.objects) + tuple(t.name for t in prob.trolleys)

    # ---------------------------------------------------------------------------------------------------------
    def _nodes(self, prob: WholeBodyProblem, info: dict):
        """Per node: active rows, parameters (np, N) and variable bounds (nw, N)."""
        groups, WI, PI = info["rows"], info["W"], info["P"]
        sched, N = prob.schedule, prob.n_nodes
        nw, npar = WI["dt"].stop, max(s.stop for s in PI.values())
        phase_of, starts = sched.node_phases(), sched.phase_starts()
        supports = sched.supports(self._names(prob))
        frames = sched.frames()
        grip_normal = {(h, o): n for h, o, n in _Structure._grip_normals(prob)}
        P = np.zeros((npar, N))
        lbw, ubw = np.full((nw, N), -1e3), np.full((nw, N), 1e3)
        qi, vi = WI["q"], WI["v"]
        q_lo, q_hi, v_max = self.model.state_bounds(base_rate=prob.base_rate)
        lbw[qi], ubw[qi] = q_lo[:, None], q_hi[:, None]
        if prob.upright:
            lbw[qi.start + 2] = c.MIN_PELVIS_HEIGHT_ABOVE_SUPPORT + UPRIGHT_HEIGHT_MARGIN
        lbw[vi], ubw[vi] = -v_max[:, None], v_max[:, None]
        if prob.arm_range is not None:
            arms = np.asarray(prob.q0)[ARMS, None]
            lbw[qi][ARMS] = np.maximum(lbw[qi][ARMS], arms - prob.arm_range)
            ubw[qi][ARMS] = np.minimum(ubw[qi][ARMS], arms + prob.arm_range)
        lbw[qi, 0] = ubw[qi, 0] = prob.q0  # starts at rest in the given configuration, ends at rest
        lbw[vi, 0] = ubw[vi, 0] = lbw[vi, -1] = ubw[vi, -1] = 0.0
        hand_limit = np.r_[[prob.hand_force_max] * 3, [prob.hand_moment_max] * 3]
        for f in frames:
            if f in SOLES:
                lbw[WI[f"s_{f}"]], ubw[WI[f"s_{f}"]] = -prob.slack_bound, prob.slack_bound
            else:
                lbw[WI[f"s_{f}"]], ubw[WI[f"s_{f}"]] = -prob.grasp_slack_bound, prob.grasp_slack_bound
        for ob in prob.obstacles:
            if ob.form == "homotopy":
                lbw[WI[f"a_{ob.name}"]], ubw[WI[f"a_{ob.name}"]] = 0.0, 1.0  # eq. (13a): alpha in [0, 1]
        for o in prob.objects:
            P[PI[f"mass_{o.name}"]] = o.mass
            P[PI[f"inertia_{o.name}"]] = o.yaw_inertia
            # eq. (3)'s pyramid, the face's half sizes and its depth below the centre (off: the wrench at the centre)
            half = np.asarray(o.size) / 2
            patch = [prob.support_mu, *(prob.support_cop_margin * half[:2]), half[2]] if prob.support_mu else [0.0] * 4
            P[PI[f"support_{o.name}"]] = np.array(patch)[:, None]
        for ph in reversed(sched.phases):  # every node gets a grasp offset (a zero one is a NaN face normal)
            for s in ph.contacts:
                if s.obj is not None:
                    P[PI[f"offset_{s.frame}_{s.obj}"]] = np.asarray(s.pos, float)[:, None]
        targets = sched.sole_targets()
        floors = {  # the lowest support of each object (its resting centres' heights)
            o.name: min(
                (self._rest_pose(o, sup[o.name])[0][2] for sup in supports if sup[o.name].mode == "resting"),
                default=None,
            )
            for o in prob.objects
        }
        for o in prob.objects:  # the start pose, at rest
            lbw[WI[f"p_{o.name}"], 0] = ubw[WI[f"p_{o.name}"], 0] = o.centre
            lbw[WI[f"r_{o.name}"], 0] = ubw[WI[f"r_{o.name}"], 0] = [o.yaw, 0.0]
            lbw[WI[f"v_{o.name}"], 0] = ubw[WI[f"v_{o.name}"], 0] = 0.0
        node_rows, yaw_ref = [], float(prob.q0[5])
        for k in range(N):
            i = phase_of[k]
            ph, first = sched.phases[i], k == starts[i]
            last = k + 1 == starts[i + 1]
            dt_nom = ph.duration / ph.n_nodes
            lbw[WI["dt"], k], ubw[WI["dt"], k] = dt_nom * prob.dt_scale[0], dt_nom * prob.dt_scale[1]
            P[PI["dt_nominal"], k] = dt_nom
            P[PI["arm_ref"], k] = prob.q0[ARMS] if ph.arm_posture is None else ph.arm_posture
            named = ("momentum", "self_collision", "obstacle_shins", "keep_out", "upright")
            rows = [groups[g] for g in named if g in groups]
            midpoints_here = prob.midpoint_phases is None or ph.name in prob.midpoint_phases  # the interval into k
            legs_bounded = prob.leg_torque_phases is None or ph.name in prob.leg_torque_phases
            if k > 0:
                rows.append(groups["dynamics"])
                rows += [groups[f"dynamics_{o.name}"] for o in prob.objects]
                if midpoints_here:
                    rows += [groups[g] for g in groups if g.startswith("keep_out_mid")]
                if not first:
                    rows.append(groups["dt_tie"])
            if prob.free_footsteps and k > 0:
                rows.append(groups["stance_width"])
            # Soles: stance patches or swings.
            support = []
            for f in SOLES:
                fs, ref = targets[f][k]
                P[PI[f"target_{f}"], k] = [*fs.pos, np.cos(fs.yaw), np.sin(fs.yaw)]
                swing_starts = ref is not None and first
                if prob.free_footsteps and k > 0 and not swing_starts:
                    rows.append(groups[f"footstep_{f}"])  # kept (eq. 2b); a swing's first node takes a new one
                elif prob.free_footsteps and k == 0:
                    lbw[WI[f"fs_{f}"], 0] = ubw[WI[f"fs_{f}"], 0] = fs.pos[:2]
                if ref is None:  # node 0's configuration is given: its patch rows are the start's (only its cone)
                    patch = ("position", "height", "flat", "yaw", "cone") if k > 0 else ("cone",)
                    patch += ("leg_torque",) if legs_bounded else ()
                    rows += [groups[f"{g}_{f}"] for g in patch if f"{g}_{f}" in groups]
                    support.append(fs.pos[2])
                    P[PI[f"ref_{f}"], k] = [*fs.pos, -1e3]
                    continue
                lbw[WI[f"w_{f}"], k] = ubw[WI[f"w_{f}"], k] = 0.0
                lbw[WI[f"s_{f}"], k] = ubw[WI[f"s_{f}"], k] = 0.0
                P[PI[f"ref_{f}"], k], P[PI[f"swing_{f}"], k] = ref, 1.0
                P[PI[f"progress_{f}"], k] = swing_progress((k - starts[i] + 1) / (ph.n_nodes + 1))
                sw = next(s for s in ph.swings if s.frame == f)
                P[PI[f"floor_{f}"], k] = min(sw.start.pos[2], sw.end.pos[2])
                rows.append(groups[f"clearance_{f}"])
                if k > 0:
                    rows.append(groups[f"floor_mid_{f}"])
                if last:  # touchdown: the last swing node is over the footstep
                    rows.append(groups[f"position_{f}"])
                if f"obstacle_{f}" in groups:
                    rows.append(groups[f"obstacle_{f}"])
            # Table I's stance terms (CoM over the feet midpoint, leg symmetry) assume level feet: on a step (one
            # sole on the box) they fight the kinematics, so such nodes get the walking terms.
            P[PI["stance"], k] = float(len(support) == 2 and np.ptp(support) < 0.02)
            own_com_here = prob.own_com_phases is None or ph.name in prob.own_com_phases
            if "own_com" in groups and len(support) == 2 and own_com_here:
                rows.append(groups["own_com"])
            if prob.capture_margin is not None:
                nxt = sched.phases[i + 1] if last and k + 1 < N else None
                stance = [s.frame for s in ph.contacts if s.frame in SOLES]
                if len(stance) == 1:
                    rows.append(groups[f"capture_{stance[0]}"])
                elif nxt is not None:  # lift-off next: the weight is already over the sole that stays
                    stays = [s.frame for s in nxt.contacts if s.frame in SOLES]
                    if len(stays) == 1:
                        rows.append(groups[f"capture_{stays[0]}"])
            yaw = float(np.mean(np.unwrap([targets[f][k][0].yaw for f in SOLES])))
            yaw_ref = yaw + 2 * np.pi * np.round((yaw_ref - yaw) / (2 * np.pi))  # continuous: no 2 pi jumps
            P[PI["yaw_ref"], k] = yaw_ref
            P[PI["base_height_ref"], k] = prob.base_height + float(np.mean(support))
            # Hands and objects.
            hands_on = [s for s in ph.contacts if s.frame in HANDS]
            for f in frames:
                if f in HANDS and ph.contact(f) is None:
                    lbw[WI[f"w_{f}"], k] = ubw[WI[f"w_{f}"], k] = 0.0  # no wrench off contact
                elif f in HANDS:
                    lbw[WI[f"w_{f}"], k], ubw[WI[f"w_{f}"], k] = -hand_limit, hand_limit
            P[PI["hands_free"], k] = float(not hands_on)
            if "palms_out" in groups and not hands_on:
                rows += [groups["palms_out"]] + (
                    [groups[g] for g in groups if g.startswith("palms_out_mid")] if k > 0 and midpoints_here else []
                )
            for o in prob.objects:
                pi_, vi_, ri, fi = (WI[f"{k}_{o.name}"] for k in ("p", "v", "r", "f"))
                sup = supports[i][o.name]
                holders = [s for s in hands_on if s.obj == o.name]
                carried = sup.mode == "carried"
                if carried and not holders:
                    raise ValueError(f"phase {ph.name!r}: {o.name!r} is carried but no hand holds it")
                P[PI[f"carried_{o.name}"], k] = float(carried)
                if sup.target_z is not None:
                    z_ref = sup.target_z
                    if sup.ramp:  # from the height at the phase's start, by a minimum-jerk profile
                        before = supports[i - 1][o.name].target_z if i > 0 else None
                        z0 = o.centre[2] if before is None else before
                        z_ref = z0 + (sup.target_z - z0) * min_jerk((k - starts[i] + 1) / ph.n_nodes)
                    P[PI[f"target_{o.name}"], k], P[PI[f"hold_{o.name}"], k] = z_ref, 1.0
                    if last:
                        lbw[pi_.start + 2, k] = sup.target_z
                if carried:
                    lbw[fi, k] = ubw[fi, k] = 0.0  # lifted: no support force
                    if floors[o.name] is not None:  # never below its lowest support
                        lbw[pi_.start + 2, k] = max(lbw[pi_.start + 2, k], floors[o.name])
                else:
                    centre, rest_yaw = self._rest_pose(o, sup)
                    lbw[pi_, k] = ubw[pi_, k] = centre  # resting on its support
                    lbw[ri, k] = ubw[ri, k] = [rest_yaw, 0.0]
                    lbw[vi_, k] = ubw[vi_, k] = 0.0
                    lbw[fi.start + 2, k] = 0.0
                    if sup.drag is not None:  # a support that rolls away under a horizontal push (a trolley's deck)
                        lbw[fi.start : fi.start + 2, k], ubw[fi.start : fi.start + 2, k] = -sup.drag, sup.drag
                    if prob.support_mu is not None:
                        rows.append(groups[f"support_{o.name}"])  # eq. (3) on the support
                    else:  # an upward force and a yaw moment only (the support's tilting moments zero)
                        lbw[fi.start + 3 : fi.start + 5, k] = ubw[fi.start + 3 : fi.start + 5, k] = 0.0
                # A grip of a resting object builds up over the phase, the palms taking up its weight in equal
                # steps (a pick-up); after a phase that carried it, the palms hand the weight to its support in
                # equal steps (a set-down).
                ramp = 1.0 if carried else (k - starts[i] + 1) / (ph.n_nodes + 1)
                if not carried and i > 0 and supports[i - 1][o.name].mode == "carried":
                    ramp = 1.0 - ramp
                share = o.mass * 9.81 / max(len(holders), 1)
                for s in holders:
                    hnd = s.frame
                    P[PI[f"on_{hnd}_{o.name}"], k] = 1.0
                    P[PI[f"offset_{hnd}_{o.name}"], k] = s.pos
                    P[PI[f"grip_min_{hnd}_{o.name}"], k] = ramp * share / prob.grip_mu if s.kind == "grip" else 0.0
                    rows.append(groups[f"grasp_{hnd}_{o.name}"])
                    named = (f"grip_{hnd}_{o.name}", f"wrist_torque_{hnd}", f"arm_torque_{hnd}")
                    rows += [groups[g] for g in named if g in groups]
                    if f"point_{hnd}_{o.name}" in groups and s.kind == "grip":
                        rows.append(groups[f"point_{hnd}_{o.name}"])
                    if f"spin_{hnd}_{o.name}" in groups and s.kind == "grip" and k > 0:
                        prev = ph if k > starts[i] else sched.phases[i - 1]
                        if any(c_.frame == hnd and c_.obj == o.name for c_ in prev.contacts):
                            rows.append(groups[f"spin_{hnd}_{o.name}"])  # held at the previous node too
                    if not carried:
                        wz = WI[f"w_{hnd}"].start + 2
                        lbw[wz, k], ubw[wz, k] = -1.2 * ramp * share, -0.8 * ramp * share
                        if s.kind == "grip":  # the drag bound: a simple bound where the tangent is a world axis
                            normal = grip_normal.get((hnd, o.name))
                            n_o = np.asarray(s.pos) / np.linalg.norm(s.pos) if normal is None else np.asarray(normal)
                            cy, sy = np.cos(rest_yaw), np.sin(rest_yaw)
                            tangent = np.array([-(sy * n_o[0] + cy * n_o[1]), cy * n_o[0] - sy * n_o[1]])  # z x n
                            axis = int(np.argmax(np.abs(tangent)))
                            if abs(tangent[axis]) > 1.0 - 1e-9:
                                wt = WI[f"w_{hnd}"].start + axis
                                lbw[wt, k], ubw[wt, k] = -RESTING_GRIP_DRAG, RESTING_GRIP_DRAG
                            else:
                                rows.append(groups[f"slide_{hnd}_{o.name}"])
                if holders or (not carried and prob.support_mu is not None):
                    rows.append(groups[f"moment_{o.name}"])
                if first and i > 0 and prob.release_slip is not None:  # palms that held o at the previous node
                    held = {s.frame: s for s in sched.phases[i - 1].contacts if s.obj == o.name}
                    for hnd, s in held.items():
                        if hnd not in {h.frame for h in holders}:
                            P[PI[f"offset_{hnd}_{o.name}"], k] = s.pos
                            rows.append(groups[f"release_{hnd}_{o.name}"])
            if "waist_torque" in groups and {s.obj for s in hands_on} & {o.name for o in prob.objects}:
                rows.append(groups["waist_torque"])  # a box in the hands (not a trolley's handle)
            for t in prob.trolleys:
                sup, xi, fi = supports[i][t.name], WI[f"x_{t.name}"], WI[f"f_{t.name}"]
                rows.append(groups[f"momentum_{t.name}"])
                if sup.mode == "resting":  # parked: at its start pose, the ground holds it
                    lbw[xi, k] = ubw[xi, k] = [*t.x0, 0.0, 0.0, 0.0]
                    lbw[fi, k] = ubw[fi, k] = 0.0
                elif k > 0:
                    rows.append(groups[f"dynamics_{t.name}"])
                P[PI[f"start_{t.name}"], k] = [t.x0[0], t.x0[1], np.cos(t.x0[2]), np.sin(t.x0[2]), sup.push or 0.0]
                if sup.push is not None and last:
                    rows.append(groups[f"push_{t.name}"])
                for s in hands_on:
                    if s.obj != t.name:
                        continue
                    if s.kind not in ("prehensile", "point"):
                        raise ValueError(
                            f"phase {ph.name!r}: a handle contact is 'prehensile' or 'point', got {s.kind!r}"
                        )
                    P[PI[f"on_{s.frame}_{t.name}"], k] = 1.0
                    named = ("grasp", "cone", "point", "bar_clear")
                    rows += [
                        groups[g]
                        for g in (
                            *(f"{n_}_{s.frame}_{t.name}" for n_ in named),
                            f"wrist_torque_{s.frame}",
                            f"arm_torque_{s.frame}",
                        )
                        if g in groups
                    ]
                    if sup.mode == "resting":  # a parked trolley would roll: no horizontal push on it
                        w0 = WI[f"w_{s.frame}"].start
                        lbw[w0 : w0 + 2, k], ubw[w0 : w0 + 2, k] = -5.0, 5.0
            node_rows.append(np.concatenate(rows))
        for kf in prob.keyframes:  # eqs. (9)-(10)
            nodes = prob.phase_nodes(kf.phase)
            if kf.base_z is not None:
                k = nodes[0] if kf.at == "first" else nodes[-1]
                yaw = kf.base_rpy[2] + 2 * np.pi * np.round((P[PI["yaw_ref"].start, k] - kf.base_rpy[2]) / (2 * np.pi))
                P[PI["kf_base"], k] = [1.0, kf.base_z, kf.base_rpy[0], kf.base_rpy[1], yaw]
            if kf.feet_xy is not None:
                P[PI["kf_feet"], nodes[0] : nodes[-1] + 1] = np.array([1.0, *kf.feet_xy])[:, None]
        for o in prob.objects:
            lbw[WI[f"v_{o.name}"], -1] = ubw[WI[f"v_{o.name}"], -1] = 0.0  # at rest at the end
            lbw[WI[f"r_{o.name}"].start + 1, -1] = ubw[WI[f"r_{o.name}"].start + 1, -1] = 0.0
        for t in prob.trolleys:
            if t.at_rest_end:
                x_end = WI[f"x_{t.name}"].start
                lbw[x_end + 3 : x_end + 6, -1] = ubw[x_end + 3 : x_end + 6, -1] = 0.0
        return node_rows, P, lbw, ubw

    # ---------------------------------------------------------------------------------------------------------
    def initial_guess(self, prob: WholeBodyProblem, info: dict, P: np.ndarray) -> np.ndarray:
        """``prob.q_guess`` (else ``q0``) per node, velocities by finite differences (at rest at the end), nominal
        time steps, the weight of the robot and the carried objects shared by the stance soles, carried objects
        following the palms that hold them (their weight shared by those palms), resting ones on their support."""
        WI, PI = info["W"], info["P"]
        sched, N = prob.schedule, prob.n_nodes
        W0 = np.zeros((WI["dt"].stop, N))
        q = np.tile(prob.q0, (N, 1)) if prob.q_guess is None else np.asarray(prob.q_guess, float).copy()
        q[0] = prob.q0
        W0[WI["q"]] = q.T
        W0[WI["dt"]] = P[PI["dt_nominal"]]
        for ob in prob.obstacles:  # eq. (13): start on the smooth body
            if ob.form == "homotopy":
                W0[WI[f"a_{ob.name}"]] = 1.0
        if prob.free_footsteps:  # the footstep plan
            for f in SOLES:
                W0[WI[f"fs_{f}"]] = P[PI[f"target_{f}"]][:2]
        dts = W0[WI["dt"].start]
        W0[WI["v"], 1:] = np.diff(W0[WI["q"]], axis=1) / dts[None, 1:]
        W0[WI["v"], -1] = 0.0
        phase_of = sched.node_phases()
        supports = sched.supports(self._names(prob))
        for k in range(N):
            ph, load = sched.phases[phase_of[k]], self.model.mass
            for o in prob.objects:
                holders = [s for s in ph.contacts if s.obj == o.name]
                sup = supports[phase_of[k]][o.name]
                if sup.mode == "resting":
                    centre, yaw = self._rest_pose(o, sup)
                    W0[WI[f"p_{o.name}"], k], W0[WI[f"r_{o.name}"].start, k] = centre, yaw
                    W0[WI[f"f_{o.name}"].start + 2, k] = o.mass * 9.81
                    continue
                load += o.mass
                palms = {s.frame: np.array(self.model.frame_position(s.frame)(q[k])).ravel() for s in holders}
                yaw = o.yaw
                if len(holders) == 2:  # the box turns with the line between the palms
                    a, b = holders
                    d_now, d_ref = palms[a.frame] - palms[b.frame], np.subtract(a.pos, b.pos)
                    yaw = float(np.arctan2(d_now[1], d_now[0]) - np.arctan2(d_ref[1], d_ref[0]))
                c_, s_ = np.cos(yaw), np.sin(yaw)
                R = np.array([[c_, -s_, 0.0], [s_, c_, 0.0], [0.0, 0.0, 1.0]])
                W0[WI[f"p_{o.name}"], k] = np.mean([palms[s.frame] - R @ s.pos for s in holders], axis=0)
                W0[WI[f"r_{o.name}"].start, k] = yaw
                for s in holders:
                    W0[WI[f"w_{s.frame}"].start + 2, k] = -o.mass * 9.81 / len(holders)
            stance = [s.frame for s in ph.contacts if s.frame in SOLES]
            for f in stance:
                W0[WI[f"w_{f}"].start + 2, k] = load * 9.81 / len(stance)
        for o in prob.objects:
            W0[WI[f"p_{o.name}"], 0], W0[WI[f"r_{o.name}"].start, 0] = o.centre, o.yaw
            W0[WI[f"r_{o.name}"].start] = np.unwrap(W0[WI[f"r_{o.name}"].start])
            W0[WI[f"v_{o.name}"], 1:] = np.diff(W0[WI[f"p_{o.name}"]], axis=1) / dts[None, 1:]
            W0[WI[f"r_{o.name}"].start + 1, 1:] = np.diff(W0[WI[f"r_{o.name}"].start]) / dts[1:]
            W0[WI[f"v_{o.name}"], -1] = W0[WI[f"r_{o.name}"].start + 1, -1] = 0.0
        for t in prob.trolleys:  # parked at its start, or following the palms that push it (keeping its heading)
            xi, model = WI[f"x_{t.name}"], _Structure._grasped_model(prob, t)
            W0[xi][:3] = np.asarray(t.x0, float)[:, None]
            R = np.array([[np.cos(t.x0[2]), -np.sin(t.x0[2])], [np.sin(t.x0[2]), np.cos(t.x0[2])]])
            for k in range(N):
                ph = sched.phases[phase_of[k]]
                holders = [s for s in ph.contacts if s.obj == t.name]
                if supports[phase_of[k]][t.name].mode != "rolling" or not holders:
                    continue
                palms = [np.array(self.model.frame_position(s.frame)(q[k])).ravel()[:2] for s in holders]
                points = [R @ np.asarray(model.grasp_points[HANDS.index(s.frame)])[:2] for s in holders]
                W0[xi.start : xi.start + 2, k] = np.mean(palms, axis=0) - np.mean(points, axis=0)
            W0[xi.start + 3 : xi.start + 6, 1:] = np.diff(W0[xi.start : xi.start + 3], axis=1) / dts[None, 1:]
            W0[xi.start + 3 : xi.start + 6, -1] = 0.0
            W0[WI[f"h_{t.name}"]] = np.stack([model.momentum(W0[xi, k]) for k in range(N)], axis=1)
        return W0

    def _guess_from_plan(self, prob: WholeBodyProblem, info: dict, plan: Plan, P: np.ndarray) -> np.ndarray:
        """The decision vectors of ``plan`` (same node count and contact frames); parameters ``P`` (np, N)."""
        WI, PI, N = info["W"], info["P"], prob.n_nodes
        if plan.n_nodes != N:
            raise ValueError(f"warm start has {plan.n_nodes} nodes; the problem has {N}")
        W0 = np.zeros((WI["dt"].stop, N))
        W0[WI["q"]], W0[WI["v"]], W0[WI["h"]] = plan.q.T, plan.v.T, plan.h.T
        for f in prob.schedule.frames():
            if f not in plan.forces:
                raise ValueError(f"warm start has no wrench for {f}; it has {sorted(plan.forces)}")
            W0[WI[f"w_{f}"]] = np.concatenate([plan.forces[f], plan.moments[f]], axis=1).T
        velocities = plan.parameters.get("object_velocity", {})
        for t in prob.trolleys:
            state = plan.parameters["trolley_state"][t.name]  # (N, 10): x (6), h (3), f_lat
            W0[WI[f"x_{t.name}"]], W0[WI[f"h_{t.name}"]] = np.asarray(state)[:, :6].T, np.asarray(state)[:, 6:9].T
            W0[WI[f"f_{t.name}"]] = np.asarray(state)[:, 9:].T
        for o in prob.objects:
            W0[WI[f"p_{o.name}"]] = (plan.objects[o.name][:, :3] + [0.0, 0.0, o.origin_below]).T
            W0[WI[f"r_{o.name}"].start] = plan.objects[o.name][:, 5]
            W0[WI[f"v_{o.name}"]] = np.asarray(velocities.get(o.name, np.zeros((N, 3)))).T
            W0[WI[f"r_{o.name}"].start + 1] = plan.parameters.get("object_yaw_rate", {}).get(o.name, np.zeros(N))
            W0[WI[f"f_{o.name}"]] = _support_wrench(plan, o.name).T
        W0[WI["dt"]] = node_timesteps(plan.t)
        for ob in prob.obstacles:
            if ob.form == "homotopy":
                W0[WI[f"a_{ob.name}"]] = plan.parameters.get("homotopy_alpha", {}).get(ob.name, np.ones(N))
        if prob.free_footsteps:
            for f in SOLES:
                xy = plan.parameters.get("footstep_xy", {}).get(f)
                W0[WI[f"fs_{f}"]] = P[PI[f"target_{f}"]][:2] if xy is None else np.asarray(xy).T
        if plan.iterate is not None and plan.iterate.layout == self._layout(info):  # what the arrays do not hold
            for f in prob.schedule.frames():
                W0[WI[f"s_{f}"]] = plan.iterate.W[WI[f"s_{f}"]]
        return W0

    @staticmethod
    def _layout(info: dict) -> tuple[tuple[str, int, int], ...]:
        return tuple((name, sl.start, sl.stop) for name, sl in info["W"].items())

    @staticmethod
    def _row_keys(info: dict, node_rows: Sequence[np.ndarray]) -> tuple[tuple[int, str, int], ...]:
        """(node, row group, index in the group) of each active row, in the solver's order."""
        group_of = {int(j): (g, i) for g, idx in info["rows"].items() for i, j in enumerate(np.atleast_1d(idx))}
        return tuple((k, *group_of[int(j)]) for k, rows in enumerate(node_rows) for j in rows)

    def _iterate(self, info: dict, node_rows: Sequence[np.ndarray], res) -> Iterate | None:
        """The plan's :class:`plan.Iterate` from the solver's result ``res`` (None without multipliers)."""
        if res.lam_x is None or res.lam_g is None:
            return None
        return Iterate(self._layout(info), self._row_keys(info, node_rows), res.W, res.lam_x, res.lam_g)

    def _unpack(self, prob: WholeBodyProblem, info: dict, W: np.ndarray, stats: SolverStats) -> Plan:
        WI, sched = info["W"], prob.schedule
        frames = sched.frames()
        starts, phase_of = sched.phase_starts(), sched.node_phases()
        supports = sched.supports(self._names(prob))
        N = prob.n_nodes
        slack = [np.abs(W[WI[f"s_{f}"]]).max() for f in frames]
        return Plan(
            t=node_times(W[WI["dt"]]),
            q=W[WI["q"]].T,
            v=W[WI["v"]].T,
            h=W[WI["h"]].T,
            forces={f: W[WI[f"w_{f}"]][:3].T for f in frames},
            moments={f: W[WI[f"w_{f}"]][3:].T for f in frames},
            objects={
                **{
                    o.name: np.concatenate(
                        [W[WI[f"p_{o.name}"]].T - [0, 0, o.origin_below], np.zeros((N, 2)), W[WI[f"r_{o.name}"]][:1].T],
                        1,
                    )
                    for o in prob.objects
                },
                **{  # body origin on the floor, yaw
                    t.name: np.stack(
                        [*W[WI[f"x_{t.name}"]][:2], np.zeros(N), np.zeros(N), np.zeros(N), W[WI[f"x_{t.name}"]][2]], 1
                    )
                    for t in prob.trolleys
                },
            },
            phases=[(p.name, int(starts[i]), int(starts[i + 1])) for i, p in enumerate(sched.phases)],
            parameters={
                "primitive": prob.name,
                "in_contact": {f: sched.active(f).tolist() for f in frames},
                "mu": prob.mu,
                "slack_max": float(max(slack)) if slack else 0.0,
                "footsteps": [  # per phase and stance sole: where it stood (the solved one with free footsteps)
                    [s.frame, [*map(float, W[WI[f"fs_{s.frame}"], starts[i + 1] - 1]), s.pos[2]], s.yaw]
                    if prob.free_footsteps
                    else [s.frame, list(s.pos), s.yaw]
                    for i, ph in enumerate(sched.phases)
                    for s in ph.contacts
                    if s.frame in SOLES
                ],
                "footstep_xy": {f: W[WI[f"fs_{f}"]].T.tolist() for f in SOLES} if prob.free_footsteps else {},
                "object_mass": {o.name: o.mass for o in prob.objects},
                "object_velocity": {o.name: W[WI[f"v_{o.name}"]].T.tolist() for o in prob.objects},
                "object_yaw_rate": {o.name: W[WI[f"r_{o.name}"]][1].tolist() for o in prob.objects},
                "support_force": {o.name: W[WI[f"f_{o.name}"]].T.tolist() for o in prob.objects},
                "object_resting": {
                    o.name: [supports[phase_of[k]][o.name].mode == "resting" for k in range(N)] for o in prob.objects
                },
                "support_patch": {  # eq. (3)'s pyramid and the bottom face's half sizes, where the support is a patch
                    o.name: [prob.support_mu, o.size[0] / 2, o.size[1] / 2]
                    for o in prob.objects
                    if prob.support_mu is not None
                },
                "homotopy_alpha": {  # eq. (13)'s alpha per node
                    ob.name: W[WI[f"a_{ob.name}"]][0].tolist() for ob in prob.obstacles if ob.form == "homotopy"
                },
                "trolley_state": {  # per node: x (6), h (3), f_lat (1)
                    t.name: np.concatenate([W[WI[k.format(t.name)]] for k in ("x_{}", "h_{}", "f_{}")]).T.tolist()
                    for t in prob.trolleys
                },
            },
            solver=stats,
        )
