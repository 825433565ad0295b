"""The S2 trolley as a planar rigid body for the TO: its mass properties from the env's MJCF, the semi-implicit
dynamics of eq. (1) under the handle wrenches, and the nonholonomic chassis contact of eq. (7).

State and frames
----------------
The planar state of the chassis body (MuJoCo body ``TrolleyObject.name``, its origin on the floor under the
platform centre, see ``envs.scene``) is

    x = (px, py, yaw, vx, vy, yaw_rate)    world frame, body origin: [m, m, rad, m/s, m/s, rad/s]

``e_x = (cos yaw, sin yaw)`` is the chassis heading (the push direction, the handle is at -x), ``e_y`` its left.
Points given in the chassis frame (CoM, rear-axle midpoint, wheels, grasp points) are planar offsets from the
body origin; a point ``r`` moves with ``v + yaw_rate * perp(R r)``, ``perp(a) = (-a_y, a_x)``.

Chassis contact (eq. (7) with (2a), (2c), (2d))
-----------------------------------------------
The chassis patch contact holds by construction in the planar model: the chassis frame stays at floor height
(eq. (2a) with zero slack, the tyres' few-mm soft-contact sink aside), level (eq. (2c): roll = pitch = 0) and
does not roll or pitch (eq. (2d)); the vertical handle forces, the pitch/roll moments and gravity are taken by
the wheels' normal forces, which the planar model does not need. Eq. (7a), zero lateral velocity of the rear
axle in the chassis frame, is a row (:meth:`TrolleyModel.stage_rows`), and its reaction is one lateral ground
force ``f_lat`` [N] along ``e_y`` at the rear-axle midpoint, a decision variable (the constraint's multiplier).
Eq. (7b), zero longitudinal ground force, holds for ideal wheels; the MJCF's wheels have spin inertia (sphere
tyre + rim + joint armature) and spin damping, so the ground pushes each wheel back along ``e_x`` with what
spins it up against its damping:

    f_i = -(I_spin / r^2 * d/dt v_long_i + d_spin / r^2 * v_long_i) e_x,   v_long_i = e_x . v - y_i yaw_rate

(``y_i`` the wheel's lateral offset). With the S2 values that is ``4 I_spin / r^2`` = 0.59 kg of extra inertia
along the heading (7 % of the 8.04 kg) and a drag of 2.2 N per m/s: a 25 N push covers 1.33 m in 1 s instead of
1.55 m with ideal wheels (MuJoCo: 1.33 m). ``dataclasses.replace(model, wheel_spin_mass=(0,)*4,
wheel_damping=(0,)*4)`` gives the paper's ideal eq. (7b).

Assumptions (ideal caster and axle):

* the front casters are aligned with their wheel's motion and carry no lateral force (a frictionless swivel
  with trail turns the wheel into its motion, so the wheel can only push along it); their wheels' spin drag is
  taken along ``e_x`` (the misalignment ``yaw_rate * wheelbase / speed`` reaches 0.12 rad in the turning test and
  tilts that ~1 N drag by that angle only). The rear axle alone takes the lateral constraint force. Measured in
  MuJoCo: casters that start straight need ~0.2 s to swing into a turn and resist the yaw like fixed wheels
  meanwhile (a turn from rest: 1.96 cm, 0.014 rad off after 1 s; the same turn begun while rolling: 0.72 cm,
  0.005 rad);
* the casters' swivel inertia, armature and damping are neglected (their bodies are counted rigidly with the
  chassis in the mass and yaw inertia);
* the tyres roll without slipping: MuJoCo's soft contacts let the rear axle creep sideways at <= 4.3 mm/s in
  the turning tests (``tests/test_planner_trolley.py``).

Momentum and discretization (eq. (1), semi-implicit like the robot's)
-------------------------------------------------------------------
Like the robot's centroidal momentum, the trolley's momentum is a node variable, so that the dynamics rows are
linear in node k-1 with constant coefficients (``transcription.SeparableNLP``: ``dg_k/dw_{k-1}`` must not depend
on any variable):

    h = (P, Lambda) (3,):  P = M v_c + sigma e_x  world [N s],   Lambda = I_c w - sum_i (y_i - c_y) sigma_i  [N m s]

with ``v_c = v + w perp(R c_b)`` the CoM velocity, ``w = yaw_rate``, ``sigma_i = I_spin / r^2 * v_long_i`` the
wheels' spin momentum (per wheel, ``sigma`` their sum) and ``c_b = (c_x, c_y)`` the CoM offset. The wheels' ground
forces ``f_i = -(d sigma_i / dt + d_spin / r^2 v_long_i) e_x`` move into the momentum; ``d/dt (sigma e_x)`` leaves
``sigma w e_y``, a lateral term. With ``+`` node k and ``-`` node k-1:

    h+ = H(x+)                                                                                   (definition)
    P+ = P- + dt (sum_j f_j + (f_lat + sigma+ w+) e_y+ - D+ e_x+)                                (eq. (1a))
    Lambda+ = Lambda- + dt (sum_j (r_j - c) x f_j + tau_z
                      + (r_axle - c) x f_lat e_y+ + sum_i (y_i - c_y) d_i v_long_i)
    (p+, yaw+) = (p-, yaw-) + dt (v+, w+)                                                        (eq. (1b))
    e_y+ . v+ + w+ e_y+ . perp(R+ r_axle) = 0                                                    (eq. (7a))

(``D = sum_i d_spin / r^2 v_long_i``): exact momentum balances discretized with every force at node k.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import casadi as cs
import mujoco
import numpy as np

from locoman.envs.scene import object_joint_name
from locoman.tasks.spec import TrolleyObject

NX = 6  # planar state (px, py, yaw, vx, vy, yaw_rate)
NH = 3  # momentum (P_x, P_y, Lambda)
STAGE_ROWS = (
    "momentum_def_x",  # h = H(x) [N s]
    "momentum_def_y",
    "yaw_momentum_def",  # [N m s]
    "momentum_x",  # eq. (1a), world [N s]
    "momentum_y",
    "yaw_momentum",  # eq. (1a), about the CoM [N m s]
    "position_x",  # eq. (1b) [m]
    "position_y",
    "yaw",  # eq. (1b) [rad]
    "rear_axle_lateral_velocity",  # eq. (7a), chassis frame [m/s]
)
NODE0_ROWS = (0, 1, 2, 9)  # rows without node k-1: the first node's (its state is given or free)


@dataclass(frozen=True)
class TrolleyModel:
    """Mass properties and geometry of the trolley for the planar model; all points in the chassis frame [m].

    mass: subtree mass of the chassis body (chassis, casters, wheels) [kg]; yaw_inertia: its inertia about the
    vertical axis through its CoM [kg m^2] (casters at zero swivel, counted as rigid); com: planar CoM offset
    from the body origin; com_height [m] (for reference: not used by the planar dynamics); rear_axle: midpoint
    of the fixed-axle wheels; grasp_points: left and right palm points on the handle (x, y, z), shape (2, 3);
    handle_axis: (x, z) of the handle bar's axis (the bar runs along y) and handle_radius [m], for the outward
    normal at a palm that pushes on it (:meth:`handle_normal`) and what stays off it (None: unknown, a model built
    by hand);
    wheel_pos: wheel centres (x, y), fixed-axle wheels first; wheel_radius [m]; wheel_spin_mass: ``(I_spin +
    armature) / r^2`` per wheel [kg]; wheel_damping: spin joint damping ``/ r^2`` per wheel [N s/m]; fixed_axle:
    per wheel, whether it is on the rear axle (else a caster).
    """

    name: str
    mass: float
    yaw_inertia: float
    com: tuple[float, float]
    com_height: float
    rear_axle: tuple[float, float]
    grasp_points: tuple[tuple[float, float, float], ...]
    wheel_pos: tuple[tuple[float, float], ...]
    wheel_radius: float
    wheel_spin_mass: tuple[float, ...]
    wheel_damping: tuple[float, ...]
    fixed_axle: tuple[bool, ...]
    handle_axis: tuple[float, float] | None = None
    handle_radius: float | None = None

    # ----------------------------------------------------------------------------------------------------------
    # Construction from the env.
    # ----------------------------------------------------------------------------------------------------------
    @classmethod
    def from_env(cls, env, name: str | None = None) -> TrolleyModel:
        """From a trolley env (``gymnasium.make("G1Trolley-v0").unwrapped``): its compiled model and the
        scenario's :class:`TrolleyObject` (the one named ``name``, or the only one)."""
        trolleys = [o for o in env.scenario.objects if isinstance(o, TrolleyObject)]
        if name is not None:
            trolleys = [o for o in trolleys if o.name == name]
        if len(trolleys) != 1:
            names = [o.name for o in env.scenario.objects if isinstance(o, TrolleyObject)]
            raise ValueError(f"scenario {env.scenario.name!r}: trolley {name!r} not found once; trolleys: {names}")
        return cls.from_model(env.model, trolleys[0])

    @classmethod
    def from_model(cls, model: mujoco.MjModel, spec: TrolleyObject) -> TrolleyModel:
        """From the compiled MuJoCo model and the trolley's spec (name, wheel radius, handle grasp points).

        The subtree's bodies are placed at ``qpos0`` (casters at zero swivel); each body's inertia is rotated
        into the chassis frame and moved to the subtree CoM (parallel-axis theorem). Wheels are the subtree's
        bodies with a horizontal hinge (the spin joint); a wheel whose parent is the chassis is on the rear axle,
        the others hang on casters.
        """
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.name)
        if bid < 0:
            roots = [model.body(b).name for b in range(1, model.nbody) if model.body_parentid[b] == 0]
            raise KeyError(f"no body {spec.name!r} in the model; bodies on the world: {roots}")
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        R0, p0 = data.xmat[bid].reshape(3, 3), data.xpos[bid]

        def in_subtree(b: int) -> bool:
            while b > 0:
                if b == bid:
                    return True
                b = model.body_parentid[b]
            return False

        bodies = [b for b in range(model.nbody) if in_subtree(b)]
        masses = model.body_mass[bodies]  # (nb,)
        com_b = (data.xipos[bodies] - p0) @ R0  # (nb, 3) chassis frame
        mass = float(masses.sum())
        if not np.isclose(mass, model.body_subtreemass[bid]):
            raise RuntimeError(f"subtree mass {mass} != body_subtreemass {model.body_subtreemass[bid]}")
        com = masses @ com_b / mass
        izz = 0.0
        for b, mb, rb in zip(bodies, masses, com_b, strict=True):
            Rb = R0.T @ data.ximat[b].reshape(3, 3)
            izz += (Rb @ np.diag(model.body_inertia[b]) @ Rb.T)[2, 2] + mb * float(np.sum((rb - com)[:2] ** 2))

        r = spec.wheel_radius
        wheels = []  # (fixed_axle, pos (2,), spin_mass, damping)
        for j in range(model.njnt):
            b = model.jnt_bodyid[j]
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or not in_subtree(b):
                continue
            axis = data.xmat[b].reshape(3, 3) @ model.jnt_axis[j]  # the joint axis is in the body frame
            if abs(axis[2]) > 1e-9:  # a caster swivel
                continue
            Rb = data.ximat[b].reshape(3, 3)
            i_spin = float(axis @ (Rb @ np.diag(model.body_inertia[b]) @ Rb.T) @ axis)
            dof = model.jnt_dofadr[j]
            fixed = model.body_parentid[b] == bid
            pos = ((data.xpos[b] - p0) @ R0)[:2]
            wheels.append((not fixed, fixed, pos, (i_spin + model.dof_armature[dof]) / r**2, model.dof_damping[dof]))
        if not any(w[1] for w in wheels):
            raise RuntimeError(f"trolley {spec.name!r}: no wheel on a fixed axle (hinge with a horizontal axis)")
        wheels.sort(key=lambda w: w[0])  # fixed-axle wheels first, else in model order
        rear = np.mean([w[2] for w in wheels if w[1]], axis=0)
        return cls(
            name=spec.name,
            mass=mass,
            yaw_inertia=float(izz),
            com=(float(com[0]), float(com[1])),
            com_height=float(com[2]),
            rear_axle=(float(rear[0]), float(rear[1])),
            grasp_points=tuple(tuple(float(v) for v in g) for g in spec.handle_grasp_points()),
            wheel_pos=tuple((float(w[2][0]), float(w[2][1])) for w in wheels),
            wheel_radius=float(r),
            wheel_spin_mass=tuple(float(w[3]) for w in wheels),
            wheel_damping=tuple(float(w[4] / r**2) for w in wheels),
            fixed_axle=tuple(bool(w[1]) for w in wheels),
            handle_axis=tuple(float(v) for v in spec.handle_grasp_points()[0, [0, 2]]),
            handle_radius=float(spec.handle_radius),
        )

    def with_load(self, mass: float, centre: tuple[float, float], yaw_inertia: float) -> TrolleyModel:
        """The trolley with a rigid load on its deck (the S2 box riding it once placed): ``mass`` [kg] at planar
        ``centre`` (chassis frame [m]) with ``yaw_inertia`` about its own vertical axis [kg m^2] joins the chassis'
        mass, CoM and yaw inertia (parallel-axis theorem). The load is assumed not to slide on the deck (check its
        friction use with the plan's accelerations, :func:`rider_friction_use`)."""
        if not mass > 0:
            raise ValueError(f"a load's mass must be > 0 kg, got {mass!r}")
        m0, c0, p = self.mass, np.asarray(self.com), np.asarray(centre, float)
        total = m0 + mass
        com = (m0 * c0 + mass * p) / total
        izz = self.yaw_inertia + m0 * np.sum((c0 - com) ** 2) + yaw_inertia + mass * np.sum((p - com) ** 2)
        return dataclasses.replace(self, mass=total, com=(float(com[0]), float(com[1])), yaw_inertia=float(izz))

    # ----------------------------------------------------------------------------------------------------------
    # Derived values.
    # ----------------------------------------------------------------------------------------------------------
    @property
    def longitudinal_inertia(self) -> float:
        """Inertia against a push along the heading [kg]: the mass plus the wheels' spin inertia ``I / r^2``."""
        return self.mass + sum(self.wheel_spin_mass)

    def grasp_points_world(self, x) -> np.ndarray:
        """Grasp points (2, 3) world [m] at planar state ``x`` (numpy); the handle's height is fixed."""
        R = _rot(x[2])
        g = np.asarray(self.grasp_points)
        return np.column_stack([np.asarray(x[:2]) + g[:, :2] @ R.T, g[:, 2]])

    def handle_normal(self, point) -> np.ndarray:
        """The handle bar's outward unit normal (3,), chassis frame, towards ``point`` (chassis frame [m], e.g. a palm
        sphere's centre against the bar): the direction from the bar's axis, across it (in the chassis xz plane)."""
        if self.handle_axis is None:
            raise ValueError(f"trolley {self.name!r}: the handle's axis is unknown (build the model with from_model)")
        n = np.array([point[0] - self.handle_axis[0], 0.0, point[2] - self.handle_axis[1]])
        if np.linalg.norm(n) < 1e-6:
            raise ValueError(f"trolley {self.name!r}: the point {tuple(point)} is on the handle's axis, no normal")
        return n / np.linalg.norm(n)

    def grasp_points_world_sx(self, x: cs.SX) -> list[cs.SX]:
        """Grasp points world [m] (each (3,)) at the symbolic planar state ``x``: the palm targets of a handle
        contact (eq. (4))."""
        c, s = cs.cos(x[2]), cs.sin(x[2])
        return [cs.vertcat(x[0] + c * g[0] - s * g[1], x[1] + s * g[0] + c * g[1], g[2]) for g in self.grasp_points]

    # ----------------------------------------------------------------------------------------------------------
    # The TO stage: eq. (1) and eq. (7a).
    # ----------------------------------------------------------------------------------------------------------
    def _wheel_sums(self) -> tuple[float, float, float, float]:
        """(sum m_i, sum m_i y_i, S1 = sum m_i (y_i - c_y), S2 = sum m_i y_i (y_i - c_y)) of the spin masses."""
        y = np.array([p[1] for p in self.wheel_pos])
        m = np.asarray(self.wheel_spin_mass)
        cy = self.com[1]
        return float(m.sum()), float(m @ y), float(m @ (y - cy)), float(m @ (y * (y - cy)))

    def momentum(self, x):
        """h = (P_x, P_y, Lambda) (3,) of planar state ``x`` (numpy or casadi): linear momentum of the CoM plus the
        wheels' spin momentum along the heading, world [N s]; yaw momentum about the CoM with the wheels'
        differential spin [N m s] (module docstring)."""
        lib = cs if isinstance(x, cs.SX | cs.MX) else np
        c, s = lib.cos(x[2]), lib.sin(x[2])
        cx, cy = self.com
        u = c * x[3] + s * x[4]  # e_x . v
        m_tot, m_y, S1, S2 = self._wheel_sums()
        sigma = m_tot * u - m_y * x[5]
        # perp(R c_b) = (-(s cx + c cy), c cx - s cy)
        px = self.mass * (x[3] - x[5] * (s * cx + c * cy)) + sigma * c
        py = self.mass * (x[4] + x[5] * (c * cx - s * cy)) + sigma * s
        lam = (self.yaw_inertia + S2) * x[5] - S1 * u
        return cs.vertcat(px, py, lam) if lib is cs else np.array([px, py, lam])

    def stage_rows(self, x, x_prev, h, h_prev, f_handles, f_lat, dt, tau_z=0.0) -> cs.SX:
        """The 10 equality rows (all = 0, names and units in :data:`STAGE_ROWS`) tying node k to node k-1.

        x, x_prev: planar states (6,) of nodes k and k-1; h, h_prev: their momenta (3,) (:meth:`momentum`);
        f_handles: the forces the palms apply at the two grasp points at node k, world [N], (6,) = (left xyz,
        right xyz) or (3, 2) (z is taken by the wheels and does not enter); f_lat: the rear axle's lateral ground
        force along ``e_y`` at node k [N] (eq. (7a)'s multiplier); dt: time step [s]; tau_z: the palms' total
        vertical moment at node k, world [N m]. Rows are nonlinear in node k and linear in node k-1 with constant
        coefficients; node 0 uses :data:`NODE0_ROWS`.
        """
        f = cs.reshape(cs.vec(f_handles), 3, 2)
        th, v, w = x[2], x[3:5], x[5]
        cth, sth = cs.cos(th), cs.sin(th)
        R = cs.vertcat(cs.horzcat(cth, -sth), cs.horzcat(sth, cth))
        ex, ey = R[:, 0], R[:, 1]

        def cross(a, b):
            return a[0] * b[1] - a[1] * b[0]

        cb = np.asarray(self.com)
        u = ex.T @ v
        m_tot, m_y, _, _ = self._wheel_sums()
        sigma = m_tot * u - m_y * w
        damp = sum(d * (u - p[1] * w) for p, d in zip(self.wheel_pos, self.wheel_damping, strict=True))
        force = f[:2, 0] + f[:2, 1] + (f_lat + sigma * w) * ey - damp * ex
        moment = tau_z + cross(R @ cs.DM(np.asarray(self.rear_axle) - cb), f_lat * ey)
        for j, g in enumerate(self.grasp_points):
            moment += cross(R @ cs.DM(np.asarray(g[:2]) - cb), f[:2, j])
        for p, d in zip(self.wheel_pos, self.wheel_damping, strict=True):
            moment += (p[1] - cb[1]) * d * (u - p[1] * w)
        lateral = ey.T @ v + w * (ey.T @ cs.vertcat(-(R @ cs.DM(self.rear_axle))[1], (R @ cs.DM(self.rear_axle))[0]))
        return cs.vertcat(
            h - self.momentum(x),
            h - h_prev - dt * cs.vertcat(force, moment),
            x[:3] - x_prev[:3] - dt * x[3:6],
            lateral,
        )

    def stage_function(self) -> cs.Function:
        """``(x, x_prev, h, h_prev, f_handles (6,), f_lat, dt, tau_z) -> rows (10,)`` as a casadi Function (SX)."""
        x, xp, f = cs.SX.sym("x", NX), cs.SX.sym("x_prev", NX), cs.SX.sym("f_handles", 6)
        h, hp = cs.SX.sym("h", NH), cs.SX.sym("h_prev", NH)
        fl, dt, tz = cs.SX.sym("f_lat"), cs.SX.sym("dt"), cs.SX.sym("tau_z")
        names = ["x", "x_prev", "h", "h_prev", "f_handles", "f_lat", "dt", "tau_z"]
        rows = self.stage_rows(x, xp, h, hp, f, fl, dt, tz)
        return cs.Function(f"{self.name}_stage", [x, xp, h, hp, f, fl, dt, tz], [rows], names, ["rows"])


# --------------------------------------------------------------------------------------------------------------
# Numerics: the same model integrated step by step, and the consistency figure of eq. (7a).
# --------------------------------------------------------------------------------------------------------------
class TrolleyRollout(NamedTuple):
    """t (T+1,) [s]; x (T+1, 6) planar states; h (T+1, 3) momenta; f_handles (T+1, 2, 3) world [N] and f_lat
    (T+1,) [N] at each node (node 0: zeros, it has no step into it)."""

    t: np.ndarray
    x: np.ndarray
    h: np.ndarray
    f_handles: np.ndarray
    f_lat: np.ndarray


def _rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _perp(a: np.ndarray) -> np.ndarray:
    return np.array([-a[1], a[0]])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def simulate(model: TrolleyModel, x0, force_fn, dt: float, T: int, tol: float = 1e-13) -> TrolleyRollout:
    """Integrate the planar model for ``T`` steps of ``dt`` [s] from ``x0`` (6,).

    force_fn: ``(t [s], x (6,)) -> f_handles (2, 3)`` world [N] (left, right grasp point), evaluated at the new
    node like every force of eq. (1). Each step solves the KKT system of the momentum balances and eq. (7a) for
    the new velocities and the rear axle's lateral force (the constraint's multiplier), linear once the new
    node's rotation, ``sigma w`` and the forces are fixed at the current estimate; it repeats until the estimate
    stops changing (``tol``): a fixed point of the rows of :meth:`TrolleyModel.stage_rows`.
    """
    M, Ic = model.mass, model.yaw_inertia
    cb, ra = np.asarray(model.com), np.asarray(model.rear_axle)
    G = np.asarray(model.grasp_points)[:, :2]
    ys = np.array([p[1] for p in model.wheel_pos])
    ds = np.asarray(model.wheel_damping)
    m_tot, m_y, S1, S2 = model._wheel_sums()
    X, H = np.zeros((T + 1, NX)), np.zeros((T + 1, NH))
    F, L = np.zeros((T + 1, 2, 3)), np.zeros(T + 1)
    X[0] = np.asarray(x0, float)
    H[0] = model.momentum(X[0])
    for k in range(1, T + 1):
        xe = X[k - 1].copy()  # estimate of node k
        for _ in range(100):
            R = _rot(xe[2])
            ex, ey = R[:, 0], R[:, 1]
            cw = R @ cb
            f = np.asarray(force_fn(k * dt, xe), float).reshape(2, 3)
            sigma_w = (m_tot * (ex @ xe[3:5]) - m_y * xe[5]) * xe[5]
            # Unknowns y = (v (2), w, f_lat): A y = b.
            A, b = np.zeros((4, 4)), np.zeros(4)
            # P(x) - dt (f_lat e_y - D e_x) = P- + dt (sum f + sigma w e_y); P(x), D linear in (v, w) at fixed yaw.
            A[:2, :2] = M * np.eye(2) + (m_tot + dt * ds.sum()) * np.outer(ex, ex)
            A[:2, 2] = M * _perp(cw) - (m_y + dt * ds @ ys) * ex
            A[:2, 3] = -dt * ey
            b[:2] = H[k - 1, :2] + dt * (f[:, :2].sum(0) + sigma_w * ey)
            # Lambda(x) - dt ((r_axle - c) x f_lat e_y + sum (y_i - c_y) d_i v_long_i) = Lambda- + dt moments.
            dy = ds * (ys - cb[1])
            A[2, :2] = (-S1 - dt * dy.sum()) * ex
            A[2, 2] = Ic + S2 + dt * dy @ ys
            A[2, 3] = -dt * _cross(R @ (ra - cb), ey)
            b[2] = H[k - 1, 2] + dt * sum(_cross(R @ (G[j] - cb), f[j, :2]) for j in range(2))
            # Eq. (7a): e_y . v + w e_y . perp(R r_axle) = 0.
            A[3, :2], A[3, 2] = ey, ey @ _perp(R @ ra)
            y = np.linalg.solve(A, b)
            xn = np.concatenate([X[k - 1, :3] + dt * y[:3], y[:3]])
            done = np.max(np.abs(xn - xe)) < tol
            xe = xn
            if done:
                break
        X[k], H[k], L[k] = xe, model.momentum(xe), y[3]
        F[k] = np.asarray(force_fn(k * dt, xe), float).reshape(2, 3)
    return TrolleyRollout(dt * np.arange(T + 1), X, H, F, L)


def rear_axle_lateral_speed(model: TrolleyModel, x: np.ndarray) -> np.ndarray:
    """Lateral velocity of the rear-axle midpoint in the chassis frame [m/s], (T,) for planar states ``x``
    (T, 6): eq. (7a)'s residual along a trajectory (the consistency report's "chassis lateral velocity")."""
    x = np.atleast_2d(x)
    ra = np.asarray(model.rear_axle)
    out = np.empty(len(x))
    for k, xk in enumerate(x):
        R = _rot(xk[2])
        out[k] = R[:, 1] @ (xk[3:5] + xk[5] * _perp(R @ ra))
    return out


def rider_friction_use(x: np.ndarray, t: np.ndarray, centre: tuple[float, float], mu: float) -> float:
    """The friction a load riding the deck at ``centre`` (chassis frame [m]) needs to keep up with the trolley's
    planar states ``x`` (T, 6) at node times ``t`` (T,) [s], as a share of its friction cone: max over the
    intervals of ``|a_h| / (mu g)``, ``a_h`` the horizontal acceleration of that deck point (backward differences
    of the velocities, eq. (1)'s implicit Euler: ``a_o + alpha x r - omega^2 r``). <= 1: the load does not slide."""
    x, t = np.atleast_2d(x), np.asarray(t, float)
    dt = np.diff(t)
    a_o, alpha = np.diff(x[:, 3:5], axis=0) / dt[:, None], np.diff(x[:, 5]) / dt
    worst = 0.0
    for k in range(len(dt)):
        r = _rot(x[k + 1, 2]) @ np.asarray(centre, float)
        a = a_o[k] + alpha[k] * _perp(r) - x[k + 1, 5] ** 2 * r
        worst = max(worst, float(np.linalg.norm(a)) / (mu * 9.81))
    return worst


def state_from_data(model: TrolleyModel, mj_model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The planar state (6,) of the trolley in MuJoCo ``data`` (after ``mj_forward`` or a step): body origin
    position and yaw from ``xpos``/``xmat``, velocity from its free joint (world linear velocity of the origin,
    body-frame angular velocity)."""
    bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, model.name)
    jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, object_joint_name(model.name))
    if bid < 0 or jid < 0:
        raise KeyError(f"no body / free joint for trolley {model.name!r} in the model")
    R = data.xmat[bid].reshape(3, 3)
    qv = data.qvel[mj_model.jnt_dofadr[jid] : mj_model.jnt_dofadr[jid] + 6]
    return np.array([*data.xpos[bid][:2], np.arctan2(R[1, 0], R[0, 0]), *qv[:2], (R @ qv[3:6])[2]])
