"""Disturbances for robustness tests: a push on the pelvis as a gymnasium wrapper."""

from __future__ import annotations

import gymnasium
import numpy as np

from locoman.envs import constants as c


class PelvisPush(gymnasium.Wrapper):
    """Apply the world-frame force ``force`` [N] (3,) at the pelvis origin from ``start_s`` for ``duration_s``
    [s] of simulated time after each reset (MuJoCo ``xfrc_applied``; the force is held over whole control steps,
    so its duration is rounded to the env's control period). ``info["push"]`` says whether it acts this step."""

    def __init__(self, env: gymnasium.Env, force, start_s: float, duration_s: float = 0.1):
        super().__init__(env)
        self.force = np.asarray(force, float)
        if self.force.shape != (3,):
            raise ValueError(f"force must be a world-frame (fx, fy, fz) in N, got shape {self.force.shape}")
        if duration_s < 0 or start_s < 0:
            raise ValueError(f"start_s={start_s} and duration_s={duration_s} must be >= 0")
        self.start_s, self.duration_s = float(start_s), float(duration_s)
        u = env.unwrapped
        self._pelvis = u.model.body(c.PELVIS_BODY).id
        self._dt = u.config.ctrl_dt
        self._t = 0.0

    def reset(self, **kwargs):
        self._t = 0.0
        self.env.unwrapped.data.xfrc_applied[self._pelvis] = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        on = self.start_s - 1e-9 <= self._t < self.start_s + self.duration_s - 1e-9
        self.env.unwrapped.data.xfrc_applied[self._pelvis, :3] = self.force if on else 0.0
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += self._dt
        return obs, reward, terminated, truncated, {**info, "push": on}
