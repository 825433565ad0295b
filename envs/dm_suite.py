"""The locoman tasks through dm_control's conventions: ``dm_env.Environment`` over the same MuJoCo physics.

::

    from locoman.envs import dm_suite
    env = dm_suite.load("trolley")                # or "basket_retrieval"; control_mode=..., seed=..., options=...
    timestep = env.reset()                        # dm_env.TimeStep(FIRST, observation=dict of arrays)
    while not timestep.last():
        timestep = env.step(np.zeros(env.action_spec().shape))

The environment wraps the registered Gymnasium env (``gymnasium.make``, so its physics, reward terms, subtask
predicates, failures and 60 s time limit are the same): observations are a dict with one array per block of the
Gymnasium observation's documented layout (``base_pos``, ``base_quat``, ``joint_pos``, ..., ``progress``);
``discount`` is 0 when the episode terminates (a failure or success) and 1 when the time limit truncates it, as
dm_control's suites do. ``env.info`` is the Gymnasium info of the last step (``success``, subtask flags,
``failure``); ``env.gym_env`` the wrapped env (``.unwrapped.model`` / ``.data`` for ``mujoco.viewer``).

``dm_control.viewer`` drives a ``dm_control.mujoco.Physics`` of its own, which these envs do not use: view them
with ``mujoco.viewer.launch_passive(model, data)`` instead (both need a display).
"""

from __future__ import annotations

import dm_env
import gymnasium
import numpy as np
from dm_env import specs

TASKS: dict[str, str] = {"trolley": "G1Trolley-v0", "basket_retrieval": "G1BasketRetrieval-v0"}


class LocomanDmEnv(dm_env.Environment):
    """A locoman Gymnasium env as a ``dm_env.Environment`` (see the module docstring)."""

    def __init__(self, env_id: str, seed: int | None = None, options: dict | None = None, **make_kwargs):
        self.gym_env = gymnasium.make(env_id, **make_kwargs)
        u = self.gym_env.unwrapped
        self._layout = [(name, sl) for name, sl, _ in u._observation_layout()]
        self._seed, self._options = seed, options
        self._reset_next = True
        self.info: dict = {}
        space = self.gym_env.action_space
        self._action_spec = specs.BoundedArray(space.shape, np.float32, space.low, space.high, name="action")
        self._observation_spec = {
            name: specs.Array((sl.stop - sl.start,), np.float32, name=name) for name, sl in self._layout
        }

    def _observation(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        return {name: flat[sl].astype(np.float32) for name, sl in self._layout}

    def reset(self) -> dm_env.TimeStep:
        """A new episode (the first reset uses ``seed``; later ones continue its generator)."""
        obs, self.info = self.gym_env.reset(seed=self._seed, options=self._options)
        self._seed = None
        self._reset_next = False
        return dm_env.restart(self._observation(obs))

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next:
            return self.reset()
        obs, reward, terminated, truncated, self.info = self.gym_env.step(np.asarray(action, dtype=np.float32))
        observation = self._observation(obs)
        if terminated:
            self._reset_next = True
            return dm_env.termination(np.float32(reward), observation)
        if truncated:
            self._reset_next = True
            return dm_env.truncation(np.float32(reward), observation)
        return dm_env.transition(np.float32(reward), observation)

    def action_spec(self) -> specs.BoundedArray:
        return self._action_spec

    def observation_spec(self) -> dict[str, specs.Array]:
        return self._observation_spec

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float32, name="reward")

    def close(self) -> None:
        self.gym_env.close()


def load(task: str, seed: int | None = None, options: dict | None = None, **make_kwargs) -> LocomanDmEnv:
    """The dm_env of ``task`` (``"trolley"`` or ``"basket_retrieval"``); ``seed`` and ``options`` go to the
    first reset, ``make_kwargs`` (``control_mode``, ``config``, ...) to ``gymnasium.make``."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid: {list(TASKS)}")
    return LocomanDmEnv(TASKS[task], seed=seed, options=options, **make_kwargs)
