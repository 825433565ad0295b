"""Kinematic replay of a plan in a scenario env: frames for a video (the plan resampled at the render rate)."""

from __future__ import annotations

import mujoco
import numpy as np

from locoman.envs import constants as c
from locoman.envs.rotations import rpy_to_quat
from locoman.planner_agent.model import G1Symbolic
from locoman.planner_agent.plan import Plan


def replay_frames(
    env, plan: Plan, fps: float = 25.0, camera: str = "track", times: np.ndarray | None = None
) -> list[np.ndarray]:
    """RGB frames of ``plan`` (robot and objects) linearly interpolated at ``fps`` (or at ``times`` [s]) and
    rendered by ``env``."""
    d = env.data
    adr = env.object_qpos_addresses
    times = np.arange(0.0, plan.t[-1] + 1e-9, 1.0 / fps) if times is None else np.asarray(times, float)
    frames = []
    for t in times:
        q = np.array([np.interp(t, plan.t, plan.q[:, i]) for i in range(plan.q.shape[1])])
        d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(q)[0]
        for name, traj in plan.objects.items():
            x = np.array([np.interp(t, plan.t, traj[:, i]) for i in range(6)])
            d.qpos[adr[name] : adr[name] + 7] = np.concatenate([x[:3], rpy_to_quat(x[3:])])
        mujoco.mj_forward(env.model, d)
        frames.append(env.render_camera(camera))
    return frames
