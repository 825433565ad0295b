"""Whole-body trajectory optimization of a two-handed pick-up in double support (paper Sec. IV, eqs. 1-5).

The robot stands on two patch contacts, reaches a box resting on a support, grasps it with both hands
(prehensile interactive contacts) and lifts it; the box is a rigid body with its own dynamics. Transcription
(one node per time step, N nodes, time steps per phase as bounded decision variables):

* robot: ``h+ = h- + dt [m g + sum f_i ; sum (r_i - c) x f_i + tau_i]`` (semi-implicit: forces, contact points
  and CoM at the next node), ``q+ = q- + dt v+``, and ``h = A(q) v`` at every node (``model.G1Symbolic``);
* soles: held at their initial pose (position, flat, yaw), linearized friction pyramid, CoP inside the patch
  and torsional friction (eq. 3) in the sole frame;
* box: ``m_b (v_b+ - v_b-) = dt (m_b g + f_support - sum f_hands)``, ``p_b+ = p_b- + dt v_b+``; it does not
  rotate, so the hand wrenches balance its angular momentum; Newton's third law couples it to the robot;
* hands: before the grasp no wrench; while grasping ``r_hand - r_grasp(box) + s = 0`` with slack ``s``
  penalized (eq. 4), any wrench (prehensile: no friction constraints);
* costs: Table I's stance terms (CoM of robot + lifted box over the feet, leg symmetry, base pitch / yaw),
  regularization (wrenches, velocities, arm posture, base height, time step) and slack penalties, with the
  paper's weights as defaults (:class:`PickupWeights`); a terminal box height target.

The initial guess is explicit: the stand pose before the grasp and a grasp keyframe after it (the paper's
subtask-like warm start), e.g. from ``perception.retarget``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as cs
import numpy as np

from locoman.envs import constants as c
from locoman.planner_agent.collision import COLLISION_SPHERES, Obstacle, scaled_penetration
from locoman.planner_agent.contacts import patch_cone
from locoman.planner_agent.costs import TableIWeights
from locoman.planner_agent.model import GRAVITY, NQ, NV, G1Symbolic
from locoman.planner_agent.plan import Plan, SolverStats
from locoman.tasks.spec import TableObject

SOLES = ("left_sole", "right_sole")
HANDS = ("left_hand", "right_hand")
LEG = slice(6, 18)
ARMS = slice(21, 35)


@dataclass(frozen=True)
class PickupWeights(TableIWeights):
    """Table I weights (paper defaults; the walking-phase terms are unused in double support), plus a terminal
    box-height weight, a wrist-moment weight and the eq. (7) penalty weight."""

    box_height: float = 1e3
    hand_moment: float = 1e-2  # not in Table I: prefer grasp forces over wrist moments (5 N m wrists)
    penetration: float = 1e3  # eq. (7) penalty weight


@dataclass(frozen=True)
class PickupProblem:
    """A pick-up: robot start ``q0`` (35,); box of ``box_mass`` [kg] at ``box_pos`` (centre, world) [m];
    palm grasp points relative to the box centre ``grasp_offsets`` (2, 3) [m] (world-aligned, the box keeps its
    orientation); lift by ``lift`` [m]; phases of ``n_reach``, ``n_lift``, ``n_hold`` nodes with nominal time
    steps ``dt`` [s] bounded to ``dt_bounds``; friction ``mu``; base height target [m]."""

    q0: np.ndarray
    box_pos: np.ndarray
    box_mass: float
    grasp_offsets: np.ndarray
    lift: float = 0.2
    n_reach: int = 10
    n_lift: int = 10
    n_hold: int = 5
    dt: float = 0.1
    dt_bounds: tuple[float, float] = (0.04, 0.15)
    mu: float = 0.7
    base_height: float = 0.75
    obstacles: tuple[Obstacle, ...] = ()
    box_name: str = "box"
    box_half_height: float = 0.0  # plan.objects stores the box's body origin: its centre minus this [m]
    weights: PickupWeights = field(default_factory=PickupWeights)

    @property
    def n_nodes(self) -> int:
        return self.n_reach + self.n_lift + self.n_hold


class PickupOptimizer:
    """Builds the NLP once for a problem's sizes and solves it with IPOPT (MUMPS)."""

    def __init__(self, model: G1Symbolic | None = None):
        self.model = model or G1Symbolic()
        self._solvers: dict = {}  # problem structure -> (solver, lbg, ubg, sole function)

    # ---------------------------------------------------------------------------------------------------------
    def _functions(self, prob: PickupProblem):
        mdl = self.model
        q, v, h = cs.SX.sym("q", NQ), cs.SX.sym("v", NV), cs.SX.sym("h", 6)
        qn, vn, hn = cs.SX.sym("qn", NQ), cs.SX.sym("vn", NV), cs.SX.sym("hn", 6)
        fs, fh = cs.SX.sym("fs", 12), cs.SX.sym("fh", 12)  # sole / hand wrenches at the next node (f, tau) x 2
        dt = cs.SX.sym("dt")
        pos = {n: mdl.frame_position(n)(qn) for n in (*SOLES, *HANDS)}
        com_n = mdl.com(qn)
        force = GRAVITY * mdl.mass
        moment = cs.SX.zeros(3)
        for k, frame in enumerate(SOLES):
            f, tau = fs[6 * k : 6 * k + 3], fs[6 * k + 3 : 6 * k + 6]
            force, moment = force + f, moment + cs.cross(pos[frame] - com_n, f) + tau
        for k, frame in enumerate(HANDS):
            f, tau = fh[6 * k : 6 * k + 3], fh[6 * k + 3 : 6 * k + 6]
            force, moment = force + f, moment + cs.cross(pos[frame] - com_n, f) + tau
        dyn = cs.vertcat(hn - h - dt * cs.vertcat(force, moment), qn - q - dt * vn)
        F_dyn = cs.Function("dyn", [q, v, h, qn, vn, hn, fs, fh, dt], [dyn])
        F_mom = cs.Function("mom", [q, v, h], [h - mdl.momentum(q, v)])
        # Sole constraints (position, flatness, yaw) and wrench cone in the sole frame.
        sole_terms, cone = [], []
        for k, frame in enumerate(SOLES):
            R = mdl.frame_rotation(frame)(q)
            sole_terms += [mdl.frame_position(frame)(q), R[0, 2], R[1, 2], R[1, 0]]
            cone.append(patch_cone(R, fs[6 * k : 6 * k + 3], fs[6 * k + 3 : 6 * k + 6], prob.mu))
        F_sole = cs.Function("sole", [q], [cs.vertcat(*sole_terms)])
        F_cone = cs.Function("cone", [q, fs], [cs.vertcat(*cone)])
        return F_dyn, F_mom, F_sole, F_cone

    def _grasp_fn(self, prob: PickupProblem) -> cs.Function:
        """Per grasp node: hands at the box grasp points (with slack, eq. 4) and the box's angular balance."""
        mdl = self.model
        q, pb, s, fh = cs.SX.sym("q", NQ), cs.SX.sym("pb", 3), cs.SX.sym("s", 6), cs.SX.sym("fh", 12)
        offs = cs.SX.sym("offs", 6)  # palm grasp points relative to the box centre (a parameter)
        res, moment = [], cs.SX.zeros(3)
        for j, frame in enumerate(HANDS):
            r = mdl.frame_position(frame)(q)
            res.append(r - (pb + offs[3 * j : 3 * j + 3]) + s[3 * j : 3 * j + 3])
            moment += cs.cross(r - pb, -fh[6 * j : 6 * j + 3]) - fh[6 * j + 3 : 6 * j + 6]  # third law on the box
        return cs.Function("grasp", [q, pb, s, fh, offs], [cs.vertcat(*res, moment)])

    def _stage_cost(self, prob: PickupProblem) -> cs.Function:
        """Table I stance and regularization terms of one node; problem data (box mass, feet midpoint, base
        height target, initial yaw) are inputs."""
        mdl, W = self.model, prob.weights
        q, v, fs, fh = cs.SX.sym("q", NQ), cs.SX.sym("v", NV), cs.SX.sym("fs", 12), cs.SX.sym("fh", 12)
        pb, lifted, arm_ref = cs.SX.sym("pb", 3), cs.SX.sym("lifted"), cs.SX.sym("arm_ref", 14)
        mb, feet_mid, base_height, yaw0 = cs.SX.sym("mb"), cs.SX.sym("feet_mid", 2), cs.SX.sym("zb"), cs.SX.sym("yaw0")
        com_all = (mdl.mass * mdl.com(q) + lifted * mb * pb) / (mdl.mass + lifted * mb)
        lp, rp = q[6:12], q[12:18]
        L = W.com_over_feet * cs.sumsqr(com_all[:2] - feet_mid)
        L += W.leg_symmetry * cs.sumsqr(cs.vertcat(lp[0] - rp[0], lp[1], rp[1], lp[2] + rp[2], lp[3] - rp[3]))
        L += W.stance_base_pose * cs.sumsqr(cs.vertcat(q[4], q[5] - yaw0))
        L += W.force * (cs.sumsqr(fs) + cs.sumsqr(fh))
        L += W.hand_moment * (cs.sumsqr(fh[3:6]) + cs.sumsqr(fh[9:12]))
        L += W.base_lin_vel * cs.sumsqr(v[0:3]) + W.base_ang_vel * cs.sumsqr(v[3:6])
        L += W.leg_vel * cs.sumsqr(v[LEG]) + W.arm_vel * cs.sumsqr(v[ARMS])
        L += W.arm_posture * 1e-2 * cs.sumsqr(q[ARMS] - arm_ref)
        L += W.base_height * cs.sumsqr(q[2] - base_height)
        for ob in prob.obstacles:
            centre = pb if ob.moves_with_box else np.asarray(ob.centre)
            for body, offset, radius in COLLISION_SPHERES:
                T = mdl.kd.forward_kinematics(body, mdl.base_transform(q), q[6:])
                point = T[:3, 3] + T[:3, :3] @ np.asarray(offset)
                p = scaled_penetration(point, centre, ob.half, radius)
                L += W.penetration * cs.fmin(p, 0.0) ** 2  # eq. (7): penalize only penetration
        inputs = [q, v, fs, fh, pb, lifted, arm_ref, mb, feet_mid, base_height, yaw0]
        return cs.Function("stage_cost", inputs, [L])

    def _build(self, prob: PickupProblem, max_iter: int, verbose: bool):
        """The IPOPT solver of a problem structure (node counts, friction, weights, obstacles). Problem data enter
        as NLP parameters, so solves for other box masses, poses or lift heights reuse it (building the expanded
        NLP and its exact Hessian is most of a first solve's time). Returns (solver, lbg, ubg, sole function)."""
        N, W = prob.n_nodes, prob.weights
        F_dyn, F_mom, F_sole, F_cone = self._functions(prob)
        Q, V, H = cs.MX.sym("Q", NQ, N), cs.MX.sym("V", NV, N), cs.MX.sym("H", 6, N)
        FS, FH = cs.MX.sym("FS", 12, N), cs.MX.sym("FH", 12, N)
        PB, VB, FB = cs.MX.sym("PB", 3, N), cs.MX.sym("VB", 3, N), cs.MX.sym("FB", 3, N)  # box pos, vel, support
        S = cs.MX.sym("S", 6, N)  # grasp slack
        DT = cs.MX.sym("DT", 3)  # one time step per phase: reach, lift, hold
        P = cs.MX.sym("P", 25 + 14 * N)
        mb, sole0, offs, feet_mid = P[0], P[1:13], P[13:19], P[19:21]
        base_height, yaw0, box_z_target, dt_nominal = P[21], P[22], P[23], P[24]
        arm_ref = cs.reshape(P[25:], 14, N)
        phase = np.array([0] * prob.n_reach + [1] * prob.n_lift + [2] * prob.n_hold)
        dts = cs.horzcat(*[DT[int(p)] for p in phase[1:]])  # time step into node k+1
        grasp = phase >= 1
        g, lbg, ubg = [], [], []

        def add(expr, lb: float, ub: float) -> None:
            expr = cs.vec(expr)
            g.append(expr)
            lbg.append(np.full(expr.shape[0], lb))
            ubg.append(np.full(expr.shape[0], ub))

        # Robot dynamics (eq. 1) and momentum coupling.
        add(
            F_dyn.map(N - 1)(Q[:, :-1], V[:, :-1], H[:, :-1], Q[:, 1:], V[:, 1:], H[:, 1:], FS[:, 1:], FH[:, 1:], dts),
            0.0,
            0.0,
        )
        add(F_mom.map(N)(Q, V, H), 0.0, 0.0)
        # Soles held at their initial pose; wrench cones.
        add(F_sole.map(N)(Q) - cs.repmat(sole0, 1, N), 0.0, 0.0)
        add(F_cone.map(N)(Q, FS), 0.0, np.inf)
        # Box: dynamics, no rotation, Newton's third law with the hands; grasp with slack.
        fh_lin = FH[[0, 1, 2], :] + FH[[6, 7, 8], :]
        gravity = cs.repmat(cs.DM(GRAVITY), 1, N - 1)
        add(mb * (VB[:, 1:] - VB[:, :-1]) - cs.repmat(dts, 3, 1) * (mb * gravity + FB[:, 1:] - fh_lin[:, 1:]), 0.0, 0.0)
        add(PB[:, 1:] - PB[:, :-1] - cs.repmat(dts, 3, 1) * VB[:, 1:], 0.0, 0.0)
        g0 = int(np.flatnonzero(grasp)[0])
        n_g = N - g0
        add(
            self._grasp_fn(prob).map(n_g)(Q[:, g0:], PB[:, g0:], S[:, g0:], FH[:, g0:], cs.repmat(offs, 1, n_g)),
            0.0,
            0.0,
        )
        add(PB[2, -1] - box_z_target, 0.0, np.inf)  # final hold: lifted
        # Costs (Table I), one mapped stage cost.
        rep = lambda a: cs.repmat(a, 1, N)  # noqa: E731
        L = self._stage_cost(prob).map(N)(
            Q, V, FS, FH, PB, cs.DM(grasp.astype(float)).T, arm_ref, rep(mb), rep(feet_mid), rep(base_height), rep(yaw0)
        )
        J = cs.sum2(L) + W.timestep * cs.sumsqr(DT - dt_nominal) + W.slack * cs.sumsqr(S)
        J += W.box_height * cs.sumsqr(PB[2, -prob.n_hold :] - box_z_target)
        x = cs.vertcat(*(cs.vec(a) for a in (Q, V, H, FS, FH, PB, VB, FB, S, DT)))
        nlp = {"x": x, "f": J, "g": cs.vertcat(*g), "p": P}
        opts = {
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": 5 if verbose else 0,
            "print_time": False,
            "expand": True,
            "ipopt.tol": 1e-6,
            "ipopt.constr_viol_tol": 1e-7,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
            "ipopt.nlp_scaling_method": "gradient-based",
        }
        return cs.nlpsol("pickup", "ipopt", nlp, opts), np.concatenate(lbg), np.concatenate(ubg), F_sole

    # ---------------------------------------------------------------------------------------------------------
    def solve(
        self,
        prob: PickupProblem,
        q_grasp: np.ndarray | None = None,
        max_iter: int = 300,
        verbose: bool = False,
        warm_start: Plan | None = None,
    ) -> Plan:
        """Solve ``prob``; ``q_grasp`` (35,) is the grasp keyframe used as the initial guess after the reach
        phase (the stand pose otherwise); ``warm_start``: a plan of the same sizes whose trajectories are the
        initial guess instead (e.g. the collision-free solution before adding collision penalties). Returns the
        plan (the last iterate if IPOPT did not converge)."""
        t0 = time.perf_counter()
        phase = np.array([0] * prob.n_reach + [1] * prob.n_lift + [2] * prob.n_hold)
        grasp = phase >= 1
        key = (prob.n_reach, prob.n_lift, prob.n_hold, prob.mu, prob.weights, prob.obstacles, max_iter, verbose)
        if key not in self._solvers:
            self._solvers[key] = self._build(prob, max_iter, verbose)
        solver, lbg, ubg, F_sole = self._solvers[key]
        # Problem data, the NLP's parameters: box mass, sole targets, grasp offsets, feet midpoint, base height,
        # initial yaw, box target height, nominal time step, arm posture reference per node.
        sole0 = np.array(F_sole(prob.q0)).ravel()
        q_after = q_grasp if q_grasp is not None else prob.q0
        arm_ref = np.where(grasp[None], q_after[ARMS, None], prob.q0[ARMS, None])  # (14, N)
        scalars = [prob.base_height, prob.q0[5], prob.box_pos[2] + prob.lift, prob.dt]
        params = np.concatenate(
            [
                [prob.box_mass],
                sole0,
                np.asarray(prob.grasp_offsets, float).ravel(),
                0.5 * (sole0[0:2] + sole0[6:8]),
                scalars,
                arm_ref.ravel(order="F"),
            ]
        )
        lbx, ubx, x0 = self._bounds_and_guess(prob, q_grasp, grasp)
        if warm_start is not None:
            x0 = self._guess_from_plan(prob, warm_start, phase)
        t_solve = time.perf_counter()
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=params)
        t_end = time.perf_counter()
        st = solver.stats()
        xs = np.array(sol["x"]).ravel()
        gv = np.array(sol["g"]).ravel()
        viol = float(np.max(np.maximum(lbg - gv, 0) + np.maximum(gv - ubg, 0))) if len(gv) else 0.0
        stats = SolverStats(
            st["return_status"],
            bool(st["success"]),
            int(st["iter_count"]),
            t_end - t0,
            float(sol["f"]),
            viol,
            len(xs),
            len(gv),
            t_solve - t0,
            t_end - t_solve,
        )
        return self._unpack(prob, xs, phase, stats)

    # ---------------------------------------------------------------------------------------------------------
    def _bounds_and_guess(self, prob, q_grasp, grasp):
        N, m = prob.n_nodes, self.model.mj_model
        jr = np.array([m.jnt_range[m.joint(j).id] for j in c.JOINT_NAMES])
        big = 1e3
        q_lo = np.concatenate([[-big] * 3, [-np.pi / 2, -1.2, -np.pi * 4], jr[:, 0]])
        q_hi = np.concatenate([[big] * 3, [np.pi / 2, 1.2, np.pi * 4], jr[:, 1]])
        v_lim = np.concatenate([[5.0] * 3, [5.0] * 3, c.VELOCITY_LIMIT])
        blocks_lo, blocks_hi, guess = [], [], []

        def block(lo, hi, x0, shape):
            blocks_lo.append(np.broadcast_to(lo, shape).ravel(order="F"))
            blocks_hi.append(np.broadcast_to(hi, shape).ravel(order="F"))
            guess.append(np.broadcast_to(x0, shape).ravel(order="F"))

        qg = q_grasp if q_grasp is not None else prob.q0
        Q0 = np.where(grasp[None], qg[:, None], prob.q0[:, None])
        qlo, qhi = np.tile(q_lo[:, None], N), np.tile(q_hi[:, None], N)
        qlo[:, 0] = qhi[:, 0] = prob.q0  # the initial state is given
        block(qlo, qhi, Q0, (NQ, N))
        v_lo = np.tile(-v_lim[:, None], N)
        v_hi = np.tile(v_lim[:, None], N)
        v_lo[:, 0] = v_hi[:, 0] = 0.0  # starts at rest
        v_lo[:, -1] = v_hi[:, -1] = 0.0  # and ends at rest
        block(v_lo, v_hi, 0.0, (NV, N))
        h_lo, h_hi = np.full((6, N), -big), np.full((6, N), big)
        block(h_lo, h_hi, 0.0, (6, N))
        weight = self.model.mass * 9.81
        fs0 = np.tile(np.array([0, 0, weight / 2, 0, 0, 0] * 2)[:, None], N)
        block(-big, big, fs0, (12, N))
        fh_lo, fh_hi = np.full((12, N), -big), np.full((12, N), big)
        fh_lo[:, ~grasp] = fh_hi[:, ~grasp] = 0.0  # no hand wrench before the grasp
        block(fh_lo, fh_hi, 0.0, (12, N))
        pb = np.tile(np.asarray(prob.box_pos, float)[:, None], N)
        pb_lo, pb_hi = np.full((3, N), -big), np.full((3, N), big)
        pb_lo[:, ~grasp] = pb_hi[:, ~grasp] = pb[:, ~grasp]  # resting on its support
        pb_lo[2, :] = prob.box_pos[2]  # never below its support
        block(pb_lo, pb_hi, pb, (3, N))
        vb_lo, vb_hi = np.full((3, N), -5.0), np.full((3, N), 5.0)
        vb_lo[:, ~grasp] = vb_hi[:, ~grasp] = 0.0
        vb_lo[:, -1] = vb_hi[:, -1] = 0.0
        block(vb_lo, vb_hi, 0.0, (3, N))
        fb_lo, fb_hi = np.full((3, N), 0.0), np.full((3, N), 0.0)  # support force: only before the grasp
        fb_lo[2, ~grasp], fb_hi[2, ~grasp] = 0.0, big
        fb_lo[:2, ~grasp], fb_hi[:2, ~grasp] = -big, big
        block(fb_lo, fb_hi, np.array([0, 0, prob.box_mass * 9.81])[:, None] * (~grasp)[None], (3, N))
        block(-0.05, 0.05, 0.0, (6, N))
        block(prob.dt_bounds[0], prob.dt_bounds[1], prob.dt, (3,))
        return np.concatenate(blocks_lo), np.concatenate(blocks_hi), np.concatenate(guess)

    def _guess_from_plan(self, prob: PickupProblem, plan: Plan, phase: np.ndarray) -> np.ndarray:
        """The decision vector of ``plan`` (same node count), in the order of ``solve``'s variables."""
        N = prob.n_nodes
        if plan.n_nodes != N:
            raise ValueError(f"warm start has {plan.n_nodes} nodes; the problem has {N}")

        def wrench(frames):  # (12, N): force and moment of each frame, stacked
            return np.concatenate([np.concatenate([plan.forces[f], plan.moments[f]], axis=1) for f in frames], 1).T

        pb = plan.objects[prob.box_name][:, :3].T + np.array([[0.0], [0.0], [prob.box_half_height]])
        vb = np.asarray(plan.parameters.get("box_velocity", np.zeros((N, 3)))).T
        fb = np.zeros((3, N))
        fb[2, phase == 0] = prob.box_mass * 9.81
        dts = np.diff(plan.t)
        dt = np.array([dts[phase[1:] == k].mean() if np.any(phase[1:] == k) else prob.dt for k in range(3)])
        parts = (plan.q.T, plan.v.T, plan.h.T, wrench(SOLES), wrench(HANDS), pb, vb, fb, np.zeros((6, N)), dt)
        return np.concatenate([np.asarray(a).ravel(order="F") for a in parts])

    def _unpack(self, prob, xs, phase, stats) -> Plan:
        N = prob.n_nodes
        sizes = [(NQ, N), (NV, N), (6, N), (12, N), (12, N), (3, N), (3, N), (3, N), (6, N), (3,)]
        parts, i = [], 0
        for shp in sizes:
            n = int(np.prod(shp))
            parts.append(xs[i : i + n].reshape(shp, order="F"))
            i += n
        Q, V, H, FS, FH, PB, VB, FB, S, DT = parts
        t = np.concatenate([[0.0], np.cumsum(DT[phase[1:]])])
        forces = {f: FS[6 * k : 6 * k + 3].T for k, f in enumerate(SOLES)}
        forces.update({f: FH[6 * k : 6 * k + 3].T for k, f in enumerate(HANDS)})
        moments = {f: FS[6 * k + 3 : 6 * k + 6].T for k, f in enumerate(SOLES)}
        moments.update({f: FH[6 * k + 3 : 6 * k + 6].T for k, f in enumerate(HANDS)})
        names = ["reach", "lift", "hold"]
        bounds = np.cumsum([0, prob.n_reach, prob.n_lift, prob.n_hold])
        plan = Plan(
            t=t,
            q=Q.T,
            v=V.T,
            h=H.T,
            forces=forces,
            moments=moments,
            objects={prob.box_name: np.concatenate([PB.T - [0, 0, prob.box_half_height], np.zeros((N, 3))], 1)},
            phases=[(names[k], int(bounds[k]), int(bounds[k + 1])) for k in range(3)],
            parameters={
                "box_mass": prob.box_mass,
                "lift": prob.lift,
                "mu": prob.mu,
                "box_velocity": VB.T.tolist(),
                "grasp_slack_max": float(np.abs(S).max()),
            },
            solver=stats,
        )
        return plan


def pickup_from_scenario(
    env, box_mass: float | None = None, standoff: float = 0.35, avoid_collisions: bool = False, **kw
):
    """The pick-up primitive in a scenario env (S2: the box on the table; S1: the box on the floor): the robot
    stands ``standoff`` [m] behind the box's grasp line, facing it along +x, palms on the box's side faces.
    Returns ``(problem, q_grasp)``, the grasp keyframe from ``perception.retarget`` (the warm start).

    ``avoid_collisions`` adds the box and the table top as obstacles (eq. 7 penalties on the arm, torso and
    pelvis spheres). Measured on S2 (15 nodes), the deepest replay penetration drops from 9.7 cm (robot-box)
    and 5.7 cm (robot-table) to <= 7 mm on every node but the grasp transition (3.8 / 2.7 cm); IPOPT then
    stops at its iteration limit (constraint violation 3e-3), so it is off by default."""
    from locoman.perception.retarget import Retargeter, RetargetTargets

    model = G1Symbolic()
    box = env.scenario.object(env.scenario.manipulated_box)
    b = env.model.body(box.name).id
    centre = env.data.xpos[b] + np.array([0.0, 0.0, box.size[2] / 2])
    half_y = box.size[1] / 2 + c.HAND_SPHERE_RADIUS
    offsets = np.array([[0.0, half_y, 0.0], [0.0, -half_y, 0.0]])
    q0 = np.zeros(NQ)
    q0[:3] = [centre[0] - standoff, centre[1], c.STAND_BASE_HEIGHT]
    q0[6:] = c.STAND_JOINT_POS
    q0[2] -= float(np.array(model.frame_position("left_sole")(q0)).ravel()[2])  # soles on the floor
    soles = {
        f: np.array(model.frame_position(s)(q0)).ravel()
        for f, s in (("left_foot", "left_sole"), ("right_foot", "right_sole"))
    }
    palms = {
        "left_hand": (centre + offsets[0] - [0, c.HAND_SPHERE_RADIUS, 0], np.array([0.0, 1.0, 0.0])),
        "right_hand": (centre + offsets[1] + [0, c.HAND_SPHERE_RADIUS, 0], np.array([0.0, -1.0, 0.0])),
    }
    targets = RetargetTargets(palms, soles, {k: v[:2] for k, v in soles.items()}, {k: 0.0 for k in soles}, 0.0, {})
    ik = Retargeter().solve(targets)
    obstacles = [Obstacle(box.name, tuple(centre), tuple(np.asarray(box.size) / 2), moves_with_box=True)]
    for obj in env.scenario.objects:
        if isinstance(obj, TableObject):
            t = obj.top_size
            obstacles.append(Obstacle(obj.name, (*obj.pos, obj.height - t[2] / 2), (t[0] / 2, t[1] / 2, t[2] / 2)))
    if avoid_collisions:
        kw.setdefault("obstacles", tuple(obstacles))
    problem = PickupProblem(
        q0=q0,
        box_pos=centre,
        box_mass=box_mass or float(env.model.body_mass[b]),  # the env's current mass (the reset's box_mass)
        grasp_offsets=offsets,
        base_height=q0[2],
        box_name=box.name,
        box_half_height=box.size[2] / 2,
        **kw,
    )
    return problem, G1Symbolic.from_mujoco(ik.qpos)
