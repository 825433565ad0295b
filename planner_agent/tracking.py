"""Closed-loop execution of plans: a whole-body inverse-dynamics QP that tracks the plan in the physics env.

Open loop (``execution.execute``) the G1 falls within ~1.5 s of any plan: nothing corrects the floating base.
:class:`PlanTracker` closes the loop at every control step from the measured MuJoCo state (the env in
``control_mode="torque"`` at ``ctrl_dt = sim_dt``, 500 Hz, see :func:`tracking_env`). It solves, with DAQP,

    min_{qdd, w}   sum_i W_i |J_i qdd - a_i*|^2 + W_w |w - w_plan|^2 + W_reg |qdd|^2
    s.t.           M_base qdd + b_base = J_c,base^T w + J_h,base^T w_h        (floating-base rows of the dynamics)
                   J_c qdd + Jdot_c qd = -K_c J_c qd                          (stance soles do not accelerate)
                   friction pyramid, CoP and torsional limits of eq. (3) on each stance sole,
                   f_min <= f_z <= f_cap(time since touchdown)

over the joint accelerations ``qdd`` (35) and the stance-sole wrenches ``w`` (6 each, at the sole patch centres,
world frame), with task accelerations ``a_i* = a_i,plan + Kp e_i + Kd e_i_dot`` for the CoM, the pelvis orientation
(optionally the torso's too, ``TrackingGains.w_torso``: its planned attitude along the geodesic between the nodes,
the tilt the envs' fall predicate reads), the swing soles (position + orientation), the palms (position +
orientation) and the joint posture (the tasks' ``Jdot qd`` terms are left out: the plans move slowly; the contact
rows keep theirs). The joint torques follow from the actuated rows, ``tau = M_j qdd + b_j - J_c,j^T w - J_h,j^T
w_h``, clipped to the G1 limits. ``w_h`` are the plan's palm wrenches (the object's reaction, with the planned
grip's squeeze; applied at the palm sphere's surface facing the object while grasping, where the box really pushes),
plus an optional extra squeeze (``squeeze`` [N]). Stance and swing come from the plan's sole forces (in contact
where the planned normal force exceeds ``contact_force`` [N]).

Corrections from the measured state: a planned touchdown that has not been felt yet (``touchdown_force``)
keeps the sole a swing foot descending onto its footstep instead of assuming it fixed; a sole that has just
touched down takes up load over ``touchdown_ramp_s`` (a full share at impact made it bounce and slide 4 cm);
the CoM target is shifted by where the stance soles really landed. On the arms, the joints' dry friction
(MJCF ``frictionloss``) is compensated, and while the hands hold an object a joint impedance about the plan
(``arm_impedance``) rejects the contact moments that acceleration feedback cannot on a light hand. While the palms
grip a box, each palm's spin about the grasp line (the contact normal) holds its attitude on the box from the
grasp on (paper eq. (5b) about the normal; plans made without ``grip_spin``, which
``trolley_scenario.POINT_GRIP`` sets, leave that spin free and turn their palms with the lifting arms), corrected
by the box's measured tilt about that line (``grip_spin_gain``); the impedance's arm reference
turns with it (damped least squares on the palm Jacobian).

The held box (``TrackingGains.box_in_qp``, on by default, off in :data:`WALKING_GAINS`): once the box rests on
nothing but the robot (no contact with the table, the floor or the trolley), the QP also holds it. Its six
accelerations join ``qdd``, and each palm's contact force and torsion about the grasp line join ``w``. The box's
free-joint dynamics (MuJoCo's inertia and bias) and the palm contact points' zero relative acceleration are
equalities. The palm forces keep a friction pyramid about the grasp line, a floor on the normal force and a
torsion limit, and the arm torques stay within their motors' limits (rows dropped for a step where they make the QP
infeasible). The box's pose tracks the plan's, and the CoM task is the CoM of robot and box (``c_all``, the plan's
Table I quantity): the palm forces are internal to it. The plan's palm wrenches no longer enter; the QP shares the
box's load between the palms as its dynamics need (the plans hold it with opposed palm moments that a palm sphere
cannot apply), and the arm impedance is off (the contact is modelled). With ``w_grip_spin`` each palm also spins with
the box about the grasp line (a soft task on their relative angular acceleration about it): that is what MuJoCo's
torsional friction does while the torsion is within its limit, and without it the QP's torsion was a force its
model applied but the physics did not, so the box's attitude about the grasp line went uncorrected (the point-grip
carry with 0.5 s steps, ``benchmarks/execution.py --cases carry_brisk``: without it the box tips out of the palms
near the carry's end, with it the box is carried to the end; ``tests/test_planner_pickup.py`` twists a held box).
With ``grip_cone_coupled`` a palm's friction and torsion share one budget, ``|t . f| / grip_mu + |m| / grip_torsion
<= N``: MuJoCo's elliptic cone couples them, so a palm whose torsion is near its limit slides along the face under
a tangential load the pyramid alone allows (in diagnostic traces of the S2 place's bow the box's side slid down one
palm and off it; ``tests/test_planner_pickup.py`` loads a held box both ways, ``benchmarks/execution.py --cases
s2_place``).

The gripped box at rest (``TrackingGains.box_support_in_qp``, off by default): where the palms grip the box while it
rests on a support and the plan keeps it still (the pick-up's grasp, the S2 set-down on the trolley's deck), the box
stays in the QP as a handhold: its accelerations are zero (damped), the support's wrench on its bottom face joins the
variables in that face's patch cone, and the palm forces are the QP's within their grip, so the robot may lean on
the box (the S2 plans do, their own CoM behind the soles) only as far as the box's support and the palms' friction
hold. Without it the plan's palm wrenches are applied as fixed forces, which the physics need not deliver. Two
further rows bound what the QP may ask (``joint_torque_margin``: every motor within its limit, where the torques are
otherwise clipped after the QP; ``joint_limit_horizon``: each joint's acceleration such that it stops within its
range), dropped for a step where they make the QP infeasible (``PlanTracker.limit_rows_dropped`` counts them).

The trolley's handle: the box's grip logic above (the grasp line between the palms, the squeeze, the palms' spin on
the box, the arm impedance about the planned joints) is for palms whose planned positions are on the planned box
(within 5 cm of its faces). Palms the plan puts elsewhere with a force, on the handle, target their planned point
on the handle carried from the planned trolley's pose to the measured one (position, height and yaw), pressed
``grasp_depth`` along the plan's force on them, so that they stay on the bar where the trolley really is. With
``felt_hand_wrenches`` a palm's planned wrench enters the QP only while the palm touches something. In the S2
whole plan the prehensile handle grasp's wrenches (pulls and lifts the palm spheres cannot apply) still fell the
robot at the push's start; the push planned with the palms' point contacts (``primitives.push_from_scenario(...,
handle_contact="point")``) is tracked with both palms on the bar and the trolley on its path for its first 2.5 s,
and falls 3-4 s in (``tests/test_planner_push.py``, ``benchmarks/execution.py --cases trolley_push``).

The gripped trolley (``TrackingGains.trolley_in_qp``): once both palms grip the handle in an env whose fingerless
hands grip it (``gymnasium.make("G1Trolley-v0", handle_grip="prehensile")``, :mod:`envs.handle_grip`: each palm
welded to the chassis), robot and trolley are one closed chain, and palm tasks or fixed palm wrenches fight the weld
(in diagnostic runs its moments tore the grips). The QP then holds the trolley as it holds a box: the
trolley's planar accelerations, the rear axle's lateral force and each palm's wrench are variables, with the
planner's planar trolley dynamics (:class:`trolley.TrolleyModel`, the box on the deck counted in), eq. (7a), the
weld's kinematics (each palm moves with its point on the chassis and turns with its yaw) and the wheels kept on the
floor as rows, and a task on the trolley's planned path in its own frame (it cannot move sideways: the lateral error
turns its heading). Measured (``benchmarks/execution.py --cases trolley_grip``): the push planned to lean on the
handle no more than it needs (:data:`primitives.EXECUTABLE_PUSH`) is tracked with the default gains to its end.

Footsteps (``TrackingGains.step_adjust``, on in :data:`WALKING_GAINS`): the G1's soles are 6 cm wide, so the CoP
can correct a lateral DCM error of a centimetre or two at most, which a single support of 0.75 s multiplies by
e^(omega t) ~ 17. A swing sole therefore lands away from its planned footstep by a gain times the DCM error
``xi - xi_ref`` (``xi = c + c_dot / omega``, the CoM target re-anchored on the stance soles as above), in its
footstep's frame: forwards 1, sideways 2, within 15 cm forwards or back, 12 cm outwards and 2 cm inwards (a sole
crossing under the body meets the other leg). The offset is low-passed over 0.05 s, frozen over the swing's last
0.05 s and blended into the swing spline by a smoothstep, from where the sole lifted off to the adapted footstep;
a landed footstep moves the CoM target with it (the re-anchoring). The CoM target itself is a C2 spline through the
plan's node CoMs (``com_spline``): interpolated linearly, its velocity steps at every node, and so would the
footsteps. The stance soles' CoP may use 80 % of the patch (``cop_margin``; the four foot spheres sit at its
corners). Each of the three is needed for a 40 N push sideways (``benchmarks/execution.py --cases push_ablation``).

Status (measured, ``benchmarks/to_primitives.py``, ``benchmarks/execution.py`` and the tests): the step-up (onto
the S1 box, both feet on top, back down; 11 s) and the S2 pick-up (reach, grasp, lift 0.2 m, hold; the box carried
at least 16.5 cm up in physics) are executed without a fall with the default gains; the walk planned for execution
(``agent.AgentConfig``: 0.5 s steps, CoP within 30 % of the sole) with :data:`WALKING_GAINS` too, through pushes
of 40 N for 0.1 s to either side (20 N fell it with the planned footsteps). Walks planned with 0.6 s steps or the
CoP on the whole sole still fall.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
import qpsolvers
from scipy.interpolate import CubicSpline

from locoman.envs import constants as c
from locoman.envs.g1_model import load_g1_spec
from locoman.envs.rotations import rpy_to_quat
from locoman.planner_agent.model import CONTACT_FRAMES, SOLE_HALF_SIZE, G1Symbolic, rpy_matrix
from locoman.planner_agent.plan import Plan
from locoman.tasks.predicates import wrap_angle
from locoman.tasks.spec import TrolleyObject

NV_ROBOT = 6 + c.NUM_JOINTS
SOLES = ("left_sole", "right_sole")
HANDS = ("left_hand", "right_hand")
LEFT_ARM, RIGHT_ARM = slice(15, 22), slice(22, 29)  # the arms' joints in constants.JOINT_NAMES


@dataclass(frozen=True)
class TrackingGains:
    """Task gains (``kp`` [1/s^2], ``kd`` [1/s]) and weights of the tracking QP; see the module docstring."""

    com_kp: float = 200.0
    com_kd: float = 28.0
    base_kp: float = 200.0
    base_kd: float = 28.0
    swing_kp: float = 400.0
    swing_kd: float = 40.0
    hand_kp: float = 200.0
    hand_kd: float = 28.0
    posture_kp: float = 100.0
    posture_kd: float = 20.0
    contact_kd: float = 20.0
    w_com: float = 1000.0
    w_base: float = 50.0
    # The torso's attitude (0, the shipped gains: no task, the torso follows from the pelvis and waist tasks; 100 in
    # ``benchmarks/execution.py --cases s2_deck_torso``).
    w_torso: float = 0.0
    w_swing: float = 100.0
    w_hand: float = 30.0
    w_hand_rotation: float = 10.0
    w_posture: float = 0.3  # legs and arms
    w_posture_waist: float = 30.0  # the waist carries the torso: track it stiffly
    w_wrench: float = 1e-4
    w_reg: float = 1e-4
    # Sole friction pyramid in the sole frame, inscribed in the G1 feet's elliptic cone (0.6 in the MJCF):
    # 0.6 / sqrt(2) = 0.42 at its corners; 0.40 leaves a margin (step-up CoM error 2.9 cm, at 0.45: 3.5 cm).
    mu: float = 0.4
    f_min: float = 5.0  # [N]
    # CoP limits as this fraction of the patch (the physical foot is four spheres); may differ between phases.
    cop_margin: float = 0.6
    contact_force: float = 1.0  # planned normal force above which a sole is in stance [N]
    touchdown_force: float = 20.0  # measured normal force that confirms a planned touchdown [N]
    touchdown_speed: float = 0.1  # a late foot keeps descending at this speed until it touches [m/s]
    touchdown_ramp_s: float = 0.1  # a touched-down sole's normal force is capped, rising to the weight over this [s]
    friction_velocity: float = 0.01  # joint speed over which the dry-friction compensation saturates [rad/s]
    arm_impedance: float = 1.0  # joint PD on the arms at this fraction of the env's gains (constants.KP, KD)
    squeeze: float = 0.0  # extra internal grasp force per hand on top of the plan's grip [N]
    grasp_depth: float = 0.01  # hand targets this far into the object along the palm line [m]
    # Gripping a box: each palm's spin about the grasp line (the palm-to-palm axis, the contact normal) follows the
    # box's planned attitude from the palm's attitude on the box at the grasp (paper eq. (5b), w_palm = w_box, about
    # the normal), instead of the plan's palm spin, plus this fraction of the box's measured tilt error about that
    # line (a tilt the palms' torsional friction let slip is driven back). None: the plan's palm attitudes.
    grip_spin_gain: float | None = 1.0
    # The held box in the QP (see "The held box" in the module docstring): once the box rests on nothing but the
    # robot, its 6 accelerations and the palm contact forces join the QP's variables, with the box's dynamics and
    # the palms' rigid contact as equalities, a friction pyramid of ``grip_mu`` (inscribed in the palm rubber's
    # 1.2) with at least ``grip_f_min`` [N] normal force and torsion within ``grip_torsion`` [m] times it, and the
    # arm torques within ``arm_torque_margin`` of their limits. False: the plan's palm wrenches as fixed forces.
    box_in_qp: bool = True
    box_kp: float = 100.0
    box_kd: float = 20.0
    w_box: float = 100.0
    grip_mu: float = 0.8
    grip_f_min: float = 10.0  # [N]
    grip_torsion: float = 0.01  # [m]
    w_grip: float = 1e-3
    arm_torque_margin: float = 0.9
    # The gripped box resting on a support (the trolley's deck, the table) stays in the QP too: fixed where it rests
    # (its accelerations zero but for damping), the support's wrench on its bottom face a variable in that face's
    # patch cone (friction ``box_support_mu``, the CoP within ``cop_margin`` of the face), so the palms' forces are
    # the QP's (a handhold that holds within its grip and the box's friction and tipping) instead of the plan's as
    # fixed forces. False: the plan's palm wrenches once the box touches anything but the robot.
    box_support_in_qp: bool = False
    # The support's friction on the box in that cone: small, since the S2 trolley under it rolls almost freely (in
    # diagnostic traces of s2_handhold's plan, with 0.5 the palms letting go of the box set the trolley rolling at
    # about 0.12 m/s, with 0.02 at about 0.04 m/s).
    box_support_mu: float = 0.05
    # Every motor within this fraction of its limit as QP rows, at every step (None: the arms' rows only, while the
    # box is held; the other joints' torques are clipped after the QP, so the base rows assumed torques the physics
    # did not apply). Rows dropped for a step where they make the QP infeasible, as the arms'.
    joint_torque_margin: float | None = None
    # The joints within their MJCF ranges as QP rows: each joint's acceleration such that, held for this horizon
    # [s], it stops within its range (q + qd T + qdd T^2 / 2 in [lo, hi]); None: no rows (MuJoCo's limit then pushes
    # back with a force the QP does not know). Dropped with the torque rows where they make the QP infeasible.
    joint_limit_horizon: float | None = None
    # The plan's palm wrenches (outside the held box's rows) applied only while the palm touches something outside
    # the robot: a palm that reaches the trolley's handle late would otherwise feel the handle's planned push in the
    # QP and lean into it (the S2 push fell forward so). False: from the plan's contact time on.
    felt_hand_wrenches: bool = False
    # The held box: weight of each palm's spin acceleration about the grasp line equal to the box's (MuJoCo's
    # torsional friction holds the palm and the box together about n while the torsion is within its limit; the
    # torsion variable is its reaction). A soft task: a torsion at its limit lets them slip. None: the spin is free.
    w_grip_spin: float | None = None
    # The held box: the palms' friction and torsion share one budget, |t . f| / grip_mu + |m| / grip_torsion <= N (a
    # polytope inside MuJoCo's elliptic cone, which couples them), so the QP squeezes harder where both are high.
    # False: each apart, |t . f| <= grip_mu N and |m| <= grip_torsion N (together they leave the cone: a palm whose
    # torsion is at its limit slides along the face).
    grip_cone_coupled: bool = False
    # The gripped trolley in the QP ("The gripped trolley" in the module docstring): while both palms grip the handle
    # (``G1Trolley-v0(handle_grip="prehensile")``), the trolley's planar accelerations and the rear axle's lateral
    # ground force join the QP's variables, with the planner's planar trolley dynamics and eq. (7a) as equalities;
    # each palm's wrench (6, world) is a variable within ``handle_force_max`` [N] and ``handle_moment_max`` [N m] per
    # axis (inside the grip's strength, ``envs.handle_grip``), near the plan's (``w_handle``); the wheels stay down
    # with ``trolley_tip_margin`` of the weight's hold; the trolley's task (weight ``w_trolley``: above the CoM's,
    # since a few newtons across the handle, 0.12 m behind the rear axle, turn the trolley by radians per second
    # squared) follows its planned position along its heading and its heading turned towards the path by
    # ``trolley_steer`` [rad/m] of the lateral error, with ``trolley_kp`` / ``trolley_kd``. False: the plan's palm
    # wrenches as fixed forces and the palms' tasks, as on the palm spheres.
    trolley_in_qp: bool = True
    trolley_kp: float = 100.0
    trolley_kd: float = 20.0
    w_trolley: float = 1e4
    handle_force_max: float = 80.0  # [N]
    handle_moment_max: float = 3.0  # [N m]
    w_handle: float = 0.05
    trolley_tip_margin: float = 0.5
    trolley_steer: float = 1.0  # [rad/m]
    # Walking (WALKING_GAINS): horizontal CoM feedback by the DCM law p_des = p_ref + (1 + k/omega)(xi - xi_ref),
    # a = omega^2 (c - p_des), i.e. kp = omega (omega + k), kd = omega + k with omega = sqrt(g / CoM height above the
    # stance soles): about 26 s^-2 and 6.8 s^-1 at k = 3 (com_kp, com_kd, 200 and 28, saturate the CoP of a
    # dynamic walk at millimetre errors and roll the stance foot). None: com_kp, com_kd in x and y too.
    com_dcm_k: float | None = None
    swing_spline: bool = False  # swing soles on a clamped cubic spline through their nodes, landing on time (below)
    # The CoM target on a C2 cubic spline through the plan's node CoMs, its velocity the spline's slope. False: the
    # nodes interpolated linearly, each interval's slope its velocity: eq. (1)'s implicit Euler makes that the next
    # node's velocity, a step in the DCM target at every node.
    com_spline: bool = False
    # Footstep adaptation (needs ``swing_spline``; "Footsteps" in the module docstring): a swing sole lands
    # ``step_adjust`` = (forward, lateral) times the DCM error (in its footstep's frame) away from its planned
    # footstep, within ``step_adjust_max`` = (forward and back, outward, inward) [m]. None: the planned footsteps.
    step_adjust: tuple[float, float] | None = None
    step_adjust_max: tuple[float, float, float] = (0.15, 0.12, 0.02)
    step_adjust_tau: float = 0.05  # low-pass time constant of the footstep's offset [s]
    # Gains for some of the plan's phases: (name, gains) pairs, a name either a phase's (``"place/lower"``) or a
    # subtask's (``"place"``: all its phases), whose gains replace these over the intervals into that phase's nodes.
    # Their settings that the tracker fixes when it starts (the CoM spline, the footstep adaptation, the held box in the
    # QP, the soles' friction coefficient, the contact threshold: :data:`FIXED_AT_START`) must be these.
    phases: tuple[tuple[str, TrackingGains], ...] = ()


# The TrackingGains a PlanTracker reads once, when it starts: equal in every phase's gains (TrackingGains.phases).
FIXED_AT_START = ("com_spline", "step_adjust", "box_in_qp", "mu", "contact_force")


# Dynamic walks: the DCM gains and the spline swings. The quasi-static plans (the step-up, the pick-up) keep the
# stiff CoM gains and the node-interpolated swings: with either walking setting the step-up falls (measured with
# tests/test_planner_locomotion.py's step-up).
#
# The walks keep the plan's palm wrenches as fixed forces (``box_in_qp`` off): with the held box in the QP the tracked
# S2 carry falls 6.1 s into the carry (at 27.4 s; its wrists are at their limit in 0.7 % of the gripped steps), with
# the plan's wrenches it walks on and drops the box (at 38.1 s; wrists at their limit in 28 %);
# ``benchmarks/execution.py --cases carry carry_held``.
#
# The walks also adapt their footsteps to the DCM error (``step_adjust``, "Footsteps" in the module docstring), on the
# CoM spline and 80 % of the sole's CoP: the tracked walk then survives 40 N pushes for 0.1 s to either side, which
# fell it at 20 N with the planned footsteps (``benchmarks/execution.py --cases push push_no_stepping``).
WALKING_GAINS = TrackingGains(
    com_dcm_k=3.0, swing_spline=True, box_in_qp=False, com_spline=True, step_adjust=(1.0, 2.0), cop_margin=0.8
)
# Scenario S2's walks keep the planned footsteps for now (``agent.PlannerAgent``'s trolley task): with the footstep
# adaptation its carry drops the box at 28.7 s instead of 38.1 s, and the carry with the point grip falls in the same
# step as without (``benchmarks/execution.py --cases carry carry_stepping``). The figures of the evaluation grid were
# measured with these.
FIXED_FOOTSTEP_GAINS = dataclasses.replace(WALKING_GAINS, com_spline=False, step_adjust=None, cop_margin=0.6)


def gripped_push(gains: TrackingGains, phase: str = "push") -> TrackingGains:
    """``gains`` with the push (the plan's ``phase``, a subtask or phase name) tracked as the gripped push is
    (``benchmarks/execution.py --cases trolley_grip``): the stiff CoM law (no DCM gains) and the swing soles on
    their node interpolation: with the walking gains (``WALKING_GAINS``) the gripped push falls (that benchmark's
    ablation). The trolley in the QP (``trolley_in_qp``) is ``gains``'."""
    if gains.step_adjust is not None:
        raise ValueError("gripped_push: the footstep adaptation needs the swing splines in every phase")
    push = dataclasses.replace(gains, com_dcm_k=None, swing_spline=False, phases=())
    return dataclasses.replace(gains, phases=(*gains.phases, (phase, push)))


# S2 as it executes, the trolley task's default (``agent.AgentConfig.executable``'s plans; ``benchmarks/execution.py
# --cases s2_replan``): the planned footsteps (:data:`FIXED_FOOTSTEP_GAINS`), the held box in the QP with the palm
# spheres' torsional friction (``constants.HAND_FRICTION``) and the palms spinning with the box about the grasp line
# (``w_grip_spin``, as torsional friction does); in the place the gripped box's support on the deck in the QP, every
# motor within its limit and the joints stopping within their ranges 0.1 s ahead (clipped after the QP instead, the
# waist pitch collapsed to its range at 50 N m), the soles' CoP within 80 % of the patch instead of the carry's 60 %
# (the place plans hold their CoP at the heel edge of their own 60 % through the lowering: with the tracker's CoP
# there too, a centimetre of CoM error behind the plan had no CoP left to correct it, and the 5 kg -0.6 rad cell fell
# in the lowering, its waist saturated; traced per 20 ms), and the torso's attitude in the set-down and the release
# (in the lowering too, the torso leans beyond the fall tilt; without it, the waist bends back to its range as the
# robot stands up and the robot falls back).
S2_CARRY_GAINS = dataclasses.replace(
    FIXED_FOOTSTEP_GAINS, box_in_qp=True, grip_torsion=c.HAND_FRICTION[1], w_grip_spin=1000.0
)
_S2_PLACE = dataclasses.replace(
    S2_CARRY_GAINS, box_support_in_qp=True, joint_torque_margin=1.0, joint_limit_horizon=0.1, cop_margin=0.8
)
S2_PLACE_GAINS = dataclasses.replace(
    S2_CARRY_GAINS,
    phases=(
        ("place", _S2_PLACE),
        ("place/set_down", dataclasses.replace(_S2_PLACE, w_torso=100.0)),
        ("place/release", dataclasses.replace(_S2_PLACE, w_torso=100.0)),
    ),
)
S2_GAINS = gripped_push(S2_PLACE_GAINS)  # and the push gripped (``push_contact="executable"``)


class TrackingRollout(NamedTuple):
    t: np.ndarray  # (T,) [s]
    base_error: np.ndarray  # (T,) pelvis position error against the plan [m]
    com_error: np.ndarray  # (T,) CoM position error [m]
    fell: bool
    fall_time: float | None  # [s]
    object_positions: dict[str, np.ndarray]  # name -> (T, 3) body origins [m]
    qp_failures: int  # control steps where the QP had no solution (the previous torques were held)


def tracking_env(env_id: str, **kwargs):
    """A locoman env for :func:`track`: torque control at the physics rate (``agent.make_env(env_id, "tracked")``,
    unwrapped)."""
    from locoman.planner_agent.agent import make_env

    return make_env(env_id, "tracked", **kwargs).unwrapped


class _Reference:
    """The plan as functions of time: robot state, joint accelerations and per-node task targets."""

    def __init__(self, plan: Plan):
        self.plan = plan
        m = load_g1_spec().compile()
        d = mujoco.MjData(m)
        n = plan.n_nodes
        self.qpos = np.zeros((n, m.nq))
        self.qvel = np.zeros((n, m.nv))
        self.com = np.zeros((n, 3))
        self.frames = {f: np.zeros((n, 3)) for f in CONTACT_FRAMES}
        self.rot = {f: np.zeros((n, 3, 3)) for f in (*CONTACT_FRAMES, "pelvis", "torso")}
        torso = m.body(c.TORSO_BODY).id
        self._m, self._d = m, d
        self._frame_ids = {f: (m.body(spec.body).id, np.asarray(spec.offset)) for f, spec in CONTACT_FRAMES.items()}
        for i in range(n):
            self.qpos[i], self.qvel[i] = G1Symbolic.to_mujoco(plan.q[i], plan.v[i])
            d.qpos[:], d.qvel[:] = self.qpos[i], self.qvel[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            self.com[i] = d.subtree_com[1]
            for f, (p, R) in self._poses(CONTACT_FRAMES).items():
                self.frames[f][i], self.rot[f][i] = p, R
            self.rot["pelvis"][i] = d.xmat[1].reshape(3, 3)
            self.rot["torso"][i] = d.xmat[torso].reshape(3, 3)
        self.mass = float(m.body_subtreemass[1])

    def _poses(self, frames) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """(position [m], rotation (3, 3)) of ``frames`` in the reference model's current kinematics."""
        d, out = self._d, {}
        for f in frames:
            b, offset = self._frame_ids[f]
            R = d.xmat[b].reshape(3, 3).copy()
            out[f] = (d.xpos[b] + R @ offset, R)
        return out

    def frames_at(self, t: float, frames=tuple(CONTACT_FRAMES), eps: float = 1e-3) -> dict[str, tuple]:
        """Targets of the contact ``frames`` at ``t``: (position [m], velocity [m/s], rotation (3, 3), angular
        velocity [rad/s], world frame) by forward kinematics of the linearly interpolated configuration, the path
        the joint-space plan (and its half-node keep-out checks) follows. Interpolating the frames' node positions
        instead would cut corners the plan goes around."""

        def poses(t: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
            self._d.qpos[:] = G1Symbolic.to_mujoco(self.lerp(self.plan.q, t))[0]
            mujoco.mj_kinematics(self._m, self._d)
            return self._poses(frames)

        t = min(t, self.plan.t[-1] - eps)
        now, later = poses(t), poses(t + eps)
        return {
            f: (now[f][0], (later[f][0] - now[f][0]) / eps, now[f][1], _rotation_error(later[f][1], now[f][1]) / eps)
            for f in now
        }

    def node(self, t: float) -> tuple[int, float]:
        """(interval k, fraction in [0, 1]) with t in [t_k, t_{k+1}]."""
        ts = self.plan.t
        k = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2))
        return k, float(np.clip((t - ts[k]) / max(ts[k + 1] - ts[k], 1e-9), 0.0, 1.0))

    def lerp(self, a: np.ndarray, t: float) -> np.ndarray:
        k, s = self.node(t)
        return (1 - s) * a[k] + s * a[k + 1]

    def torso_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The torso's planned rotation (3, 3) at ``t``, along the geodesic between its node attitudes, and its
        angular velocity [rad/s] over that interval (world frame)."""
        k, s = self.node(t)
        R0, R1 = self.rot["torso"][k], self.rot["torso"][k + 1]
        turn = _rotation_error(R1, R0)
        quat, R = np.zeros(4), np.zeros(9)
        mujoco.mju_axisAngle2Quat(quat, turn / max(np.linalg.norm(turn), 1e-12), s * np.linalg.norm(turn))
        mujoco.mju_quat2Mat(R, quat)
        return R.reshape(3, 3) @ R0, turn / max(self.plan.t[k + 1] - self.plan.t[k], 1e-9)

    def rate(self, a: np.ndarray, t: float) -> np.ndarray:
        k, _ = self.node(t)
        return (a[k + 1] - a[k]) / max(self.plan.t[k + 1] - self.plan.t[k], 1e-9)


def _rotation_error(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking R to R_ref [rad]."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (R_ref @ R.T).ravel())
    err = np.zeros(3)
    mujoco.mju_quat2Vel(err, quat, 1.0)
    return err


def _patch_cone(mu: float, X: float, Y: float) -> np.ndarray:
    """Eq. (3) on a rectangular contact patch of half sizes ``X``, ``Y`` [m] as rows ``C w <= 0`` on its wrench
    ``w = (f, m)`` in the patch frame (z its normal, the moment about the patch centre): f_z >= 0 (the first row,
    whose bound the caller sets for a floor), the friction pyramid ``mu``, the CoP within the patch, torsion."""
    return np.array(
        [
            [0, 0, -1, 0, 0, 0],
            [1, 0, -mu, 0, 0, 0],
            [-1, 0, -mu, 0, 0, 0],
            [0, 1, -mu, 0, 0, 0],
            [0, -1, -mu, 0, 0, 0],
            [0, 0, -X, 0, 1, 0],
            [0, 0, -X, 0, -1, 0],
            [0, 0, -Y, 1, 0, 0],
            [0, 0, -Y, -1, 0, 0],
            [0, 0, -mu * max(X, Y), 0, 0, 1],
            [0, 0, -mu * max(X, Y), 0, 0, -1],
        ],
        float,
    )


class PlanTracker:
    """Torques for the env's current state that track ``plan`` at time ``t`` (see the module docstring)."""

    def __init__(self, env, plan: Plan, gains: TrackingGains | None = None):
        self.env, self.plan, self.g = env, plan, gains or TrackingGains()
        self._interval_gains = self._phase_gains(plan, self.g)
        self.ref = _Reference(plan)
        splines = any(g.swing_spline for g in self._interval_gains)
        self._swings = {f: self._swing_splines(f) for f in SOLES} if splines else {f: [] for f in SOLES}
        if self.g.step_adjust is not None and not all(g.swing_spline for g in self._interval_gains):
            raise ValueError("step_adjust moves the swing splines' footsteps: it needs swing_spline in every phase")
        self._swing_index = dict.fromkeys(SOLES, -1)  # footstep adaptation: the swing under way, per sole
        self._liftoff_offset = {f: np.zeros(3) for f in SOLES}  # where it lifted off, against the plan [m]
        self._step_offset = {f: np.zeros(3) for f in SOLES}  # its footstep's offset [m]
        self._com_spline = CubicSpline(plan.t, self.ref.com) if self.g.com_spline else None
        m = env.model
        self.body = {f: m.body(spec.body).id for f, spec in CONTACT_FRAMES.items()}
        self.offset = {f: np.asarray(spec.offset) for f, spec in CONTACT_FRAMES.items()}
        self.torque_limit = env.torque_limit
        self._frictionloss = m.dof_frictionloss[6:NV_ROBOT].copy()
        self._joint_range = np.array([m.jnt_range[m.joint(j).id] for j in c.JOINT_NAMES])  # (29, 2) [rad]
        self._palm_geom = {h: m.geom(g).id for h, g in zip(HANDS, c.HAND_GEOMS, strict=True)}
        self._cones: dict[float, np.ndarray] = {}  # cop_margin -> self._cone(cop_margin)
        self.nv = m.nv
        self._M = np.zeros((m.nv, m.nv))
        self._jp, self._jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        self._tau = np.zeros(c.NUM_JOINTS)
        self.failures = 0
        self.box_support: np.ndarray | None = None
        self.handle_wrenches: dict[str, np.ndarray] = {}  # the QP's trolley wrench on each gripping palm (world)
        self.limit_rows_dropped = 0  # steps solved without the torque and joint-range rows (they were infeasible)
        self._touched = {f: bool(plan.forces[f][min(1, plan.n_nodes - 1)][2] > self.g.contact_force) for f in SOLES}
        self._touchdown_t = dict.fromkeys(SOLES, -np.inf)
        self._carrying = any(np.abs(plan.forces.get(h, np.zeros((1, 3)))).max() > 1e-3 for h in HANDS)
        box = env.scenario.manipulated_box
        self._box = (m.body(box).id, plan.objects[box]) if box in plan.objects else None
        self._torso = m.body(c.TORSO_BODY).id
        self._palm_on_box: dict[str, np.ndarray] | None = None  # R_box^T R_palm at the grasp, per hand
        if self._box is not None:
            jnt = m.body_jntadr[self._box[0]]
            if jnt < 0 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
                raise ValueError(f"the manipulated box {box!r} must be a free body to be held in the tracking QP")
            self._box_dofs = np.arange(m.jnt_dofadr[jnt], m.jnt_dofadr[jnt] + 6)
        self._robot_root = m.body_rootid[1]
        trolleys = [o for o in env.scenario.objects if isinstance(o, TrolleyObject) and o.name in plan.objects]
        self._trolley = (m.body(trolleys[0].name).id, plan.objects[trolleys[0].name]) if trolleys else None
        self._trolley_model = None  # (the gripped trolley's planar model, whether the box on the deck is in it)

    def _cone(self, cop_margin: float) -> np.ndarray:
        """Eq. (3) on a stance sole as rows C w_local <= h: f_z >= f_min, friction pyramid, CoP within ``cop_margin``
        of the patch, torsional friction, and the touchdown cap on f_z (its bound is set per step)."""
        if cop_margin not in self._cones:
            cone = _patch_cone(self.g.mu, *(cop_margin * SOLE_HALF_SIZE))
            self._cones[cop_margin] = np.vstack([cone, [0, 0, 1, 0, 0, 0]])
        return self._cones[cop_margin]

    @staticmethod
    def _phase_gains(plan: Plan, gains: TrackingGains) -> list[TrackingGains]:
        """The gains of each of the plan's intervals (``TrackingGains.phases``)."""
        names = {name for name, *_ in plan.phases} | {name.split("/")[0] for name, *_ in plan.phases}
        out = [gains] * max(plan.n_nodes - 1, 1)
        for name, g in gains.phases:
            if name not in names:
                raise ValueError(
                    f"TrackingGains.phases: {name!r} is not a phase or subtask of the plan: {sorted(names)}"
                )
            if g.phases:
                raise ValueError(f"TrackingGains.phases: the gains of {name!r} have phases of their own")
            changed = [f for f in FIXED_AT_START if getattr(g, f) != getattr(gains, f)]
            if changed:
                raise ValueError(
                    f"TrackingGains.phases: {name!r} changes {changed}, which the tracker fixes at its start"
                )
            for phase, a, b in plan.phases:
                if name in (phase, phase.split("/")[0]):
                    out[a:b] = [g] * (b - a)
        return out

    def _swing_splines(self, f: str) -> list[tuple[float, float, object]]:
        """(t_start, t_end, spline) of each swing of sole ``f``: a clamped cubic spline (zero velocity at lift-off
        and touchdown) through the swing's node positions, its last node moved onto the footstep (position and
        attitude in the reference), so that the sole lands when the plan starts loading it. (The plan still has it
        3-5 cm up there, landing a whole double-support interval late and, along the interpolated nodes, at
        0.3 m/s: the other foot then slid.)"""
        ref, t = self.ref, self.plan.t
        unloaded = self.plan.forces[f][:, 2] <= self.g.contact_force
        out, k, n = [], 1, self.plan.n_nodes
        while k < n:
            if not unloaded[k]:
                k += 1
                continue
            first = k
            while k + 1 < n and unloaded[k + 1]:
                k += 1
            if k + 1 < n:  # node k is the last swing node, k + 1 the touchdown: land at t_k
                ref.frames[f][k], ref.rot[f][k] = ref.frames[f][k + 1], ref.rot[f][k + 1]
            nodes = np.arange(first - 1, k + 1)
            spline = CubicSpline(t[nodes], ref.frames[f][nodes], bc_type="clamped")
            out.append((float(t[first - 1]), float(t[k]), spline, k))
            k += 1
        return out

    def _footstep(self, f: str, swing: int, t: float, dcm_error: np.ndarray, p: np.ndarray):
        """The offset (position [m], velocity [m/s], acceleration [m/s^2], world) of swing sole ``f``'s target from
        its spline at ``t`` in its ``swing``-th swing: from where the sole lifted off (against the plan) to its
        adapted footstep, blended by a smoothstep over the swing. The footstep moves by ``step_adjust`` times the
        DCM error ``xi - xi_ref`` [m] (x, y) in the footstep's frame, clipped to ``step_adjust_max``, low-passed
        (``step_adjust_tau``) and frozen over the swing's last 0.05 s."""
        g = self.g
        t0, t1, spline, land = self._swings[f][swing]
        if self._swing_index[f] != swing:  # lift-off: start from where the sole is
            self._swing_index[f] = swing
            self._liftoff_offset[f] = np.append(p[:2] - spline(t0)[:2], 0.0)
            self._step_offset[f] = np.zeros(3)
        if t1 - t > 0.05:
            R = self.ref.rot[f][land]
            yaw = np.arctan2(R[1, 0], R[0, 0])
            Rz = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
            step = np.asarray(g.step_adjust) * (Rz.T @ dcm_error)
            fwd, out, inward = g.step_adjust_max
            side = 1.0 if f == "left_sole" else -1.0  # the footstep frame's +y points out of the left sole
            step = np.array([np.clip(step[0], -fwd, fwd), np.clip(step[1], *sorted((-side * inward, side * out)))])
            alpha = min(self.env.config.ctrl_dt / g.step_adjust_tau, 1.0)
            self._step_offset[f] += alpha * (np.append(Rz @ step, 0.0) - self._step_offset[f])
        T = max(t1 - t0, 1e-6)
        x = np.clip((t - t0) / T, 0.0, 1.0)
        s, ds, dds = 3 * x**2 - 2 * x**3, (6 * x - 6 * x**2) / T, (6 - 12 * x) / T**2
        d0, d1 = self._liftoff_offset[f], self._step_offset[f]
        return (1 - s) * d0 + s * d1, ds * (d1 - d0), dds * (d1 - d0)

    def _jac(self, frame_or_body, point=None, dot=False) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.env.model, self.env.data
        if isinstance(frame_or_body, str):
            b, point = self.body[frame_or_body], self._frame_position(frame_or_body)
        else:
            b = frame_or_body
        (mujoco.mj_jacDot if dot else mujoco.mj_jac)(m, d, self._jp, self._jr, point, b)
        return self._jp[:, :NV_ROBOT].copy(), self._jr[:, :NV_ROBOT].copy()

    def _frame_position(self, f: str) -> np.ndarray:
        """World position of the contact frame ``f`` (sole or palm centre) in the measured state [m]."""
        d, b = self.env.data, self.body[f]
        return d.xpos[b] + d.xmat[b].reshape(3, 3) @ self.offset[f]

    def _sole_normal_forces(self) -> dict[str, float]:
        """Measured contact normal force on each sole's foot body [N]."""
        m, d = self.env.model, self.env.data
        out = dict.fromkeys(SOLES, 0.0)
        bodies = {self.body[f]: f for f in SOLES}
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            for geom in (con.geom1, con.geom2):
                f = bodies.get(int(m.geom_bodyid[geom]))
                if f is not None:
                    mujoco.mj_contactForce(m, d, i, f6)
                    out[f] += f6[0]
        return out

    def _stance(self, kn: int, t: float) -> tuple[list[str], list[str]]:
        """(stance soles, late soles): a sole is in stance where the plan loads it and it has touched down
        since its last swing; a planned touchdown not yet felt (``touchdown_force``) makes the sole *late*: it
        is tracked as a swing foot descending onto its footstep instead of being assumed fixed. Records the
        touchdown times (``t`` [s])."""
        planned = [f for f in SOLES if self.plan.forces[f][kn][2] > self.g.contact_force]
        felt = self._sole_normal_forces()
        for f in SOLES:
            if f not in planned:
                self._touched[f] = False
            elif felt[f] > self.g.touchdown_force and not self._touched[f]:
                self._touched[f], self._touchdown_t[f] = True, t
        stance = [f for f in planned if self._touched[f]]
        if not stance:  # never leave the QP without support: trust the plan
            return planned, []
        return stance, [f for f in planned if f not in stance]

    def _grip_spin(self, t: float, grasping: bool, palms: dict) -> dict[str, tuple[np.ndarray, float, float]]:
        """Per gripping hand, (grasp line n (unit, world), rotation error about n [rad], angular velocity target
        about n [rad/s]) that keep the palm on the box as at the grasp: the target attitude is the box's planned
        attitude times the palm's attitude on the box when the grasp began (eq. (5b): no spin relative to the
        box), turned further by ``grip_spin_gain`` times the box's measured tilt error about n. Empty outside a
        box grip or with ``grip_spin_gain`` None."""
        if not grasping or self._box is None or self.g.grip_spin_gain is None:
            self._palm_on_box = None
            return {}
        d, (bid, planned) = self.env.data, self._box
        R_box = d.xmat[bid].reshape(3, 3)
        R_palm = {h: d.xmat[self.body[h]].reshape(3, 3) for h in HANDS}
        if self._palm_on_box is None:
            self._palm_on_box = {h: R_box.T @ R_palm[h] for h in HANDS}
        R_box_ref = rpy_matrix(self.ref.lerp(planned[:, 3:6], t))
        w_box_ref = np.array([0.0, 0.0, self.ref.rate(planned[:, 5], t)])  # the plan's boxes turn about z only
        n = palms["right_hand"] - palms["left_hand"]
        n /= max(np.linalg.norm(n), 1e-9)
        tilt = n @ _rotation_error(R_box_ref, R_box)
        return {
            h: (
                n,
                n @ _rotation_error(R_box_ref @ self._palm_on_box[h], R_palm[h]) + self.g.grip_spin_gain * tilt,
                n @ w_box_ref,
            )
            for h in HANDS
        }

    def _box_contact(self) -> str:
        """The box's contacts: "" (no box, or ``box_in_qp`` off), "held" (it rests on nothing but the robot: no
        contact with the world, the table, the trolley) or "supported" (it touches something else too)."""
        if self._box is None or not self.g.box_in_qp:
            return ""
        m, d, bid = self.env.model, self.env.data, self._box[0]
        for con in d.contact[: d.ncon]:
            b1, b2 = m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]
            if bid in (b1, b2) and m.body_rootid[b2 if b1 == bid else b1] != self._robot_root:
                return "supported"
        return "held"

    def _grips_box(self, k: int) -> bool:
        """Whether both palms' planned positions at node ``k`` are within 5 cm of the planned box (its geom)."""
        if self._box is None:
            return False
        m, (bid, planned) = self.env.model, self._box
        geom = m.body_geomadr[bid]
        R = rpy_matrix(planned[k, 3:6])
        centre = planned[k, :3] + R @ m.geom_pos[geom]
        for h in HANDS:
            local = R.T @ (self.ref.frames[h][k] - centre)
            if np.linalg.norm(np.maximum(np.abs(local) - m.geom_size[geom], 0.0)) > 0.05:
                return False
        return True

    def _on_handle(self, t: float, target: np.ndarray, v_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A palm target on the trolley's handle (world position, velocity at ``t``) moved from the planned trolley's
        pose to the measured one (position, height and yaw), so that a palm that pushes the trolley stays on the bar
        where the trolley really is, ahead of or behind the plan."""
        bid, planned = self._trolley
        d = self.env.data
        p_ref, yaw_ref = self.ref.lerp(planned[:, :3], t), float(self.ref.lerp(planned[:, 5], t))
        R = d.xmat[bid].reshape(3, 3)
        turn = np.arctan2(R[1, 0], R[0, 0]) - yaw_ref
        c_, s_ = np.cos(turn), np.sin(turn)
        Rz = np.array([[c_, -s_, 0.0], [s_, c_, 0.0], [0.0, 0.0, 1.0]])
        # (its height too: the tyres sink a few millimetres into the floor, the planar model's chassis does not)
        return Rz @ (target - p_ref) + d.xpos[bid], Rz @ v_ref

    def _gripped(self, hand: str) -> bool:
        """Whether ``hand``'s palm grips the trolley's handle (``G1Trolley-v0(handle_grip="prehensile")``)."""
        return bool(getattr(self.env, "handle_held", (False, False))[HANDS.index(hand)])

    def _palm_touching(self, hand: str) -> bool:
        """Whether ``hand``'s palm geom touches anything outside the robot."""
        m, d, geom = self.env.model, self.env.data, self._palm_geom[hand]
        for con in d.contact[: d.ncon]:
            if geom in (con.geom1, con.geom2):
                other = con.geom2 if con.geom1 == geom else con.geom1
                if m.body_rootid[m.geom_bodyid[other]] != self._robot_root:
                    return True
        return False

    def _box_planned_still(self, t: float) -> bool:
        """Whether the plan keeps the box still over the interval at ``t`` (under 1 mm/s and 0.01 rad/s)."""
        planned = self._box[1]
        v, w = self.ref.rate(planned[:, :3], t), self.ref.rate(planned[:, 3:6], t)
        return bool(np.linalg.norm(v) < 1e-3 and np.linalg.norm(w) < 1e-2)

    def _held_box_rows(self, t, palms, normals, cols, nx, H, r, eq_A, eq_b, ineq_G, ineq_h, gen, support=None) -> None:
        """The held box's rows of the QP (appended in place): its task, its dynamics and the palms' contacts.

        Per hand ``h`` the variables ``cols[h]`` are the box's force on the palm ``f_h`` (world, at the palm
        sphere's surface point facing the box [N]) and its torsion ``m_h`` about the grasp line ``n_h`` (the unit
        vector from palm ``h`` towards the other palm) [N m]; the box's six accelerations are the columns after the
        robot's. Rows:

            M_b qdd_b + b_b = - sum_h (J_b,h^T f_h + J_b,r^T n_h m_h)      (the box's dynamics, its free joint)
            J_h qdd + Jdot_h qd - J_b,h qdd_b - Jdot_b,h qd_b = -K_c v_rel  (the palm point stays on the box)
            N_h = -n_h . f_h >= grip_f_min, |t_i . f_h| <= grip_mu N_h, |m_h| <= grip_torsion N_h

        and the box's pose task: its planned acceleration plus ``box_kp``/``box_kd`` feedback on its planned pose.
        ``gen`` gets each hand block's generalized force on the robot (for the base rows and the torques).

        Resting on a support (``support``: the columns of its wrench ``w_s`` on the box, world frame, about the
        centre of the box's bottom face), the box stays where it is instead of the pose task, ``qdd_b = -K_c qd_b``,
        its dynamics gain ``+ J_s^T w_s``, and ``w_s`` keeps eq. (3) on the bottom face (the box's frame): friction
        ``box_support_mu``, the CoP within ``cop_margin`` of the face, f_z >= 0."""
        g, m, d = self.g, self.env.model, self.env.data
        bid, planned = self._box
        dofs, nr = self._box_dofs, NV_ROBOT
        box = slice(nr, nr + 6)
        qd_b = d.qvel[dofs]
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        H[box, box] += g.w_reg * np.eye(6)
        if support is None:  # the box's task at its body origin
            mujoco.mj_jac(m, d, jp, jr, d.xpos[bid], bid)
            Jb = np.vstack([jp[:, dofs], jr[:, dofs]])
            p_ref, v_ref = self.ref.lerp(planned[:, :3], t), self.ref.rate(planned[:, :3], t)
            R_ref = rpy_matrix(self.ref.lerp(planned[:, 3:6], t))
            w_ref = np.array([0.0, 0.0, self.ref.rate(planned[:, 5], t)])
            vel = Jb @ qd_b
            a_box = np.concatenate(
                [
                    g.box_kp * (p_ref - d.xpos[bid]) + g.box_kd * (v_ref - vel[:3]),
                    g.box_kp * _rotation_error(R_ref, d.xmat[bid].reshape(3, 3)) + g.box_kd * (w_ref - vel[3:]),
                ]
            )
            H[box, box] += g.w_box * Jb.T @ Jb
            r[box] -= g.w_box * Jb.T @ a_box
        # Its dynamics (MuJoCo's inertia and bias of its free joint; self._M is this step's full inertia).
        dyn = np.zeros((6, nx))
        dyn[:, box] = self._M[np.ix_(dofs, dofs)]
        b_box = d.qfrc_bias[dofs] - d.qfrc_passive[dofs]
        qd = d.qvel[:nr]
        for h, sl in cols.items():
            n = normals[h]
            point = palms[h] + c.HAND_SPHERE_RADIUS * n  # where the box presses on the palm sphere
            Jp, Jr = self._jac(self.body[h], point)
            Jdp, Jdr = self._jac(self.body[h], point, dot=True)
            mujoco.mj_jac(m, d, jp, jr, point, bid)
            Jbp, Jbr = jp[:, dofs].copy(), jr[:, dofs].copy()
            mujoco.mj_jacDot(m, d, jp, jr, point, bid)
            Jdbp, Jdbr = jp[:, dofs].copy(), jr[:, dofs].copy()
            if g.w_grip_spin is not None:  # static torsional friction: the palm spins with the box about n
                row = np.zeros((1, nx))
                row[0, :nr], row[0, box] = n @ Jr, -(n @ Jbr)
                spin_rate = n @ (Jr @ qd - Jbr @ qd_b)
                a_spin = -(n @ (Jdr @ qd - Jdbr @ qd_b)) - g.contact_kd * spin_rate
                H += g.w_grip_spin * row.T @ row
                r -= g.w_grip_spin * row[0] * a_spin
            dyn[:, sl.start : sl.start + 3], dyn[:, sl.start + 3] = Jbp.T, Jbr.T @ n
            row = np.zeros((3, nx))
            row[:, :nr], row[:, box] = Jp, -Jbp
            eq_A.append(row)
            eq_b.append(-(Jdp @ qd - Jdbp @ qd_b) - g.contact_kd * (Jp @ qd - Jbp @ qd_b))
            gen[sl.start] = (sl, np.hstack([Jp.T, (Jr.T @ n)[:, None]]))
            # Friction pyramid about n, the normal force's floor and the torsion.
            t1 = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(n, t1)
            if g.grip_cone_coupled:  # |t . f| / grip_mu + |m| / grip_torsion <= N, inside MuJoCo's elliptic cone
                rows = [(tv, s) for tv in (t1, -t1, t2, -t2) for s in (1.0, -1.0)]
            else:  # |t . f| <= grip_mu N and |m| <= grip_torsion N apart
                rows = [(tv, 0.0) for tv in (t1, -t1, t2, -t2)] + [(np.zeros(3), 1.0), (np.zeros(3), -1.0)]
            Gi = np.zeros((1 + len(rows), nx))
            Gi[0, sl.start : sl.start + 3] = n  # n . f <= -f_min
            for i, (tv, s) in enumerate(rows, start=1):  # (t . f) / grip_mu + s m / grip_torsion <= N = -n . f
                Gi[i, sl.start : sl.start + 3] = tv / g.grip_mu + n
                Gi[i, sl.start + 3] = s / g.grip_torsion
            hi = np.zeros(len(Gi))
            hi[0] = -g.grip_f_min
            ineq_G.append(Gi)
            ineq_h.append(hi)
            H[sl, sl] += g.w_grip * np.eye(4)
        if support is not None:
            R = d.xmat[bid].reshape(3, 3)
            geom = m.body_geomadr[bid]
            half = m.geom_size[geom]  # the box geom's half sizes [m]
            bottom = d.geom_xpos[geom] - half[2] * R[:, 2]
            mujoco.mj_jac(m, d, jp, jr, bottom, bid)
            dyn[:, support] = -np.vstack([jp[:, dofs], jr[:, dofs]]).T
            still = np.zeros((6, nx))
            still[:, box] = np.eye(6)
            eq_A.append(still)
            eq_b.append(-g.contact_kd * qd_b)
            T = np.zeros((6, 6))  # world wrench -> box-frame wrench
            T[:3, :3], T[3:, 3:] = R.T, R.T
            Gi = np.zeros((11, nx))
            Gi[:, support] = _patch_cone(g.box_support_mu, *(g.cop_margin * half[:2])) @ T
            ineq_G.append(Gi)
            ineq_h.append(np.zeros(11))
            H[support, support] += g.w_grip * np.eye(6)
        eq_A.append(dyn)
        eq_b.append(-b_box)

    def _gripped_trolley_rows(self, t, kn, tc, cols, nx, H, r, eq_A, eq_b, ineq_G, ineq_h, gen) -> None:
        """The gripped trolley's rows of the QP (appended in place; ``TrackingGains.trolley_in_qp``).

        Variables: ``tc`` = (a_x, a_y, alpha, f_lat): the trolley body origin's planar acceleration (world [m/s^2])
        and yaw acceleration [rad/s^2], the rear axle's lateral ground force along ``e_y`` [N]; ``cols[h]`` = the
        trolley's wrench on palm ``h`` (force, moment; world [N], [N m], about the palm centre, where the grip welds
        it, ``envs.handle_grip``). With ``p`` the origin,
        ``w`` the yaw rate, ``c``, ``r_a``, ``r_h`` the CoM, the rear axle and palm ``h`` as world offsets from the
        origin, ``perp(x) = (-x_y, x_x)`` and ``a(x) = a + alpha perp(x) - w^2 x`` the planar acceleration of the
        point at ``x``, the rows are the planar model of :mod:`trolley` (wheel spin mass ``m_s`` along ``e_x``, spin
        drag ``D u``):

            m a(c) + m_s e_x e_x . a(r_a) = - sum_h f_h,xy + f_lat e_y - D u e_x               (Newton)
            I_c alpha = sum_h ((r_h - c) x (-f_h,xy) - m_h,z) + (r_a - c) x f_lat e_y         (Euler, about the CoM)
            e_y . a(r_a) - w e_x . v(r_a) = -K_c e_y . v(r_a)                                 (eq. (7a), differentiated)
            J_h qdd + Jdot_h qd = (a(r_h), 0),  J_r,h qdd + Jdot_r,h qd = (0, 0, alpha)      (the weld, damped by K_c)

        the wheels kept on the floor, and the trolley's task (below)."""
        from locoman.planner_agent.trolley import state_from_data

        g, m, d = self.g, self.env.model, self.env.data
        bid, planned = self._trolley
        tm = self._trolley_model_now()
        x = state_from_data(tm, m, d)
        yaw, v, w = x[2], x[3:5], x[5]
        Rz = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        ex, ey = Rz[:, 0], Rz[:, 1]
        perp = lambda a: np.array([-a[1], a[0]])  # noqa: E731
        cross = lambda a, b: a[0] * b[1] - a[1] * b[0]  # noqa: E731
        com, axle = Rz @ np.asarray(tm.com), Rz @ np.asarray(tm.rear_axle)
        m_s, drag = sum(tm.wheel_spin_mass), sum(tm.wheel_damping)
        u = ex @ v
        ax, ay, al, fl = range(tc.start, tc.stop)
        qd = d.qvel[:NV_ROBOT]
        # Newton (2 rows) and Euler (1 row).
        dyn = np.zeros((3, nx))
        dyn[:2, [ax, ay]] = tm.mass * np.eye(2) + m_s * np.outer(ex, ex)
        dyn[:2, al] = tm.mass * perp(com) + m_s * ex * (ex @ perp(axle))
        dyn[:2, fl] = -ey
        rhs = np.zeros(3)
        rhs[:2] = tm.mass * w**2 * com + m_s * ex * (ex @ (w**2 * axle)) - drag * u * ex
        dyn[2, al] = tm.yaw_inertia
        dyn[2, fl] = -cross(axle - com, ey)
        for h, sl in cols.items():
            p = self._frame_position(h)
            rh = p[:2] - d.xpos[bid][:2]
            dyn[:2, sl.start : sl.start + 2] = np.eye(2)
            dyn[2, sl.start : sl.start + 2] = [-(rh - com)[1], (rh - com)[0]]  # (r_h - c) x f_xy
            dyn[2, sl.start + 5] = 1.0
            # The weld: the palm moves with the trolley's point under it and turns with its yaw.
            Jp, Jr = self._jac(h)
            Jdp, Jdr = self._jac(h, dot=True)
            J6, Jd6 = np.vstack([Jp, Jr]), np.vstack([Jdp, Jdr])
            row = np.zeros((6, nx))
            row[:, :NV_ROBOT] = J6
            row[:2, [ax, ay]] = -np.eye(2)
            row[:2, al] = -perp(rh)
            row[5, al] = -1.0
            v_pt = np.r_[v + w * perp(rh), 0.0, 0.0, 0.0, w]
            eq_A.append(row)
            eq_b.append(np.r_[-(w**2) * rh, 0.0, 0.0, 0.0, 0.0] - Jd6 @ qd - g.contact_kd * (J6 @ qd - v_pt))
            gen[sl.start] = (sl, J6.T)
            lim = np.r_[np.full(3, g.handle_force_max), np.full(3, g.handle_moment_max)]
            Gi = np.zeros((12, nx))
            Gi[:6, sl], Gi[6:, sl] = np.eye(6), -np.eye(6)
            ineq_G.append(Gi)
            ineq_h.append(np.r_[lim, lim])
            H[sl, sl] += g.w_handle * np.eye(6)
            r[sl] -= g.w_handle * np.concatenate([self.plan.forces[h][kn], self.plan.moments[h][kn]])
        eq_A.append(dyn)
        eq_b.append(rhs)
        # The wheels stay on the floor: about each edge of their support rectangle on the floor (the rear and the
        # front wheels' lines along e_y, the left and the right ones along e_x), the palms' moment on the trolley
        # keeps at least ``trolley_tip_margin`` of what its weight holds it down with: with ``u`` along the edge,
        # signed so that the weight's moment M_W . u > 0, M . u >= -(1 - margin) M_W . u, where per palm
        # M . u = -f . (u x arm) - u . m (the palm's load -f, -m at the palm, arm from a point of the edge; the
        # trolley's own inertia neglected).
        wheels = np.asarray(tm.wheel_pos)
        com3 = np.r_[d.xpos[bid][:2] + com, 0.0]
        edges = (
            (wheels[:, 0].min(), ex),  # (the edge's offset along its normal, the normal), chassis x then y
            (wheels[:, 0].max(), ex),
            (wheels[:, 1].min(), ey),
            (wheels[:, 1].max(), ey),
        )
        weight = np.array([0.0, 0.0, -tm.mass * 9.81])
        for offset, normal in edges:
            A3 = np.r_[d.xpos[bid][:2] + offset * normal, 0.0]
            u = np.r_[perp(normal), 0.0]  # along the edge
            hold = u @ np.cross(com3 - A3, weight)
            if hold < 0:
                u, hold = -u, -hold
            row = np.zeros((1, nx))
            for h, sl in cols.items():
                row[0, sl.start : sl.start + 3] = -np.cross(u, self._frame_position(h) - A3)
                row[0, sl.start + 3 : sl.start + 6] = -u
            ineq_G.append(-row)
            ineq_h.append([(1.0 - g.trolley_tip_margin) * hold])
        # eq. (7a): the rear axle does not slide sideways.
        row = np.zeros((1, nx))
        row[0, [ax, ay]] = ey
        row[0, al] = ey @ perp(axle)
        v_axle = v + w * perp(axle)
        eq_A.append(row)
        eq_b.append([ey @ (w**2 * axle) + w * (ex @ v_axle) - g.contact_kd * (ey @ v_axle)])
        # The trolley's task, in its own frame (it cannot move sideways): along its heading, the planned position;
        # its yaw, the planned heading turned towards the planned path by ``trolley_steer`` [rad/m] of the chassis
        # origin's lateral offset from it (a pursuit law: the lateral error closes as the trolley rolls on).
        ref = self.ref
        p_ref = np.array([ref.lerp(planned[:, i], t) for i in (0, 1, 5)])
        v_ref = np.array([ref.rate(planned[:, i], t) for i in (0, 1, 5)])
        e = p_ref[:2] - x[:2]
        heading_error = wrap_angle(p_ref[2] - yaw + np.arctan(g.trolley_steer * (ey @ e)))
        a_long = g.trolley_kp * (ex @ e) + g.trolley_kd * (ex @ (v_ref[:2] - v))
        a_yaw = g.trolley_kp * heading_error + g.trolley_kd * (v_ref[2] - w)
        H[ax : ay + 1, ax : ay + 1] += g.w_trolley * np.outer(ex, ex)
        r[ax : ay + 1] -= g.w_trolley * a_long * ex
        H[al, al] += g.w_trolley
        r[al] -= g.w_trolley * a_yaw
        H[fl, fl] += g.w_reg

    def _trolley_model_now(self):
        """The gripped trolley's planar model: the chassis', with the manipulated box counted in once it rests on
        the deck (a contact between them; then kept)."""
        from locoman.planner_agent.trolley import TrolleyModel

        m, d = self.env.model, self.env.data
        tid = self._trolley[0]
        if self._trolley_model is None:
            self._trolley_model = (TrolleyModel.from_env(self.env, m.body(tid).name), False)
        model, loaded = self._trolley_model
        if loaded:
            return model
        bid = m.body(self.env.scenario.manipulated_box).id
        gb = m.geom_bodyid
        for con in d.contact[: d.ncon]:
            b1, b2 = gb[con.geom1], gb[con.geom2]
            if bid in (b1, b2) and m.body_rootid[b2 if b1 == bid else b1] == m.body_rootid[tid]:
                local = d.xmat[tid].reshape(3, 3).T @ (d.xipos[bid] - d.xpos[tid])  # its CoM, chassis frame
                centre = (float(local[0]), float(local[1]))
                model = model.with_load(float(m.body_mass[bid]), centre, float(m.body_inertia[bid][2]))
                self._trolley_model = (model, True)
                break
        return model

    @staticmethod
    def _arm_turn(hand: str, Jp: np.ndarray, Jr: np.ndarray, turn: np.ndarray) -> np.ndarray:
        """Joint offsets (29,) of ``hand``'s arm that turn its palm by the rotation vector ``turn`` [rad] and
        keep it in place: damped least squares on the palm's Jacobian (``Jp``, ``Jr``: 3 x 35 each)."""
        arm = RIGHT_ARM if hand.startswith("right") else LEFT_ARM  # joint indices; their dofs are 6 further
        J = np.vstack([Jp, Jr])[:, 6 + arm.start : 6 + arm.stop]
        out = np.zeros(c.NUM_JOINTS)
        out[arm] = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), np.r_[0.0, 0.0, 0.0, turn])
        return out

    def torques(self, t: float) -> np.ndarray:
        ref, env = self.ref, self.env
        k, _ = ref.node(t)
        self.g = g = self._interval_gains[min(k, len(self._interval_gains) - 1)]
        m, d = env.model, env.data
        mujoco.mj_forward(m, d)
        qd = d.qvel[:NV_ROBOT]
        mujoco.mj_fullM(m, d, self._M)
        M = self._M[:NV_ROBOT, :NV_ROBOT]
        b = d.qfrc_bias[:NV_ROBOT] - d.qfrc_passive[:NV_ROBOT]
        kn = k + 1  # the plan's forces of node k+1 act over [t_k, t_k+1]
        stance, late = self._stance(kn, t)
        rows_A, rows_a, weights = [], [], []

        def task(J, a, w):
            rows_A.append(J)
            rows_a.append(a)
            weights.append(np.full(len(a), w))

        grasping = self._carrying and all(np.abs(self.plan.forces[h][kn]).max() > 1e-3 for h in HANDS)
        # The palms grip the box (its faces' grip: the grasp line, the squeeze, the box's attitude), or something
        # else (the trolley's handle: each palm pressed along its planned push).
        grip_box = grasping and self._grips_box(kn)
        contact = self._box_contact() if grip_box else ""
        held = contact == "held"
        # The gripped box on its support where the plan keeps it still (TrackingGains.box_support_in_qp): in the QP as
        # a fixed handhold. (Where the plan moves it, lifting it off the table, the plan's palm wrenches as before.)
        resting = contact == "supported" and g.box_support_in_qp and self._box_planned_still(t)
        in_qp = held or resting
        # Both palms grip the trolley's handle (TrackingGains.trolley_in_qp): the trolley and palm wrenches in the QP.
        on_handle = g.trolley_in_qp and not in_qp and self._trolley is not None and all(self._gripped(h) for h in HANDS)
        # CoM: planned acceleration from the plan's net force, plus feedback. Holding the box, the CoM of robot and
        # box (c_all, as the plan's Table I terms): the palm forces are internal to it, only the soles move it.
        Jc = np.zeros((3, self.nv))
        mujoco.mj_jacSubtreeCom(m, d, Jc, 1)
        Jc = Jc[:, :NV_ROBOT]
        com, com_v = d.subtree_com[1].copy(), Jc @ qd
        if g.com_spline:
            com_ref, com_v_ref = self._com_spline(t), self._com_spline(t, 1)
        else:
            com_ref, com_v_ref = ref.lerp(ref.com, t), ref.rate(ref.com, t)
        mass, external = ref.mass, list(self.plan.forces)
        if held:
            bid, planned = self._box
            m_box, dofs = m.body_mass[bid], self._box_dofs
            Jb = np.zeros((3, self.nv))
            mujoco.mj_jac(m, d, Jb, None, d.xipos[bid], bid)
            Jb = Jb[:, dofs]
            R_box_ref = rpy_matrix(self.ref.lerp(planned[:, 3:6], t))
            box_com_ref = self.ref.lerp(planned[:, :3], t) + R_box_ref @ m.body_ipos[bid]
            mass = ref.mass + m_box
            com = (ref.mass * com + m_box * d.xipos[bid]) / mass
            com_v = (ref.mass * com_v + m_box * Jb @ d.qvel[dofs]) / mass
            com_ref = (ref.mass * com_ref + m_box * box_com_ref) / mass
            com_v_ref = (ref.mass * com_v_ref + m_box * self.ref.rate(planned[:, :3], t)) / mass
            external = [f for f in external if f not in HANDS]
        f_net = sum(self.plan.forces[f][kn] for f in external) + mass * np.array([0, 0, -9.81])
        # Re-anchor the CoM to where the stance soles really are (a footstep landed off by a centimetre, or moved by
        # the footstep adaptation, would otherwise put the planned CoM that far off the support).
        com_ref[:2] += np.mean([self._frame_position(f)[:2] - ref.frames[f][kn][:2] for f in stance], axis=0)
        kp, kd = np.full(3, g.com_kp), np.full(3, g.com_kd)
        w = np.sqrt(9.81 / max(com[2] - np.mean([self._frame_position(f)[2] for f in stance]), 0.3))
        if g.com_dcm_k is not None:  # horizontal: the DCM law's gains, omega of the LIPM over the stance soles
            kp[:2], kd[:2] = w * (w + g.com_dcm_k), w + g.com_dcm_k
        a_com = f_net / mass + kp * (com_ref - com) + kd * (com_v_ref - com_v)
        dcm_error = (com - com_ref + (com_v - com_v_ref) / w)[:2]  # xi - xi_ref, xi = c + c_dot / omega [m]
        wide = []  # tasks over the robot's and the held box's accelerations
        if held:
            wide.append((np.hstack([ref.mass * Jc, m_box * Jb]) / mass, a_com, g.w_com))
        else:
            task(Jc, a_com, g.w_com)
        # Pelvis orientation.
        _, Jr = self._jac(1, d.xpos[1])
        R_ref = ref.rot["pelvis"][k if ref.node(t)[1] < 0.5 else k + 1]
        omega = Jr @ qd
        task(Jr, g.base_kp * _rotation_error(R_ref, d.xmat[1].reshape(3, 3)) - g.base_kd * omega, g.w_base)
        if g.w_torso:  # the torso's attitude (the env's fall predicate reads its tilt), interpolated along the plan
            _, Jr = self._jac(self._torso, d.xpos[self._torso])
            R_ref, omega_ref = ref.torso_at(t)
            e = _rotation_error(R_ref, d.xmat[self._torso].reshape(3, 3))
            task(Jr, g.base_kp * e + g.base_kd * (omega_ref - Jr @ qd), g.w_torso)
        # Swing soles: their node positions interpolated (touchdown rows put the last swing node over the footstep).
        for f in SOLES:
            if f in stance:
                continue
            Jp, Jr = self._jac(f)
            bid, p = self.body[f], self._frame_position(f)
            p_ref, v_ref, a_ff = ref.lerp(ref.frames[f], t), ref.rate(ref.frames[f], t), np.zeros(3)
            for i, (t0, t1, spline, _) in enumerate(self._swings[f] if g.swing_spline else ()):
                if t0 <= t <= t1:
                    p_ref, v_ref, a_ff = spline(t), spline(t, 1), spline(t, 2)
                    if g.step_adjust is not None:
                        dp, dv, da = self._footstep(f, i, t, dcm_error, p)
                        p_ref, v_ref, a_ff = p_ref + dp, v_ref + dv, a_ff + da
            if f in late:  # planned down but not touching yet: keep descending over the footstep
                p_ref = ref.frames[f][kn] + self._step_offset[f] - np.array([0.0, 0.0, 0.01])
                v_ref = np.array([0.0, 0.0, -g.touchdown_speed])
            a = a_ff + g.swing_kp * (p_ref - p) + g.swing_kd * (v_ref - Jp @ qd)
            R_ref = ref.rot[f][k + 1]
            ar = g.swing_kp * _rotation_error(R_ref, d.xmat[bid].reshape(3, 3)) - g.swing_kd * (Jr @ qd)
            task(np.vstack([Jp, Jr]), np.concatenate([a, ar]), g.w_swing)
        # Hands: along the joint-space path (the pick-up's keep-out constraints hold on it at half nodes too).
        hands = [h for h in HANDS if h in self.plan.forces]
        targets = ref.frames_at(t, hands) if hands else {}
        hand_force = {}
        palms = {h: self._frame_position(h) for h in HANDS}
        spin = self._grip_spin(t, grip_box, palms)
        arm_offsets, grip_normals = {}, {}
        for h in hands:
            Jp, Jr = self._jac(h)
            target, v_ref, R_ref, omega_ref = targets[h]
            inward = np.zeros(3)
            if grip_box:
                other = HANDS[1 - HANDS.index(h)]
                inward = palms[other] - palms[h]
                inward /= max(np.linalg.norm(inward), 1e-9)
                target = target + g.grasp_depth * inward
                grip_normals[h] = inward
            elif grasping:  # into what the palm pushes on, against the planned reaction
                if self._trolley is not None:
                    target, v_ref = self._on_handle(t, target, v_ref)
                if not self._gripped(h):  # (a palm that grips the handle holds it where it is)
                    f = self.plan.forces[h][kn]
                    target = target - g.grasp_depth * f / max(np.linalg.norm(f), 1e-9)
            if not (in_qp or on_handle):  # a held box or the gripped trolley moves the palms (their rows below)
                a = g.hand_kp * (target - palms[h]) + g.hand_kd * (v_ref - Jp @ qd)
                task(Jp, a, g.w_hand)
            # The palm's orientation too: a palm sphere pressed on a face rolls up it if the wrist is left free.
            R = d.xmat[self.body[h]].reshape(3, 3)
            e_rot = _rotation_error(R_ref, R)
            if h in spin:  # about the grasp line: the box's attitude instead of the plan's palm spin
                n, e_n, w_n = spin[h]
                arm_offsets[h] = self._arm_turn(h, Jp, Jr, n * (e_n - n @ e_rot))  # the turn from the plan's target
                e_rot += n * (e_n - n @ e_rot)
                omega_ref = omega_ref + n * (w_n - n @ omega_ref)
            if not on_handle:  # (a welded palm turns with the trolley)
                task(Jr, g.hand_kp * e_rot + g.hand_kd * (omega_ref - Jr @ qd), g.w_hand_rotation)
            if in_qp or on_handle:  # the QP's own palm forces (_held_box_rows, _gripped_trolley_rows), not the plan's
                continue
            wrench = np.concatenate([self.plan.forces[h][kn] - g.squeeze * inward * grip_box, self.plan.moments[h][kn]])
            if g.felt_hand_wrenches and not self._palm_touching(h):  # no object there yet: nothing to push against
                continue
            if grip_box:  # the box pushes on the palm sphere's surface, not its centre: a light hand feels the lever
                Jp, _ = self._jac(self.body[h], palms[h] + c.HAND_SPHERE_RADIUS * inward)
            hand_force[h] = (np.vstack([Jp, Jr]), wrench)
        # Posture.
        q_ref = G1Symbolic.to_mujoco(ref.lerp(self.plan.q, t))[0]
        qj, qdj = d.qpos[7 : c.NQ_ROBOT], qd[6:]
        vj_ref = ref.lerp(ref.qvel, t)[6:]
        a_post = ref.rate(ref.qvel, t)[6:] + g.posture_kp * (q_ref[7:] - qj) + g.posture_kd * (vj_ref - qdj)
        rows_A.append(np.hstack([np.zeros((c.NUM_JOINTS, 6)), np.eye(c.NUM_JOINTS)]))
        rows_a.append(a_post)
        w_post = np.full(c.NUM_JOINTS, g.w_posture)
        w_post[12:15] = g.w_posture_waist
        weights.append(w_post)

        # QP over x = [qdd (35), box qdd (6, held), w (6 per stance sole), palm force (3) and torsion (1) per hand
        # (held), the support's wrench on the box (6, resting)]; tau = Tau x + tau0.
        ns, nb = len(stance), 6 if in_qp else 0
        nq = NV_ROBOT + nb
        sole_cols = [slice(nq + 6 * i, nq + 6 * i + 6) for i in range(ns)]
        nh = len(HANDS) if in_qp else 0
        hand_cols = {h: slice(nq + 6 * ns + 4 * i, nq + 6 * ns + 4 * i + 4) for i, h in enumerate(HANDS[:nh])}
        nx = nq + 6 * ns + 4 * nh
        support = slice(nx, nx + 6) if resting else None
        nx += 6 if resting else 0
        # The gripped trolley: its planar accelerations and axle force (4), then each palm's wrench (6).
        trolley_cols = slice(nx, nx + 4) if on_handle else None
        handle_cols = {h: slice(nx + 4 + 6 * i, nx + 10 + 6 * i) for i, h in enumerate(HANDS)} if on_handle else {}
        nx += 16 if on_handle else 0
        A = np.vstack(rows_A)
        a = np.concatenate(rows_a)
        W = np.concatenate(weights)
        H = np.zeros((nx, nx))
        r = np.zeros(nx)
        H[:NV_ROBOT, :NV_ROBOT] = A.T @ (W[:, None] * A) + g.w_reg * np.eye(NV_ROBOT)
        r[:NV_ROBOT] = -A.T @ (W * a)
        for J, a_task, w in wide:
            H[:nq, :nq] += w * J.T @ J
            r[:nq] -= w * J.T @ a_task
        eq_A, eq_b = [], []
        ineq_G, ineq_h = [], []
        gen = {}  # column block -> (nv_robot x block) generalized force of that block's wrench on the robot
        for f, sl in zip(stance, sole_cols, strict=True):
            Jp, Jr = self._jac(f)
            Jdp, Jdr = self._jac(f, dot=True)
            Jf = np.vstack([Jp, Jr])
            gen[sl.start] = (sl, Jf.T)
            row = np.zeros((6, nx))
            row[:, :NV_ROBOT] = Jf
            eq_A.append(row)
            eq_b.append(-np.vstack([Jdp, Jdr]) @ qd - g.contact_kd * (Jf @ qd))
            w_plan = np.concatenate([self.plan.forces[f][kn], self.plan.moments[f][kn]])
            H[sl, sl] += g.w_wrench * np.eye(6)
            r[sl] -= g.w_wrench * w_plan
            R = d.xmat[self.body[f]].reshape(3, 3)
            T = np.zeros((6, 6))  # world wrench -> sole-frame wrench
            T[:3, :3], T[3:, 3:] = R.T, R.T
            Gi = np.zeros((12, nx))
            Gi[:, sl] = self._cone(g.cop_margin) @ T
            hi = np.zeros(12)
            hi[0] = -g.f_min
            # A sole that just touched down takes up load gradually: a full share at impact makes it bounce and slide.
            ramp = (t - self._touchdown_t[f]) / g.touchdown_ramp_s if g.touchdown_ramp_s > 0 else np.inf
            hi[11] = g.f_min + 1.0 + ref.mass * 9.81 * min(ramp, 1e3)
            ineq_G.append(Gi)
            ineq_h.append(hi)
        ext = np.zeros(NV_ROBOT)
        if in_qp:
            self._held_box_rows(t, palms, grip_normals, hand_cols, nx, H, r, eq_A, eq_b, ineq_G, ineq_h, gen, support)
        elif on_handle:
            self._gripped_trolley_rows(t, kn, trolley_cols, handle_cols, nx, H, r, eq_A, eq_b, ineq_G, ineq_h, gen)
        else:
            for J, wrench in hand_force.values():  # (6 x nv Jacobian at the contact point, world wrench)
                ext += J.T @ wrench
        base = np.zeros((6, nx))
        base[:, :NV_ROBOT] = M[:6]
        Tau = np.zeros((c.NUM_JOINTS, nx))
        Tau[:, :NV_ROBOT] = M[6:]
        for sl, J in gen.values():
            base[:, sl] = -J[:6]
            Tau[:, sl] = -J[6:]
        tau0 = b[6:] - ext[6:]
        eq_A.append(base)
        eq_b.append(-b[:6] + ext[:6])
        limits = []
        if g.joint_torque_margin is not None:  # every motor within its limit (the arms' tighter margin while held)
            lim = g.joint_torque_margin * self.torque_limit
            if in_qp:
                lim[15:] = np.minimum(lim[15:], g.arm_torque_margin * self.torque_limit[15:])
            limits = [np.vstack([Tau, -Tau]), np.concatenate([lim - tau0, lim + tau0])]
        elif in_qp or on_handle:  # the arms' motors within their limits (the load is shared so that they can hold it)
            arms = slice(15, c.NUM_JOINTS)
            lim = g.arm_torque_margin * self.torque_limit[arms]
            limits = [np.vstack([Tau[arms], -Tau[arms]]), np.concatenate([lim - tau0[arms], lim + tau0[arms]])]
        if g.joint_limit_horizon is not None:
            T, qj, qdj = g.joint_limit_horizon, d.qpos[7 : c.NQ_ROBOT], qd[6:]
            lo, hi = (2 * (self._joint_range[:, i] - qj - qdj * T) / T**2 for i in (0, 1))
            sel = np.zeros((c.NUM_JOINTS, nx))
            sel[:, 6:NV_ROBOT] = np.eye(c.NUM_JOINTS)
            rows = [np.vstack([sel, -sel]), np.concatenate([hi, -lo])]
            limits = [np.vstack([limits[0], rows[0]]), np.concatenate([limits[1], rows[1]])] if limits else rows
        x = None
        for rows in ([limits] if limits else []) + [[]]:  # without the torque and range rows if they are infeasible
            G = ineq_G + [rows[0]] if rows else ineq_G
            h_ = ineq_h + [rows[1]] if rows else ineq_h
            x = qpsolvers.solve_qp(
                H,
                r,
                np.vstack(G) if G else None,
                np.concatenate(h_) if h_ else None,
                np.vstack(eq_A),
                np.concatenate(eq_b),
                solver="daqp",
            )
            if x is not None:
                self.limit_rows_dropped += bool(limits) and not rows
                break
        if x is None:
            self.failures += 1
            return self._tau
        qdd = x[:NV_ROBOT]
        # The support's wrench on a gripped resting box (world, at its bottom face's centre), as the QP models it.
        self.box_support = x[support].copy() if support is not None else None
        self.handle_wrenches = {h: x[sl].copy() for h, sl in handle_cols.items()}  # the trolley's on each palm
        tau = Tau @ x + tau0
        # Arms: Coulomb friction compensation (the joints' dry friction, MJCF frictionloss 0.3 N m, is a constraint
        # force the dynamics rows above do not see; a wrist asked for less stays put) and, while the hands hold an
        # object, a joint impedance about the plan (the env's PD gains times ``arm_impedance``): acceleration
        # feedback alone cannot reject an unmodelled contact moment on a light hand. Outside grasps it is off: torques
        # the QP's base rows do not know of upset the balance (the step-up fell with it). The legs carry torques far
        # above the friction; compensating it there (sign flips at standstill) only shakes the stance.
        arms = slice(15, c.NUM_JOINTS)
        v_next = qd[6:][arms] + qdd[6:][arms] * self.env.config.ctrl_dt
        tau[arms] += self._frictionloss[arms] * np.tanh(v_next / g.friction_velocity)
        if grip_box and not in_qp:  # (not on a trolley's handle: its palm targets follow the measured trolley)
            q_imp = q_ref[7:].copy()
            for offset in arm_offsets.values():  # the impedance about the joints that turn the palm as targeted
                q_imp += offset
            pd = c.KP[arms] * (q_imp[arms] - qj[arms]) + c.KD[arms] * (vj_ref[arms] - qdj[arms])
            tau[arms] += g.arm_impedance * pd
        self._tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        return self._tau


def track(env, plan: Plan, gains: TrackingGains | None = None, settle_s: float = 1.0, monitor=None) -> TrackingRollout:
    """Execute ``plan`` closed loop in ``env`` (from :func:`tracking_env`, reset), starting from the plan's
    initial configuration, then hold its final state for ``settle_s`` [s]. ``monitor(t, env)``, if given, is
    called after every physics step (recording, video frames)."""
    if env.control_mode != "torque" or not np.isclose(env.config.ctrl_dt, env.config.sim_dt):
        raise ValueError("track needs a torque-mode env stepping at the physics rate; build it with tracking_env()")
    objects = {n: np.concatenate([x[0, :3], rpy_to_quat(x[0, 3:6])]) for n, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0], objects)
    tracker = PlanTracker(env, plan, gains)
    dt = env.config.ctrl_dt
    times = np.arange(0.0, plan.t[-1] + settle_s, dt)
    base_err, com_err, positions = [], [], {n: [] for n in env.movable_object_names}
    fell, fall_time = False, None
    for t in times:
        tau = tracker.torques(min(t, plan.t[-1]))
        _, _, terminated, _, info = env.step((tau / env.torque_limit).astype(np.float32))
        if monitor is not None:
            monitor(float(t + dt), env)
        te = min(t + dt, plan.t[-1])
        base_err.append(float(np.linalg.norm(env.data.qpos[:3] - tracker.ref.lerp(plan.q[:, :3], te))))
        com_err.append(float(np.linalg.norm(env.data.subtree_com[1] - tracker.ref.lerp(tracker.ref.com, te))))
        for n in positions:
            positions[n].append(env.data.xpos[env.model.body(n).id].copy())
        if info["fallen"]:
            fell, fall_time = True, float(t)
            break
    n = len(base_err)
    return TrackingRollout(
        times[:n],
        np.array(base_err),
        np.array(com_err),
        fell,
        fall_time,
        {k: np.array(v) for k, v in positions.items()},
        tracker.failures,
    )
