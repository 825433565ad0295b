"""One episode through gymnasium's loop: how it ended, when each subtask latched, what it cost."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from locoman.tasks.predicates import yaw_of


@dataclass(frozen=True)
class Episode:
    """One episode of :func:`run_episode`.

    steps, sim_s: env steps and simulated time [s]; wall_s: the loop's wall time [s] (an agent's planning in its
    ``reset`` excluded); act_s: median wall time of one ``predict`` call [s]; failure: the env's
    ``info["failure"]`` at the end ("" if none); success: ``info["success"]``; truncated: the time limit or
    ``max_s`` ended it; base: the pelvis pose at the end (x, y [m], yaw [rad]); episode_return: the sum of the
    rewards; subtask_s: the simulated time [s] at which each subtask's latched flag (``info["progress"]``) first
    held, ``None`` for those that never did; info: the env's last info.
    """

    steps: int
    sim_s: float
    wall_s: float
    act_s: float
    failure: str
    success: bool
    truncated: bool
    base: tuple[float, float, float]
    info: dict
    episode_return: float = 0.0
    subtask_s: dict[str, float | None] = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second of the control loop."""
        return self.sim_s / max(self.wall_s, 1e-9)

    @property
    def subtasks_reached(self) -> list[str]:
        """The subtasks that latched, in scenario order."""
        return [k for k, t in self.subtask_s.items() if t is not None]


def run_episode(env, agent, obs, max_s: float | None = None, on_step=None, reset_info: dict | None = None) -> Episode:
    """Step ``env`` (already reset, ``obs`` its observation, ``reset_info`` its info) with ``agent.predict``
    through gymnasium's loop until it terminates, truncates, or ``max_s`` [s] of simulated time have passed;
    ``on_step(env.unwrapped)`` is called after every step (recording)."""
    u = env.unwrapped
    dt = u.config.ctrl_dt
    subtask_s: dict[str, float | None] = dict.fromkeys(u.scenario.subtask_names)
    for k, v in (reset_info or {}).get("progress", {}).items():
        if v >= 0.5:
            subtask_s[k] = 0.0
    steps, act, info, ret = 0, [], {}, 0.0
    terminated = truncated = False
    limit = np.inf if max_s is None else round(max_s / dt)
    t0 = time.perf_counter()
    while steps < limit:
        a0 = time.perf_counter()
        action, _ = agent.predict(obs, deterministic=True)
        act.append(time.perf_counter() - a0)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        ret += float(reward)
        for k, v in info["progress"].items():
            if v >= 0.5 and subtask_s[k] is None:
                subtask_s[k] = steps * dt
        if on_step is not None:
            on_step(u)
        if terminated or truncated:
            break
    wall = time.perf_counter() - t0
    return Episode(
        steps=steps,
        sim_s=steps * dt,
        wall_s=wall,
        act_s=float(np.median(act)) if act else 0.0,
        failure=str(info.get("failure", "")),
        success=bool(info.get("success", False)),
        truncated=bool(truncated or (steps >= limit and not terminated)),
        base=(float(u.data.qpos[0]), float(u.data.qpos[1]), yaw_of(u.data.xmat[u._pelvis].reshape(3, 3))),
        info=info,
        episode_return=ret,
        subtask_s=subtask_s,
    )
