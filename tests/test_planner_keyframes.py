"""Keyframe costs (paper Sec. IV-C, eqs. 9-10) and footsteps as decision variables, on the issue's walk."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("adam")

from locoman.planner_agent.consistency import contact_report, dynamics_residual  # noqa: E402
from locoman.planner_agent.keyframes import KeyframeTarget  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import walk_problem  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return G1Symbolic()


@pytest.fixture(scope="module")
def walk(model):
    """The issue's walk (1.5 m, 0.6 rad) and its plan with the footsteps fixed and no keyframes."""
    prob = walk_problem(model, distance=1.5, turn=0.6)
    return prob, TrajectoryOptimizer(model).solve(prob)


def _feet_midpoint(model, q) -> np.ndarray:
    return 0.5 * sum(np.array(model.frame_position(f)(q)).ravel()[:2] for f in ("left_sole", "right_sole"))


def _check(plan, model, prob):
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    assert dynamics_residual(plan, model) <= 1e-6
    assert contact_report(plan, model, prob.mu).sole_drift <= 0.003


def test_foot_keyframe_moves_the_free_footsteps_to_its_target(model, walk):
    """eq. (10) on the final stance with the footsteps free: the soles' midpoint ends at a target 11 cm off the
    footstep plan (within 1 cm), where the fixed footsteps end on the plan. With the paper's W_f = 5e2 over this
    4-node stance the pull is weak (the midpoint stops ~17 cm short, a diagnostic run), so the test raises it."""
    prob, fixed = walk
    target = np.array([1.45, 0.10])
    assert np.linalg.norm(_feet_midpoint(model, fixed.q[-1]) - target) > 0.10
    free = dataclasses.replace(
        prob,
        free_footsteps=True,
        keyframes=(KeyframeTarget(prob.schedule.phases[-1].name, feet_xy=tuple(target)),),
        weights=dataclasses.replace(prob.weights, keyframe_foot=5e4),
    )
    plan = TrajectoryOptimizer(model).solve(free)
    _check(plan, model, free)
    assert np.linalg.norm(_feet_midpoint(model, plan.q[-1]) - target) < 0.01
    xy = np.asarray(plan.parameters["footstep_xy"]["left_sole"])
    sole = np.array(model.frame_position("left_sole")(plan.q[-1])).ravel()[:2]
    np.testing.assert_allclose(xy[-1], sole, atol=1e-6)  # the footstep variable is where the sole stands
    last_left = [pos for frame, pos, _ in plan.parameters["footsteps"] if frame == "left_sole"][-1]
    assert last_left[:2] == pytest.approx(list(xy[-1]), abs=1e-9)


def test_base_keyframe_pulls_the_final_base_height_and_pitch(model, walk):
    """eq. (9) at the walk's last node, the paper's W_b = [100, 10]: the base ends lower and pitched toward a
    keyframe 5 cm below and 0.1 rad forward of the plain plan's end."""
    prob, plain = walk
    z0, pitch0 = plain.q[-1, 2], plain.q[-1, 4]
    kf = KeyframeTarget(prob.schedule.phases[-1].name, base_z=float(z0 - 0.05), base_rpy=(0.0, 0.1, 0.6))
    plan = TrajectoryOptimizer(model).solve(dataclasses.replace(prob, keyframes=(kf,)))
    _check(plan, model, prob)
    assert plan.q[-1, 2] < z0 - 0.003
    assert plan.q[-1, 4] > pitch0 + 0.01


def test_keyframe_mismatches_name_the_phase(model, walk):
    prob, _ = walk
    with pytest.raises(ValueError, match="phase 'carry', which the schedule lacks"):
        dataclasses.replace(prob, keyframes=(KeyframeTarget("carry", feet_xy=(0.0, 0.0)),))
    last = prob.schedule.phases[-1].name
    with pytest.raises(ValueError, match="needs free_footsteps=True"):
        dataclasses.replace(prob, keyframes=(KeyframeTarget(last, feet_xy=(0.0, 0.0)),))
    swing = next(p.name for p in prob.schedule.phases if p.swings)
    with pytest.raises(ValueError, match=f"on '{swing}'.*not a stance"):
        dataclasses.replace(prob, free_footsteps=True, keyframes=(KeyframeTarget(swing, feet_xy=(0.0, 0.0)),))
    with pytest.raises(ValueError, match="both base_z and base_rpy"):
        KeyframeTarget(last, base_z=0.7)
    with pytest.raises(ValueError, match="at must be one of"):
        KeyframeTarget(last, feet_xy=(0.0, 0.0), at="middle")
