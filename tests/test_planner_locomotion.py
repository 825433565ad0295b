"""Walk and step-up TO (schedules of the one builder): separable NLP, convergence, eq. (1), contacts, penetration."""

from __future__ import annotations

import casadi as cs
import gymnasium
import numpy as np
import pytest

pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.planner_agent.consistency import (  # noqa: E402
    contact_report,
    dynamics_residual,
    inverse_dynamics,
    kinematic_replay,
)
from locoman.planner_agent.model import CONTACT_FRAMES, G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import step_up_from_scenario, walk_problem  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.tracking import track, tracking_env  # noqa: E402
from locoman.planner_agent.transcription import SeparableNLP, node_times, node_timesteps  # noqa: E402

from helpers import assert_penetration_within  # noqa: E402


def _double_integrator(N: int = 12):
    """Minimum-effort 1-D double integrator with a nonlinear cost, as stage functions: w = [x, v, u, dt]."""
    w, wp, p = cs.SX.sym("w", 4), cs.SX.sym("wp", 4), cs.SX.sym("p", 1)
    cost = w[2] ** 2 + 0.1 * (w[0] - p[0]) ** 4 + cs.cos(w[0])
    g = cs.vertcat(w[1] - wp[1] - w[3] * w[2], w[0] - wp[0] - w[3] * w[1], w[3] - wp[3])
    F_l, F_g = cs.Function("l", [w, p], [cost]), cs.Function("g", [w, wp, p], [g])
    rows = [np.array([], int)] + [np.arange(3)] * (N - 1)
    lbw, ubw = np.full((4, N), -10.0), np.full((4, N), 10.0)
    lbw[:2, 0] = ubw[:2, 0] = 0.0
    lbw[3], ubw[3] = 0.05, 0.2
    lbw[1, -1] = ubw[1, -1] = 0.0
    P = np.full((1, N), 1.0)
    return F_l, F_g, rows, lbw, ubw, P


def test_separable_nlp_matches_plain_ipopt():
    F_l, F_g, rows, lbw, ubw, P = _double_integrator()
    N = len(rows)
    nlp = SeparableNLP(F_l, F_g, rows, {"ipopt.print_level": 0, "ipopt.tol": 1e-10})
    ng = sum(len(r) for r in rows)
    W0 = np.zeros((4, N))
    W0[3] = 0.1
    res = nlp.solve(W0, lbw, ubw, np.zeros(ng), np.zeros(ng), P)
    assert res.stats["success"]
    # The same NLP through casadi's own derivatives.
    X = cs.MX.sym("X", 4, N)
    g = [F_g(X[:, k], X[:, k - 1], P[:, k])[rows[k]] for k in range(1, N)]
    f = sum(F_l(X[:, k], P[:, k]) for k in range(N))
    ref = cs.nlpsol(
        "ref",
        "ipopt",
        {"x": cs.vec(X), "f": f, "g": cs.vertcat(*g)},
        {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10},
    )
    sol = ref(x0=W0.ravel(order="F"), lbx=lbw.ravel(order="F"), ubx=ubw.ravel(order="F"), lbg=0, ubg=0)
    np.testing.assert_allclose(res.W.ravel(order="F"), np.array(sol["x"]).ravel(), atol=1e-6)


def test_node_times_and_timesteps_are_inverse():
    t = np.cumsum(np.r_[0.0, np.random.default_rng(0).uniform(0.1, 0.3, 9)])
    dts = node_timesteps(t)
    assert dts.shape == t.shape and dts[0] == dts[1] and np.all(dts > 0)
    np.testing.assert_allclose(node_times(dts), t, atol=1e-12)


def test_separable_nlp_rejects_nonlinear_coupling():
    w, wp, p = cs.SX.sym("w", 2), cs.SX.sym("wp", 2), cs.SX.sym("p", 1)
    F_l = cs.Function("l", [w, p], [cs.sumsqr(w)])
    F_g = cs.Function("g", [w, wp, p], [w[0] - wp[0] * w[1]])  # product with the previous node
    with pytest.raises(ValueError, match="linear in w_prev"):
        SeparableNLP(F_l, F_g, [np.array([0])] * 3)


@pytest.fixture(scope="module")
def model():
    return G1Symbolic()


@pytest.fixture(scope="module")
def optimizer(model):
    return TrajectoryOptimizer(model)


def _check_plan(plan, model, mu):
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    assert dynamics_residual(plan, model) <= 1e-6
    rep = contact_report(plan, model, mu)
    assert rep.sole_drift <= 0.003
    assert rep.friction_use <= 1 + 1e-6 and rep.cop_use <= 1 + 1e-6
    lo, hi = (np.array([model.mj_model.jnt_range[j + 1][k] for j in range(29)]) for k in (0, 1))
    assert np.all(plan.q[:, 6:] >= lo - 1e-6) and np.all(plan.q[:, 6:] <= hi + 1e-6)
    assert inverse_dynamics(plan).within_limits
    return rep


def test_walk_to_target_pose(model, optimizer):
    """The issue's walk: 1.5 m forward with a 0.6 rad turn, to the target pose of the soles' midpoint."""
    prob = walk_problem(model, distance=1.5, turn=0.6)
    plan = optimizer.solve(prob)
    rep = _check_plan(plan, model, prob.mu)
    assert rep.swing_clearance >= 0.04  # every swing lifts its sole (z_lb: half the 8 cm clearance)
    soles = [np.array(model.frame_position(f)(plan.q[-1])).ravel() for f in ("left_sole", "right_sole")]
    mid = 0.5 * (soles[0] + soles[1])
    assert np.hypot(mid[0] - 1.5, mid[1]) < 0.01
    assert abs(plan.q[-1, 5] - 0.6) < 0.03  # base yaw at the target heading
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    assert_penetration_within(kinematic_replay(env, plan), plan)


def test_unconverged_solve_restarts_from_its_last_iterate(model, optimizer):
    """``restarts``: a walk cut off at 8 iterations starts again from its last iterate until it converges, to the
    optimum of one uninterrupted solve; the stats add the tries up. A negative count is refused."""
    prob = walk_problem(model, distance=0.5, turn=0.0)
    cut = optimizer.solve(prob, max_iter=8)
    assert cut.solver.status == "Maximum_Iterations_Exceeded" and cut.solver.restarts == 0
    plan = optimizer.solve(prob, max_iter=8, restarts=10)
    assert plan.solver.success, plan.solver.status
    assert 1 <= plan.solver.restarts <= 10
    assert plan.solver.iterations > 8 * plan.solver.restarts
    whole = optimizer.solve(prob)
    assert abs(plan.solver.objective - whole.solver.objective) <= 1e-3 * abs(whole.solver.objective)
    with pytest.raises(ValueError, match="restarts"):
        optimizer.solve(prob, restarts=-1)


def _sole_heights(env) -> list[float]:
    """Heights of the two sole frames in the physics [m]."""
    out = []
    for f in ("left_sole", "right_sole"):
        spec = CONTACT_FRAMES[f]
        b = env.model.body(spec.body).id
        out.append(float((env.data.xpos[b] + env.data.xmat[b].reshape(3, 3) @ np.asarray(spec.offset))[2]))
    return out


def test_step_up_on_s1_box(model, optimizer, tmp_path):
    """Step up onto the S1 box where the env placed it and back down: no penetration deeper than 5 mm, and the
    plan executed in physics without a fall."""
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    prob = step_up_from_scenario(env, model)
    plan = optimizer.solve(prob)
    rep = _check_plan(plan, model, prob.mu)
    assert rep.swing_clearance >= 0.04
    box = env.scenario.object("box")
    on_box = [i for i, (name, _, _) in enumerate(plan.phases) if name == "on_box"][0]
    k = plan.phases[on_box][1]
    for f in ("left_sole", "right_sole"):
        assert abs(float(np.array(model.frame_position(f)(plan.q[k])).ravel()[2]) - box.size[2]) < 0.002
    assert_penetration_within(kinematic_replay(env, plan), plan)
    back = type(plan).load(plan.save(tmp_path / "step_up.npz"))
    np.testing.assert_array_equal(back.q, plan.q)
    assert back.parameters["in_contact"]["left_sole"] == plan.parameters["in_contact"]["left_sole"]
    # Executed in physics (the tracking QP at 500 Hz): up onto the real box, both feet on its top, and down,
    # without a fall.
    tenv = tracking_env("G1BasketRetrieval-v0")
    tenv.reset(seed=0, options={"randomize_poses": False})
    heights = []
    rollout = track(tenv, plan, settle_s=0.5, monitor=lambda t, e: heights.append((t, _sole_heights(e))))
    assert not rollout.fell and rollout.qp_failures == 0
    assert rollout.t[-1] >= plan.t[-1]
    assert rollout.com_error.max() < 0.05
    t_on, t_off = plan.t[plan.phases[on_box][1]], plan.t[plan.phases[on_box][2] - 1]
    on_top = [h for t, h in heights if t_on + 0.1 <= t <= t_off]
    assert on_top and np.abs(np.array(on_top) - box.size[2]).max() < 0.01
    assert np.abs(np.array(heights[-1][1])).max() < 0.01  # back on the floor
    box_shift = np.linalg.norm(rollout.object_positions["box"][-1] - rollout.object_positions["box"][0])
    assert box_shift < 0.01  # stood on, not kicked


def test_heading_references_are_continuous_across_pi(model, optimizer):
    """A walk whose heading crosses +-pi (turning from 2.9 to 3.5 rad, i.e. to -2.78 wrapped): the per-node base yaw
    reference and the IK warm start's base yaw follow it without a 2 pi jump (one cost Table I's base-pose term
    1e2 * (2 pi)^2 per node)."""
    from locoman.planner_agent.phases import Pose2D
    from locoman.planner_agent.primitives import standing_q0, walk_to
    from locoman.planner_agent.problem import _Structure

    q0 = standing_q0(model, yaw=2.9)
    problem = walk_to(model, q0, Pose2D(-0.3, 0.05, 3.5 - 2 * np.pi))
    info = optimizer.stage_functions(_Structure.of(problem))[2]
    _, P, _, _ = optimizer._nodes(problem, info)
    yaw_ref = P[info["P"]["yaw_ref"]].ravel()
    for yaws in (yaw_ref, problem.q_guess[:, 5]):
        assert np.max(np.abs(np.diff(yaws))) < 0.5
        assert abs(yaws[0] - 2.9) < 0.1 and abs(yaws[-1] - 3.5) < 0.1  # ends at 3.5, not at -2.78
