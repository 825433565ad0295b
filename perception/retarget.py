"""IK retargeting of a depicted human to a G1 keyframe configuration (paper Sec. III-A-3), with mink.

Inputs, in the world frame (after the contact-transfer transform): the transferred hand and foot contacts, the
human's planar foot positions and hip line, and the human's joint angles. The G1 configuration solves

    min  sum_hands w_h |p_palm - (contact + r n)|^2 + sum_feet w_f |p_foot - target_foot|^2
         + w_o |log(R_foot^T R_foot_target)|^2 + w_b |log(R_pelvis^T R_pelvis_target)|^2
         + w_c |(c_xy - (p_left_foot + p_right_foot)_xy / 2)|^2 + w_q |q_joints - q_human|^2
         [+ w_t |log(R_torso^T R_torso_target)|^2, with ``RetargetConfig.torso_pitch`` set]
    s.t. joint limits (mink ConfigurationLimit),

with the foot height set by the task (its support surface), the foot pitch given (flat by default), the foot
and pelvis yaw from the human, and ``q_human`` the stand pose with the joints that have a human counterpart
(knees, elbows) set from the human's angles, as a regularization only (the paper's design, after HumanPlus). The
CoM term (``c`` the whole-body CoM) keeps the keyframe statically balanced: without it a low reach (a box on the
trolley's platform) left the hips 39 cm ahead of the feet, a pose the G1 cannot hold.
mink solves it as a sequence of QPs (daqp) on the full floating-base G1.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from locoman.envs import constants as c
from locoman.envs.g1_model import load_g1_spec
from locoman.envs.rotations import quat_to_rpy, rpy_to_quat, yaw_quat

HUMAN_KEYPOINTS = (
    "nose",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hand", "right_hand", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)  # fmt: skip
"""Keypoints the pipeline uses; ``*_hand`` is the centre of the hand (palm), the hands' contact location."""


@dataclass(frozen=True)
class RetargetConfig:
    """Weights of the IK terms and solver settings (see module docstring)."""

    hand_cost: float = 10.0
    foot_position_cost: float = 10.0
    foot_orientation_cost: float = 3.0
    pelvis_orientation_cost: float | tuple[float, float, float] = 1.0  # per pelvis axis (roll, pitch, yaw) if 3
    pelvis_height_cost: float = 0.0
    com_cost: float = 0.0  # the whole-body CoM over the feet's midpoint, horizontally (KEYFRAME_RETARGET)
    posture_cost: float = 0.05
    foot_pitch: float = 0.0  # [rad]
    # The torso's attitude: pitched forward by this much [rad] about the heading's lateral axis (None: no term). A
    # reach to the floor needs the bow from the hips: with the pelvis held level the IK squats straight down.
    torso_pitch: float | None = None
    torso_cost: float = 2.0
    iterations: int = 300
    dt: float = 0.05
    tolerance: float = 1e-4  # stop when the velocity norm falls below this [rad/s]
    solver: str = "daqp"
    start: str = "stand"  # the IK's first guess: "stand" (the stand pose) or "posture" (see Retargeter.solve)

    def __post_init__(self):
        if self.start not in RETARGET_STARTS:
            raise ValueError(f"unknown retarget start {self.start!r}; valid: {list(RETARGET_STARTS)}")


RETARGET_STARTS = ("stand", "posture")


# Perception's keyframes: statically balanced (the CoM term), the human's joint angles a lighter pull, and the
# IK started from them. With the stand-pose defaults the box on the trolley's platform (a deep reach) stopped in a
# local minimum, the left palm 20 cm from its contact, and without the CoM term the hips hung 39 cm ahead of the
# feet. The defaults stay what the planner's warm-start IK uses (its plans depend on them bit for bit).
KEYFRAME_RETARGET = RetargetConfig(com_cost=1.0, posture_cost=0.01, start="posture")

# A reach to an object on the floor: the torso bowed 0.95 rad from the hips, the pelvis free to tilt with it, the CoM
# over the soles. With the pelvis held level the IK squats straight down (the pelvis 18 cm up for a box's side faces
# 11 cm above the floor, a pose the G1's legs cannot take without self-collision). The floor pick-up's warm start
# (``planner_agent.primitives.FLOOR_PICKUP``) and the synthetic demonstrator's floor grasps use it.
FLOOR_REACH_RETARGET = RetargetConfig(
    pelvis_orientation_cost=0.0, com_cost=1.0, posture_cost=0.01, torso_pitch=0.95, torso_cost=10.0
)


class RetargetTargets(NamedTuple):
    """World-frame targets. hands / feet: end effector -> contact point [m] (hands: on the object surface, with
    its outward normal); foot_xy: planar foot positions [m] for feet without contacts; support_height: surface
    height under each foot [m]; yaw: heading of the pelvis [rad]; joint_angles: G1 joint name -> angle [rad]."""

    hands: dict[str, tuple[np.ndarray, np.ndarray]]
    feet: dict[str, np.ndarray]
    foot_xy: dict[str, np.ndarray]
    support_height: dict[str, float]
    yaw: float
    joint_angles: dict[str, float]


class RetargetResult(NamedTuple):
    """q35: base xyz, roll pitch yaw, 29 joints; qpos: MuJoCo qpos (36,); errors: per target [m]."""

    q35: np.ndarray
    qpos: np.ndarray
    errors: dict[str, float]
    iterations: int


def qpos_to_q35(qpos: np.ndarray) -> np.ndarray:
    return np.concatenate([qpos[:3], quat_to_rpy(qpos[3:7]), qpos[7 : c.NQ_ROBOT]])


def q35_to_qpos(q35: np.ndarray) -> np.ndarray:
    q35 = np.asarray(q35, float)
    return np.concatenate([q35[:3], rpy_to_quat(q35[3:6]), q35[6:]])


def _angle(a, b, c_) -> float:
    """Angle at b between b->a and b->c [rad]."""
    u, v = np.asarray(a) - b, np.asarray(c_) - b
    return math.acos(max(-1.0, min(1.0, float(u @ v / (np.linalg.norm(u) * np.linalg.norm(v) + 1e-12)))))


class Retargeter:
    """IK retargeting onto the G1 (Menagerie MJCF with locoman's palm sites)."""

    def __init__(self, config: RetargetConfig | None = None, mjcf=None):
        try:
            import mink
        except ImportError as e:
            raise ImportError("retargeting needs mink: pip install 'locoman[perception]'") from e
        self.mink = mink
        self.cfg = config or RetargetConfig()
        self.model = load_g1_spec(mjcf).compile()
        self._flexion_tables = {
            j: self._flexion_table(j)
            for j in ("left_elbow_joint", "right_elbow_joint", "left_knee_joint", "right_knee_joint")
        }

    def with_config(self, config: RetargetConfig) -> Retargeter:
        """This retargeter (its model and tables) with other IK settings."""
        out = copy.copy(self)
        out.cfg = config
        return out

    # Human joint angles -> G1 joints, through the G1's own kinematics (no hand-tuned offsets). ---------------
    # (upstream, joint, downstream) link origins whose angle depends on the joint alone.
    _CHAINS = {
        "left_elbow_joint": ("left_shoulder_yaw_link", "left_elbow_link", "left_wrist_roll_link"),
        "right_elbow_joint": ("right_shoulder_yaw_link", "right_elbow_link", "right_wrist_roll_link"),
        "left_knee_joint": ("left_hip_yaw_link", "left_knee_link", "left_ankle_pitch_link"),
        "right_knee_joint": ("right_hip_yaw_link", "right_knee_link", "right_ankle_pitch_link"),
    }
    _HUMAN_CHAINS = {
        "left_elbow_joint": ("left_shoulder", "left_elbow", "left_wrist"),
        "right_elbow_joint": ("right_shoulder", "right_elbow", "right_wrist"),
        "left_knee_joint": ("left_hip", "left_knee", "left_ankle"),
        "right_knee_joint": ("right_hip", "right_knee", "right_ankle"),
    }

    def _flexion_table(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """(flexion angle, joint angle) samples on the joint's flexing branch, sorted by flexion.

        The flexion is the signed angle between the upper and lower link about the joint axis; a human limb
        only flexes one way, so only the side of the range that bends like one is kept."""
        m = self.model
        d = mujoco.MjData(m)
        jid = m.joint(joint).id
        lo, hi = m.jnt_range[jid]
        qs = np.linspace(lo, hi, 120)
        flex = []
        for q in qs:
            d.qpos[:7] = [0, 0, 1, 1, 0, 0, 0]
            d.qpos[7:] = c.STAND_JOINT_POS
            d.qpos[m.jnt_qposadr[jid]] = q
            mujoco.mj_kinematics(m, d)
            a, b, e = (d.body(n).xpos.copy() for n in self._CHAINS[joint])
            u, v = b - a, e - b
            flex.append(math.atan2(float(np.cross(u, v) @ d.xaxis[jid]), float(u @ v)))
        flex = np.array(flex)
        sign = np.sign(flex[np.argmax(np.abs(flex))])
        keep = sign * flex >= 0
        f, q = sign * flex[keep], qs[keep]
        order = np.argsort(f)
        return f[order], q[order]

    def human_joint_angles(self, keypoints_3d: dict[str, np.ndarray]) -> dict[str, float]:
        """G1 knee and elbow angles [rad] matching the human's limb flexion (3D keypoints, any metric frame)."""
        out = {}
        for joint, (a, b, e) in self._HUMAN_CHAINS.items():
            if all(k in keypoints_3d for k in (a, b, e)):
                flex = math.pi - _angle(keypoints_3d[a], keypoints_3d[b], keypoints_3d[e])  # 0 when straight
                table_flex, table_q = self._flexion_tables[joint]
                out[joint] = float(np.interp(flex, table_flex, table_q))
        return out

    # IK. ---------------------------------------------------------------------------------------------------
    def solve(self, targets: RetargetTargets, initial_qpos: np.ndarray | None = None) -> RetargetResult:
        mink, cfg, m = self.mink, self.cfg, self.model
        unknown = [j for j in targets.joint_angles if j not in c.JOINT_NAMES]
        if unknown:
            raise KeyError(f"unknown G1 joints {unknown}; valid: {list(c.JOINT_NAMES)}")
        q0 = np.zeros(m.nq)
        if initial_qpos is not None:
            q0[:] = initial_qpos
        else:
            feet = [targets.feet.get(f, None) for f in ("left_foot", "right_foot")]
            xy = np.mean(
                [
                    f[:2] if f is not None else targets.foot_xy[n]
                    for f, n in zip(feet, ("left_foot", "right_foot"), strict=True)
                ],
                axis=0,
            )
            support = float(np.mean(list(targets.support_height.values()) or [0.0]))
            q0[:7] = [*xy, c.STAND_BASE_HEIGHT + support, *yaw_quat(targets.yaw)]
            q0[7:] = c.STAND_JOINT_POS
            if cfg.start == "posture":  # the human's joint angles (a crouching human starts the IK crouched),
                for j, v in targets.joint_angles.items():  # lowered until the soles are on the support
                    q0[m.jnt_qposadr[m.joint(j).id]] = v
                d = mujoco.MjData(m)
                d.qpos[:] = q0
                mujoco.mj_kinematics(m, d)
                q0[2] += support - min(d.site(s).xpos[2] - c.SOLE_HEIGHT_BELOW_FOOT_SITE for s in c.FOOT_SITES)
        config = mink.Configuration(m, q0)
        tasks, named = [], {}
        for hand, site in zip(("left_hand", "right_hand"), c.HAND_SITES, strict=True):
            if hand in targets.hands:
                point, normal = targets.hands[hand]
                t = mink.FrameTask(site, "site", position_cost=cfg.hand_cost, orientation_cost=0.0)
                goal = np.asarray(point) + c.HAND_SPHERE_RADIUS * np.asarray(normal)
                t.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.identity(), goal))
                tasks.append(t)
                named[hand] = (site, goal)
        for foot, site in zip(("left_foot", "right_foot"), c.FOOT_SITES, strict=True):
            if foot in targets.feet:
                goal = np.asarray(targets.feet[foot], float) + [0, 0, c.SOLE_HEIGHT_BELOW_FOOT_SITE]
            else:
                goal = np.array(
                    [*targets.foot_xy[foot], targets.support_height.get(foot, 0.0) + c.SOLE_HEIGHT_BELOW_FOOT_SITE]
                )
            rot = mink.SO3.from_rpy_radians(0.0, cfg.foot_pitch, targets.yaw)
            t = mink.FrameTask(
                site, "site", position_cost=cfg.foot_position_cost, orientation_cost=cfg.foot_orientation_cost
            )
            t.set_target(mink.SE3.from_rotation_and_translation(rot, goal))
            tasks.append(t)
            named[foot] = (site, goal)
        pelvis = mink.FrameTask(
            c.PELVIS_BODY,
            "body",
            position_cost=[0.0, 0.0, cfg.pelvis_height_cost],
            orientation_cost=cfg.pelvis_orientation_cost,
        )
        pelvis.set_target(
            mink.SE3.from_rotation_and_translation(
                mink.SO3.from_rpy_radians(0.0, 0.0, targets.yaw), np.array([0.0, 0.0, q0[2]])
            )
        )
        tasks.append(pelvis)
        if cfg.torso_pitch is not None:
            torso = mink.FrameTask(c.TORSO_BODY, "body", position_cost=0.0, orientation_cost=cfg.torso_cost)
            torso.set_target(
                mink.SE3.from_rotation_and_translation(
                    mink.SO3.from_rpy_radians(0.0, cfg.torso_pitch, targets.yaw), np.zeros(3)
                )
            )
            tasks.append(torso)
        if cfg.com_cost > 0:  # statically balanced: the CoM above the feet's midpoint (its height is free)
            com = mink.ComTask(cost=[cfg.com_cost, cfg.com_cost, 0.0])
            com.set_target(np.array([*np.mean([named[f][1][:2] for f in ("left_foot", "right_foot")], axis=0), 0.0]))
            tasks.append(com)
        posture = mink.PostureTask(m, cost=cfg.posture_cost)
        q_reg = q0.copy()
        q_reg[7:] = c.STAND_JOINT_POS
        for j, v in targets.joint_angles.items():
            q_reg[m.jnt_qposadr[m.joint(j).id]] = v
        posture.set_target(q_reg)
        tasks.append(posture)
        limits = [mink.ConfigurationLimit(m)]
        iterations = 0
        while iterations < cfg.iterations:
            iterations += 1
            vel = mink.solve_ik(config, tasks, cfg.dt, cfg.solver, damping=1e-3, limits=limits)
            config.integrate_inplace(vel, cfg.dt)
            if np.linalg.norm(vel) < cfg.tolerance:
                break
        qpos = config.q.copy()
        d = mujoco.MjData(m)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        errors = {k: float(np.linalg.norm(d.site(site).xpos - goal)) for k, (site, goal) in named.items()}
        return RetargetResult(qpos_to_q35(qpos), qpos, errors, iterations)
