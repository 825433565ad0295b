"""Physical consistency of a plan: penetration in a kinematic replay, and joint torques by inverse dynamics.

**Penetration** (the paper's Fig. 3-5 metric): each node's configuration (robot and objects) is set in the
scenario's MuJoCo scene and MuJoCo's collision detection reports signed distances. Per node, the deepest
penetration [m] of each category: ``robot_object`` (robot vs a movable object), ``robot_environment`` (robot vs
floor and fixed furniture) and ``self`` (robot vs robot); then its sum over nodes and the average over shooting
nodes (sum / N).

**Torques**: ``tau = M(q) a + b(q, v) - sum_c J_c^T w_c`` (MuJoCo's ``mj_inverse`` without constraints, the
planned contact wrenches ``w_c`` applied at their frames); the joint rows are the motor torques (checked against
the G1 limits), the six base rows the *base residual*, zero when the plan's centroidal dynamics agree with the
full rigid-body dynamics.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from locoman.envs import constants as c
from locoman.envs.rotations import rpy_to_quat
from locoman.planner_agent.model import CONTACT_FRAMES, G1Symbolic
from locoman.planner_agent.plan import Plan

CATEGORIES = ("robot_object", "robot_environment", "self")


class PenetrationReport(NamedTuple):
    per_node: dict[str, np.ndarray]  # category -> (N,) deepest penetration [m]
    total: dict[str, float]  # sum over nodes [m]
    mean: dict[str, float]  # sum / N [m]


class TorqueReport(NamedTuple):
    """Row 0 (the initial state) has no dynamics step behind it; read the figures from node 1 on."""

    joint_torques: np.ndarray  # (N, 29) [N m]
    base_residual: np.ndarray  # (N, 6): force [N], moment [N m] the base would need
    limit_ratio: np.ndarray  # (N, 29) |tau| / tau_max
    within_limits: bool


def kinematic_replay(env, plan: Plan) -> PenetrationReport:
    """Penetration per node of ``plan`` replayed kinematically in ``env``'s scene (an env of the plan's
    scenario; its state is overwritten)."""
    m, d = env.model, env.data
    robot = env.robot_geom_mask
    entity = env.geom_entity_names
    movable = set(env.movable_object_names)
    per = {k: np.zeros(plan.n_nodes) for k in CATEGORIES}
    adr = env.object_qpos_addresses
    for i in range(plan.n_nodes):
        d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(plan.q[i])[0]
        for name, traj in plan.objects.items():
            if name not in adr:
                raise KeyError(f"plan object {name!r} is not in the scene; movable objects: {sorted(adr)}")
            d.qpos[adr[name] : adr[name] + 7] = np.concatenate([traj[i, :3], rpy_to_quat(traj[i, 3:6])])
        mujoco.mj_forward(m, d)
        for k in range(d.ncon):
            con = d.contact[k]
            if con.dist >= 0:
                continue
            g1, g2 = con.geom
            r1, r2 = robot[g1], robot[g2]
            if r1 and r2:
                cat = "self"
            elif r1 or r2:
                other = entity[g2] if r1 else entity[g1]
                cat = "robot_object" if other in movable else "robot_environment"
            else:
                continue
            per[cat][i] = max(per[cat][i], -float(con.dist))
    total = {k: float(v.sum()) for k, v in per.items()}
    return PenetrationReport(per, total, {k: t / plan.n_nodes for k, t in total.items()})


def inverse_dynamics(plan: Plan) -> TorqueReport:
    """Joint torques and base residual along ``plan`` (backward-difference accelerations)."""
    from locoman.envs.g1_model import load_g1_spec

    m = load_g1_spec().compile()  # the robot alone, without contact constraints: the plan supplies the wrenches
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(m)
    n = plan.n_nodes
    qpos = np.zeros((n, m.nq))
    qvel = np.zeros((n, m.nv))
    for i in range(n):
        qpos[i], qvel[i] = G1Symbolic.to_mujoco(plan.q[i], plan.v[i])
    # Backward differences: the plan's dynamics (eq. 1) apply the forces of node k+1 over the step k -> k+1.
    qacc = np.zeros_like(qvel)
    if n > 1:
        qacc[1:] = (qvel[1:] - qvel[:-1]) / np.diff(plan.t)[:, None]
        qacc[0] = 0.0  # node 0 is the given initial state: its forces enter no dynamics step
    tau = np.zeros((n, m.nv))
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for i in range(n):
        d.qpos[:], d.qvel[:], d.qacc[:] = qpos[i], qvel[i], qacc[i]
        mujoco.mj_inverse(m, d)
        ext = np.zeros(m.nv)
        for frame, spec in CONTACT_FRAMES.items():
            f = plan.forces.get(frame)
            mo = plan.moments.get(frame)
            if f is None and mo is None:
                continue
            b = m.body(spec.body).id
            point = d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.asarray(spec.offset)
            mujoco.mj_jac(m, d, jacp, jacr, point, b)
            if f is not None:
                ext += jacp.T @ f[i]
            if mo is not None:
                ext += jacr.T @ mo[i]
        tau[i] = d.qfrc_inverse - ext
    limits = np.array([m.jnt_actfrcrange[m.joint(j).id, 1] for j in c.JOINT_NAMES])
    tau[0] = np.nan  # the initial state: no dynamics step ends there
    ratio = np.abs(tau[:, 6:]) / limits
    return TorqueReport(tau[:, 6:], tau[:, :6], ratio, bool(np.all(ratio[1:] <= 1.0 + 1e-9)))
