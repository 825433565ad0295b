"""What ``--agent`` names: the agents an evaluation runs, each with the env (control mode and rate) it acts in.

=====================  ===================================================================================
spec                   agent
=====================  ===================================================================================
``planner``            :class:`~locoman.planner_agent.agent.PlannerAgent`, tracked (whole-body QP at 500 Hz,
                       torque mode), the env's scenario task (S2: ``trolley``; S1 has no planner task yet)
``planner:TASK[:UNTIL]`` the same with the task ``walk`` or ``trolley`` (and S2's last subtask ``UNTIL``)
``ppo:PATH``           a stable-baselines3 PPO run of ``locoman train`` (its folder or its ``model.zip``)
``sac:PATH``           the same for SAC
``bc:PATH``            a behaviour-cloning policy of ``locoman train --algo bc`` (folder or ``policy.pt``)
``zero``               zero actions (position mode: hold the stand pose; torque mode: no torque)
``random``             uniform random actions, seeded by the cell's seed
=====================  ===================================================================================

Every agent has ``reset(env)`` (called after ``env.reset``) and stable-baselines3's ``predict(obs, state,
episode_start, deterministic) -> (action, state)``. Learned agents act in the control mode and rate they were
trained in (kept in their run's ``run.json``); ``zero`` and ``random`` in the env's default ``position`` mode.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

KINDS: tuple[str, ...] = ("planner", "ppo", "sac", "bc", "zero", "random")
LEARNED: tuple[str, ...] = ("ppo", "sac", "bc")
FINGERPRINTED: tuple[str, ...] = (*LEARNED, "planner")  # kinds whose records carry AgentSpec.fingerprint()
RUN_FILE = "run.json"  # a learned agent's run: env id, control mode, env kwargs, algorithm, budget


class ZeroAgent:
    """Zero actions."""

    def __init__(self, action_space):
        self._action = np.zeros(action_space.shape, dtype=np.float32)

    def reset(self, env) -> None:
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self._action.copy(), state


class RandomAgent:
    """Uniform random actions in the action space, from a generator seeded with ``seed``."""

    def __init__(self, action_space, seed: int = 0):
        self._space, self._seed = action_space, seed

    def reset(self, env) -> None:
        self._space.seed(self._seed)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self._space.sample(), state


def read_run(path: str | Path) -> tuple[Path, dict]:
    """A learned agent's run folder and its ``run.json`` (``path``: the folder or a file in it)."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    run_file = folder / RUN_FILE
    if not run_file.exists():
        raise FileNotFoundError(f"{run_file} not found: give the folder that `locoman train` wrote (--out)")
    return folder, json.loads(run_file.read_text())


class PolicyAgent:
    """A stable-baselines3 PPO or SAC policy of ``locoman train`` (its final ``model.zip``), with the run's final
    ``VecNormalize`` observation statistics; actions are the policy's deterministic ones by default."""

    def __init__(self, folder: str | Path, algo: str):
        import stable_baselines3 as sb3

        self.folder, self.run = read_run(folder)
        if self.run["algo"] != algo:
            raise ValueError(f"{self.folder} is a {self.run['algo']!r} run, not {algo!r}")
        self.model = getattr(sb3, algo.upper()).load(self.folder / "model.zip", device="cpu")
        stats = self.folder / "vecnormalize.json"
        norm = json.loads(stats.read_text()) if stats.exists() else None
        self._mean = None if norm is None else np.asarray(norm["mean"])
        self._scale = None if norm is None else 1.0 / np.sqrt(np.asarray(norm["var"]) + norm["epsilon"])
        self._clip = None if norm is None else norm["clip_obs"]

    def reset(self, env) -> None:
        pass

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """``VecNormalize.normalize_obs`` with the training run's final statistics."""
        if self._mean is None:
            return observation
        return np.clip((observation - self._mean) * self._scale, -self._clip, self._clip).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        action, _ = self.model.predict(self.normalize(np.asarray(observation)), deterministic=deterministic)
        return action, state


@dataclass(frozen=True)
class AgentSpec:
    """A parsed ``--agent`` value (see the module docstring)."""

    kind: str
    arg: str = ""

    @classmethod
    def parse(cls, text: str) -> AgentSpec:
        kind, _, arg = text.partition(":")
        if kind not in KINDS:
            raise ValueError(
                f"unknown agent {text!r}; valid: planner[:TASK[:UNTIL]], ppo:PATH, sac:PATH, bc:PATH, zero, random"
            )
        if kind in LEARNED and not arg:
            raise ValueError(f"agent {kind!r} needs the run it loads: {kind}:PATH (the folder `locoman train` wrote)")
        if kind in ("zero", "random") and arg:
            raise ValueError(f"agent {kind!r} takes no argument, got {text!r}")
        return cls(kind, arg)

    def __str__(self) -> str:
        return f"{self.kind}:{self.arg}" if self.arg else self.kind

    @property
    def slug(self) -> str:
        """A file-name-safe name (results folders): ``ppo:runs/ppo1`` -> ``ppo-ppo1``."""
        if self.kind in LEARNED:
            path = Path(self.arg).resolve()
            return f"{self.kind}-{(path if path.is_dir() else path.parent).name}"
        return str(self).replace(":", "-")

    def planner_task(self, env_id: str) -> tuple[str, str | None]:
        """The planner's (task, until) in ``env_id``."""
        from locoman.planner_agent.agent import TASKS

        task, _, until = self.arg.partition(":")
        if not task:
            if env_id != "G1Trolley-v0":
                raise ValueError(
                    f"the planner has no task for {env_id} yet (S1 is planned by no scenario task); "
                    f"use planner:walk, or one of the tasks {list(TASKS)}"
                )
            task = "trolley"
        if task not in TASKS:
            raise ValueError(f"unknown planner task {task!r}; valid: {list(TASKS)}")
        return task, until or None

    def fingerprint(self) -> str | None:
        """What the agent's episodes depend on beyond its spec, as a hash: a learned agent's weights file, the
        planner's code (the source of ``planner_agent``, ``envs`` and ``tasks``: its plans, tracker and physics);
        None for the others. An evaluation record with another fingerprint is not reused."""
        if self.kind == "planner":
            from locoman.planner_agent.agent import episode_fingerprint

            return episode_fingerprint()
        if self.kind not in LEARNED:
            return None
        folder, _ = read_run(self.arg)
        weights = folder / ("policy.pt" if self.kind == "bc" else "model.zip")
        return hashlib.sha256(weights.read_bytes()).hexdigest()[:16]

    def make_env(self, env_id: str, **kwargs):
        """The env this agent acts in: ``env_id`` in the agent's control mode and rate."""
        import gymnasium

        from locoman.planner_agent.agent import make_env

        if self.kind == "planner":  # S2 with the palms gripping the handle, as AgentConfig.executable's push needs
            if self.planner_task(env_id)[0] == "trolley":
                kwargs.setdefault("handle_grip", "prehensile")
            return make_env(env_id, "tracked", **kwargs)
        if self.kind in LEARNED:
            _, run = read_run(self.arg)
            if run["env_id"] != env_id:
                raise ValueError(f"{self} was trained on {run['env_id']}, not {env_id}")
            if run.get("max_episode_steps"):  # the recorded time limit (e.g. 60 s at the demonstrations' rate)
                kwargs.setdefault("max_episode_steps", run["max_episode_steps"])
            return gymnasium.make(env_id, **(run["env_kwargs"] | kwargs))
        return gymnasium.make(env_id, **kwargs)

    def build(self, env, seed: int = 0, cache_dir=None, optimizer=None):
        """The agent for ``env`` (made by :meth:`make_env`); ``seed`` seeds ``random``; ``cache_dir`` and
        ``optimizer`` are the planner's (``PlannerAgent``)."""
        if self.kind == "zero":
            return ZeroAgent(env.action_space)
        if self.kind == "random":
            return RandomAgent(env.action_space, seed)
        if self.kind in ("ppo", "sac"):
            return PolicyAgent(self.arg, self.kind)
        if self.kind == "bc":
            from locoman.learning.bc import BCAgent

            return BCAgent(self.arg)
        from locoman.planner_agent.agent import AgentConfig, PlannerAgent

        task, until = self.planner_task(env.spec.id if env.spec else "")
        executable = AgentConfig.executable if task == "trolley" else AgentConfig
        config = executable(until=until) if until else executable()
        return PlannerAgent(task, "tracked", config=config, cache_dir=cache_dir, optimizer=optimizer)
