"""Physical consistency of a plan: penetration in a kinematic replay, and joint torques by inverse dynamics.

**Penetration** (the paper's Fig. 3-5 metric), measured per timestep: the plan is interpolated at ``rate``
(>= 100 Hz; joint and base coordinates linear between nodes, as the tracker follows them, objects' positions and
roll/pitch/yaw linear), every sample's configuration (robot and objects) is set in the scenario's MuJoCo scene
and MuJoCo's collision detection reports signed distances. Per sample, the deepest penetration [m] of each
category: ``robot_object`` (robot vs a movable object), ``robot_environment`` (robot vs floor and fixed
furniture) and ``self`` (robot vs robot); per shooting node the deepest over its interval ``(t_{k-1}, t_k]``;
then the sum over samples and its average per shooting node (sum / N), as the paper reports them. As in the
paper, contacts the plan makes are not collisions: the contacts of a foot that is in stance at both ends of a
sample's interval with what it stands on, and of a palm that is in contact then with a movable object (the one
it holds), are not counted (a swinging foot's, or a free palm's, are).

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
from locoman.planner_agent.model import CONTACT_FRAMES, GRAVITY, SOLE_HALF_SIZE, G1Symbolic
from locoman.planner_agent.plan import Plan
from locoman.tasks.predicates import FEET, HANDS

CATEGORIES = ("robot_object", "robot_environment", "self")
SOLE_FRAMES = ("left_sole", "right_sole")
HAND_FRAMES = ("left_hand", "right_hand")
# contact frame -> the env's contact entity of that foot or palm
CONTACT_ENTITIES = {**dict(zip(SOLE_FRAMES, FEET, strict=True)), **dict(zip(HAND_FRAMES, HANDS, strict=True))}


class PenetrationReport(NamedTuple):
    per_node: dict[str, np.ndarray]  # category -> (N,) deepest penetration over each node's interval [m]
    total: dict[str, float]  # sum over the samples [m]
    mean: dict[str, float]  # sum / N: per shooting node [m]
    per_sample: dict[str, np.ndarray]  # category -> (S,) deepest penetration per sample [m]
    t_sample: np.ndarray  # (S,) sample times [s], the node times included


class TorqueReport(NamedTuple):
    """Row 0 (the initial state) has no dynamics step behind it; read the figures from node 1 on."""

    joint_torques: np.ndarray  # (N, 29) [N m]
    base_residual: np.ndarray  # (N, 6): force [N], moment [N m] the base would need
    limit_ratio: np.ndarray  # (N, 29) |tau| / tau_max
    within_limits: bool


def sample_times(t: np.ndarray, rate: float) -> np.ndarray:
    """Times at which a plan with node times ``t`` [s] is checked: every node, and each interval split evenly
    so that samples are at most ``1 / rate`` [s] apart (``rate`` [Hz])."""
    out = [t[:1]]
    for a, b in zip(t[:-1], t[1:], strict=True):
        n = max(1, int(np.ceil((b - a) * rate - 1e-9)))
        out.append(a + (b - a) * np.arange(1, n + 1) / n)
    return np.concatenate(out)


def kinematic_replay(env, plan: Plan, rate: float = 100.0) -> PenetrationReport:
    """Penetration of ``plan`` replayed kinematically in ``env``'s scene (an env of the plan's scenario; its
    state is overwritten), sampled at ``rate`` [Hz] (>= 100 Hz: the paper's per-timestep check)."""
    if rate < 100.0:
        raise ValueError(f"rate must be >= 100 Hz (the per-timestep check), got {rate}")
    m, d = env.model, env.data
    robot = env.robot_geom_mask
    entity = env.geom_entity_names
    movable = set(env.movable_object_names)
    adr = env.object_qpos_addresses
    for name in plan.objects:
        if name not in adr:
            raise KeyError(f"plan object {name!r} is not in the scene; movable objects: {sorted(adr)}")
    ts = sample_times(plan.t, rate)
    q = np.stack([np.interp(ts, plan.t, plan.q[:, j]) for j in range(plan.q.shape[1])], axis=1)
    objects = {n: np.stack([np.interp(ts, plan.t, x[:, j]) for j in range(6)], axis=1) for n, x in plan.objects.items()}
    per = {k: np.zeros(len(ts)) for k in CATEGORIES}
    node = np.searchsorted(plan.t, ts - 1e-12)  # the node whose interval (t_{k-1}, t_k] holds each sample
    effectors = {g for g, e in enumerate(entity) if e in CONTACT_ENTITIES.values()}
    stored = plan.parameters.get("in_contact", {})
    in_contact = {**sole_contacts(plan), **{f: np.asarray(stored[f], bool) for f in HAND_FRAMES if f in stored}}
    planned = {  # per foot / palm entity, per sample: in contact at both ends of the sample's interval
        CONTACT_ENTITIES[f]: a[node] & a[np.maximum(node - 1, 0)] for f, a in in_contact.items()
    }
    for i in range(len(ts)):
        d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(q[i])[0]
        for name, x in objects.items():
            d.qpos[adr[name] : adr[name] + 7] = np.concatenate([x[i, :3], rpy_to_quat(x[i, 3:6])])
        mujoco.mj_forward(m, d)
        for k in range(d.ncon):
            con = d.contact[k]
            if con.dist >= 0:
                continue
            g1, g2 = con.geom
            own, other = (g1, g2) if g1 in effectors else (g2, g1)
            held = own in effectors and entity[own] in planned and planned[entity[own]][i]
            if held and (entity[own] in FEET or entity[other] in movable):
                continue  # a stance sole on its support, a palm on what it holds
            r1, r2 = robot[g1], robot[g2]
            if r1 and r2:
                cat = "self"
            elif r1 or r2:
                other = entity[g2] if r1 else entity[g1]
                cat = "robot_object" if other in movable else "robot_environment"
            else:
                continue
            per[cat][i] = max(per[cat][i], -float(con.dist))
    per_node = {k: np.zeros(plan.n_nodes) for k in CATEGORIES}
    for k, v in per.items():
        np.maximum.at(per_node[k], node, v)
    total = {k: float(v.sum()) for k, v in per.items()}
    return PenetrationReport(per_node, total, {k: t / plan.n_nodes for k, t in total.items()}, per, ts)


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


def dynamics_residual(plan: Plan, model) -> float:
    """Largest violation of eq. (1) and of h = A(q) v along ``plan`` (recomputed from the stored arrays with the
    symbolic model ``model``: a ``G1Symbolic``)."""
    worst = 0.0
    for k in range(plan.n_nodes):
        worst = max(worst, float(np.abs(plan.h[k] - np.array(model.momentum(plan.q[k], plan.v[k])).ravel()).max()))
    for k in range(plan.n_nodes - 1):
        dt = plan.t[k + 1] - plan.t[k]
        qn = plan.q[k + 1]
        com = np.array(model.com(qn)).ravel()
        force, moment = GRAVITY * model.mass, np.zeros(3)
        for frame, f in plan.forces.items():
            r = np.array(model.frame_position(frame)(qn)).ravel()
            tau = plan.moments.get(frame, np.zeros_like(f))[k + 1]
            force, moment = force + f[k + 1], moment + np.cross(r - com, f[k + 1]) + tau
        worst = max(worst, float(np.abs(plan.h[k + 1] - plan.h[k] - dt * np.concatenate([force, moment])).max()))
        worst = max(worst, float(np.abs(qn - plan.q[k] - dt * plan.v[k + 1]).max()))
    return worst


class ContactReport(NamedTuple):
    """Contact figures of a plan: stance-sole drift [m] (largest displacement within a stance), friction use
    max(|f_t| / (mu f_n)) and CoP use max(|CoP| / half patch size), both <= 1 when eq. (3) holds; swing clearance
    [m]: the lowest, over the swings, of the sole's peak height above the higher of its two footsteps (nan
    without swings)."""

    sole_drift: float
    friction_use: float
    cop_use: float
    swing_clearance: float


def sole_contacts(plan: Plan) -> dict[str, np.ndarray]:
    """(N,) bool per sole: in contact at each node (``plan.parameters['in_contact']`` when the planner stored
    it, else every node)."""
    stored = plan.parameters.get("in_contact", {})
    return {f: np.asarray(stored.get(f, np.ones(plan.n_nodes)), bool) for f in SOLE_FRAMES}


def contact_report(plan: Plan, model, mu: float) -> ContactReport:
    drift, fric, cop, clearance = 0.0, 0.0, 0.0, np.inf
    X, Y = SOLE_HALF_SIZE
    for frame, active in sole_contacts(plan).items():
        p = np.array([np.array(model.frame_position(frame)(q)).ravel() for q in plan.q])
        edges = np.flatnonzero(np.diff(np.concatenate([[0], active.astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):  # stance runs [start, stop)
            drift = max(drift, float(np.linalg.norm(p[start:stop] - p[start], axis=1).max()))
        for start, stop in zip(edges[1::2][:-1], edges[2::2], strict=True):  # swings between stance runs
            ground = max(p[start - 1, 2], p[stop, 2])
            clearance = min(clearance, float(p[start:stop, 2].max() - ground))
        for k, q in enumerate(plan.q):
            R = np.array(model.frame_rotation(frame)(q))
            f, tau = R.T @ plan.forces[frame][k], R.T @ plan.moments[frame][k]
            if not active[k] or f[2] <= 1e-6:
                continue
            fric = max(fric, abs(f[0]) / (mu * f[2]), abs(f[1]) / (mu * f[2]))
            cop = max(cop, abs(tau[1]) / (X * f[2]), abs(tau[0]) / (Y * f[2]))
    return ContactReport(drift, fric, cop, clearance if np.isfinite(clearance) else float("nan"))


def support_report(plan: Plan, mu: float | None = None) -> dict[str, tuple[float, float]]:
    """Per object of ``plan``: (friction use, CoP use) of its support wrench on the bottom face over the nodes where
    it rests (from node 1: eq. (1)'s dynamics start there), in the object's frame: max(|f_t| / (mu f_n)) with the
    pyramid ``mu`` (None: the plan's ``support_mu``) and max(|CoP| / half face), both <= 1 when eq. (3) holds on the
    face; (0, 0) where it rests at its start only. Only objects planned with the support as eq. (3)'s patch
    (``WholeBodyProblem.support_mu``) have an entry."""
    out = {}
    stored = plan.parameters.get("support_force", {})
    for name, patch in plan.parameters.get("support_patch", {}).items():
        mu_plan, X, Y = patch
        mu_ = mu_plan if mu is None else mu
        wrench, resting = np.asarray(stored[name], float), plan.parameters["object_resting"][name]
        fric = cop = 0.0
        for k in range(1, plan.n_nodes):
            if not resting[k] or wrench[k, 2] <= 1e-6:
                continue
            yaw = plan.objects[name][k, 5]
            c_, s_ = np.cos(yaw), np.sin(yaw)
            Rt = np.array([[c_, s_, 0.0], [-s_, c_, 0.0], [0.0, 0.0, 1.0]])
            f, tau = Rt @ wrench[k, :3], Rt @ wrench[k, 3:]
            fric = max(fric, max(abs(f[0]), abs(f[1])) / (mu_ * f[2]))
            cop = max(cop, abs(tau[1]) / (X * f[2]), abs(tau[0]) / (Y * f[2]))
        out[name] = (float(fric), float(cop))
    return out
