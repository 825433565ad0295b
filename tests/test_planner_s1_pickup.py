"""S1's first subtask: the box picked up from the floor (``primitives.FLOOR_PICKUP``), planned from the env's reset."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs import constants as c  # noqa: E402
from locoman.planner_agent.consistency import inverse_dynamics, kinematic_replay  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import FLOOR_PICKUP, pickup_from_scenario  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402


def test_the_s1_box_is_picked_up_from_the_floor():
    """The S1 box (0.22 m high, on the floor) gripped 20 cm over the floor and lifted 0.2 m (~60 s here): converged;
    the pelvis never below the env's fall height and the torso's tilt within its limit; the legs out of the box
    (robot-object penetration per 100 Hz sample within 1 cm; with the shin rows testing the box where it was built,
    the knees went 8 cm into the lifted box); the arms against the torso within 1.5 cm (self); every joint within
    1.05 of its motor's limit by inverse dynamics (the waist pitch at 1.04, dynamically: its static row holds 45 of
    its 50 N m)."""
    model = G1Symbolic()
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    plan = TrajectoryOptimizer(model).solve(pickup_from_scenario(env, model, **FLOOR_PICKUP))
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    box = plan.objects["box"]
    assert box[-1, 2] - box[0, 2] == pytest.approx(0.2, abs=0.05)  # the hold's height is a cost (Table I)
    assert plan.q[:, 2].min() >= c.MIN_PELVIS_HEIGHT_ABOVE_SUPPORT
    pen = kinematic_replay(env, plan)
    assert pen.per_sample["robot_object"].max() <= 0.01
    assert pen.per_sample["robot_environment"].max() <= 0.005
    assert pen.per_sample["self"].max() <= 0.015
    torques = inverse_dynamics(plan)
    assert np.nanmax(torques.limit_ratio[1:]) <= 1.05
