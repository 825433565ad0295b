"""Symbolic G1 model for trajectory optimization: kinematics, CoM and centroidal momentum as casadi functions.

Built with adam-robotics (casadi backend) from the same MJCF the envs use (``envs.g1_model``), so there is no
URDF to keep in sync. Coordinates follow the paper (Sec. IV): a floating base with **Euler angles**,

    q = [p (3) world [m], Theta = (roll, pitch, yaw) (3) [rad], joints (29) [rad]]        (nq = 35)
    v = dq/dt = [p_dot (3) world [m/s], Theta_dot (3) [rad/s], joint rates (29) [rad/s]]  (nv = 35)

with ``R(Theta) = Rz(yaw) Ry(pitch) Rx(roll)`` (the keyframe convention), so that ``q+ = q- + v+ dt`` holds
exactly. The centroidal momentum is ``h = A(q) v`` (linear momentum [kg m/s], then angular momentum about the
CoM [kg m^2/s], world frame): adam's centroidal momentum matrix in the mixed velocity representation times the
map from ``v`` to the mixed base twist (world angular velocity ``omega = E(Theta) Theta_dot``).

Frames: every body of the MJCF, plus the contact frames of :data:`CONTACT_FRAMES` (sole patch centres on the
sole plane, palm centres), given as offsets in a parent body frame.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import casadi as cs
import mujoco
import numpy as np

from locoman.envs import constants as c
from locoman.envs.g1_model import load_g1_spec
from locoman.envs.rotations import quat_to_rpy

NQ = 6 + c.NUM_JOINTS  # 35
NV = NQ
GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s^2], world frame

# Sole patch: the four Menagerie foot spheres (radius 5 mm, centres at z = -0.03 in the ankle-roll frame) span
# x in [-0.05, 0.12], y in [-0.03, 0.03]; the patch lies on the plane the spheres touch, z = -0.035.
SOLE_CENTRE = np.array([0.035, 0.0, -0.035])  # in the ankle-roll link frame [m]
SOLE_HALF_SIZE = np.array([0.085, 0.03])  # patch half length (x) and half width (y) [m]


@dataclass(frozen=True)
class ContactFrame:
    """A frame rigidly attached to ``body`` at ``offset`` (body frame) [m], with the body's orientation."""

    body: str
    offset: tuple[float, float, float]


CONTACT_FRAMES: dict[str, ContactFrame] = {
    "left_sole": ContactFrame(c.FOOT_BODIES[0], tuple(SOLE_CENTRE)),
    "right_sole": ContactFrame(c.FOOT_BODIES[1], tuple(SOLE_CENTRE)),
    "left_hand": ContactFrame(c.HAND_BODIES[0], tuple(c.HAND_SITE_OFFSET)),
    "right_hand": ContactFrame(c.HAND_BODIES[1], tuple(c.HAND_SITE_OFFSET)),
}


def rpy_matrix(rpy):
    """R = Rz(yaw) Ry(pitch) Rx(roll) for casadi or numpy inputs."""
    r, p, y = rpy[0], rpy[1], rpy[2]
    lib = cs if isinstance(rpy, cs.SX | cs.MX | cs.DM) else np
    cr, sr, cp, sp, cy, sy = lib.cos(r), lib.sin(r), lib.cos(p), lib.sin(p), lib.cos(y), lib.sin(y)
    rows = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]  # fmt: skip
    if lib is np:
        return np.array(rows, dtype=float)
    return cs.vertcat(*[cs.horzcat(*row) for row in rows])


def euler_rate_matrix(rpy):
    """E(Theta) with world angular velocity omega = E(Theta) Theta_dot (ZYX convention above)."""
    p, y = rpy[1], rpy[2]
    lib = cs if isinstance(rpy, cs.SX | cs.MX | cs.DM) else np
    cp, sp, cy, sy = lib.cos(p), lib.sin(p), lib.cos(y), lib.sin(y)
    rows = [[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]]
    if lib is np:
        return np.array(rows, dtype=float)
    return cs.vertcat(*[cs.horzcat(*row) for row in rows])


class G1Symbolic:
    """casadi functions of the G1 (see the module docstring for coordinates and frames).

    Attributes: ``mass`` [kg]; functions ``com(q)``, ``momentum(q, v)`` (6,), ``cmm(q)`` (6, 35),
    ``frame_position(name)(q)`` (3,), ``frame_rotation(name)(q)`` (3, 3).
    """

    def __init__(self, mjcf=None):
        from adam import Representations
        from adam.casadi import KinDynComputations

        self.mj_model = load_g1_spec(mjcf).compile()
        with warnings.catch_warnings():  # adam reports a benign gimbal lock converting one inertial frame
            warnings.simplefilter("ignore")
            self.kd = KinDynComputations.from_mujoco_model(self.mj_model, joints_name_list=list(c.JOINT_NAMES))
        self.kd.set_frame_velocity_representation(Representations.MIXED_REPRESENTATION)
        self.mass = float(sum(self.mj_model.body_mass))
        q = cs.SX.sym("q", NQ)
        v = cs.SX.sym("v", NV)
        H = self.base_transform(q)
        joints = q[6:]
        self._q, self._v = q, v
        com = self.kd.CoM_position(H, joints)
        A = self.kd.centroidal_momentum_matrix(H, joints)  # (6, 6 + 29), mixed representation
        T = cs.SX.zeros(NV, NV)  # v (Euler rates) -> mixed velocity (base linear, world angular, joints)
        T[:3, :3] = cs.SX.eye(3)
        T[3:6, 3:6] = euler_rate_matrix(q[3:6])
        T[6:, 6:] = cs.SX.eye(c.NUM_JOINTS)
        cmm = A @ T
        self.com = cs.Function("com", [q], [com], ["q"], ["com"])
        self.cmm = cs.Function("cmm", [q], [cmm], ["q"], ["A"])
        self.momentum = cs.Function("momentum", [q, v], [cmm @ v], ["q", "v"], ["h"])
        self._frames: dict[str, tuple[cs.Function, cs.Function]] = {}

    @staticmethod
    def base_transform(q):
        """4x4 world_T_pelvis from q (casadi)."""
        H = cs.SX.eye(4)
        H[:3, :3] = rpy_matrix(q[3:6])
        H[:3, 3] = q[:3]
        return H

    def _frame(self, name: str) -> tuple[cs.Function, cs.Function]:
        if name not in self._frames:
            q = self._q
            if name in CONTACT_FRAMES:
                body, offset = CONTACT_FRAMES[name].body, np.asarray(CONTACT_FRAMES[name].offset)
            else:
                body, offset = name, np.zeros(3)
            bodies = [self.mj_model.body(i).name for i in range(1, self.mj_model.nbody)]
            if body not in bodies:
                raise KeyError(f"unknown frame {name!r}; valid: {sorted(CONTACT_FRAMES)} or a body: {bodies}")
            T = self.kd.forward_kinematics(body, self.base_transform(q), q[6:])
            R, p = T[:3, :3], T[:3, 3] + T[:3, :3] @ offset
            self._frames[name] = (
                cs.Function(f"{name}_pos", [q], [p], ["q"], ["p"]),
                cs.Function(f"{name}_rot", [q], [R], ["q"], ["R"]),
            )
        return self._frames[name]

    def frame_position(self, name: str) -> cs.Function:
        return self._frame(name)[0]

    def frame_rotation(self, name: str) -> cs.Function:
        return self._frame(name)[1]

    def static_joint_torques(self, frame: str, joints: tuple[str, ...]) -> cs.Function:
        """``tau(q, f, m)`` (len(joints),) [N m]: the torques at ``joints`` that hold the wrench (force ``f`` [N],
        moment ``m`` [N m], world frame) applied to ``frame``, statically: ``tau_j = (dp/dq_j) . f + a_j . m`` with
        ``a_j`` the joint's world axis (the frame's Jacobian transposed; link weights are not included)."""
        q, f, m = self._q, cs.SX.sym("f", 3), cs.SX.sym("m", 3)
        p = self.frame_position(frame)(q)
        tau = []
        for name in joints:
            i = self._joint_index(name)
            jid = self.mj_model.joint(name).id
            body = self.mj_model.body(int(self.mj_model.jnt_bodyid[jid])).name
            axis = self.frame_rotation(body)(q) @ self.mj_model.jnt_axis[jid]
            dp = cs.jacobian(p, q[6 + i])
            tau.append(cs.dot(dp, f) + cs.dot(axis, m))
        return cs.Function(f"{frame}_static_torques", [q, f, m], [cs.vertcat(*tau)], ["q", "f", "m"], ["tau"])

    def gravity_torques(self, joints: tuple[str, ...]) -> cs.Function:
        """``tau(q)`` (len(joints),) [N m]: the torques at ``joints`` that hold the robot's own weight with the base
        fixed, ``tau_j = m g dz_com / dq_j`` (the gradient of its potential energy)."""
        q = self._q
        z = self.com(q)[2]
        tau = [self.mass * 9.81 * cs.jacobian(z, q[6 + self._joint_index(j)]) for j in joints]
        return cs.Function("gravity_torques", [q], [cs.vertcat(*tau)], ["q"], ["tau"])

    @staticmethod
    def _joint_index(name: str) -> int:
        if name not in c.JOINT_NAMES:
            raise KeyError(f"unknown joint {name!r}; valid: {list(c.JOINT_NAMES)}")
        return c.JOINT_NAMES.index(name)

    def state_bounds(self, base_rate: float, base_range: float = 1e3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_lo, q_hi, v_max), each (35,): base position within +-``base_range`` [m], roll +-pi/2, pitch
        +-1.2, yaw +-4 pi [rad], the MJCF joint ranges; base rates up to ``base_rate`` [m/s, rad/s] and the G1
        joint velocity limits [rad/s]."""
        jr = np.array([self.mj_model.jnt_range[self.mj_model.joint(j).id] for j in c.JOINT_NAMES])
        q_lo = np.concatenate([[-base_range] * 3, [-np.pi / 2, -1.2, -4 * np.pi], jr[:, 0]])
        q_hi = np.concatenate([[base_range] * 3, [np.pi / 2, 1.2, 4 * np.pi], jr[:, 1]])
        return q_lo, q_hi, np.concatenate([[base_rate] * 6, c.VELOCITY_LIMIT])

    # Conversions to and from MuJoCo's generalized coordinates. --------------------------------------------
    @staticmethod
    def to_mujoco(q: np.ndarray, v: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """(qpos (36,), qvel (35,)) for MuJoCo from (q, v); qvel's angular part is in the pelvis frame."""
        q = np.asarray(q, float)
        R = rpy_matrix(q[3:6])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, R.ravel())
        qpos = np.concatenate([q[:3], quat, q[6:]])
        if v is None:
            return qpos, None
        v = np.asarray(v, float)
        omega_local = R.T @ euler_rate_matrix(q[3:6]) @ v[3:6]
        return qpos, np.concatenate([v[:3], omega_local, v[6:]])

    @staticmethod
    def from_mujoco(qpos: np.ndarray) -> np.ndarray:
        """q (35,) from a MuJoCo qpos (36,)."""
        return np.concatenate([qpos[:3], quat_to_rpy(np.asarray(qpos[3:7])), qpos[7 : c.NQ_ROBOT]])
