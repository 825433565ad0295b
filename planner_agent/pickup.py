"""Whole-body trajectory optimization of a two-handed pick-up in double support (paper Sec. IV, eqs. 1-5).

The robot stands on two patch contacts (bent knees: a straight-kneed start is a singular configuration the
tracker cannot steer), reaches a box resting on a support, grasps it with both hands (interactive contacts),
lets the grip build up while the box still rests (the palm forces take up the weight in equal steps), lifts it
and holds it; the box is a rigid body with its own dynamics. Transcribed node by node with
:class:`transcription.SeparableNLP` (one decision vector per node: q, v, h, sole and palm wrenches, box position,
velocity and support force, grasp slack, and the time step, tied within each of the phases reach / grasp / lift /
hold):

* robot: ``h_k = h_{k-1} + dt_k [m g + sum f_i ; sum (r_i - c) x f_i + tau_i]`` (semi-implicit: forces, contact
  points and CoM of node k), ``q_k = q_{k-1} + dt_k v_k``, and ``h = A(q) v`` at every node;
* soles: held at their start pose (position, flat, yaw), linearized friction pyramid, CoP inside ``cop_margin``
  of the patch and torsional friction (eq. 3) in the sole frame;
* box: ``m_b (v_b,k - v_b,k-1) = dt_k (m_b g + f_support - sum f_hands)``, ``p_b,k = p_b,k-1 + dt_k v_b,k``; it
  does not rotate, so the palm wrenches balance its angular momentum; Newton's third law couples it to the
  robot; it rests (support force, no motion) until the lift;
* palms: no wrench before the grasp; while grasping ``r_hand - r_grasp(box) + s = 0`` with slack ``s``
  penalized (eq. 4) and a bounded wrench. The paper's prehensile contact has no friction constraints; the G1's
  rubber hands have no fingers, so by default (``grip_mu``) the box is held by friction between the palms: each
  palm force lies in a friction pyramid about the side face's normal, which makes the plan squeeze the box, and
  the static wrist torques ``J^T w`` of the palm wrenches stay within ``wrist_torque_max`` (the G1's wrist pitch
  and yaw motors hold 5 N m: the grasp posture has to carry the box's weight on short levers);
* collisions, eq. (5) as hard constraints (``avoid_collisions``): arm, torso and pelvis spheres out of the box
  (at its planned pose) and the table top, palms out of the table and, before the grasp, out of the box; at the
  nodes and half-way between them (``q - v dt / 2``, still a node-k expression);
* costs: Table I's stance terms (CoM of robot + lifted box over the feet, leg symmetry, base pitch / yaw),
  regularization (wrenches, velocities incl. the waist's, arm posture, base height, time step) and slack
  penalties, with the paper's weights as defaults (:class:`PickupWeights`); a box height target in the hold.

The initial guess is explicit: keyframes (pre-grasp, grasp, lifted) from ``perception.retarget``, blended over
the phases: the paper's subtask keyframe warm start.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as cs
import numpy as np

from locoman.envs import constants as c
from locoman.planner_agent.collision import COLLISION_SPHERES, Obstacle, scaled_penetration, self_collision_terms
from locoman.planner_agent.contacts import patch_cone
from locoman.planner_agent.costs import TableIWeights
from locoman.planner_agent.locomotion import standing_q0
from locoman.planner_agent.model import GRAVITY, NQ, NV, SOLE_HALF_SIZE, G1Symbolic
from locoman.planner_agent.plan import Plan, SolverStats
from locoman.planner_agent.transcription import SolverCache, layout_slices, node_times, node_timesteps
from locoman.tasks.spec import TableObject

SOLES = ("left_sole", "right_sole")
HANDS = ("left_hand", "right_hand")
LEG, WAIST, ARMS = slice(6, 18), slice(18, 21), slice(21, 35)


@dataclass(frozen=True)
class PickupWeights(TableIWeights):
    """Table I weights (paper defaults; the walking-phase terms are unused in double support), plus a terminal
    box-height weight, a wrist-moment weight and a box-velocity weight."""

    box_height: float = 1e3
    hand_moment: float = 1e-2  # not in Table I: prefer grasp forces over wrist moments (5 N m wrists)
    box_velocity: float = 1e3  # not in Table I: a smooth lift (without it the box jumps 9 cm in the first step)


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
    n_reach: int = 8
    n_grasp: int = 3
    n_lift: int = 8
    n_hold: int = 3
    dt: float = 0.2
    dt_bounds: tuple[float, float] = (0.1, 0.3)
    mu: float = 0.7
    base_height: float = 0.75
    obstacles: tuple[Obstacle, ...] = ()
    box_name: str = "box"
    box_half_height: float = 0.0  # plan.objects stores the box's body origin: its centre minus this [m]
    keyframes: tuple[tuple[str, np.ndarray], ...] = ()  # ("pre_grasp" | "grasp" | "lifted", q (35,)) warm start
    cop_margin: float = 0.6  # CoP limits of eq. (3) at this fraction of the sole patch (the tracker's margin)
    hand_force_max: float = 60.0  # per palm and axis [N]
    hand_moment_max: float = 2.0  # per palm and axis [N m] (the G1 wrists hold 5 N m)
    # Friction grip: palm forces within grip_mu of the face normal (the palm spheres have 1.2 in the MJCF; the
    # margin covers the slip as the box takes off: tracked, 0.7 and 0.6 lifted it 15.5 cm at most, 0.5 19.3 cm).
    # None: the paper's prehensile contact (no friction constraint).
    grip_mu: float | None = 0.5
    wrist_torque_max: float = 2.5  # static wrist pitch / yaw torque of the palm wrenches [N m] (limit 5 N m:
    # half is left to the tracker: the hand's own weight, accelerations and where the palm really touches)
    weights: PickupWeights = field(default_factory=PickupWeights)

    @property
    def n_nodes(self) -> int:
        return self.n_reach + self.n_grasp + self.n_lift + self.n_hold

    @property
    def phase_of_nodes(self) -> np.ndarray:
        """Per node: 0 reach, 1 grasp (hands on the box, which still rests on its support: the grip builds up),
        2 lift (the hands carry the box), 3 hold."""
        sizes = (self.n_reach, self.n_grasp, self.n_lift, self.n_hold)
        return np.repeat(np.arange(4), sizes)


# Layout of a node's decision vector w and parameter vector p.
_W = {
    "q": NQ,
    "v": NV,
    "h": 6,
    "w_soles": 12,  # (f, tau) of the left, then the right sole
    "w_hands": 12,  # (f, tau) of the left, then the right palm (on the robot)
    "pb": 3,  # box centre [m]
    "vb": 3,  # box velocity [m/s]
    "fb": 3,  # support force on the box (before the grasp) [N]
    "s": 6,  # grasp slack (eq. 4)
    "dt": 1,
}
_P = {
    "mb": 1,
    "sole0": 12,  # per sole: position (3), R[0, 2], R[1, 2], R[1, 0] of the start pose
    "offsets": 6,  # palm grasp points relative to the box centre
    "feet_mid": 2,
    "base_height": 1,
    "yaw0": 1,
    "box_z_target": 1,
    "dt_nominal": 1,
    "arm_ref": 14,
    "lifted": 1,  # 1 while the hands hold the box
    "hold": 1,  # 1 in the hold phase (box-height cost)
    "grip_min": 1,  # lower bound of each palm's normal force [N] (the grip builds up over the grasp phase)
}
W_IDX, P_IDX = layout_slices(_W), layout_slices(_P)
NW, NPAR = sum(_W.values()), sum(_P.values())
PHASES = ("reach", "grasp", "lift", "hold")


class PickupOptimizer:
    """Transcribes :class:`PickupProblem` s into :class:`transcription.SeparableNLP` and solves them. The
    stage functions depend on the weights, friction and obstacles only; a built solver is reused for problems of
    the same sizes (box mass, poses, lift height and keyframes are NLP parameters and bounds)."""

    def __init__(self, model: G1Symbolic | None = None):
        self.model = model or G1Symbolic()
        self._stage: dict = {}
        self._solvers = SolverCache()

    # ---------------------------------------------------------------------------------------------------------
    def stage_functions(
        self,
        weights: PickupWeights,
        mu: float,
        obstacles: tuple[Obstacle, ...],
        cop_margin: float = 1.0,
        grip_mu: float | None = None,
        wrist_torque_max: float = np.inf,
    ):
        """(stage cost, stage constraints, row groups with bounds) of one node."""
        key = (weights, mu, obstacles, cop_margin, grip_mu, wrist_torque_max)
        if key in self._stage:
            return self._stage[key]
        mdl, Wt = self.model, weights
        w, wp, p = cs.SX.sym("w", NW), cs.SX.sym("wp", NW), cs.SX.sym("p", NPAR)
        get = lambda name, vec=w: vec[W_IDX[name]]  # noqa: E731
        par = lambda name: p[P_IDX[name]]  # noqa: E731
        q, v, h, dt, pb, vb, s = (get(k) for k in ("q", "v", "h", "dt", "pb", "vb", "s"))
        ws, wh, fb = get("w_soles"), get("w_hands"), get("fb")
        mb, offs = par("mb"), par("offsets")
        com = mdl.com(q)
        pos = {f: mdl.frame_position(f)(q) for f in (*SOLES, *HANDS)}
        force, moment = GRAVITY * mdl.mass, cs.SX.zeros(3)
        for k, f in enumerate(SOLES):
            force, moment = force + ws[6 * k : 6 * k + 3], moment + cs.cross(pos[f] - com, ws[6 * k : 6 * k + 3])
            moment += ws[6 * k + 3 : 6 * k + 6]
        for k, f in enumerate(HANDS):
            force, moment = force + wh[6 * k : 6 * k + 3], moment + cs.cross(pos[f] - com, wh[6 * k : 6 * k + 3])
            moment += wh[6 * k + 3 : 6 * k + 6]
        groups, rows, lb, ub = {}, [], [], []

        def add(group: str, expr, lo: float = 0.0, hi: float = 0.0) -> None:
            start = sum(r.shape[0] for r in rows)
            groups[group] = np.arange(start, start + expr.shape[0])
            rows.append(expr)
            lb.extend([lo] * expr.shape[0])
            ub.extend([hi] * expr.shape[0])

        add("dynamics", cs.vertcat(h - get("h", wp) - dt * cs.vertcat(force, moment), q - get("q", wp) - dt * v))
        add("momentum", h - mdl.momentum(q, v))
        add("dt_tie", dt - get("dt", wp))
        soles, cones = [], []
        for k, f in enumerate(SOLES):
            R = mdl.frame_rotation(f)(q)
            soles += [pos[f], R[0, 2], R[1, 2], R[1, 0]]
            wrench = (ws[6 * k : 6 * k + 3], ws[6 * k + 3 : 6 * k + 6])
            cones.append(patch_cone(R, *wrench, mu, cop_margin * SOLE_HALF_SIZE))  # eq. (3)
        add("soles", cs.vertcat(*soles) - par("sole0"))
        add("cones", cs.vertcat(*cones), 0.0, np.inf)
        # Box: a rigid body with its own dynamics; Newton's third law with the hands (eq. 4 coupling).
        f_hands = wh[0:3] + wh[6:9]
        add(
            "box_dynamics",
            cs.vertcat(mb * (vb - get("vb", wp)) - dt * (mb * GRAVITY + fb - f_hands), pb - get("pb", wp) - dt * vb),
        )
        grasp, box_moment = [], cs.SX.zeros(3)
        for j, f in enumerate(HANDS):
            grasp.append(pos[f] - (pb + offs[3 * j : 3 * j + 3]) + s[3 * j : 3 * j + 3])
            box_moment += cs.cross(pos[f] - pb, -wh[6 * j : 6 * j + 3]) - wh[6 * j + 3 : 6 * j + 6]
        add("grasp", cs.vertcat(*grasp, box_moment))
        if grip_mu is not None:  # friction grip: each palm force in the pyramid about its face normal
            grip = []
            for j in range(2):
                o = offs[3 * j : 3 * j + 3]
                n = o / cs.norm_2(o)  # outward normal of the gripped face: the box pushes the palm along it
                t1 = cs.cross(np.array([0.0, 0.0, 1.0]), n)  # horizontal tangent (the faces are vertical)
                t2 = cs.cross(n, t1)
                f = wh[6 * j : 6 * j + 3]
                fn = cs.dot(f, n)
                grip += [fn - par("grip_min"), grip_mu * fn - cs.dot(f, t1), grip_mu * fn + cs.dot(f, t1)]
                grip += [grip_mu * fn - cs.dot(f, t2), grip_mu * fn + cs.dot(f, t2)]
            add("grip", cs.vertcat(*grip), 0.0, np.inf)
        if np.isfinite(wrist_torque_max):
            tau = []
            for j, (f, side) in enumerate(zip(HANDS, ("left", "right"), strict=True)):
                joints = (f"{side}_wrist_pitch_joint", f"{side}_wrist_yaw_joint")
                tau.append(mdl.static_joint_torques(f, joints)(q, wh[6 * j : 6 * j + 3], wh[6 * j + 3 : 6 * j + 6]))
            add("wrist_torque", cs.vertcat(*tau), -wrist_torque_max, wrist_torque_max)

        def body_pose(name, q=q):
            T = mdl.kd.forward_kinematics(name, mdl.base_transform(q), q[6:])
            return T[:3, :3], T[:3, 3]

        def keep_out_terms(q, pb):
            """eq. (5) for configuration ``q`` and box centre ``pb``: (arm/torso/pelvis spheres out of the box and
            the table, palms out of the table; palms out of the box)."""
            keep_out, palms_out = [], []
            palm = {f: mdl.frame_position(f)(q) for f in HANDS}
            for ob in obstacles:
                centre = pb if ob.moves_with_box else np.asarray(ob.centre)
                for body, offset, radius in COLLISION_SPHERES:
                    R, r = body_pose(body, q)
                    keep_out.append(scaled_penetration(r + R @ np.asarray(offset), centre, ob.half, radius, order=8))
                palms = [scaled_penetration(palm[f], centre, ob.half, c.HAND_SPHERE_RADIUS, order=8) for f in HANDS]
                (palms_out if ob.moves_with_box else keep_out).extend(palms)  # palms touch the box only grasping
            return keep_out, palms_out

        # At the nodes and half-way between them (the tracker interpolates joint positions): a reach that rounds
        # the table edge between two nodes would otherwise cut through it. By the dynamics rows, the configuration
        # half-way from node k-1 is q - v dt / 2 (a node-k expression: the NLP stays separable).
        mid = keep_out_terms(q - 0.5 * dt * v, pb - 0.5 * dt * vb)
        for suffix, (keep_out, palms_out) in (("", keep_out_terms(q, pb)), ("_mid", mid)):
            if keep_out:
                add("keep_out" + suffix, cs.vertcat(*keep_out), 0.0, np.inf)
            if palms_out:
                add("palms_out" + suffix, cs.vertcat(*palms_out), 0.0, np.inf)
        add("self_collision", cs.vertcat(*self_collision_terms(body_pose)), 0.0, np.inf)

        # Costs: Table I stance and regularization terms, the terminal box height and the slack penalty.
        lifted = par("lifted")
        com_all = (mdl.mass * com + lifted * mb * pb) / (mdl.mass + lifted * mb)
        lq, rq = q[6:12], q[12:18]
        L = Wt.com_over_feet * cs.sumsqr(com_all[:2] - par("feet_mid"))
        L += Wt.leg_symmetry * cs.sumsqr(cs.vertcat(lq[0] - rq[0], lq[1], rq[1], lq[2] + rq[2], lq[3] - rq[3]))
        L += Wt.stance_base_pose * cs.sumsqr(cs.vertcat(q[4], q[5] - par("yaw0")))
        L += Wt.force * (cs.sumsqr(ws) + cs.sumsqr(wh))
        L += Wt.hand_moment * (cs.sumsqr(wh[3:6]) + cs.sumsqr(wh[9:12]))
        L += Wt.base_lin_vel * cs.sumsqr(v[0:3]) + Wt.base_ang_vel * cs.sumsqr(v[3:6])
        L += Wt.leg_vel * cs.sumsqr(v[LEG]) + Wt.arm_vel * (cs.sumsqr(v[ARMS]) + cs.sumsqr(v[WAIST]))
        L += Wt.arm_posture * 1e-2 * cs.sumsqr(q[ARMS] - par("arm_ref"))
        L += Wt.base_height * (q[2] - par("base_height")) ** 2
        L += Wt.timestep * (dt - par("dt_nominal")) ** 2
        L += Wt.slack * cs.sumsqr(s) + par("hold") * Wt.box_height * (pb[2] - par("box_z_target")) ** 2
        L += Wt.box_velocity * cs.sumsqr(vb)
        out = (
            cs.Function("pickup_cost", [w, p], [L]),
            cs.Function("pickup_constraints", [w, wp, p], [cs.vertcat(*rows)]),
            {"rows": groups, "lb": np.array(lb), "ub": np.array(ub)},
        )
        self._stage[key] = out
        return out

    # ---------------------------------------------------------------------------------------------------------
    def solve(
        self,
        prob: PickupProblem,
        q_grasp: np.ndarray | None = None,
        max_iter: int = 300,
        verbose: bool = False,
        warm_start: Plan | None = None,
        threads: int = 2,
    ) -> Plan:
        """Solve ``prob``; ``q_grasp`` (35,) overrides the problem's grasp keyframe in the initial guess;
        ``warm_start``: a plan of the same sizes whose trajectories are the initial guess instead. Returns the
        plan (IPOPT's last iterate, with its status, if it did not converge)."""
        t0 = time.perf_counter()
        structure = (prob.weights, prob.mu, prob.obstacles, prob.cop_margin, prob.grip_mu, prob.wrist_torque_max)
        stages = self.stage_functions(*structure)
        node_rows, P, lbw, ubw = self._nodes(prob, stages[2]["rows"], q_grasp)
        W0 = self._guess_from_plan(prob, warm_start) if warm_start is not None else self.initial_guess(prob, q_grasp)
        W, stats = self._solvers.solve(
            structure, stages, node_rows, W0, lbw, ubw, P, t0, "pickup", max_iter, verbose, threads
        )
        return self._unpack(prob, W, stats)

    # ---------------------------------------------------------------------------------------------------------
    def _nodes(self, prob: PickupProblem, groups: dict, q_grasp):
        """Per node: active rows, parameters (NPAR, N) and variable bounds (NW, N)."""
        N, phase = prob.n_nodes, prob.phase_of_nodes
        grasp, carried = phase >= 1, phase >= 2
        lbw, ubw = np.full((NW, N), -1e3), np.full((NW, N), 1e3)
        qi, vi = W_IDX["q"], W_IDX["v"]
        q_lo, q_hi, v_max = self.model.state_bounds(base_rate=5.0)
        lbw[qi], ubw[qi] = q_lo[:, None], q_hi[:, None]
        lbw[vi], ubw[vi] = -v_max[:, None], v_max[:, None]
        lbw[qi, 0] = ubw[qi, 0] = prob.q0  # starts at rest in the given configuration, ends at rest
        lbw[vi, 0] = ubw[vi, 0] = lbw[vi, -1] = ubw[vi, -1] = 0.0
        lbw[W_IDX["dt"]], ubw[W_IDX["dt"]] = prob.dt_bounds
        box = np.asarray(prob.box_pos, float)
        hands, pbi, vbi, fbi = W_IDX["w_hands"], W_IDX["pb"], W_IDX["vb"], W_IDX["fb"]
        hand_limit = np.tile(np.r_[[prob.hand_force_max] * 3, [prob.hand_moment_max] * 3], 2)
        lbw[hands], ubw[hands] = -hand_limit[:, None], hand_limit[:, None]
        for k in range(N):
            if not grasp[k]:
                lbw[hands, k] = ubw[hands, k] = 0.0  # no hand wrench before the grasp
            elif not carried[k]:  # gripping a resting box: the palms take up its weight step by step
                share = (k - prob.n_reach + 1) / (prob.n_grasp + 1) * prob.box_mass * 9.81 / 2
                for j in (0, 6):
                    lbw[hands.start + j + 2, k], ubw[hands.start + j + 2, k] = -1.2 * share, -0.8 * share
                    lbw[hands.start + j, k], ubw[hands.start + j, k] = -5.0, 5.0
            if carried[k]:
                lbw[fbi, k] = ubw[fbi, k] = 0.0  # lifted: no support force
                lbw[pbi.start + 2, k] = box[2]  # never below its support
            else:
                lbw[pbi, k] = ubw[pbi, k] = box  # resting on its support
                lbw[vbi, k] = ubw[vbi, k] = 0.0
                lbw[fbi.start + 2, k] = 0.0
        lbw[vbi, -1] = ubw[vbi, -1] = 0.0
        lbw[pbi.start + 2, -1] = box[2] + prob.lift  # lifted by `lift` at the end
        lbw[W_IDX["s"]], ubw[W_IDX["s"]] = -0.05, 0.05
        sole0 = np.concatenate([self._sole_terms(prob.q0, f) for f in SOLES])
        kf = self._keyframes(prob, q_grasp)
        P = np.zeros((NPAR, N))
        P[P_IDX["mb"]] = prob.box_mass
        P[P_IDX["sole0"]] = sole0[:, None]
        P[P_IDX["offsets"]] = np.asarray(prob.grasp_offsets, float).ravel()[:, None]
        P[P_IDX["feet_mid"]] = (0.5 * (sole0[0:2] + sole0[6:8]))[:, None]
        P[P_IDX["base_height"]] = prob.base_height
        P[P_IDX["yaw0"]] = prob.q0[5]
        P[P_IDX["box_z_target"]] = box[2] + prob.lift
        P[P_IDX["dt_nominal"]] = prob.dt
        P[P_IDX["arm_ref"]] = np.where(grasp[None], kf["grasp"][ARMS, None], prob.q0[ARMS, None])
        P[P_IDX["lifted"]] = carried.astype(float)
        P[P_IDX["hold"]] = (phase == 3).astype(float)
        if prob.grip_mu is not None:  # the normal force that carries the box's weight share, reached at the lift
            full = prob.box_mass * 9.81 / (2 * prob.grip_mu)
            P[P_IDX["grip_min"]] = np.clip((np.arange(N) - prob.n_reach + 1) / (prob.n_grasp + 1), 0, 1) * full
        node_rows = []
        for k in range(N):
            rows = [groups[g] for g in ("momentum", "soles", "cones", "self_collision")]
            if k > 0:
                rows += [groups["dynamics"], groups["box_dynamics"]]
                if phase[k] == phase[k - 1]:
                    rows.append(groups["dt_tie"])
            if grasp[k]:
                rows += [groups[g] for g in ("grasp", "grip", "wrist_torque") if g in groups]
            elif "palms_out" in groups:
                rows += [groups["palms_out"]] + ([groups["palms_out_mid"]] if k > 0 else [])
            if "keep_out" in groups:
                rows += [groups["keep_out"]] + ([groups["keep_out_mid"]] if k > 0 else [])
            node_rows.append(np.concatenate(rows))
        return node_rows, P, lbw, ubw

    def _sole_terms(self, q: np.ndarray, f: str) -> np.ndarray:
        R = np.array(self.model.frame_rotation(f)(q))
        return np.concatenate([np.array(self.model.frame_position(f)(q)).ravel(), [R[0, 2], R[1, 2], R[1, 0]]])

    @staticmethod
    def _keyframes(prob: PickupProblem, q_grasp) -> dict[str, np.ndarray]:
        kf = {"grasp": prob.q0, **dict(prob.keyframes)}
        if q_grasp is not None:
            kf["grasp"] = np.asarray(q_grasp, float)
        return kf

    def initial_guess(self, prob: PickupProblem, q_grasp=None) -> np.ndarray:
        """The keyframe warm start: the reach blends start -> pre-grasp -> grasp, the grasp holds it, the lift
        blends grasp -> lifted (the box rising with it), the hold stays lifted; soles share the weight, the hands
        carry the box once it is lifted."""
        N, phase = prob.n_nodes, prob.phase_of_nodes
        kf = self._keyframes(prob, q_grasp)
        pre, grasp_q = kf.get("pre_grasp", kf["grasp"]), kf["grasp"]
        lifted = kf.get("lifted", grasp_q)
        W0 = np.zeros((NW, N))
        box = np.asarray(prob.box_pos, float)
        reach = np.flatnonzero(phase == 0)
        lift = np.flatnonzero(phase == 2)
        W0[W_IDX["q"], phase == 1] = grasp_q[:, None]
        for i, k in enumerate(reach):
            a = i / max(len(reach) - 1, 1)  # start -> pre-grasp over 70 % of the reach, then -> grasp
            q_a, q_b, s = (prob.q0, pre, a / 0.7) if a <= 0.7 else (pre, grasp_q, (a - 0.7) / 0.3)
            W0[W_IDX["q"], k] = (1 - s) * q_a + s * q_b
        for i, k in enumerate(lift):
            a = (i + 1) / len(lift)
            W0[W_IDX["q"], k] = (1 - a) * grasp_q + a * lifted
            W0[W_IDX["pb"], k] = box + [0.0, 0.0, a * prob.lift]
        for k in np.flatnonzero(phase == 3):
            W0[W_IDX["q"], k] = lifted
            W0[W_IDX["pb"], k] = box + [0.0, 0.0, prob.lift]
        W0[W_IDX["pb"], phase <= 1] = box[:, None]
        W0[W_IDX["dt"]] = prob.dt
        dts = W0[W_IDX["dt"].start]
        W0[W_IDX["v"], 1:] = np.diff(W0[W_IDX["q"]], axis=1) / dts[None, 1:]
        W0[W_IDX["v"], -1] = 0.0
        weight = (self.model.mass + prob.box_mass * (phase >= 2)) * 9.81
        W0[W_IDX["w_soles"].start + 2] = W0[W_IDX["w_soles"].start + 8] = weight / 2
        W0[W_IDX["w_hands"].start + 2, phase >= 2] = W0[W_IDX["w_hands"].start + 8, phase >= 2] = (
            -prob.box_mass * 9.81 / 2
        )
        W0[W_IDX["fb"].start + 2, phase <= 1] = prob.box_mass * 9.81
        return W0

    def _guess_from_plan(self, prob: PickupProblem, plan: Plan) -> np.ndarray:
        """The decision vectors of ``plan`` (same node count)."""
        N = prob.n_nodes
        if plan.n_nodes != N:
            raise ValueError(f"warm start has {plan.n_nodes} nodes; the problem has {N}")
        W0 = np.zeros((NW, N))
        W0[W_IDX["q"]], W0[W_IDX["v"]], W0[W_IDX["h"]] = plan.q.T, plan.v.T, plan.h.T
        for key, frames in (("w_soles", SOLES), ("w_hands", HANDS)):
            W0[W_IDX[key]] = np.concatenate(
                [np.concatenate([plan.forces[f], plan.moments[f]], axis=1) for f in frames], 1
            ).T
        W0[W_IDX["pb"]] = (plan.objects[prob.box_name][:, :3] + [0.0, 0.0, prob.box_half_height]).T
        W0[W_IDX["vb"]] = np.asarray(plan.parameters.get("box_velocity", np.zeros((N, 3)))).T
        W0[W_IDX["fb"].start + 2, prob.phase_of_nodes <= 1] = prob.box_mass * 9.81
        W0[W_IDX["dt"]] = node_timesteps(plan.t)
        return W0

    def _unpack(self, prob: PickupProblem, W: np.ndarray, stats: SolverStats) -> Plan:
        N = prob.n_nodes
        t = node_times(W[W_IDX["dt"]])
        ws, wh, pb = W[W_IDX["w_soles"]], W[W_IDX["w_hands"]], W[W_IDX["pb"]]
        forces = {f: ws[6 * k : 6 * k + 3].T for k, f in enumerate(SOLES)}
        forces.update({f: wh[6 * k : 6 * k + 3].T for k, f in enumerate(HANDS)})
        moments = {f: ws[6 * k + 3 : 6 * k + 6].T for k, f in enumerate(SOLES)}
        moments.update({f: wh[6 * k + 3 : 6 * k + 6].T for k, f in enumerate(HANDS)})
        bounds = np.cumsum([0, prob.n_reach, prob.n_grasp, prob.n_lift, prob.n_hold])
        return Plan(
            t=t,
            q=W[W_IDX["q"]].T,
            v=W[W_IDX["v"]].T,
            h=W[W_IDX["h"]].T,
            forces=forces,
            moments=moments,
            objects={prob.box_name: np.concatenate([pb.T - [0, 0, prob.box_half_height], np.zeros((N, 3))], 1)},
            phases=[(PHASES[k], int(bounds[k]), int(bounds[k + 1])) for k in range(4)],
            parameters={
                "primitive": "pickup",
                "box_mass": prob.box_mass,
                "lift": prob.lift,
                "mu": prob.mu,
                "box_velocity": W[W_IDX["vb"]].T.tolist(),
                "grasp_slack_max": float(np.abs(W[W_IDX["s"]]).max()),
            },
            solver=stats,
        )


def pickup_from_scenario(
    env,
    box_mass: float | None = None,
    standoff: float = 0.35,
    avoid_collisions: bool = True,
    approach: float = 0.08,
    table_margin: float = 0.03,
    **kw,
):
    """The pick-up primitive in a scenario env (S2: the box on the table; S1: the box on the floor): the robot
    stands ``standoff`` [m] behind the box's grasp line, facing it along +x, palms on the box's side faces.
    Returns ``(problem, q_grasp)``. The problem carries the keyframe warm start from ``perception.retarget``:
    pre-grasp (palms ``approach`` [m] outside the side faces), grasp and lifted.

    ``avoid_collisions`` (default) keeps the arm, torso and pelvis spheres out of the box (at its planned pose)
    and the table top, and the palms out of the box before the grasp: eq. (5) as hard constraints. The table top is
    grown by ``table_margin`` [m] on every side: eq. (5) holds at the nodes and half nodes only, and a tracked arm
    lags its plan by a centimetre or two; a wrist that touches the table drags on it and the hands arrive late."""
    from locoman.perception.retarget import Retargeter, RetargetTargets

    model = G1Symbolic()
    box = env.scenario.object(env.scenario.manipulated_box)
    b = env.model.body(box.name).id
    centre = env.data.xpos[b] + np.array([0.0, 0.0, box.size[2] / 2])
    half_y = box.size[1] / 2 + c.HAND_SPHERE_RADIUS
    offsets = np.array([[0.0, half_y, 0.0], [0.0, -half_y, 0.0]])
    # Bent knees, as for walking: straight knees are a kinematic singularity that the tracking QP cannot steer.
    q0 = standing_q0(model, x=centre[0] - standoff, y=centre[1])
    soles = {
        f: np.array(model.frame_position(s)(q0)).ravel()
        for f, s in (("left_foot", "left_sole"), ("right_foot", "right_sole"))
    }
    ik = Retargeter()
    lift = kw.get("lift", PickupProblem.lift)

    def keyframe(out: float, up: float, initial=None):
        """IK with the palm *surface points* ``out`` [m] outside the side faces and ``up`` [m] above the grasp."""
        palms = {}
        for hand, side in (("left_hand", 1.0), ("right_hand", -1.0)):
            normal = np.array([0.0, side, 0.0])  # outward normal of the box's side face
            palms[hand] = (centre + (box.size[1] / 2 + out) * normal + [0.0, 0.0, up], normal)
        targets = RetargetTargets(palms, soles, {k: v[:2] for k, v in soles.items()}, {k: 0.0 for k in soles}, 0.0, {})
        res = ik.solve(targets, initial_qpos=initial)
        return G1Symbolic.from_mujoco(res.qpos), res.qpos

    q_grasp, qpos = keyframe(0.0, 0.0)
    q_pre, _ = keyframe(approach, 0.0, qpos)
    q_lifted, _ = keyframe(0.0, lift, qpos)
    obstacles = [Obstacle(box.name, tuple(centre), tuple(np.asarray(box.size) / 2), moves_with_box=True)]
    for obj in env.scenario.objects:
        if isinstance(obj, TableObject):
            t = obj.top_size
            half = np.asarray(t) / 2 + table_margin
            obstacles.append(Obstacle(obj.name, (*obj.pos, obj.height - t[2] / 2), tuple(half)))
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
        keyframes=(("pre_grasp", q_pre), ("grasp", q_grasp), ("lifted", q_lifted)),
        **kw,
    )
    return problem, q_grasp
