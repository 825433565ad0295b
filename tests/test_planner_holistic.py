"""The holistic solve (paper eq. (14)): subtask problems joined into one NLP, the stops between them released,
warm-started from the subtask plans (Sec. IV-C-2). Two walks, each solved on its own (stopping at the end of the
first), then as one problem: the robot no longer stops between them."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("adam")

from locoman.planner_agent.consistency import contact_report, dynamics_residual  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.phases import Pose2D  # noqa: E402
from locoman.planner_agent.primitives import sole_midpoint, standing_q0, walk_to  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley_scenario import SubtaskResult, chain  # noqa: E402


@pytest.fixture(scope="module")
def walks():
    model = G1Symbolic()
    opt = TrajectoryOptimizer(model)
    q0 = standing_q0(model)
    here = sole_midpoint(model, q0)
    first = walk_to(model, q0, Pose2D(here.x + 0.4, here.y, 0.0), name="first")
    p1 = opt.solve(first)
    second = walk_to(model, p1.q[-1], Pose2D(here.x + 0.8, here.y + 0.1, 0.3), name="second")
    p2 = opt.solve(second)
    held = opt.solve_holistic([first, second], [p1, p2])
    return model, [first, second], [p1, p2], held


def test_subtasks_and_the_holistic_solve_converge(walks):
    model, problems, subtasks, held = walks
    assert [p.solver.status for p in subtasks + held] == ["Solve_Succeeded"] * 4
    assert held[0].solver.iterations == held[1].solver.iterations  # one solve
    # A relaxation of the subtask chain, started from it: a lower optimum (the stop is no longer imposed).
    assert held[0].solver.objective < sum(p.solver.objective for p in subtasks) - 1.0


def test_the_junction_is_no_longer_a_stop(walks):
    """The subtask plans stand still where they meet; the holistic plan keeps moving there (measured: it sways,
    0.7 kg m/s of linear momentum, while standing in the double supports between the walks), and the junction is one
    state (configuration and velocity tied by the link rows)."""
    model, problems, subtasks, held = walks
    assert np.abs(subtasks[0].v[-1]).max() == 0.0 and np.abs(subtasks[1].v[0]).max() == 0.0
    np.testing.assert_allclose(held[0].q[-1], held[1].q[0], atol=1e-9)
    np.testing.assert_allclose(held[0].v[-1], held[1].v[0], atol=1e-9)
    assert np.linalg.norm(held[0].h[-1, :3]) > 0.3  # [kg m/s]
    np.testing.assert_allclose(held[0].q[0], problems[0].q0, atol=1e-9)  # starts where the scenario does
    assert np.abs(held[1].v[-1]).max() <= 1e-9  # and ends at rest


def test_the_holistic_plan_is_consistent(walks):
    """Eq. (1) along the chained plan (across the junction: its dynamics rows tie the second walk's node 1 to the
    shared state), the soles on their footsteps, friction and CoP within their limits."""
    model, problems, subtasks, held = walks
    plan = chain([SubtaskResult(p.name, p, h) for p, h in zip(problems, held, strict=True)])
    assert dynamics_residual(plan, model) <= 1e-6
    rep = contact_report(plan, model, problems[0].mu)
    assert rep.sole_drift <= 0.003 and rep.friction_use <= 1 + 1e-6 and rep.cop_use <= 1 + 1e-6


def test_the_plans_keep_their_iterate_and_the_multipliers_warm_start(walks):
    """Each plan keeps the solver's iterate (its node vectors and multipliers, one per active row), from which a
    warm start is exact (the contact slacks too); started from the subtasks' multipliers as well, the holistic solve
    reaches the same optimum."""
    model, problems, subtasks, held = walks
    for plan in subtasks + held:
        it = plan.iterate
        assert it.W.shape == it.lam_x.shape and len(it.lam_g) == len(it.rows) == plan.solver.n_constraints
        a, b = next((a, b) for name, a, b in it.layout if name == "q")
        np.testing.assert_array_equal(it.W[a:b].T, plan.q)
    opt = TrajectoryOptimizer(model)
    hot = opt.solve_holistic(problems, subtasks, multipliers=True)
    assert hot[0].solver.status == "Solve_Succeeded"
    assert hot[0].solver.objective == pytest.approx(held[0].solver.objective, rel=1e-5)
    with pytest.raises(ValueError, match="multipliers=True needs warm starts"):
        opt.solve_holistic(problems, None, multipliers=True)


def test_bad_input_is_named():
    opt = TrajectoryOptimizer(G1Symbolic())
    model = opt.model
    q0 = standing_q0(model)
    problem = walk_to(model, q0, Pose2D(0.3, 0.0, 0.0))
    with pytest.raises(ValueError, match=">= 2 subtask problems"):
        opt.solve_holistic([problem])
    with pytest.raises(ValueError, match="1 warm starts for 2 problems"):
        opt.solve_holistic([problem, problem], [None])
