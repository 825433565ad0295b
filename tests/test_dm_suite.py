"""``envs.dm_suite``: the tasks as ``dm_env.Environment``s, conforming to dm_env's own tests, same physics."""

from __future__ import annotations

import unittest

import gymnasium
import numpy as np
import pytest

dm_env = pytest.importorskip("dm_env")
from dm_env import test_utils  # noqa: E402

from locoman.envs import dm_suite  # noqa: E402


class TrolleyConformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return dm_suite.load("trolley", seed=0)


class BasketConformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
    def make_object_under_test(self):
        return dm_suite.load("basket_retrieval", seed=0, control_mode="torque")


def test_same_physics_rewards_and_success_as_gymnasium():
    """The same seed, options and actions give the same observations, rewards and info in both APIs."""
    options = {"box_mass": 5.0, "robot_yaw": 0.6}
    dm = dm_suite.load("trolley", seed=3, options=options)
    gym = gymnasium.make("G1Trolley-v0")
    ts = dm.reset()
    obs, _ = gym.reset(seed=3, options=options)
    assert ts.first() and np.array_equal(np.concatenate(list(ts.observation.values())), obs)
    assert list(ts.observation) == [name for name, _, _ in gym.unwrapped._observation_layout()]
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-0.3, 0.3, 29).astype(np.float32)
        ts = dm.step(a)
        obs, reward, terminated, truncated, info = gym.step(a)
        assert np.array_equal(np.concatenate(list(ts.observation.values())), obs)
        assert ts.reward == np.float32(reward) and dm.info["success"] == info["success"]
        assert dm.info["progress"] == info["progress"]
        if terminated:
            break


def test_a_fall_terminates_with_zero_discount():
    env = dm_suite.load("trolley", seed=0, control_mode="torque")
    env.reset()
    ts = env.step(np.zeros(29))
    for _ in range(500):  # zero torque: the G1 collapses
        if ts.last():
            break
        ts = env.step(np.zeros(29))
    assert ts.last() and ts.discount == 0.0 and env.info["failure"] == "fallen"
    assert env.step(np.zeros(29)).first()  # the next step starts a new episode, as dm_env specifies
    with pytest.raises(ValueError, match="valid: \\['trolley', 'basket_retrieval'\\]"):
        dm_suite.load("kitchen")
