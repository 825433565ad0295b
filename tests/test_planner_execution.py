"""Plans to PD + feed-forward actions, and their open-loop rollout report."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")

from locoman.envs import constants as c  # noqa: E402
from locoman.planner_agent.execution import execute, plan_to_actions  # noqa: E402
from locoman.planner_agent.plan import Plan  # noqa: E402


def _stand_plan(n=6, duration=1.0):
    q = np.zeros((n, 35))
    q[:, :3] = [0.0, 0.0, c.STAND_BASE_HEIGHT]
    q[:, 6:] = c.STAND_JOINT_POS
    q[:, 6 + c.JOINT_NAMES.index("left_elbow_joint")] = np.linspace(1.28, 0.8, n)  # bend the left elbow
    t = np.linspace(0.0, duration, n)
    v = np.gradient(q, t, axis=0)
    return Plan(t=t, q=q, v=v, h=np.zeros((n, 6)))


def test_actions_follow_the_plan():
    plan = _stand_plan()
    times, actions = plan_to_actions(plan, 0.02)
    assert actions.shape == (len(times), 87) and times[-1] == pytest.approx(1.0)
    elbow = c.JOINT_NAMES.index("left_elbow_joint")
    # The planned elbow ramp is linear, 1.28 -> 0.8 rad over 1 s: the resampled targets lie on that line and its
    # rate is -0.48 rad/s throughout; the other joints hold the stand pose.
    np.testing.assert_allclose(actions[:, elbow], 1.28 - 0.48 * times, atol=1e-12)
    np.testing.assert_allclose(actions[:, 29 + elbow], -0.48, atol=1e-12)
    others = np.arange(c.NUM_JOINTS) != elbow
    np.testing.assert_allclose(actions[:, :29][:, others], np.tile(c.STAND_JOINT_POS[others], (len(times), 1)))
    # The feed-forward holds the forearm against gravity: its moment about the elbow grows as the forearm straightens
    # towards the horizontal (measured: -0.21 -> -0.89 N m).
    tau_elbow = actions[:, 58 + elbow]
    assert tau_elbow[0] < -0.1 and tau_elbow[-1] < tau_elbow[0] - 0.4 and np.all(np.isfinite(actions))


def test_open_loop_pd_tracking_of_a_slow_arm_motion():
    env = gymnasium.make("G1Trolley-v0", control_mode="pd_ff").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    plan = _stand_plan()
    rollout = execute(env, plan, feedforward=False)
    assert not rollout.fell
    assert rollout.base_error.max() < 0.02  # the pelvis stays within 2 cm of the plan
    elbow = env._jq[c.JOINT_NAMES.index("left_elbow_joint")]
    assert env.data.qpos[elbow] == pytest.approx(0.8, abs=0.05)  # the arm reached the planned angle
    with pytest.raises(ValueError, match="pd_ff"):
        execute(gymnasium.make("G1Trolley-v0").unwrapped, plan)
