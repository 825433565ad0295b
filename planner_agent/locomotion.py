"""Whole-body trajectory optimization of contact schedules on the soles: walking, stepping up and down.

A :class:`LocomotionProblem` is a :class:`phases.Schedule` whose contacts are sole patches (each ``ContactSpec``
with its footstep ``pos``/``yaw``) and whose swings move a foot between footsteps. It is transcribed node by node
(:mod:`transcription`, one decision vector per node, the time step a per-node variable tied within a phase) as:

* dynamics, eq. (1): ``h_k = h_{k-1} + dt_k [m g + sum f_i ; sum (r_i - c) x f_i + tau_i]`` (forces, contact
  points and CoM of node k: semi-implicit), ``q_k = q_{k-1} + dt_k v_k``, and ``h_k = A(q_k) v_k``;
* patch contacts, eq. (2), for a sole in contact at a footstep ``(x, y, z_g, yaw)``:
  ``(r_z - z_g) + r_dot_z / k_z + s_z = 0`` with ``r_dot = (dr/dq) v`` and slack ``s_z`` (penalized), the
  patch held at the footstep in x, y (eq. 2b integrated: a fixed footstep does not slide), flat (eq. 2c) and at
  the footstep's yaw; the linearized friction pyramid, CoP and torsional limits of eq. (3) in the sole frame;
* swing feet: no wrench, and the sole above ``z_lb`` (the higher of its two footsteps plus half the clearance)
  over the middle of the swing, so a foot stepping onto a box clears its edge; at the last swing node the sole
  is over its footstep (touchdown), so the foot descends vertically in the last interval rather than cutting
  a box corner between nodes;
* costs, Table I with the paper's weights (:class:`LocomotionWeights`): stance (CoM over the feet midpoint, leg
  symmetry, foot-yaw symmetry, base pitch/yaw), walking (foot clearance toward the swing profile, leg roll, base
  pitch/yaw), regularization (wrenches, base and joint velocities, arm posture, base height, time step) and the
  slack penalty; plus terms not in Table I, documented in :class:`LocomotionWeights` (swing path and flatness,
  waist posture, angular momentum);
* collisions, eq. (5): the swing soles' toe, heel and mid-sole spheres and both shins out of the problem's
  obstacles, and self-collision proxies (wrists vs hips, upper arms vs torso) at every node.

The initial guess is explicit: per node a whole-body IK pose (``perception.retarget``) with the soles at their
footsteps or on the swing profile, the subtask-keyframe warm start of the paper.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as cs
import numpy as np

from locoman.envs import constants as c
from locoman.planner_agent.collision import (
    FOOT_SPHERES,
    SHIN_SPHERES,
    Obstacle,
    scaled_penetration,
    self_collision_terms,
)
from locoman.planner_agent.contacts import patch_cone
from locoman.planner_agent.costs import TableIWeights
from locoman.planner_agent.model import GRAVITY, NQ, NV, SOLE_CENTRE, SOLE_HALF_SIZE, G1Symbolic
from locoman.planner_agent.phases import (
    FOOT_OF,
    Footstep,
    Pose2D,
    Schedule,
    double_support,
    plan_footsteps,
    single_support,
    walk,
)
from locoman.planner_agent.plan import Plan, SolverStats
from locoman.planner_agent.transcription import SolverCache, layout_slices, node_times, node_timesteps

SOLES = ("left_sole", "right_sole")
LEG, WAIST, ARMS = slice(6, 18), slice(18, 21), slice(21, 35)
LEG_ROLL = (7, 13)  # q indices of the hip roll joints
BENT_KNEES = {"hip_pitch": -0.4, "knee": 0.8, "ankle_pitch": -0.4}  # nominal walking posture [rad]
WALK_BASE_HEIGHT = 0.742  # pelvis height above the soles in the bent-knee posture [m]
COM_HEIGHT = 0.65  # CoM height above the soles in that posture [m]: sets the capture-point frequency
OMEGA = float(np.sqrt(9.81 / COM_HEIGHT))  # linear-inverted-pendulum frequency [1/s]

# Layout of a node's decision vector w and parameter vector p.
_W = {"q": NQ, "v": NV, "h": 6, "w_left_sole": 6, "w_right_sole": 6, "dt": 1, "s": 2}
_P = {
    "target_left_sole": 5,  # footstep x, y, z, cos yaw, sin yaw
    "target_right_sole": 5,
    "ref_left_sole": 4,  # swing profile x, y, z, and the lower bound z_lb
    "ref_right_sole": 4,
    "stance": 1,  # b_st: both soles in contact
    "swing": 2,  # left, right swinging
    "dt_nominal": 1,
    "yaw_ref": 1,
    "base_height_ref": 1,
    "arm_ref": 14,
}


W_IDX, P_IDX = layout_slices(_W), layout_slices(_P)
NW, NPAR = sum(_W.values()), sum(_P.values())


@dataclass(frozen=True)
class LocomotionWeights(TableIWeights):
    """Table I weights (paper defaults) and the patch-contact stiffness. Not in Table I (locoman's): the swing
    foot's horizontal path and flatness, the waist posture (Table I names no waist term; without one the
    optimizer balances the step-down by rolling the torso ~0.5 rad into the arms) and the centroidal angular
    momentum (without it the plans start single support with the CoM 4 cm outside the stance sole, carried by
    4 kg m^2/s of angular momentum that a tracking controller cannot reproduce) and the horizontal CoM
    acceleration (the net horizontal contact force; added against the step-up plans' lunges onto the box)."""

    swing_path: float = 1e2
    swing_flat: float = 1e2
    waist_posture: float = 1e2
    angular_momentum: float = 1e2
    com_acceleration: float = 1e-2  # horizontal net contact force [N]^-2
    contact_stiffness: float = 1000.0  # k_z of eq. (2a) [1/s]


@dataclass(frozen=True)
class LocomotionProblem:
    """A sole-contact schedule from the start configuration ``q0`` (35,) (at rest, its soles on the schedule's
    first footsteps); friction ``mu`` (the G1 soles have 0.6 in the MJCF; 0.4 leaves the tracker a margin); time steps
    bounded to ``dt_scale`` times each phase's nominal step; ``obstacles`` the swing feet keep out of (eq. 5 on
    the toe, heel and mid-sole spheres of :data:`collision.FOOT_SPHERES`, superellipsoid order 8); eq. (2a)
    slack bounded by ``slack_bound`` [m]; the arm joints kept within ``arm_range`` [rad] of ``q0``'s (arms
    swinging freely for balance hit the hips and torso in replay: 5.5 cm deep on the step-down without it).

    ``capture_margin`` (not in the paper; None: off): in single support the instantaneous capture point
    ``xi = c_xy + c_dot_xy / omega`` (``omega = sqrt(g / COM_HEIGHT)``) stays inside the stance patch shrunk to
    this fraction of its half sizes. The robot could then stop on the stance foot at any node, which is what
    lets a tracking controller execute the plan despite errors (without it the step-up plan lifts the foot
    with the CoM 9 cm beside the stance sole, carried by momentum). The CoM itself is held there too, from the
    last double-support node before each lift-off on: weight shifts happen in double support, and the sole
    that lifts is unloaded when it does."""

    schedule: Schedule
    q0: np.ndarray
    mu: float = 0.4
    dt_scale: tuple[float, float] = (0.5, 1.5)
    obstacles: tuple[Obstacle, ...] = ()
    slack_bound: float = 5e-4
    arm_range: float = 0.25
    capture_margin: float | None = None
    name: str = "locomotion"
    weights: LocomotionWeights = field(default_factory=LocomotionWeights)

    def __post_init__(self):
        for ph in self.schedule.phases:
            for cs_ in ph.contacts:
                if cs_.frame not in SOLES or cs_.kind != "patch":
                    raise ValueError(f"phase {ph.name!r}: locomotion contacts are sole patches, got {cs_}")
                if cs_.pos is None or cs_.yaw is None:
                    raise ValueError(f"phase {ph.name!r}: contact {cs_.frame} needs its footstep pos and yaw")
            if not ph.contacts:
                raise ValueError(f"phase {ph.name!r} has no contact (flight phases are not supported)")
        if np.shape(self.q0) != (NQ,):
            raise ValueError(f"q0 has shape {np.shape(self.q0)}, expected ({NQ},)")


class LocomotionOptimizer:
    """Transcribes :class:`LocomotionProblem` s into :class:`transcription.SeparableNLP` and solves them. The
    stage functions depend only on the weights, friction and obstacles, so one optimizer serves many schedules;
    a built solver is reused for schedules with the same contact structure (footsteps, timing and the start
    configuration are NLP parameters and bounds)."""

    def __init__(self, model: G1Symbolic | None = None):
        self.model = model or G1Symbolic()
        self._stage: dict = {}  # (weights, mu, obstacles, capture margin) -> stage functions
        self._solvers = SolverCache()

    # ---------------------------------------------------------------------------------------------------------
    def stage_functions(
        self,
        weights: LocomotionWeights,
        mu: float,
        obstacles: tuple[Obstacle, ...] = (),
        capture_margin: float | None = None,
    ) -> tuple[cs.Function, cs.Function, dict]:
        """(stage cost, stage constraints, row index groups) of one node."""
        key = (weights, mu, obstacles, capture_margin)
        if key in self._stage:
            return self._stage[key]
        mdl, Wt = self.model, weights
        w, wp, p = cs.SX.sym("w", NW), cs.SX.sym("wp", NW), cs.SX.sym("p", NPAR)
        q, v, h, dt, s = (w[W_IDX[k]] for k in ("q", "v", "h", "dt", "s"))
        qp, hp, dtp = wp[W_IDX["q"]], wp[W_IDX["h"]], wp[W_IDX["dt"]]
        com = mdl.com(q)
        pos = {f: mdl.frame_position(f)(q) for f in SOLES}
        rot = {f: mdl.frame_rotation(f)(q) for f in SOLES}
        force, moment = GRAVITY * mdl.mass, cs.SX.zeros(3)
        for f in SOLES:
            wr = w[W_IDX[f"w_{f}"]]
            force, moment = force + wr[:3], moment + cs.cross(pos[f] - com, wr[:3]) + wr[3:]
        groups: dict[str, list[int]] = {}
        rows: list[cs.SX] = []
        lb: list[float] = []
        ub: list[float] = []

        def add(group: str, expr, lo: float = 0.0, hi: float = 0.0) -> None:
            n = expr.shape[0]
            start = sum(r.shape[0] for r in rows)
            groups[group] = list(range(start, start + n))
            rows.append(expr)
            lb.extend([lo] * n)
            ub.extend([hi] * n)

        add("dynamics", cs.vertcat(h - hp - dt * cs.vertcat(force, moment), q - qp - dt * v))  # eq. (1)
        add("momentum", h - mdl.momentum(q, v))
        add("dt_tie", dt - dtp)
        for k, f in enumerate(SOLES):
            tgt, ref = p[P_IDX[f"target_{f}"]], p[P_IDX[f"ref_{f}"]]
            R, r = rot[f], pos[f]
            r_dot_z = cs.jtimes(r[2], q, v)
            add(f"position_{f}", r[:2] - tgt[:2])
            add(f"height_{f}", (r[2] - tgt[2]) + r_dot_z / Wt.contact_stiffness + s[k])  # eq. (2a)
            add(f"flat_{f}", cs.vertcat(R[0, 2], R[1, 2]))  # eq. (2c)
            add(f"yaw_{f}", -R[0, 0] * tgt[4] + R[1, 0] * tgt[3])  # sole x axis along the footstep yaw
            wr = w[W_IDX[f"w_{f}"]]
            add(f"cone_{f}", patch_cone(R, wr[:3], wr[3:], mu), 0.0, np.inf)  # eq. (3)
            add(f"clearance_{f}", r[2] - ref[3], 0.0, np.inf)
            if capture_margin is not None:  # capture point in the stance patch (see LocomotionProblem)
                Rt = cs.vertcat(cs.horzcat(tgt[3], tgt[4]), cs.horzcat(-tgt[4], tgt[3]))  # world xy -> sole xy
                xi = com[:2] + h[:2] / (mdl.mass * OMEGA)  # capture point
                local = cs.vertcat(Rt @ (com[:2] - tgt[:2]), Rt @ (xi - tgt[:2])) / np.tile(SOLE_HALF_SIZE, 2)
                add(f"capture_{f}", local, -capture_margin, capture_margin)
            origin = r - R @ SOLE_CENTRE  # ankle-roll body origin
            keep_out = [
                scaled_penetration(origin + R @ np.asarray(off), np.asarray(ob.centre), ob.half, rad, order=8)
                for ob in obstacles
                for off, rad in FOOT_SPHERES
            ]
            if keep_out:
                add(f"obstacle_{f}", cs.vertcat(*keep_out), 0.0, np.inf)  # eq. (5)

        def body_pose(name):
            T = mdl.kd.forward_kinematics(name, mdl.base_transform(q), q[6:])
            return T[:3, :3], T[:3, 3]

        if obstacles:  # eq. (5) on both shins at every node: a knee bent over the box edge
            shins = []
            for side in ("left", "right"):
                Rk, pk = body_pose(f"{side}_knee_link")
                shins += [
                    scaled_penetration(pk + Rk @ np.asarray(off), np.asarray(ob.centre), ob.half, rad, order=8)
                    for ob in obstacles
                    for off, rad in SHIN_SPHERES
                ]
            add("obstacle_shins", cs.vertcat(*shins), 0.0, np.inf)

        add("self_collision", cs.vertcat(*self_collision_terms(body_pose)), 0.0, np.inf)  # eq. (5), robot-robot
        g = cs.vertcat(*rows)

        # Costs (Table I).
        stance, swing = p[P_IDX["stance"]], p[P_IDX["swing"]]
        yaw_ref = p[P_IDX["yaw_ref"]]
        tl_, tr_ = p[P_IDX["target_left_sole"]], p[P_IDX["target_right_sole"]]
        lq, rq = q[6:12], q[12:18]
        base_pose = cs.sumsqr(cs.vertcat(q[4], q[5] - yaw_ref))
        L_st = Wt.com_over_feet * cs.sumsqr(com[:2] - 0.5 * (tl_[:2] + tr_[:2]))
        L_st += Wt.leg_symmetry * cs.sumsqr(cs.vertcat(lq[0] - rq[0], lq[1], rq[1], lq[2] + rq[2], lq[3] - rq[3]))
        L_st += Wt.foot_yaw_symmetry * cs.sumsqr(rot["left_sole"][:, 0] - rot["right_sole"][:, 0])
        L_st += Wt.stance_base_pose * base_pose
        L_wk = Wt.leg_roll * (q[LEG_ROLL[0]] ** 2 + q[LEG_ROLL[1]] ** 2) + Wt.walk_base_pose * base_pose
        for k, f in enumerate(SOLES):
            ref = p[P_IDX[f"ref_{f}"]]
            L_wk += swing[k] * Wt.foot_clearance * (pos[f][2] - ref[2]) ** 2
            L_wk += swing[k] * Wt.swing_path * cs.sumsqr(pos[f][:2] - ref[:2])
            L_wk += swing[k] * Wt.swing_flat * (rot[f][0, 2] ** 2 + rot[f][1, 2] ** 2)
        wrenches = cs.vertcat(*(w[W_IDX[f"w_{f}"]] for f in SOLES))
        L_reg = Wt.force * cs.sumsqr(wrenches)
        L_reg += Wt.base_lin_vel * cs.sumsqr(v[0:3]) + Wt.base_ang_vel * cs.sumsqr(v[3:6])
        L_reg += Wt.leg_vel * cs.sumsqr(v[LEG]) + Wt.arm_vel * (cs.sumsqr(v[ARMS]) + cs.sumsqr(v[WAIST]))
        L_reg += Wt.arm_posture * cs.sumsqr(q[ARMS] - p[P_IDX["arm_ref"]]) + Wt.waist_posture * cs.sumsqr(q[WAIST])
        L_reg += Wt.base_height * (q[2] - p[P_IDX["base_height_ref"]]) ** 2
        L_reg += Wt.angular_momentum * cs.sumsqr(h[3:])
        L_reg += Wt.com_acceleration * cs.sumsqr(force[:2])
        L_reg += Wt.timestep * (dt - p[P_IDX["dt_nominal"]]) ** 2
        L = stance * L_st + (1 - stance) * L_wk + L_reg + Wt.slack * cs.sumsqr(s)
        F_l = cs.Function("locomotion_cost", [w, p], [L])
        F_g = cs.Function("locomotion_constraints", [w, wp, p], [g])
        groups = {k: np.array(v_) for k, v_ in groups.items()}
        out = (F_l, F_g, {"rows": groups, "lb": np.array(lb), "ub": np.array(ub)})
        self._stage[key] = out
        return out

    # ---------------------------------------------------------------------------------------------------------
    def solve(
        self,
        prob: LocomotionProblem,
        max_iter: int = 300,
        verbose: bool = False,
        warm_start: Plan | None = None,
        threads: int = 2,
    ) -> Plan:
        """Solve ``prob``; returns the plan (IPOPT's last iterate, with its status, if it did not converge).
        ``warm_start``: a plan with the same node count whose trajectories are the initial guess."""
        t0 = time.perf_counter()
        structure = (prob.weights, prob.mu, prob.obstacles, prob.capture_margin)
        stages = self.stage_functions(*structure)
        node_rows, P, lbw, ubw = self._nodes(prob, stages[2]["rows"])
        W0 = self._guess_from_plan(warm_start) if warm_start is not None else self.initial_guess(prob, P)
        # Same contact structure: the built solver is reused (problem data are parameters and bounds).
        W, stats = self._solvers.solve(
            structure, stages, node_rows, W0, lbw, ubw, P, t0, prob.name, max_iter, verbose, threads
        )
        return self._unpack(prob, W, stats)

    # ---------------------------------------------------------------------------------------------------------
    def _nodes(self, prob: LocomotionProblem, groups: dict[str, np.ndarray]):
        """Per node: active rows, parameters (NPAR, N) and variable bounds (NW, N)."""
        sched, N = prob.schedule, prob.schedule.n_nodes
        phase_of = sched.node_phases()
        P = np.zeros((NPAR, N))
        lbw, ubw = np.full((NW, N), -1e3), np.full((NW, N), 1e3)
        qi, vi = W_IDX["q"], W_IDX["v"]
        q_lo, q_hi, v_max = self.model.state_bounds(base_rate=3.0)
        lbw[qi], ubw[qi] = q_lo[:, None], q_hi[:, None]
        lbw[vi], ubw[vi] = -v_max[:, None], v_max[:, None]
        arms = np.asarray(prob.q0)[ARMS, None]
        lbw[qi][ARMS] = np.maximum(lbw[qi][ARMS], arms - prob.arm_range)
        ubw[qi][ARMS] = np.minimum(ubw[qi][ARMS], arms + prob.arm_range)
        lbw[W_IDX["s"]], ubw[W_IDX["s"]] = -prob.slack_bound, prob.slack_bound
        # Initial state given and at rest; final state at rest.
        lbw[qi, 0] = ubw[qi, 0] = prob.q0
        lbw[vi, 0] = ubw[vi, 0] = 0.0
        lbw[vi, -1] = ubw[vi, -1] = 0.0
        arm_ref = np.asarray(prob.q0)[ARMS]
        footsteps = self._footsteps(prob)
        starts = np.cumsum([0] + [p_.n_nodes for p_ in sched.phases])
        node_rows = []
        for k in range(N):
            ph = sched.phases[phase_of[k]]
            first_of_phase = k == 0 or phase_of[k - 1] != phase_of[k]
            dt_nom = ph.duration / ph.n_nodes
            lbw[W_IDX["dt"], k], ubw[W_IDX["dt"], k] = dt_nom * prob.dt_scale[0], dt_nom * prob.dt_scale[1]
            rows = [
                groups["momentum"],
                groups["self_collision"],
                *([groups["obstacle_shins"]] if prob.obstacles else []),
            ]
            if k > 0:
                rows.append(groups["dynamics"])
                if not first_of_phase:
                    rows.append(groups["dt_tie"])
            P[P_IDX["dt_nominal"], k] = dt_nom
            P[P_IDX["arm_ref"], k] = arm_ref
            support = []
            for j, f in enumerate(SOLES):
                spec = ph.contact(f)
                fs = footsteps[f][k]
                P[P_IDX[f"target_{f}"], k] = [*fs.pos, np.cos(fs.yaw), np.sin(fs.yaw)]
                widx = W_IDX[f"w_{f}"]
                if spec is not None:
                    rows += [groups[f"{g}_{f}"] for g in ("position", "height", "flat", "yaw", "cone")]
                    support.append(fs.pos[2])
                    P[P_IDX[f"ref_{f}"], k] = [*fs.pos, -1e3]
                else:
                    lbw[widx, k] = ubw[widx, k] = 0.0
                    lbw[W_IDX["s"].start + j, k] = ubw[W_IDX["s"].start + j, k] = 0.0
                    sw = next(s for s in ph.swings if s.frame == f)
                    k0 = starts[phase_of[k]]
                    P[P_IDX[f"ref_{f}"], k] = swing_reference(sw, (k - k0 + 1) / (ph.n_nodes + 1))
                    P[P_IDX["swing"].start + j, k] = 1.0
                    rows.append(groups[f"clearance_{f}"])
                    if k + 1 == starts[phase_of[k] + 1]:  # touchdown: the last swing node is over the footstep
                        rows.append(groups[f"position_{f}"])
                    if prob.obstacles:
                        rows.append(groups[f"obstacle_{f}"])
            # Table I's stance terms (CoM over the feet midpoint, leg symmetry) assume level feet: on a step
            # (one sole on the box) they fight the kinematics, so such nodes get the walking terms.
            P[P_IDX["stance"], k] = float(len(support) == 2 and np.ptp(support) < 0.02)
            if prob.capture_margin is not None:
                nxt = sched.phases[phase_of[k] + 1] if k + 1 == starts[phase_of[k] + 1] and k + 1 < N else None
                if len(support) == 1:
                    rows.append(groups[f"capture_{ph.contacts[0].frame}"])
                elif nxt is not None and len(nxt.contacts) == 1:  # lift-off next: the weight is already over
                    rows.append(groups[f"capture_{nxt.contacts[0].frame}"])  # the sole that stays
            yaws = [footsteps[f][k].yaw for f in SOLES]
            P[P_IDX["yaw_ref"], k] = float(np.mean(np.unwrap(yaws)))
            P[P_IDX["base_height_ref"], k] = WALK_BASE_HEIGHT + float(np.mean(support))
            node_rows.append(np.concatenate(rows))
        return node_rows, P, lbw, ubw

    @staticmethod
    def _footsteps(prob: LocomotionProblem) -> dict[str, list[Footstep]]:
        """Per sole and node: the footstep it stands on, or (swinging) the one it is heading to."""
        out = {f: [] for f in SOLES}
        for i in prob.schedule.node_phases():
            ph = prob.schedule.phases[i]
            for f in SOLES:
                spec = ph.contact(f)
                if spec is not None:
                    out[f].append(Footstep(f.split("_")[0], spec.pos, spec.yaw))
                else:
                    out[f].append(next(s for s in ph.swings if s.frame == f).end)
        return out

    # ---------------------------------------------------------------------------------------------------------
    def initial_guess(self, prob: LocomotionProblem, P: np.ndarray) -> np.ndarray:
        """Per node a whole-body IK pose with the soles at their footsteps or on the swing profile (bent knees,
        arms as in ``q0``), the time steps at their nominal values and the weight shared by the stance soles."""
        from locoman.perception.retarget import RetargetConfig, Retargeter, RetargetTargets

        ik = Retargeter(RetargetConfig(posture_cost=0.5, iterations=100))
        N = prob.schedule.n_nodes
        W0 = np.zeros((NW, N))
        bent = bent_knee_joints(np.concatenate([c.STAND_JOINT_POS[12:15], prob.q0[21:]]))
        joints = dict(zip(c.JOINT_NAMES, bent, strict=True))
        qpos = G1Symbolic.to_mujoco(prob.q0)[0]
        for k in range(N):
            feet, yaw = {}, float(P[P_IDX["yaw_ref"].start, k])
            for f, foot in (("left_sole", "left_foot"), ("right_sole", "right_foot")):
                ref = P[P_IDX[f"ref_{f}"], k]
                fyaw = float(np.arctan2(P[P_IDX[f"target_{f}"], k][4], P[P_IDX[f"target_{f}"], k][3]))
                # The retargeter's foot target is the sole point under the ankle; the sole frame sits ahead of it.
                feet[foot] = ref[:3] - SOLE_CENTRE[0] * np.array([np.cos(fyaw), np.sin(fyaw), 0.0])
            targets = RetargetTargets({}, feet, {}, {f: 0.0 for f in feet}, yaw, joints)
            res = ik.solve(targets, initial_qpos=qpos)
            qpos = res.qpos
            q = G1Symbolic.from_mujoco(qpos)
            W0[W_IDX["q"], k] = q
            W0[W_IDX["dt"].start, k] = P[P_IDX["dt_nominal"].start, k]
            stance = [f for j, f in enumerate(SOLES) if P[P_IDX["swing"].start + j, k] == 0.0]
            for f in stance:
                W0[W_IDX[f"w_{f}"], k][2] = self.model.mass * 9.81 / len(stance)
        W0[W_IDX["q"], 0] = prob.q0
        dts = W0[W_IDX["dt"].start]
        W0[W_IDX["v"], 1:] = np.diff(W0[W_IDX["q"]], axis=1) / dts[None, 1:]
        W0[W_IDX["v"], -1] = 0.0
        return W0

    def _guess_from_plan(self, plan: Plan) -> np.ndarray:
        N = plan.n_nodes
        W0 = np.zeros((NW, N))
        W0[W_IDX["q"]], W0[W_IDX["v"]], W0[W_IDX["h"]] = plan.q.T, plan.v.T, plan.h.T
        for f in SOLES:
            W0[W_IDX[f"w_{f}"]] = np.concatenate([plan.forces[f], plan.moments[f]], 1).T
        W0[W_IDX["dt"]] = node_timesteps(plan.t)
        return W0

    def _unpack(self, prob: LocomotionProblem, W: np.ndarray, stats: SolverStats) -> Plan:
        sched = prob.schedule
        t = node_times(W[W_IDX["dt"]])
        bounds = np.cumsum([0] + [p.n_nodes for p in sched.phases])
        return Plan(
            t=t,
            q=W[W_IDX["q"]].T,
            v=W[W_IDX["v"]].T,
            h=W[W_IDX["h"]].T,
            forces={f: W[W_IDX[f"w_{f}"]][:3].T for f in SOLES},
            moments={f: W[W_IDX[f"w_{f}"]][3:].T for f in SOLES},
            phases=[(p.name, int(bounds[i]), int(bounds[i + 1])) for i, p in enumerate(sched.phases)],
            parameters={
                "primitive": prob.name,
                "in_contact": {f: sched.active(f).tolist() for f in SOLES},
                "mu": prob.mu,
                "slack_max": float(np.abs(W[W_IDX["s"]]).max()),
                "footsteps": [[cs_.frame, list(cs_.pos), cs_.yaw] for ph in sched.phases for cs_ in ph.contacts],
            },
            solver=stats,
        )


def swing_reference(swing, s: float) -> np.ndarray:
    """The swing profile at phase fraction ``s`` in (0, 1): (x, y, z, z_lb). The foot first rises (horizontal
    progress follows a smoothstep between s = 0.2 and 0.8), peaks ``clearance`` above the higher footstep at
    mid-swing and descends; ``z_lb`` is the higher footstep plus half the clearance for s in [0.3, 0.7] (else no
    bound)."""
    a, b = np.asarray(swing.start.pos, float), np.asarray(swing.end.pos, float)
    u = np.clip((s - 0.2) / 0.6, 0.0, 1.0)
    u = u * u * (3 - 2 * u)
    xy = a[:2] + u * (b[:2] - a[:2])
    top = max(a[2], b[2]) + swing.clearance
    z = (a[2] if s <= 0.5 else b[2]) + (top - (a[2] if s <= 0.5 else b[2])) * np.sin(np.pi * s)
    z_lb = max(a[2], b[2]) + 0.5 * swing.clearance if 0.3 <= s <= 0.7 else -1e3
    return np.array([xy[0], xy[1], z, z_lb])


# -------------------------------------------------------------------------------------------------------------
# Primitives.
def bent_knee_joints(arms: np.ndarray | None = None) -> np.ndarray:
    """The nominal walking posture (29,) [rad]: the stand pose with :data:`BENT_KNEES` legs; waist and arms from
    ``arms`` (the last 17 joints of a configuration) when given."""
    j = np.asarray(c.STAND_JOINT_POS, float).copy()
    for side in (0, 6):
        j[side + 0], j[side + 3], j[side + 4] = BENT_KNEES["hip_pitch"], BENT_KNEES["knee"], BENT_KNEES["ankle_pitch"]
    if arms is not None:
        j[12:] = arms
    return j


def standing_q0(model: G1Symbolic, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, z_ground: float = 0.0):
    """A bent-knee standing configuration (35,) at rest, soles flat on the ground at height ``z_ground``."""
    q = np.zeros(NQ)
    q[6:] = bent_knee_joints()
    q[5] = yaw
    q[2] = WALK_BASE_HEIGHT
    sole = np.array(model.frame_position("left_sole")(q)).ravel()
    sole_r = np.array(model.frame_position("right_sole")(q)).ravel()
    mid = 0.5 * (sole + sole_r)
    q[:3] += np.array([x, y, z_ground]) - mid  # soles' midpoint at (x, y, z_ground)
    return q


def sole_footsteps(model: G1Symbolic, q: np.ndarray) -> tuple[Footstep, Footstep]:
    """The footsteps (left, right) the soles of ``q`` stand on."""
    out = []
    for side in ("left", "right"):
        f = FOOT_OF[side]
        p = np.array(model.frame_position(f)(q)).ravel()
        R = np.array(model.frame_rotation(f)(q))
        out.append(Footstep(side, tuple(p), float(np.arctan2(R[1, 0], R[0, 0]))))
    return out[0], out[1]


def walk_problem(
    model: G1Symbolic,
    distance: float = 1.5,
    turn: float = 0.6,
    max_step: float = 0.3,
    step_duration: float = 0.6,
    nodes_per_step: int = 6,
    double_support_duration: float = 0.1,
    nodes_per_double_support: int = 1,
    start_duration: float = 0.3,
    nodes_at_start: int = 3,
    **kw,
) -> LocomotionProblem:
    """Walk ``distance`` [m] forward while turning ``turn`` [rad] to a target base pose, on footsteps from
    ``phases.plan_footsteps`` (heading from the start yaw towards the goal); steps of ``step_duration`` [s]
    separated by double support of ``double_support_duration`` [s], after ``start_duration`` [s] standing."""
    q0 = standing_q0(model)
    left, right = sole_footsteps(model, q0)
    width = float(np.hypot(*(np.array(left.pos[:2]) - right.pos[:2])))
    goal = Pose2D(distance, 0.0, turn)
    steps = plan_footsteps(Pose2D(0.0, 0.0, 0.0), goal, max_step=max_step, max_turn=0.3, width=width)
    sched = double_support(start_duration, nodes_at_start, left, right, name="start")
    sched = Schedule((sched,)) + walk(
        left,
        right,
        steps,
        step_duration=step_duration,
        nodes_per_step=nodes_per_step,
        double_support_duration=double_support_duration,
        nodes_per_double_support=nodes_per_double_support,
    )
    last = {s.side: s for s in steps[-2:]}
    sched = sched + double_support(0.4, 3, last["left"], last["right"], name="stop")
    return LocomotionProblem(sched, q0, name="walk", **kw)


def step_up_problem(
    model: G1Symbolic,
    height: float = 0.22,
    box_x: float = 0.30,
    step_duration: float = 0.9,
    nodes_per_step: int = 6,
    clearance: float = 0.08,
    depth: float = 0.36,
    start: tuple[float, float] = (0.0, 0.0),
    shift_duration: float = 0.8,
    nodes_per_shift: int = 4,
    capture_margin: float | None = 0.5,
    onto: float | None = None,
    **kw,
) -> LocomotionProblem:
    """Step up onto a box of ``height`` [m] and ``depth`` [m] whose near face is ``box_x`` [m] ahead of the
    soles' midpoint at ``start`` (x, y) [m], facing +x (the S1 box: 0.22 m high, 0.36 m deep), stand on it with
    both feet, and step back down. Quasi-static by default (``capture_margin``, see :class:`LocomotionProblem`):
    the weight moves between the feet in double-support phases of ``shift_duration`` [s]. ``onto`` [m]: the
    sole centres land this far past the near face (None: over the middle of the top)."""
    q0 = standing_q0(model, *start)
    left, right = sole_footsteps(model, q0)
    ahead = box_x + (depth / 2 if onto is None else onto)
    up = {s.side: Footstep(s.side, (s.pos[0] + ahead, s.pos[1], height), s.yaw) for s in (left, right)}
    down = {"left": left, "right": right}

    def step(name, stance, start, end):
        return single_support(name, step_duration, nodes_per_step, stance, start, end, clearance)

    def shift(name, a, b):
        return double_support(shift_duration, nodes_per_shift, a, b, name=name)

    sched = Schedule(
        (
            shift("start", left, right),
            step("up_right", left, right, up["right"]),
            shift("ds_up1", left, up["right"]),
            step("up_left", up["right"], left, up["left"]),
            shift("on_box", up["left"], up["right"]),
            step("down_left", up["right"], up["left"], down["left"]),
            shift("ds_down1", down["left"], up["right"]),
            step("down_right", down["left"], up["right"], down["right"]),
            shift("stop", down["left"], down["right"]),
        )
    )
    return LocomotionProblem(sched, q0, name="step_up", capture_margin=capture_margin, **kw)


def step_up_from_scenario(
    env, model: G1Symbolic, gap: float = 0.06, onto: float = 0.13, margin: float = 0.03, **kw
) -> LocomotionProblem:
    """The step-up primitive on a scenario's box (S1) where the env placed it: the robot starts ``gap`` [m]
    (toes to box face) in front of its -x face, facing +x (the box must be axis-aligned), and steps with the
    sole centres ``onto`` [m] past that face (heels 4.5 cm onto the top: a shorter step than to the middle).
    The swing feet keep out of the box grown by ``margin`` [m]: eq. (5) holds at the nodes, and the margin keeps
    the straight segments between nodes (what a tracker follows) off the box's edges."""
    box = env.scenario.object(env.scenario.manipulated_box)
    pos = env.data.xpos[env.model.body(box.name).id]
    box_x = gap + SOLE_HALF_SIZE[0]  # soles' centre to the box face: the gap plus the sole centre to toe [m]
    start = (float(pos[0] - box.size[0] / 2 - box_x), float(pos[1]))
    half = np.asarray(box.size, float) / 2
    grown = tuple(half + margin)
    kw.setdefault("obstacles", (Obstacle(box.name, (float(pos[0]), float(pos[1]), float(half[2])), grown),))
    return step_up_problem(model, height=box.size[2], box_x=box_x, depth=box.size[0], start=start, onto=onto, **kw)
