"""The simulation plumbing shared by the locoman envs: model, control modes, state, observation, rendering.

Task envs (``envs.basket_retrieval``, ``envs.trolley``) only add their stage reward terms; everything else,
including the subtask predicates (``tasks.predicates``), is driven by the :class:`~locoman.tasks.spec.Scenario`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Literal

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from locoman.envs import constants as c
from locoman.envs.cameras import CameraInfo, camera_info
from locoman.envs.g1_model import joint_dof_indices, joint_qpos_indices
from locoman.envs.scene import build_scene_spec, object_joint_name
from locoman.tasks import predicates as P
from locoman.tasks.spec import BasketObject, BoxObject, Scenario, TrolleyObject

ControlMode = Literal["position", "torque", "pd_ff"]
CONTROL_MODES: tuple[str, ...] = ("position", "torque", "pd_ff")
RENDER_MODES: tuple[str, ...] = ("rgb_array", "depth_array", "rgbd_tuple")
RESET_OPTIONS: tuple[str, ...] = ("box_mass", "robot_yaw", "randomize_poses")
RENDER_QUALITIES: tuple[str, ...] = ("fast", "high")
OBS_POS_LIMIT = 100.0  # [m]
OBS_VEL_LIMIT = 200.0  # [m/s] and [rad/s]


@dataclass(frozen=True)
class RewardWeights:
    """Scales of the named reward terms (each term is reported unscaled x weight in ``info['reward_terms']``)."""

    alive: float = 0.1
    upright: float = 0.1
    reach: float = 0.5
    lift: float = 1.0
    place: float = 1.0
    progress: float = 1.0
    success: float = 100.0
    action_rate: float = 0.01


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of a locoman env; override fields with ``dataclasses.replace``.

    ctrl_dt: control period [s] (50 Hz); sim_dt: physics step [s] (500 Hz);
    action_scale: position mode, joint target = stand pose + action_scale * action [rad];
    robot_pos_noise / object_pos_noise: half-width of the uniform xy noise on reset [m];
    robot_yaw_noise / object_yaw_noise: half-width of the uniform yaw noise on reset [rad] (robot: added to the
    requested or sampled initial yaw only when ``randomize_poses``);
    terminate_on_success: end the episode (terminated=True) once ``info['success']`` holds;
    stuck_s: S2 only: a grasped trolley that has not been pushed a further ``tasks.predicates.STUCK_DISTANCE``
    along its heading for this long [s] (before the push is done) is stuck: ``info['failure'] = "trolley_stuck"``
    ends the episode; 0 disables it.
    """

    ctrl_dt: float = c.CTRL_DT
    sim_dt: float = c.SIM_DT
    action_scale: float = 0.5
    robot_pos_noise: float = 0.02
    robot_yaw_noise: float = 0.0
    object_pos_noise: float = 0.02
    object_yaw_noise: float = 0.05
    terminate_on_success: bool = True
    stuck_s: float = 5.0
    reward: RewardWeights = field(default_factory=RewardWeights)

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        n = round(self.ctrl_dt / self.sim_dt)
        if n < 1 or not math.isclose(n * self.sim_dt, self.ctrl_dt, rel_tol=1e-9):
            raise ValueError(f"ctrl_dt={self.ctrl_dt} must be a positive multiple of sim_dt={self.sim_dt}")
        return n

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> EnvConfig:
        """An ``EnvConfig`` from plain data (``dataclasses.asdict``'s layout, ``reward`` a nested mapping), as
        kept in a JSON env spec (Minari datasets, ``gymnasium.make`` from a spec); unknown keys raise."""
        values = dict(values)
        _check_keys("config", values, cls)
        if isinstance(values.get("reward"), Mapping):
            _check_keys("config['reward']", values["reward"], RewardWeights)
            values["reward"] = RewardWeights(**values["reward"])
        return cls(**values)


def _check_keys(what: str, values: Mapping[str, Any], cls) -> None:
    unknown = sorted(set(values) - {f.name for f in fields(cls)})
    if unknown:
        raise ValueError(f"unknown {what} key(s) {unknown}; valid: {[f.name for f in fields(cls)]}")


@dataclass
class EnvState:
    """A snapshot for planning from and restoring to (``get_state`` / ``set_state``)."""

    physics: np.ndarray  # mj_getState(mjSTATE_INTEGRATION)
    progress: np.ndarray  # latched subtask flags, (n_subtasks,)
    prev_action: np.ndarray
    initial_object_pos: dict[str, np.ndarray]
    initial_object_rot: dict[str, np.ndarray]
    box_mass: float
    robot_yaw: float
    push_mark: tuple[float, float] = (0.0, 0.0)  # the trolley-stuck check's last advance (time [s], distance [m])
    task: dict[str, Any] = field(default_factory=dict)  # a task env's own state (``_task_state``)


class G1LocoManipEnv(gymnasium.Env):
    """Base class; see the task envs for the documented spaces, rewards and episode ends.

    A task env sets the class attribute ``scenario`` and defines ``_stage_reward_terms(stage, snapshot) ->
    dict[str, float]``: the dense, already weighted terms of the current stage, with the same keys at every
    stage so that ``info['reward_terms']`` has a fixed layout.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 50}
    scenario: ClassVar[Scenario]

    def __init__(
        self,
        control_mode: ControlMode = "position",
        render_mode: str | None = None,
        camera: str = c.TRACK_CAMERA,
        width: int = 640,
        height: int = 480,
        config: EnvConfig | Mapping[str, Any] | None = None,
        mjcf: str | os.PathLike | None = None,
        render_quality: str = "fast",
    ):
        if control_mode not in CONTROL_MODES:
            raise ValueError(f"unknown control_mode {control_mode!r}; valid: {list(CONTROL_MODES)}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {list(RENDER_MODES)} or None")
        if camera not in c.CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; valid: {list(c.CAMERAS)}")
        self.config = EnvConfig.from_mapping(config) if isinstance(config, Mapping) else (config or EnvConfig())
        self.control_mode = control_mode
        self.render_mode = render_mode
        self.camera = camera
        self.width, self.height = int(width), int(height)
        self._n_substeps = self.config.n_substeps

        spec = build_scene_spec(self.scenario, mjcf)
        spec.option.timestep = self.config.sim_dt
        self._extend_spec(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.ctrl_dt)}
        self.set_render_quality(render_quality)
        self._index_model()
        self._configure_actuators()
        self._build_spaces()
        self._predicates = P.subtask_predicates(self.scenario)
        self._done_threshold = [P.done_threshold(self.scenario, name) for name in self._predicates]
        self._renderer: mujoco.Renderer | None = None
        self._progress = np.zeros(len(self.scenario.subtasks))
        self._prev_action = np.zeros(self.action_space.shape)
        self._box_mass = self.scenario.object(self.scenario.manipulated_box).mass
        self._robot_yaw = 0.0
        self._initial_pos: dict[str, np.ndarray] = {}
        self._initial_rot: dict[str, np.ndarray] = {}
        self._push_mark = (0.0, 0.0)

    # ----------------------------------------------------------------------------------------------------------
    # Model bookkeeping (done once).
    # ----------------------------------------------------------------------------------------------------------
    def set_render_quality(self, quality: str) -> None:
        """``"fast"``: no shadows, reflections or multisampling (~10x faster on a CPU renderer, and depth and
        segmentation without blended edge pixels); ``"high"``: shadows, floor reflections and 4x MSAA."""
        if quality not in RENDER_QUALITIES:
            raise ValueError(f"unknown render_quality {quality!r}; valid: {list(RENDER_QUALITIES)}")
        high = quality == "high"
        m = self.model
        m.light_castshadow[:] = high
        m.vis.quality.offsamples = 4 if high else 0
        floor_mat = m.geom_matid[m.geom(c.FLOOR_GEOM).id]
        m.mat_reflectance[floor_mat] = 0.15 if high else 0.0
        if getattr(self, "_renderer", None) is not None:  # multisampling is fixed when the GL context is made
            self._renderer.close()
            self._renderer = None

    def _index_model(self) -> None:
        m = self.model
        self._jq = joint_qpos_indices(m)  # (29,)
        self._jv = joint_dof_indices(m)  # (29,)
        self._act_ids = np.array([m.actuator(j).id for j in c.JOINT_NAMES])
        if not np.array_equal(self._act_ids, np.arange(c.NUM_JOINTS)):
            raise ValueError("the G1 MJCF's actuators must follow constants.JOINT_NAMES order")
        jids = [m.joint(j).id for j in c.JOINT_NAMES]
        self.joint_range = m.jnt_range[jids].copy()  # (29, 2) [rad]
        self.torque_limit = np.abs(m.jnt_actfrcrange[jids, 1]).copy()  # (29,) [N m]
        self._objects = self.scenario.movable_objects
        self._object_names = tuple(o.name for o in self._objects)
        self._body_ids = {n: m.body(n).id for n in self._object_names}
        obj_q, obj_v = [], []
        for name in self._object_names:
            j = m.joint(object_joint_name(name))
            obj_q.append(np.arange(m.jnt_qposadr[j.id], m.jnt_qposadr[j.id] + 7))
            obj_v.append(np.arange(m.jnt_dofadr[j.id], m.jnt_dofadr[j.id] + 6))
        self._obj_qadr = {n: q[0] for n, q in zip(self._object_names, obj_q, strict=True)}
        self._obs_q = np.concatenate([np.arange(c.NQ_ROBOT), *obj_q])
        self._obs_v = np.concatenate([np.arange(c.NV_ROBOT), *obj_v])
        self._ee_sites = np.array([m.site(s).id for s in (*c.HAND_SITES, *c.FOOT_SITES)])
        self._pelvis = m.body(c.PELVIS_BODY).id
        self._torso = m.body(c.TORSO_BODY).id
        self._box_body = m.body(self.scenario.manipulated_box).id
        self._box_inertia = m.body_inertia[self._box_body].copy()
        self._box_mass0 = float(m.body_mass[self._box_body])
        self._grasp_local = {n: self._grasp_points_local(n) for n in self._object_names}

        # Contact entities: every geom maps to an object name, a hand, a foot, "robot" or "floor".
        self.entities: tuple[str, ...] = ("none", "floor", "robot", *P.HANDS, *P.FEET, *self._all_object_names())
        ent_index = {e: i for i, e in enumerate(self.entities)}
        robot_bodies = self._robot_body_ids()
        geom_entity = np.zeros(m.ngeom, dtype=np.int64)
        for g in range(m.ngeom):
            body = m.geom_bodyid[g]
            name = m.geom(g).name
            if name == c.FLOOR_GEOM:
                geom_entity[g] = ent_index["floor"]
            elif name in c.HAND_GEOMS:
                geom_entity[g] = ent_index[P.HANDS[c.HAND_GEOMS.index(name)]]
            elif body in robot_bodies:
                bname = m.body(body).name
                geom_entity[g] = (
                    ent_index[P.FEET[c.FOOT_BODIES.index(bname)]] if bname in c.FOOT_BODIES else ent_index["robot"]
                )
            else:
                root = body
                while m.body_parentid[root] != 0:
                    root = m.body_parentid[root]
                geom_entity[g] = ent_index.get(m.body(root).name, 0)
        self._geom_entity = geom_entity
        self._entity_index = ent_index
        self._n_entities = len(self.entities)
        self._robot_geoms = np.isin(m.geom_bodyid, list(robot_bodies))

    @property
    def robot_geom_mask(self) -> np.ndarray:
        """(ngeom,) bool: which geoms belong to the robot."""
        return self._robot_geoms

    @property
    def geom_entity_names(self) -> list[str]:
        """Per geom, its contact entity (object name, "floor", "robot", a hand or a foot; "none" for the rest)."""
        return [self.entities[e] for e in self._geom_entity]

    @property
    def movable_object_names(self) -> tuple[str, ...]:
        """Objects with a free joint, in observation order."""
        return self._object_names

    @property
    def object_qpos_addresses(self) -> dict[str, int]:
        """qpos address of each movable object's free joint (position, then quaternion w, x, y, z)."""
        return dict(self._obj_qadr)

    def _all_object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.scenario.objects)

    def _robot_body_ids(self) -> set[int]:
        m = self.model
        root = m.body(c.PELVIS_BODY).id
        return {b for b in range(m.nbody) if m.body_rootid[b] == root}

    def _configure_actuators(self) -> None:
        """Position / PD+ff: force = kp (ctrl - q) - kd qd (exact PD with ctrl = q_des + (kd qd_des + tau_ff)/kp);
        torque: force = ctrl. Forces are clamped to the G1 torque limits in every mode."""
        m = self.model
        a = self._act_ids
        m.actuator_gaintype[a] = mujoco.mjtGain.mjGAIN_FIXED
        m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_gainprm[a] = 0.0
        m.actuator_biasprm[a] = 0.0
        m.actuator_forcelimited[a] = 1
        m.actuator_forcerange[a] = np.stack([-self.torque_limit, self.torque_limit], axis=1)
        if self.control_mode == "torque":
            m.actuator_gainprm[a, 0] = 1.0
            m.actuator_ctrllimited[a] = 1
            m.actuator_ctrlrange[a] = m.actuator_forcerange[a]
        else:
            m.actuator_gainprm[a, 0] = c.KP
            m.actuator_biasprm[a, 1] = -c.KP
            m.actuator_biasprm[a, 2] = -c.KD
            m.actuator_ctrllimited[a] = 0

    def _build_spaces(self) -> None:
        n = c.NUM_JOINTS
        if self.control_mode == "pd_ff":
            low = np.concatenate([self.joint_range[:, 0], -c.VELOCITY_LIMIT, -self.torque_limit])
            high = np.concatenate([self.joint_range[:, 1], c.VELOCITY_LIMIT, self.torque_limit])
            self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.observation_layout = self._observation_layout()
        low, high = self._observation_bounds()
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._act_low = self.action_space.low.astype(np.float64)
        self._act_high = self.action_space.high.astype(np.float64)
        self._q_low, self._q_high = self.joint_range[:, 0].copy(), self.joint_range[:, 1].copy()
        self._obs = np.zeros(len(low), dtype=np.float64)
        self._obs_low, self._obs_high = low, high

    def _observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite bounds per block; observations are clipped to them (they are far outside normal motion):
        positions +-OBS_POS_LIMIT m, quaternions +-1, joints their range +-0.2 rad, velocities +-OBS_VEL_LIMIT,
        progress [0, 1]."""
        low, high = [], []
        for name, sl, _ in self.observation_layout:
            n = sl.stop - sl.start
            if name == "joint_pos":
                lo, hi = self.joint_range[:, 0] - 0.2, self.joint_range[:, 1] + 0.2
            elif name.endswith("quat"):
                lo, hi = -np.ones(n), np.ones(n)
            elif name.endswith("pos"):
                lo, hi = np.full(n, -OBS_POS_LIMIT), np.full(n, OBS_POS_LIMIT)
            elif name == "progress":
                lo, hi = np.zeros(n), np.ones(n)
            else:
                lo, hi = np.full(n, -OBS_VEL_LIMIT), np.full(n, OBS_VEL_LIMIT)
            low.append(lo)
            high.append(hi)
        return np.concatenate(low), np.concatenate(high)

    def _observation_layout(self) -> list[tuple[str, slice, str]]:
        """(name, slice, description) of every observation block, in order."""
        rows: list[tuple[str, int, str]] = [
            ("base_pos", 3, "pelvis position, world frame [m]"),
            ("base_quat", 4, "pelvis orientation quaternion (w, x, y, z), world frame"),
            ("joint_pos", c.NUM_JOINTS, "joint positions in constants.JOINT_NAMES order [rad]"),
        ]
        for name in self._object_names:
            rows += [
                (f"{name}_pos", 3, f"{name} body-frame origin, world [m]"),
                (f"{name}_quat", 4, f"{name} quaternion (w, x, y, z)"),
            ]
        rows += [
            ("base_linvel", 3, "pelvis linear velocity, world frame [m/s]"),
            ("base_angvel", 3, "pelvis angular velocity, pelvis frame [rad/s]"),
            ("joint_vel", c.NUM_JOINTS, "joint velocities [rad/s]"),
        ]
        for name in self._object_names:
            rows += [
                (f"{name}_linvel", 3, f"{name} linear velocity, world [m/s]"),
                (f"{name}_angvel", 3, f"{name} angular velocity, body frame [rad/s]"),
            ]
        rows.append(
            (
                "progress",
                len(self.scenario.subtasks),
                f"latched subtask flags {list(self.scenario.subtask_names)} (0/1)",
            )
        )
        out, start = [], 0
        for name, size, desc in rows:
            out.append((name, slice(start, start + size), desc))
            start += size
        return out

    # Hooks of a task env with physics of its own (the trolley's handle grip); no-ops here ------------------------
    def _extend_spec(self, spec: mujoco.MjSpec) -> None:
        """Edit the scene before it is compiled."""

    def _reset_task(self) -> None:
        """On reset, after MuJoCo's data are reset."""

    def _after_physics(self) -> None:
        """After each control step's physics steps, before the predicates are evaluated."""

    def _on_teleport(self) -> None:
        """When ``set_robot_configuration`` moves the robot or objects."""

    def _task_state(self) -> dict[str, Any]:
        """The task env's own state for ``get_state``."""
        return {}

    def _set_task_state(self, state: dict[str, Any]) -> None:
        """Restore ``_task_state``'s output."""

    # ----------------------------------------------------------------------------------------------------------
    # Gymnasium API.
    # ----------------------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(RESET_OPTIONS)}")
        grid = self.scenario.grid
        self._box_mass = self._draw_option("box_mass", options.get("box_mass"), grid.box_masses, positive=True)
        self._robot_yaw = self._draw_option("robot_yaw", options.get("robot_yaw"), grid.robot_yaws)
        randomize = bool(options.get("randomize_poses", True))

        m, d = self.model, self.data
        m.body_mass[self._box_body] = self._box_mass
        m.body_inertia[self._box_body] = self._box_inertia * (self._box_mass / self._box_mass0)
        mujoco.mj_resetData(m, d)
        mujoco.mj_setConst(m, d)
        self._reset_task()
        cfg, rng = self.config, self.np_random
        noise = (lambda s: rng.uniform(-s, s)) if randomize else (lambda s: 0.0)
        yaw = self._robot_yaw + noise(cfg.robot_yaw_noise)
        d.qpos[0:2] = np.asarray(self.scenario.robot_start) + [noise(cfg.robot_pos_noise), noise(cfg.robot_pos_noise)]
        d.qpos[2] = c.STAND_BASE_HEIGHT
        d.qpos[3:7] = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
        d.qpos[self._jq] = c.STAND_JOINT_POS
        for obj in self._objects:
            adr = self._obj_qadr[obj.name]
            oyaw = obj.yaw + noise(cfg.object_yaw_noise)
            d.qpos[adr : adr + 2] = np.asarray(obj.pos[:2]) + [noise(cfg.object_pos_noise), noise(cfg.object_pos_noise)]
            d.qpos[adr + 2] = obj.pos[2] if len(obj.pos) == 3 else 0.0
            d.qpos[adr + 3 : adr + 7] = [math.cos(oyaw / 2), 0, 0, math.sin(oyaw / 2)]
        d.ctrl[:] = c.STAND_JOINT_POS if self.control_mode != "torque" else 0.0
        mujoco.mj_forward(m, d)
        self._initial_pos = {n: d.xpos[b].copy() for n, b in self._body_ids.items()}
        self._initial_rot = {n: d.xmat[b].reshape(3, 3).copy() for n, b in self._body_ids.items()}
        self._progress[:] = 0.0
        self._prev_action = np.zeros(self.action_space.shape)
        flags = self._evaluate_flags()
        self._push_mark = (0.0, 0.0)  # (time [s], pushed distance [m]) when the trolley last advanced
        info = self._info(flags, {}, failure="", success=P.success(self.scenario, flags))
        return self._observation(), info

    def _draw_option(self, key: str, value, grid_values: tuple[float, ...], positive: bool = False) -> float:
        """A float option: a number, a (low, high) range sampled uniformly, or None (a random grid value)."""
        if value is None:
            return float(grid_values[self.np_random.integers(len(grid_values))])
        if isinstance(value, tuple | list) and len(value) == 2:
            lo, hi = float(value[0]), float(value[1])
            if not lo <= hi:
                raise ValueError(f"reset option {key}={value}: a range must be (low, high) with low <= high")
            out = float(self.np_random.uniform(lo, hi))
        else:
            try:
                out = float(value)
            except (TypeError, ValueError):
                raise ValueError(
                    f"reset option {key}={value!r}: give a number, a (low, high) range, or leave it out to draw "
                    f"one of the paper's grid values {list(grid_values)}"
                ) from None
        if not math.isfinite(out) or (positive and out <= 0):
            raise ValueError(f"reset option {key}={value!r} must be finite{' and > 0' if positive else ''}")
        return out

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"action has shape {action.shape}; {self.control_mode!r} mode expects {self.action_space.shape} "
                f"({self._action_description()})"
            )
        if not math.isfinite(action.sum()):
            bad = [c.JOINT_NAMES[i % c.NUM_JOINTS] for i in np.flatnonzero(~np.isfinite(action))[:5]]
            raise ValueError(f"action contains NaN or inf (entries for {bad}); actions must be finite")
        action = np.minimum(np.maximum(action, self._act_low), self._act_high)  # np.clip, without its overhead
        self.data.ctrl[:] = self._action_to_ctrl(action)
        mujoco.mj_step(self.model, self.data, self._n_substeps)
        self._after_physics()

        finite = math.isfinite(self.data.qpos.sum() + self.data.qvel.sum())
        flags = self._evaluate_flags() if finite else {k: 0.0 for k in self._predicates}
        fallen = (not finite) or self._fallen()
        failure = "fallen" if fallen else self._failure(flags)
        success = P.success(self.scenario, flags)
        terms = self._reward_terms(action, fallen, success)
        reward = float(sum(terms.values()))
        info = self._info(flags, terms, failure, success)
        terminated = bool(failure) or (self.config.terminate_on_success and success)
        self._prev_action = action
        obs = self._observation() if finite else np.zeros(self.observation_space.shape, dtype=np.float32)
        return obs, reward, terminated, False, info

    def _action_description(self) -> str:
        if self.control_mode == "pd_ff":
            return "q_des (29) [rad], qd_des (29) [rad/s], tau_ff (29) [N m]"
        if self.control_mode == "torque":
            return "normalized joint torques in [-1, 1] x torque limit"
        return f"normalized joint targets in [-1, 1]: q_des = stand pose + {self.config.action_scale} rad x action"

    def _action_to_ctrl(self, action: np.ndarray) -> np.ndarray:
        n = c.NUM_JOINTS
        if self.control_mode == "position":
            q_des = c.STAND_JOINT_POS + self.config.action_scale * action
            return np.minimum(np.maximum(q_des, self._q_low), self._q_high)
        if self.control_mode == "torque":
            return action * self.torque_limit
        q_des, qd_des, tau_ff = action[:n], action[n : 2 * n], action[2 * n :]
        return q_des + (c.KD * qd_des + tau_ff) / c.KP

    def _observation(self) -> np.ndarray:
        d, o = self.data, self._obs
        nq, nv = len(self._obs_q), len(self._obs_v)
        np.take(d.qpos, self._obs_q, out=o[:nq])
        np.take(d.qvel, self._obs_v, out=o[nq : nq + nv])
        o[nq + nv :] = self._progress
        np.maximum(o, self._obs_low, out=o)
        np.minimum(o, self._obs_high, out=o)
        return o.astype(np.float32)

    # ----------------------------------------------------------------------------------------------------------
    # Predicates, falls, rewards, info.
    # ----------------------------------------------------------------------------------------------------------
    def snapshot(self) -> P.SceneSnapshot:
        """World quantities of the current state for ``tasks.predicates``."""
        d = self.data
        k = self._n_entities
        codes: frozenset[int] = frozenset()
        if d.ncon:
            ent = self._geom_entity[d.contact.geom].tolist()  # [(entity, entity)] per contact
            codes = frozenset([a * k + b if a < b else b * k + a for a, b in ent])
        xpos, xmat = d.xpos, d.xmat
        sites = d.site_xpos[self._ee_sites]  # (4, 3): left/right palm, left/right foot
        return P.SceneSnapshot(
            object_pos={n: xpos[b] for n, b in self._body_ids.items()},
            object_rot={n: xmat[b].reshape(3, 3) for n, b in self._body_ids.items()},
            initial_object_pos=self._initial_pos,
            initial_object_rot=self._initial_rot,
            hand_pos=sites[:2],
            foot_pos=sites[2:],
            contact_codes=codes,
            entity_index=self._entity_index,
        )

    def _evaluate_flags(self) -> dict[str, float]:
        snap = self.snapshot()
        self._snap = snap
        flags = {name: f(snap) for name, f in self._predicates.items()}
        for i, value in enumerate(flags.values()):
            if value >= self._done_threshold[i]:
                self._progress[i] = 1.0
        return flags

    def _fallen(self) -> bool:
        d = self.data
        torso_z = d.xmat[self._torso][8]  # world z component of the torso z axis
        tilt = math.acos(max(-1.0, min(1.0, torso_z)))
        return d.xpos[self._pelvis][2] < c.MIN_PELVIS_HEIGHT_ABOVE_SUPPORT or tilt > c.MAX_TORSO_TILT

    def _failure(self, flags: dict[str, float]) -> str:
        """The first of ``tasks.predicates.FAILURES`` (after ``fallen``, checked by the caller) that holds, or ""."""
        sc, snap, progress = self.scenario, self._snap, dict(zip(self._predicates, self._progress, strict=True))
        if P.box_dropped(sc, snap, bool(progress.get("box_picked", 0.0))):
            return "box_dropped"
        if "trolley_pushed" not in flags:
            return ""
        if P.tilt(snap, "trolley") > P.TIP_ANGLE:
            return "trolley_tipped"
        now, pushed = float(self.data.time), flags["trolley_pushed"]
        pushing = progress["trolley_grasped"] and not progress["trolley_pushed"]
        if not pushing or pushed > self._push_mark[1] + P.STUCK_DISTANCE:
            self._push_mark = (now, max(pushed, self._push_mark[1]))
        elif self.config.stuck_s > 0 and now - self._push_mark[0] > self.config.stuck_s:
            return "trolley_stuck"
        return ""

    @property
    def stage(self) -> int:
        """Index of the first subtask not yet achieved (== number of subtasks when all are done)."""
        for i, p in enumerate(self._progress.tolist()):
            if p < 0.5:
                return i
        return len(self._progress)

    def _reward_terms(self, action: np.ndarray, fallen: bool, success: bool) -> dict[str, float]:
        w = self.config.reward
        d = self.data
        terms = {
            "alive": w.alive * (0.0 if fallen else 1.0),
            "upright": w.upright * float(d.xmat[self._torso][8]),
            "progress": w.progress * self.stage,
            "success": w.success * float(success),
            "action_rate": -w.action_rate * float(np.dot(action - self._prev_action, action - self._prev_action)),
        }
        terms.update(self._stage_reward_terms(self.stage, self._snap))
        return terms

    def _info(self, flags: dict[str, float], terms: dict[str, float], failure: str, success: bool) -> dict[str, Any]:
        return {
            **{k: float(v) for k, v in flags.items()},
            "flags": dict(flags),
            "progress": dict(zip(self._predicates, self._progress.tolist(), strict=True)),
            "stage": self.stage,
            "success": bool(success),
            "fallen": failure == "fallen",
            "failure": failure,
            "reward_terms": terms,
            "box_mass": self._box_mass,
            "robot_yaw": self._robot_yaw,
        }

    # Grasp targets used by the dense terms --------------------------------------------------------------------
    def _grasp_points_local(self, name: str) -> np.ndarray:
        """Where the (left, right) palm centres go to hold object ``name``, object frame [m], shape (2, 3)."""
        obj = self.scenario.object(name)
        if isinstance(obj, BoxObject):
            sx, sy, sz = obj.size
            r = c.HAND_SPHERE_RADIUS
            return np.array([[0, sy / 2 + r, sz / 2], [0, -sy / 2 - r, sz / 2]])
        if isinstance(obj, BasketObject):
            return obj.grasp_points()
        if isinstance(obj, TrolleyObject):
            return obj.handle_grasp_points()
        raise KeyError(f"{name!r} is not graspable; graspable: {list(self._object_names)}")

    def grasp_points_world(self, name: str) -> np.ndarray:
        """Where the (left, right) palm centres go to hold object ``name``, world frame [m], shape (2, 3)."""
        if name not in self._grasp_local:
            raise KeyError(f"{name!r} is not graspable; graspable: {list(self._grasp_local)}")
        b = self._body_ids[name]
        return self.data.xpos[b] + self._grasp_local[name] @ self.data.xmat[b].reshape(3, 3).T

    def _reach_term(self, name: str) -> float:
        snap = self._snap
        target = snap.object_pos[name] + self._grasp_local[name] @ snap.object_rot[name].T
        err = (snap.hand_pos - target).ravel()
        return math.exp(-float(err @ err) / 0.1)

    # ----------------------------------------------------------------------------------------------------------
    # State save / restore.
    # ----------------------------------------------------------------------------------------------------------
    def get_state(self) -> EnvState:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, physics, spec)
        return EnvState(
            physics=physics,
            progress=self._progress.copy(),
            prev_action=self._prev_action.copy(),
            initial_object_pos={k: v.copy() for k, v in self._initial_pos.items()},
            initial_object_rot={k: v.copy() for k, v in self._initial_rot.items()},
            box_mass=self._box_mass,
            robot_yaw=self._robot_yaw,
            push_mark=self._push_mark,
            task=self._task_state(),
        )

    def set_state(self, state: EnvState) -> None:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        expected = mujoco.mj_stateSize(self.model, spec)
        if state.physics.shape != (expected,):
            raise ValueError(f"state.physics has shape {state.physics.shape}; this env's model needs ({expected},)")
        self._box_mass = state.box_mass
        self._robot_yaw = state.robot_yaw
        self.model.body_mass[self._box_body] = state.box_mass
        self.model.body_inertia[self._box_body] = self._box_inertia * (state.box_mass / self._box_mass0)
        mujoco.mj_setConst(self.model, self.data)
        mujoco.mj_setState(self.model, self.data, state.physics, spec)
        mujoco.mj_forward(self.model, self.data)
        self._progress[:] = state.progress
        self._prev_action = state.prev_action.copy()
        self._initial_pos = {k: v.copy() for k, v in state.initial_object_pos.items()}
        self._initial_rot = {k: v.copy() for k, v in state.initial_object_rot.items()}
        self._push_mark = state.push_mark
        self._set_task_state(state.task)

    def set_robot_configuration(self, qpos_robot: np.ndarray, object_pos: dict[str, np.ndarray] | None = None) -> None:
        """Teleport the robot (qpos (36,): base pos, quat wxyz, 29 joints) and optionally objects (pos (3,) or
        pos + quat (7,)), zero all velocities and recompute kinematics and contacts. For keyframes and tests."""
        qpos_robot = np.asarray(qpos_robot, float)
        if qpos_robot.shape != (c.NQ_ROBOT,):
            raise ValueError(f"qpos_robot has shape {qpos_robot.shape}; expected ({c.NQ_ROBOT},)")
        d = self.data
        d.qpos[: c.NQ_ROBOT] = qpos_robot
        for name, pose in (object_pos or {}).items():
            if name not in self._obj_qadr:
                raise KeyError(f"unknown movable object {name!r}; valid: {list(self._object_names)}")
            pose = np.asarray(pose, float)
            adr = self._obj_qadr[name]
            d.qpos[adr : adr + len(pose)] = pose
        d.qvel[:] = 0.0
        self._on_teleport()
        mujoco.mj_forward(self.model, d)

    def evaluate(self) -> dict[str, Any]:
        """Predicate values, success and fall state of the current physics state (no stepping)."""
        flags = self._evaluate_flags()
        return {"flags": flags, "success": bool(P.success(self.scenario, flags)), "fallen": self._fallen()}

    # ----------------------------------------------------------------------------------------------------------
    # Rendering and cameras.
    # ----------------------------------------------------------------------------------------------------------
    def renderer(self) -> mujoco.Renderer:
        """The env's off-screen renderer (made on first use, at the env's width x height)."""
        return self._get_renderer()

    def _get_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        return self._renderer

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode=... to gymnasium.make")
            return None
        return self.render_camera(self.camera, self.render_mode)

    @staticmethod
    def _check_camera(camera) -> None:
        if not isinstance(camera, mujoco.MjvCamera) and camera not in c.CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; valid: {list(c.CAMERAS)} or a mujoco.MjvCamera")

    def render_camera(self, camera: str | mujoco.MjvCamera, mode: str = "rgb_array"):
        """Render ``camera`` (``'track'``, ``'scene'`` or a free ``mujoco.MjvCamera``) as ``mode``: rgb_array
        (H, W, 3) uint8, depth_array (H, W) float32 z-depth [m], or rgbd_tuple (rgb, depth)."""
        self._check_camera(camera)
        if mode not in RENDER_MODES:
            raise ValueError(f"unknown render mode {mode!r}; valid: {list(RENDER_MODES)}")
        r = self._get_renderer()
        r.update_scene(self.data, camera)
        rgb = r.render().copy() if mode in ("rgb_array", "rgbd_tuple") else None
        depth = None
        if mode in ("depth_array", "rgbd_tuple"):
            r.enable_depth_rendering()
            depth = r.render().astype(np.float32)
            r.disable_depth_rendering()
        return {"rgb_array": rgb, "depth_array": depth}.get(mode, (rgb, depth))

    def render_geom_ids(self, camera: str | mujoco.MjvCamera = c.SCENE_CAMERA) -> np.ndarray:
        """Geom id seen at each pixel of ``camera``, (H, W) int32, -1 where no geom (sky)."""
        self._check_camera(camera)
        r = self._get_renderer()
        r.update_scene(self.data, camera)
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (seg[..., 0] >= 0)
        return np.where(is_geom, seg[..., 0], -1).astype(np.int32)

    def segmentation(self, camera: str | mujoco.MjvCamera = c.SCENE_CAMERA) -> dict[str, np.ndarray]:
        """Per-entity boolean masks (H, W) seen from ``camera``: every scenario object, ``'robot'`` and
        ``'floor'``."""
        return self.masks_from_geom_ids(self.render_geom_ids(camera))

    def masks_from_geom_ids(self, geom_ids: np.ndarray) -> dict[str, np.ndarray]:
        """Per-entity boolean masks from a per-pixel geom-id image (-1: no geom)."""
        ent = np.where(geom_ids >= 0, self._geom_entity[np.clip(geom_ids, 0, None)], 0)
        masks = {name: ent == self._entity_index[name] for name in self._all_object_names()}
        masks["robot"] = np.isin(ent, [self._entity_index[e] for e in ("robot", *P.HANDS, *P.FEET)])
        masks["floor"] = ent == self._entity_index["floor"]
        return masks

    def camera_info(self, camera: str = c.SCENE_CAMERA) -> CameraInfo:
        """Intrinsics and world pose (OpenCV convention) of ``camera`` at the env's render size."""
        return camera_info(self.model, self.data, camera, self.width, self.height)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _unit(x: float) -> float:
    """``x`` clipped to [0, 1] (scalar; cheaper than ``np.clip``)."""
    return min(max(float(x), 0.0), 1.0)


def _norm2(v: np.ndarray) -> float:
    """Euclidean norm of a short vector."""
    return math.sqrt(float(v @ v))
