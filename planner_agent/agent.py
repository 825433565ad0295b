"""The planner as an agent: plans from an env's reset state, then returns the env's action at every step.

The design card's shape: "the LDM-keyframe TO planner acts as an agent producing open-loop actions, allowing
comparison with RL baselines and reuse as demonstration generator". :class:`PlannerAgent` runs inside the
*registered* envs, built by ``gymnasium.make`` (use :func:`make_env` for the control mode and rate each mode
needs), through gymnasium's normal loop::

    env = make_env("G1Trolley-v0", mode="tracked")
    agent = PlannerAgent("walk", mode="tracked")
    obs, info = env.reset(seed=0)
    agent.reset(env)                        # plans (or loads the cached plan of this reset state)
    while True:
        action, _ = agent.predict(obs)      # stable-baselines3's signature: evaluation treats it like a policy
        obs, reward, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break

It is a model-based agent and reads *privileged* state: ``reset`` plans from the env's exact reset state (robot
configuration, object poses, the box mass), and in ``tracked`` mode the whole-body QP reads the measured MuJoCo
state (``env.unwrapped.data``: joint and base state, contact forces) at every step. It never teleports the robot:
the plan starts from the reset configuration.

Modes:

* ``open_loop``: the plan resampled into the env's ``pd_ff`` actions at its control rate (50 Hz):
  ``execution.plan_to_actions``, joint targets, rates and the inverse-dynamics torques. Nothing corrects the
  floating base; this is what the design card names, and it falls (``benchmarks/execution.py`` reports when).
* ``tracked``: ``tracking.PlanTracker``, the whole-body QP, closes the loop at the physics rate (torque control,
  500 Hz).

After the plan ends the agent holds its last state (open loop: the last action; tracked: the final reference).

Tasks (what is planned from the reset): ``walk`` (the walk primitive: ``distance`` [m] forward along the reset
heading, turning ``turn`` [rad]; either env) and ``trolley`` (scenario S2 from ``G1Trolley-v0``'s reset, its
subtasks up to ``until``: ``"carry"`` is walk to the box, pick it up and carry it to the trolley; ``"push"`` the
whole scenario). Plans are cached in ``cache_dir`` (default ``~/.cache/locoman/plans``) under a key of the task,
its settings, the reset state and the planner's source (:func:`planner_fingerprint`), so an evaluation grid plans
each cell once and a changed planner plans again.

A plan that did not converge (IPOPT's status in :attr:`PlannerAgent.plan_status`) is still executed: the solver's
last iterate is a full trajectory; the agent says so (a warning, and ``plan_converged`` is False). A fall ends
the episode through the env's own termination (``info["fallen"]``, ``info["failure"]``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from locoman.envs import constants as c
from locoman.planner_agent.plan import Plan
from locoman.tasks.predicates import wrap_angle
from locoman.tasks.scenarios import SCENARIOS

MODES: tuple[str, ...] = ("open_loop", "tracked")
TASKS: tuple[str, ...] = ("walk", "trolley")
CONTROL_MODE = {"open_loop": "pd_ff", "tracked": "torque"}


def default_cache_dir() -> Path:
    """Where plans are cached: ``$LOCOMAN_PLAN_CACHE``, else ``~/.cache/locoman/plans``."""
    return Path(os.environ.get("LOCOMAN_PLAN_CACHE", Path.home() / ".cache" / "locoman" / "plans"))


# The source that shapes a plan, relative to the folder holding the locoman packages: the planner's modules, the
# retargeting that makes its warm starts, the scenario specifications it reads (sizes, placements) and the G1's
# constants. A cached plan is keyed on it, so that a plan made by other code is not reused (planning again is slow,
# executing a stale plan silently wrong).
PLAN_SOURCES = (
    *(
        f"planner_agent/{name}.py"
        for name in (
            "collision",
            "contacts",
            "costs",
            "model",
            "phases",
            "primitives",
            "problem",
            "transcription",
            "trolley",
            "trolley_scenario",
        )
    ),
    "perception/retarget.py",
    "tasks/spec.py",
    "tasks/scenarios.py",
    "envs/constants.py",
)
# What an episode of the agent depends on besides that: the tracker and the agent (this package), the physics and
# the task predicates (the evaluation's resume keys the planner's records on it).
EPISODE_PACKAGES = ("planner_agent", "envs", "tasks")
_ROOT = Path(__file__).parent.parent  # the folder holding the locoman packages (source tree or installed)


def _source_hash(paths) -> str:
    digest = hashlib.sha256()
    for path in paths:
        digest.update(Path(path).read_bytes())
    return digest.hexdigest()[:16]


@functools.cache
def planner_fingerprint() -> str:
    """A hash of :data:`PLAN_SOURCES` as this process loaded them (part of the plan cache key)."""
    return _source_hash(_ROOT / path for path in PLAN_SOURCES)


@functools.cache
def episode_fingerprint() -> str:
    """A hash of the source of :data:`EPISODE_PACKAGES` and :data:`PLAN_SOURCES` as this process loaded it: the
    code a planner episode depends on (``evaluation.agents.AgentSpec.fingerprint``)."""
    paths = [path for package in EPISODE_PACKAGES for path in sorted((_ROOT / package).glob("*.py"))]
    if not {p.parent.name for p in paths} >= set(EPISODE_PACKAGES):
        raise FileNotFoundError(f"the source of {EPISODE_PACKAGES} is not beside {Path(__file__).parent}")
    return _source_hash([*paths, *(_ROOT / path for path in PLAN_SOURCES)])


def make_env(env_id: str, mode: str = "tracked", **kwargs):
    """``gymnasium.make(env_id, ...)`` with the control mode and rate that ``mode`` needs: ``open_loop`` the
    ``pd_ff`` mode at the env's 50 Hz; ``tracked`` the ``torque`` mode at the physics rate (``EnvConfig.ctrl_dt =
    sim_dt``, 500 Hz), with the episode's step limit scaled to keep the registered duration."""
    import gymnasium

    from locoman.envs.base_env import EnvConfig
    from locoman.envs.registration import MAX_EPISODE_STEPS

    _check("mode", mode, MODES)
    cfg = kwargs.pop("config", None) or EnvConfig()
    if mode == "tracked":
        steps = MAX_EPISODE_STEPS.get(env_id)
        if steps is not None:
            kwargs.setdefault("max_episode_steps", round(steps * cfg.ctrl_dt / cfg.sim_dt))
        cfg = dataclasses.replace(cfg, ctrl_dt=cfg.sim_dt)
    # the config as plain data: the env spec stays JSON-serializable (Minari datasets record it)
    return gymnasium.make(env_id, control_mode=CONTROL_MODE[mode], config=dataclasses.asdict(cfg), **kwargs)


def _check(what: str, value, valid) -> None:
    if value not in valid:
        raise ValueError(f"unknown {what} {value!r}; valid: {list(valid)}")


@dataclass(frozen=True)
class AgentConfig:
    """What the agent plans and how (see the module docstring).

    distance, turn: the walk task's forward distance [m] and heading change [rad];
    step_duration [s], max_step [m], cop_margin (fraction of the sole patch, eq. (3)): the walks of every task
    (the trolley task's approach and to_handle; its carry takes the CoP margin only), made for execution: steps
    shorter than ``walk_problem``'s 0.6 s (the capture point diverges as e^(omega t) over a single support) and a
    CoP within 30 % of the patch, which leaves the tracker the rest to correct with (measured: with the full
    patch, or with 0.6 s steps, the tracked walk falls; ``benchmarks/execution.py``);
    until: the trolley task's last subtask (``trolley_scenario.SUBTASKS``);
    grip: the trolley task's grip settings, as (name, value) pairs (``plan_trolley_scenario``'s ``grip``, e.g.
    ``tuple(trolley_scenario.PATCH_GRIP.items())``; empty: the shipped ones); grasp_height [m], carry_momentum,
    carry_max_step [m], carry_step_duration [s], carry_turn, place_waist_torque [N m], place_upright,
    place_tilt_margin [rad], place_thighs, place_standoff [m], deck_inset [m], legs_under_deck, place_lower_s [s],
    place_ramp, place_own_com, place_release_s [s], push_contact: the trolley task's ``plan_trolley_scenario``
    settings of those names (0 and False: the shipped plans; ``"point"``: the push with the palm spheres' point
    contacts on the handle; ``"executable"``: the push made for execution with the env's grip, tracked with
    ``tracking.gripped_push``'s gains, in an env made with ``handle_grip="prehensile"``;
    ``trolley_scenario.PUSH_CONTACTS``); :meth:`executable` gives the trolley task's settings that execute (the
    agent's default for it), the fields' own defaults are the planner's (``plan_trolley_scenario``'s);
    replan_push: tracked, at the push's start (its first phase), if the trolley is more than
    :data:`REPLAN_TOLERANCE` off its planned pose, the walk to the handle and the push are planned again from the
    measured state (``trolley_scenario.replan_push``) and tracked from there (``PlannerAgent.replans`` records it);
    max_iter: IPOPT iterations per problem at most;
    problem: further ``primitives.walk_problem`` settings of the walk task, as (name, value) pairs.
    """

    distance: float = 1.5
    turn: float = 0.6
    step_duration: float = 0.5
    max_step: float = 0.25
    cop_margin: float = 0.3
    until: str = "push"
    grip: tuple[tuple[str, object], ...] = ()
    grasp_height: float = 0.0
    carry_momentum: bool = False
    carry_max_step: float = 0.0
    carry_step_duration: float = 0.0
    carry_turn: bool = False
    place_waist_torque: float = 0.0
    place_upright: bool = False
    place_tilt_margin: float = 0.0
    place_thighs: bool = False
    place_standoff: float = 0.0
    deck_inset: float = 0.0
    legs_under_deck: bool = False
    place_lower_s: float = 0.0
    place_release_s: float = 0.0
    place_ramp: bool = False
    place_own_com: float = 0.0
    push_contact: str = "prehensile"
    replan_push: bool = False
    max_iter: int = 300
    problem: tuple[tuple[str, object], ...] = ()

    @classmethod
    def executable(cls, **changes) -> AgentConfig:
        """The trolley task's settings that execute in physics, the agent's default for it (``changes``: other fields,
        e.g. ``until``). Each was added where a tracked S2 episode failed without it (``benchmarks/execution.py``, the
        case in brackets): the palms as point contacts that do not spin on the box (``trolley_scenario.POINT_GRIP``),
        the wrists' static torques within 2.5 N m, the grasp 5 cm above the box's centre and the carry's
        angular-momentum terms [carry_point]; carry steps of 15 cm at most [carry_short] over 0.5 s [carry_brisk], the
        box turning with the robot [carry_turn]; the palms' whole attitude on the box and the holding arms within
        75 % of their motors [s2_upright]; the place out of the fall predicate [s2_upright], the toes under the
        deck's edge, the stance 0.27 m from the box, the box lowered over 3 s along a minimum-jerk height
        [s2_lowered], the torso 0.25 rad within the fall tilt and the waist within 40 N m [s2_squat], the robot's own
        CoM over its soles in a 1.6 s release [s2_handhold]; the push planned for the env's handle grip
        [trolley_grip, s2_grip] and re-planned where the trolley stands at its start [s2_replan]."""
        from locoman.planner_agent.trolley_scenario import POINT_GRIP

        grip = POINT_GRIP | {"wrist_torque_max": 2.5, "grip_roll": True, "arm_torque_ratio": 0.75}
        settings = {
            "grip": tuple(grip.items()),
            "grasp_height": 0.05,
            "carry_momentum": True,
            "carry_max_step": 0.15,
            "carry_step_duration": 0.5,
            "carry_turn": True,
            "place_upright": True,
            "legs_under_deck": True,
            "place_standoff": 0.27,
            "place_lower_s": 3.0,
            "place_ramp": True,
            "place_tilt_margin": 0.25,
            "place_waist_torque": 40.0,
            "place_own_com": 0.5,
            "place_release_s": 1.6,
            "push_contact": "executable",
            "replan_push": True,
        }
        return cls(**(settings | changes))

    @property
    def walking(self) -> dict:
        """The walk settings (``primitives.walk_to`` keywords) of every task's walks."""
        return {"step_duration": self.step_duration, "max_step": self.max_step, "cop_margin": self.cop_margin}


REPLAN_TOLERANCE = (0.03, 0.05)  # [m], [rad]: the trolley's offset from its planned pose that re-plans the push

# AgentConfig fields passed to plan_trolley_scenario under the same names (0 and False: its defaults).
_TROLLEY_OPTIONS = (
    "carry_max_step",
    "carry_step_duration",
    "carry_turn",
    "place_waist_torque",
    "place_upright",
    "place_tilt_margin",
    "place_thighs",
    "place_standoff",
    "deck_inset",
    "legs_under_deck",
    "place_lower_s",
    "place_release_s",
    "place_ramp",
    "place_own_com",
)


def _gains_for(plan: Plan, gains, warn: bool = True):
    """``gains`` without the per-phase gains (``TrackingGains.phases``) of phases ``plan`` lacks: a chain that
    stopped at a subtask that did not converge, or a re-planned remainder. ``warn``: say which were dropped."""
    names = {n for n, *_ in plan.phases} | {n.split("/")[0] for n, *_ in plan.phases}
    kept = tuple(p for p in gains.phases if p[0] in names)
    if warn and len(kept) < len(gains.phases):
        dropped = [p[0] for p in gains.phases if p[0] not in names]
        warnings.warn(f"the plan has no phase {dropped}: tracking without their gains", stacklevel=3)
    return dataclasses.replace(gains, phases=kept)


class PlannerAgent:
    """The keyframe-guided TO planner as an agent (see the module docstring)."""

    def __init__(
        self,
        task: str = "walk",
        mode: str = "tracked",
        config: AgentConfig | None = None,
        plan: Plan | str | os.PathLike | None = None,
        cache_dir: str | os.PathLike | None = None,
        optimizer=None,
        gains=None,
    ):
        """``plan``: execute this plan (or plan file) instead of planning (it must start at the reset state);
        ``cache_dir``: the plan cache (``None``: :func:`default_cache_dir`; ``False``: no cache); ``optimizer``: a
        ``problem.TrajectoryOptimizer`` to reuse (its NLPs stay built across cells); ``gains``: the tracker's
        ``tracking.TrackingGains`` (default: the walk task ``tracking.WALKING_GAINS``, with the footstep adaptation;
        the trolley task ``tracking.S2_PLACE_GAINS``, its planned footsteps, with ``tracking.gripped_push`` for an
        executable push: ``tracking.S2_GAINS``). ``config``: None, the walk task's :class:`AgentConfig` defaults, the
        trolley task's :meth:`AgentConfig.executable`."""
        _check("task", task, TASKS)
        _check("mode", mode, MODES)
        self.task, self.mode = task, mode
        self.config = config or (AgentConfig.executable() if task == "trolley" else AgentConfig())
        if task == "trolley":
            from locoman.planner_agent.trolley_scenario import PUSH_CONTACTS, SUBTASKS

            _check("until (a subtask of S2)", self.config.until, SUBTASKS)
            _check("push_contact", self.config.push_contact, PUSH_CONTACTS)
        self._given = Plan.load(plan) if isinstance(plan, str | os.PathLike) else plan
        self.cache_dir = None if cache_dir is False else Path(cache_dir or default_cache_dir())
        self.optimizer, self.gains = optimizer, gains
        self.plan: Plan | None = None
        self.plan_status = ""
        self.plan_converged = False
        self.plan_cached = False
        self._env = None
        self._step = 0
        self._replan_at: float | None = None
        self.replans: list[dict] = []  # per check at the push's start: time, trolley offset, whether re-planned, status

    @property
    def _executable_push(self) -> bool:
        return self.task == "trolley" and self.config.push_contact == "executable" and self.config.until == "push"

    # -- planning ------------------------------------------------------------------------------------------------
    def reset(self, env) -> Plan:
        """Plan from ``env``'s current (reset) state, or load the cached plan of that state; set up execution."""
        u = env.unwrapped
        if u.control_mode != CONTROL_MODE[self.mode]:
            raise ValueError(
                f"mode {self.mode!r} acts in control_mode {CONTROL_MODE[self.mode]!r}, the env has "
                f"{u.control_mode!r}: build it with planner_agent.agent.make_env(env_id, mode={self.mode!r})"
            )
        if self.mode == "tracked" and not np.isclose(u.config.ctrl_dt, u.config.sim_dt):
            raise ValueError("tracked mode steps at the physics rate (ctrl_dt = sim_dt): use make_env(..., 'tracked')")
        if self.task == "trolley" and u.scenario.name != "trolley":
            raise ValueError(f"task 'trolley' plans G1Trolley-v0, the env is scenario {u.scenario.name!r}")
        if self._executable_push and self.mode == "tracked" and getattr(u, "handle_grip", "none") != "prehensile":
            raise ValueError(
                "push_contact='executable' is tracked with the palms gripping the handle: build the env with "
                "make_env('G1Trolley-v0', 'tracked', handle_grip='prehensile')"
            )
        self._env, self._step = u, 0
        self.plan = self._given if self._given is not None else self._cached_plan(u)
        self._check_start(u)
        s = self.plan.solver
        self.plan_status, self.plan_converged = s.status, bool(s.success)
        if not self.plan_converged:
            warnings.warn(
                f"the {self.task} plan did not converge ({s.status}, violation {s.constraint_violation:.1e}): "
                "executing the solver's last iterate",
                stacklevel=2,
            )
        if self.mode == "open_loop":
            from locoman.planner_agent.execution import plan_to_actions

            self._actions = plan_to_actions(self.plan, u.config.ctrl_dt)[1].astype(np.float32)
        else:
            from locoman.planner_agent.tracking import S2_PLACE_GAINS, WALKING_GAINS, PlanTracker, gripped_push

            default = WALKING_GAINS if self.task == "walk" else S2_PLACE_GAINS
            if self._executable_push:
                default = gripped_push(default)
            self._base_gains = self.gains or default
            self._tracker = PlanTracker(u, self.plan, _gains_for(self.plan, self._base_gains))
            starts = [self.plan.t[a] for name, a, _ in self.plan.phases if name.startswith("push/")]
            self._replan_at = (
                float(starts[0]) if self.config.replan_push and self.task == "trolley" and starts else None
            )
        self.replans = []
        return self.plan

    def _replan_push(self) -> None:
        """``AgentConfig.replan_push`` at the push's start: the trolley's measured pose against the plan's; beyond
        :data:`REPLAN_TOLERANCE`, the walk to the handle and the push planned again from here and tracked."""
        from locoman.planner_agent.model import G1Symbolic
        from locoman.planner_agent.problem import TrajectoryOptimizer
        from locoman.planner_agent.tracking import PlanTracker
        from locoman.planner_agent.trolley_scenario import chain, replan_push

        u, t = self._env, self.time
        from locoman.tasks.spec import TrolleyObject

        name = next(o.name for o in u.scenario.objects if isinstance(o, TrolleyObject))
        X, b = self.plan.objects[name], u.model.body(name).id
        ref = [np.interp(t, self.plan.t, X[:, i]) for i in (0, 1, 5)]
        R = u.data.xmat[b].reshape(3, 3)
        dp = float(np.hypot(u.data.xpos[b][0] - ref[0], u.data.xpos[b][1] - ref[1]))
        dyaw = abs(wrap_angle(float(np.arctan2(R[1, 0], R[0, 0])) - ref[2]))
        record = {"t_s": t, "trolley_offset_m": dp, "trolley_offset_rad": dyaw, "replanned": False}
        self.replans.append(record)
        if dp <= REPLAN_TOLERANCE[0] and dyaw <= REPLAN_TOLERANCE[1]:
            return
        if self.optimizer is None:
            self.optimizer = TrajectoryOptimizer(G1Symbolic())
        cfg = self.config
        results = replan_push(u, self.optimizer, cfg.walking, cfg.push_contact, cfg.max_iter)
        plan = chain(results)
        plan.t = plan.t + t
        plan.scenario = u.scenario.name
        record |= {
            "replanned": True,
            "subtasks": [
                (r.name, r.plan.solver.status, r.plan.solver.iterations, r.plan.solver.restarts) for r in results
            ],
            "wall_s": float(sum(r.plan.solver.wall_s for r in results)),
        }
        if not plan.solver.success:
            warnings.warn(f"the re-planned push did not converge ({plan.solver.status}): executing it", stacklevel=3)
        self.plan = plan
        self._tracker = PlanTracker(u, plan, _gains_for(plan, self._base_gains, warn=False))

    def _check_start(self, env, tolerance: tuple[float, float] = (0.05, 0.1)) -> None:
        """A given plan must start where the env is (pelvis within ``tolerance`` = (m, rad)): the agent does not
        teleport the robot."""
        from locoman.planner_agent.model import G1Symbolic

        q = G1Symbolic.from_mujoco(env.data.qpos[: c.NQ_ROBOT].copy())
        dp = float(np.linalg.norm(self.plan.q[0, :3] - q[:3]))
        dyaw = abs(wrap_angle(self.plan.q[0, 5] - q[5]))
        if dp > tolerance[0] or dyaw > tolerance[1]:
            raise ValueError(
                f"the plan starts {100 * dp:.1f} cm / {dyaw:.2f} rad from the env's reset pelvis (at most "
                f"{100 * tolerance[0]:.0f} cm / {tolerance[1]} rad): plan from this reset state (plan=None)"
            )

    def _key(self, env) -> str:
        d = env.data
        cfg = self.config
        settings = {"walking": cfg.walking, "max_iter": cfg.max_iter}
        if self.task == "walk":
            settings |= {"distance": cfg.distance, "turn": cfg.turn, "problem": [list(p) for p in cfg.problem]}
        else:
            settings["until"] = cfg.until
            if cfg.grip:  # only when set: the keys of plans made without it stay valid
                settings["grip"] = [list(p) for p in cfg.grip]
            if cfg.grasp_height or cfg.carry_momentum:
                settings |= {"grasp_height": cfg.grasp_height, "carry_momentum": cfg.carry_momentum}
            for name in _TROLLEY_OPTIONS:  # each only when set, as the grip
                if getattr(cfg, name):
                    settings[name] = getattr(cfg, name)
            if cfg.push_contact != "prehensile":
                settings["push_contact"] = cfg.push_contact
        state = {
            "task": self.task,
            "planner": planner_fingerprint(),
            "settings": settings,
            "qpos": np.round(d.qpos, 5).tolist(),  # robot and objects, 10 um / 1e-5 rad
            "box_mass": round(float(env._box_mass), 6),
            "scenario": env.scenario.name,
        }
        if env.scenario != SCENARIOS[env.scenario.name]:  # a variant of the scene (e.g. the trolley's deck height)
            state["objects"] = repr(env.scenario.objects)
        if self.task == "walk":  # the walk does not depend on the objects or the box
            state["qpos"] = state["qpos"][: c.NQ_ROBOT]
            state.pop("box_mass"), state.pop("scenario")
        return hashlib.sha256(json.dumps(state, sort_keys=True).encode()).hexdigest()[:16]

    def _cached_plan(self, env) -> Plan:
        path = None if self.cache_dir is None else self.cache_dir / f"{self.task}-{self._key(env)}.npz"
        if path is not None and path.exists():
            self.plan_cached = True
            return Plan.load(path)
        self.plan_cached = False
        plan = self._solve(env)
        if path is not None:
            plan.save(path)
        return plan

    def _solve(self, env) -> Plan:
        from locoman.planner_agent.model import G1Symbolic
        from locoman.planner_agent.problem import TrajectoryOptimizer

        cfg = self.config
        if self.optimizer is None:
            self.optimizer = TrajectoryOptimizer(G1Symbolic())
        opt = self.optimizer
        if self.task == "walk":
            from locoman.planner_agent.primitives import walk_problem

            q0 = G1Symbolic.from_mujoco(env.data.qpos[: c.NQ_ROBOT].copy())
            settings = cfg.walking | dict(cfg.problem)
            problem = walk_problem(opt.model, distance=cfg.distance, turn=cfg.turn, q0=q0, **settings)
            plan = opt.solve(problem, max_iter=cfg.max_iter)
        else:
            from locoman.planner_agent.trolley_scenario import DECK_EDGE_INSET, SUBTASKS, chain, plan_trolley_scenario

            subtasks = SUBTASKS[: SUBTASKS.index(cfg.until) + 1]
            results = plan_trolley_scenario(
                env,
                opt,
                subtasks=subtasks,
                max_iter=cfg.max_iter,
                walking=cfg.walking,
                grip=dict(cfg.grip),
                grasp_height=cfg.grasp_height,
                carry_momentum=cfg.carry_momentum,
                carry_max_step=cfg.carry_max_step or None,
                carry_step_duration=cfg.carry_step_duration or None,
                carry_turn=cfg.carry_turn,
                place_waist_torque=cfg.place_waist_torque or None,
                place_upright=cfg.place_upright,
                place_tilt_margin=cfg.place_tilt_margin or None,
                place_thighs=cfg.place_thighs,
                place_standoff=cfg.place_standoff or None,
                deck_inset=cfg.deck_inset or DECK_EDGE_INSET,
                legs_under_deck=cfg.legs_under_deck,
                place_lower_s=cfg.place_lower_s or None,
                place_release_s=cfg.place_release_s or None,
                place_ramp=cfg.place_ramp,
                place_own_com=cfg.place_own_com or None,
                push_contact=cfg.push_contact,
            )
            plan = chain(results)
        plan.scenario = env.scenario.name
        return plan

    # -- acting --------------------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Time since the reset [s]."""
        return self._step * self._env.config.ctrl_dt

    def act(self, obs: np.ndarray | None = None) -> np.ndarray:
        """The env's action for the current step (``obs`` is not needed: the agent reads the privileged state)."""
        if self._env is None:
            raise RuntimeError("call agent.reset(env) after env.reset() before acting")
        if self.mode == "open_loop":
            action = self._actions[min(self._step, len(self._actions) - 1)]
        else:
            if self._replan_at is not None and self.time >= self._replan_at:
                self._replan_at = None
                self._replan_push()
            tau = self._tracker.torques(min(self.time, float(self.plan.t[-1])))
            action = (tau / self._env.torque_limit).astype(np.float32)
        self._step += 1
        return action

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """stable-baselines3's ``policy.predict``: ``(action, state)``; the agent is deterministic and keeps no
        recurrent state."""
        return self.act(observation), state
