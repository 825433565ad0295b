"""Every MJCF name and every number that describes the Unitree G1, in one place.

Logic elsewhere refers to these constants, never to string literals. Joint order is the actuator order of
Menagerie's ``unitree_g1/g1.xml`` (29 actuated joints: 6 per leg, 3 waist, 7 per arm).

PD gains
--------
Menagerie's G1 uses ``kp = 500`` with ``dampratio = 1`` on every joint and marks it *needs tuning*: 500 N m/rad
on a 5 N m wrist saturates at 0.01 rad of error. The gains below are per joint group and were chosen as
follows:

* arms and wrists use the stiffness Unitree uses for the real G1's joint-position controllers (arms 40,
  wrists 10-20 N m/rad). Legs are stiffer than Unitree's (hips 100, knees 150, ankles 40 N m/rad), which
  rely on an active balance policy: with ankles at 40 the G1 falls over in 2.4 s under zero action
  (measured). A passive stance needs each ankle above the inverted-pendulum bound ``m g l / 2`` = 33 kg *
  9.81 m/s^2 * 0.6 m / 2 ~ 100 N m/rad; with ankles at 120 the G1 still fell, at 150 it drifted 6.5 cm in
  5 s, and at 200 (hips 150, knees 200) it drifts 4 mm;
* the damping gives a damping ratio ``zeta = kd / (2 sqrt(kp M_jj))`` between 0.3 and 1.4 at the stand pose,
  where ``M_jj`` is the diagonal of the joint-space inertia (armature included; ``g1_model.damping_ratios``,
  printed by ``locoman envs --gains``); Unitree's kd of 2 on the hips would give zeta = 0.09 here;
* the result holds the stand pose for 5 s under zero action with pelvis motion < 1 cm (``tests/test_envs.py``).

Torque limits are the ``actuatorfrcrange`` values of the MJCF (Unitree's motor peak torques).
"""

from __future__ import annotations

import numpy as np

# --------------------------------------------------------------------------------------------------------------
# Joints and actuators (actuator order == joint order in qpos after the free joint).
# --------------------------------------------------------------------------------------------------------------
FREE_JOINT = "floating_base_joint"
PELVIS_BODY = "pelvis"
TORSO_BODY = "torso_link"

LEG_JOINTS_PER_SIDE = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
WAIST_JOINTS = ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
ARM_JOINTS_PER_SIDE = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_roll",
    "wrist_pitch",
    "wrist_yaw",
)

JOINT_NAMES: tuple[str, ...] = (
    *(f"left_{j}_joint" for j in LEG_JOINTS_PER_SIDE),
    *(f"right_{j}_joint" for j in LEG_JOINTS_PER_SIDE),
    *WAIST_JOINTS,
    *(f"left_{j}_joint" for j in ARM_JOINTS_PER_SIDE),
    *(f"right_{j}_joint" for j in ARM_JOINTS_PER_SIDE),
)
NUM_JOINTS = len(JOINT_NAMES)  # 29
NQ_ROBOT = 7 + NUM_JOINTS  # 36: free joint (pos xyz, quat wxyz) + joints
NV_ROBOT = 6 + NUM_JOINTS  # 35: free joint (lin vel world, ang vel local) + joints

# --------------------------------------------------------------------------------------------------------------
# End effectors. Sites at the sole centre come from Menagerie; hand sites and hand collision spheres are added
# by ``envs.g1_model`` because the 29-DoF G1 ships its rubber hands as visual meshes only.
# --------------------------------------------------------------------------------------------------------------
FOOT_SITES = ("left_foot", "right_foot")  # on the ankle roll link, ~3 cm above the sole
FOOT_BODIES = ("left_ankle_roll_link", "right_ankle_roll_link")
HAND_BODIES = ("left_wrist_yaw_link", "right_wrist_yaw_link")
HAND_SITES = ("left_hand", "right_hand")  # palm centre, added by envs.g1_model
HAND_GEOMS = ("left_hand_collision", "right_hand_collision")
HAND_SITE_OFFSET = np.array([0.10, 0.0, 0.0])  # palm centre in the wrist-yaw-link frame [m]
HAND_SPHERE_RADIUS = 0.04  # collision sphere approximating the rubber hand [m]
# The hand sphere's MJCF friction (condim 4): sliding [-], torsional [m: torsion <= 0.02 m x normal force], rolling.
HAND_FRICTION = (1.2, 0.02, 0.001)
SOLE_HEIGHT_BELOW_FOOT_SITE = 0.035  # foot-site height above the sole contact spheres' lowest point [m]
# Contact patch of the sole: the four Menagerie foot spheres span x in [-0.05, 0.12], y in [-0.03, 0.03] [m].
SOLE_PATCH_X = (-0.05, 0.12)
SOLE_PATCH_Y = (-0.03, 0.03)

# --------------------------------------------------------------------------------------------------------------
# Stand pose: Menagerie's "stand" keyframe (straight legs, arms relaxed at the sides, elbows bent).
# --------------------------------------------------------------------------------------------------------------
STAND_BASE_HEIGHT = 0.79  # pelvis height [m]; the soles then sit ~1 mm inside the floor, as in Menagerie
_ARM_STAND_LEFT = (0.2, 0.2, 0.0, 1.28, 0.0, 0.0, 0.0)
_ARM_STAND_RIGHT = (0.2, -0.2, 0.0, 1.28, 0.0, 0.0, 0.0)
STAND_JOINT_POS = np.array((0.0,) * 12 + (0.0,) * 3 + _ARM_STAND_LEFT + _ARM_STAND_RIGHT)  # (29,) [rad]
STAND_JOINT_POS.setflags(write=False)

# --------------------------------------------------------------------------------------------------------------
# PD gains per joint group (see module docstring). Keys are matched against the joint name.
# --------------------------------------------------------------------------------------------------------------
GAINS_BY_GROUP: dict[str, tuple[float, float]] = {
    # group: (kp [N m/rad], kd [N m s/rad])
    "hip": (150.0, 7.0),
    "knee": (200.0, 5.0),
    "ankle": (200.0, 4.0),
    "waist": (150.0, 7.0),
    "shoulder": (40.0, 2.0),
    "elbow": (40.0, 1.0),
    "wrist_roll": (20.0, 0.5),
    "wrist_pitch": (10.0, 0.3),
    "wrist_yaw": (10.0, 0.3),
}


def _group_of(joint: str) -> str:
    for group in ("wrist_roll", "wrist_pitch", "wrist_yaw", "hip", "knee", "ankle", "waist", "shoulder", "elbow"):
        if group in joint:
            return group
    raise KeyError(f"joint {joint!r} belongs to no gain group; groups: {sorted(GAINS_BY_GROUP)}")


KP = np.array([GAINS_BY_GROUP[_group_of(j)][0] for j in JOINT_NAMES])  # (29,) [N m/rad]
KD = np.array([GAINS_BY_GROUP[_group_of(j)][1] for j in JOINT_NAMES])  # (29,) [N m s/rad]
KP.setflags(write=False)
KD.setflags(write=False)

# Joint velocity limits used for the PD+feedforward action space [rad/s] (Unitree's motor no-load speeds,
# rounded down: 32 rad/s for the 88/139 N m motors, 37 rad/s for the 25/50 N m motors, 22 rad/s for wrists).
VELOCITY_LIMIT_BY_GROUP = {
    "hip": 32.0,
    "knee": 20.0,
    "ankle": 37.0,
    "waist": 32.0,
    "shoulder": 37.0,
    "elbow": 37.0,
    "wrist_roll": 37.0,
    "wrist_pitch": 22.0,
    "wrist_yaw": 22.0,
}
VELOCITY_LIMIT = np.array([VELOCITY_LIMIT_BY_GROUP[_group_of(j)] for j in JOINT_NAMES])  # (29,) [rad/s]
VELOCITY_LIMIT.setflags(write=False)

# --------------------------------------------------------------------------------------------------------------
# Simulation and the camera defaults.
# --------------------------------------------------------------------------------------------------------------
SIM_DT = 0.002  # physics step [s] (500 Hz)
IMPRATIO = 10.0  # frictional-to-normal constraint impedance ratio (elliptic cones; envs.scene)
# MuJoCo's no-slip post-solver (iterations per step; envs.scene): soft friction constraints let a held object creep
# under a steady load, worst in torsion (a 5 kg box between two palm spheres pressed with 47 N, its centre of mass
# 2 cm off the grasp line, turns 5.6 deg in 3 s without it and under 1 deg with 3 iterations: tests/test_envs.py).
# Costs about 0.1 ms per 2 ms physics step on this machine.
NOSLIP_ITERATIONS = 3
CTRL_DT = 0.02  # control step [s] (50 Hz)
FLOOR_GEOM = "floor"
TRACK_CAMERA = "track"
SCENE_CAMERA = "scene"
CAMERAS = (TRACK_CAMERA, SCENE_CAMERA)

# Fall detection.
# The G1's pelvis stands at 0.79 m, squats to about 0.40 m (setting a box down on the S2 trolley's 0.26 m deck with
# the torso upright) and lies below 0.2 m once fallen; falls forward or back cross the tilt first. (At 0.45 m the
# S2 place had to bow the torso to within 0.1 rad of the tilt, where the tracked waist pitch motor saturated.)
MIN_PELVIS_HEIGHT_ABOVE_SUPPORT = 0.30  # [m] pelvis height above the floor below which the robot has fallen
MAX_TORSO_TILT = 1.0  # [rad] angle between torso z axis and world z above which the robot has fallen
