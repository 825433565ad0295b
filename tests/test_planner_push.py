"""The S2 trolley push on the one problem builder: a prehensile handle grasp, the trolley rolling on its chassis
(eq. 7), walking behind it; the plan satisfies the env's own predicates in kinematic replay. And the push with the
palm spheres' point contacts on the bar (what the G1's fingerless hands can do in physics), planned and tracked."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs import constants as c  # noqa: E402
from locoman.envs import handle_grip  # noqa: E402
from locoman.envs.rotations import rpy_to_quat  # noqa: E402
from locoman.planner_agent.consistency import (  # noqa: E402
    contact_report,
    dynamics_residual,
    inverse_dynamics,
    kinematic_replay,
)
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import EXECUTABLE_PUSH, POINT_PUSH, push_from_scenario  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.tracking import WALKING_GAINS, PlanTracker, TrackingGains, tracking_env  # noqa: E402
from locoman.planner_agent.trolley import rear_axle_lateral_speed  # noqa: E402
from locoman.tasks.predicates import wrap_angle  # noqa: E402

from helpers import assert_penetration_within  # noqa: E402


@pytest.fixture(scope="module")
def solved():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    model = G1Symbolic()
    problem = push_from_scenario(env, model, distance=1.0)
    plan = TrajectoryOptimizer(model).solve(problem)
    return env, model, problem, plan


def test_push_converges_and_is_consistent(solved):
    env, model, problem, plan = solved
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    assert dynamics_residual(plan, model) <= 1e-6
    rep = contact_report(plan, model, problem.mu)
    assert rep.sole_drift <= 0.003 and rep.friction_use <= 1 + 1e-6 and rep.cop_use <= 1 + 1e-6
    assert rep.swing_clearance >= 0.04
    assert inverse_dynamics(plan).within_limits
    assert_penetration_within(kinematic_replay(env, plan), plan)


def test_trolley_rolls_without_slipping_sideways(solved):
    env, model, problem, plan = solved
    trolley = problem.trolleys[0]
    X = np.array(plan.parameters["trolley_state"][trolley.name])[:, :6]
    heading = np.array([np.cos(trolley.x0[2]), np.sin(trolley.x0[2])])
    assert (X[-1, :2] - X[0, :2]) @ heading >= 1.0 - 1e-6
    assert np.abs(X[-1, 3:]).max() <= 1e-6  # at rest at the end
    # eq. (7a) along the interpolated plan (nodes and half-way between them): <= 1 cm/s
    mid = 0.5 * (X[1:] + X[:-1])
    assert np.abs(rear_axle_lateral_speed(trolley.model, np.vstack([X, mid]))).max() <= 0.01
    # The palms stay on the handle: each palm within 1 cm of its grasp point on the moving chassis.
    for hand in ("left_hand", "right_hand"):
        g = problem.schedule.phases[-1].contact(hand).pos
        for k in np.flatnonzero(plan.parameters["in_contact"][hand]):
            c, s = np.cos(X[k, 2]), np.sin(X[k, 2])
            target = [X[k, 0] + c * g[0] - s * g[1], X[k, 1] + s * g[0] + c * g[1], g[2]]
            palm = np.array(model.frame_position(hand)(plan.q[k])).ravel()
            assert np.linalg.norm(palm - target) <= 0.01, (hand, k)


def test_plan_satisfies_the_env_predicates(solved):
    """Replayed kinematically at its last node: the env says the trolley is grasped and pushed >= 1 m."""
    env, model, problem, plan = solved
    trolley = plan.objects[problem.trolleys[0].name][-1]
    env.set_robot_configuration(
        G1Symbolic.to_mujoco(plan.q[-1])[0], {"trolley": np.concatenate([trolley[:3], rpy_to_quat(trolley[3:])])}
    )
    flags = env.evaluate()["flags"]
    assert flags["trolley_grasped"] and flags["trolley_pushed"] >= 1.0 - 1e-3, flags


@pytest.fixture(scope="module")
def point_solved():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    model = G1Symbolic()
    problem = push_from_scenario(env, model, distance=1.0, **POINT_PUSH)
    plan = TrajectoryOptimizer(model).solve(problem)
    return env, model, problem, plan


def _handle_frames(problem, plan, k):
    """The bar's outward normal at the left palm, the bar's direction and the heading (world) at node ``k``."""
    trolley = problem.trolleys[0]
    yaw = plan.objects[trolley.name][k, 5]
    c_, s_ = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c_, -s_, 0.0], [s_, c_, 0.0], [0.0, 0.0, 1.0]])
    g = problem.schedule.phases[-1].contact("left_hand").pos
    return Rz @ trolley.model.handle_normal(g), Rz[:, 1], Rz[:, 0]


def test_point_push_plans_only_forces_a_palm_sphere_can_apply(point_solved):
    """Every node a palm is on the bar: its normal force within the bounds, the rest in the friction pyramid, none
    along the bar and no moment but torsion about the contact point; the palms brake the trolley by friction."""
    env, model, problem, plan = point_solved
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    assert dynamics_residual(plan, model) <= 1e-6
    mu, r = problem.grip_mu, c.HAND_SPHERE_RADIUS
    brake = 0.0
    for hand in ("left_hand", "right_hand"):
        nodes = np.flatnonzero(plan.parameters["in_contact"][hand])
        assert len(nodes) >= plan.n_nodes - 2
        for k in nodes:
            n, bar, heading = _handle_frames(problem, plan, k)
            f, tau = plan.forces[hand][k], plan.moments[hand][k]
            fn = f @ n
            assert 5.0 - 1e-5 <= fn <= 15.0 + 1e-5, (hand, k, fn)
            assert abs(f @ bar) <= 1e-5
            assert np.linalg.norm(f - fn * n) <= np.sqrt(2) * mu * fn + 1e-5  # inside the pyramid's corners
            tau_c = tau + r * np.cross(n, f)
            assert np.linalg.norm(tau_c - (tau_c @ n) * n) <= 1e-5
            brake = max(brake, f @ heading)  # a palm pushed forward: it holds the trolley back
    assert brake >= 1.0
    X = plan.objects[problem.trolleys[0].name]
    assert (X[-1, :2] - X[0, :2]) @ np.array([np.cos(X[0, 5]), np.sin(X[0, 5])]) >= 1.0 - 1e-6
    assert np.abs(np.asarray(plan.parameters["trolley_state"][problem.trolleys[0].name])[-1, 3:6]).max() <= 1e-6
    assert_penetration_within(kinematic_replay(env, plan), plan)


def test_tracked_point_push_keeps_the_palms_on_the_bar(point_solved):
    """Its first 2.5 s tracked in physics (planned footsteps' DCM walk, the palms' targets on the measured
    trolley): both palm spheres on the handle in >= 90 % of the steps (99 %; the tracker's box-grip logic on the
    handle kept them there in 83 %), the trolley within 6 cm of its planned path and 0.1 rad of its heading."""
    _, _, problem, plan = point_solved
    env = tracking_env("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    objects = {n: np.concatenate([x[0, :3], rpy_to_quat(x[0, 3:6])]) for n, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0], objects)
    tracker = PlanTracker(env, plan, WALKING_GAINS)
    name = problem.trolleys[0].name
    b, X = env.model.body(name).id, plan.objects[name]
    palms = [env.model.geom(g).id for g in c.HAND_GEOMS]
    bar = env.model.geom(f"{name}_handle").id
    on_bar, err, yaw_err = [], [], []
    for t in np.arange(0.0, 2.5, env.config.ctrl_dt):
        _, _, _, _, info = env.step((tracker.torques(t) / env.torque_limit).astype(np.float32))
        assert not info["fallen"], t
        pairs = {frozenset((con.geom1, con.geom2)) for con in env.data.contact[: env.data.ncon]}
        on_bar.append(all(frozenset((p, bar)) in pairs for p in palms))
        te = t + env.config.ctrl_dt
        ref = np.array([np.interp(te, plan.t, X[:, i]) for i in (0, 1, 5)])
        R = env.data.xmat[b].reshape(3, 3)
        err.append(np.linalg.norm(env.data.xpos[b][:2] - ref[:2]))
        yaw_err.append(abs(np.arctan2(R[1, 0], R[0, 0]) - ref[2]))
    assert np.mean(on_bar) >= 0.9, np.mean(on_bar)
    assert max(err) <= 0.06 and max(yaw_err) <= 0.1, (max(err), max(yaw_err))
    assert env.data.xpos[b][0] - X[0, 0] >= 0.2  # pushed


def test_coasting_push_lets_go_of_a_rolling_trolley():
    """Palms behind the bar push it only: with ``coast`` the stop lets go and the trolley rolls on."""
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    model = G1Symbolic()
    kw = POINT_PUSH | {"palm_angle": 0.0, "handle_normal_force": (2.0, 8.0)}
    problem = push_from_scenario(env, model, distance=1.0, coast=True, **kw)
    plan = TrajectoryOptimizer(model).solve(problem)
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    state = np.asarray(plan.parameters["trolley_state"][problem.trolleys[0].name])
    heading = np.array([np.cos(state[0, 2]), np.sin(state[0, 2])])
    assert (state[-1, :2] - state[0, :2]) @ heading >= 1.0 - 1e-6
    assert state[-1, 3:5] @ heading >= 0.05  # still rolling
    first_stop = dict((n, a) for n, a, _ in plan.phases)["stop"]
    for hand in ("left_hand", "right_hand"):
        in_contact = np.asarray(plan.parameters["in_contact"][hand], bool)
        assert not in_contact[first_stop:].any()
        on = np.flatnonzero(in_contact)
        f_heading = plan.forces[hand][on, :2] @ heading
        assert f_heading.max() <= 1e-6  # the bar only ever pushes the palm back


def test_push_settings_are_checked():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    model = G1Symbolic()
    with pytest.raises(ValueError, match="handle_contact"):
        push_from_scenario(env, model, handle_contact="grip")
    with pytest.raises(ValueError, match="palm_angle"):
        push_from_scenario(env, model, palm_angle=2.0)
    with pytest.raises(ValueError, match="handle_normal_force"):
        push_from_scenario(env, model, handle_contact="point", handle_normal_force=(5.0, 2.0))
    with pytest.raises(ValueError, match="handle_side_force"):
        push_from_scenario(env, model, handle_contact="point", handle_side_force=-1.0)


# --------------------------------------------------------------------------------------------------------------
# The executable push: the env's prehensile grip (envs.handle_grip) and the gripped trolley in the tracker's QP.
# --------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def executable():
    """EXECUTABLE_PUSH planned from the unrandomized reset with the 5 kg box riding the deck; a gripping env, and
    the box's pose on the deck."""
    env = tracking_env("G1Trolley-v0", handle_grip="prehensile").unwrapped
    env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    trolley = next(o for o in env.scenario.objects if o.name == "trolley")
    box = env.scenario.object(env.scenario.manipulated_box)
    deck = env.data.xpos[env.model.body("trolley").id].copy()
    deck[2] = trolley.platform_height + trolley.platform_size[2] / 2 + 1e-3
    load = (5.0, tuple(deck[:2]), 5.0 * (box.size[0] ** 2 + box.size[1] ** 2) / 12)
    model = G1Symbolic()
    plan = TrajectoryOptimizer(model).solve(push_from_scenario(env, model, distance=1.0, load=load, **EXECUTABLE_PUSH))
    return env, plan, np.concatenate([deck, [1.0, 0.0, 0.0, 0.0]])


def _at_plan_start(env, plan, box_pose):
    env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    objects = {n: np.concatenate([x[0, :3], rpy_to_quat(x[0, 3:6])]) for n, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0], {**objects, "box": box_pose})


def test_handle_grip_engages_holds_and_slips(executable, monkeypatch):
    """Palms on the bar grip it at the first step; the grip holds the trolley to the palms (a 60 N pull on the
    trolley moves it by millimetres), slips beyond its strength (here lowered to 20 N) and does not grip again while
    the palm stays on the bar; the grip is part of the env's saved state."""
    env, plan, box = executable
    _at_plan_start(env, plan, box)
    hold = np.zeros(c.NUM_JOINTS, np.float32)
    _, _, _, _, info = env.step(hold)
    assert info["handle_grip"] == [True, True] and info["grip_releases"] == 0
    saved = env.get_state()
    b = env.model.body("trolley").id
    palm = env.model.geom(c.HAND_GEOMS[0]).id
    offset = env.data.xpos[b] - env.data.geom_xpos[palm]
    env.data.xfrc_applied[b, :3] = [-60.0, 0.0, 0.0]
    for _ in range(25):
        env.step(hold)
    assert np.linalg.norm(env.data.xpos[b] - env.data.geom_xpos[palm] - offset) <= 0.01
    monkeypatch.setattr(handle_grip, "MAX_FORCE", 20.0)  # a grip this weak slips under the 60 N pull
    _, _, _, _, info = env.step(hold)
    assert info["handle_grip"] == [False, False] and info["grip_releases"] == 2
    env.data.xfrc_applied[b] = 0.0
    monkeypatch.undo()
    _, _, _, _, info = env.step(hold)
    assert info["handle_grip"] == [False, False]  # a slipped palm must leave the bar before it grips again
    env.set_state(saved)
    assert env.handle_held == (True, True) and env._grip.releases == 0
    with pytest.raises(ValueError, match="handle_grip"):
        gymnasium.make("G1Trolley-v0", handle_grip="magnet")


def test_executable_push_is_tracked_in_physics(executable):
    """The push with the grip and the gripped trolley in the QP, tracked with the default gains to its end and 1 s
    after: no fall, no grip slips, the trolley pushed >= 0.98 m along its heading (the plan: 1 m), within 5 cm of its
    planned path and 0.1 rad of its planned heading, the box still on the deck."""
    env, plan, box = executable
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    _at_plan_start(env, plan, box)
    tracker = PlanTracker(env, plan, TrackingGains())
    b, X = env.model.body("trolley").id, plan.objects["trolley"]
    err, yaw_err = [], []
    for t in np.arange(0.0, plan.t[-1] + 1.0, env.config.ctrl_dt):
        _, _, _, _, info = env.step((tracker.torques(min(t, plan.t[-1])) / env.torque_limit).astype(np.float32))
        assert not info["fallen"], t
        te = min(t + env.config.ctrl_dt, plan.t[-1])
        ref = np.array([np.interp(te, plan.t, X[:, i]) for i in (0, 1, 5)])
        R = env.data.xmat[b].reshape(3, 3)
        err.append(np.linalg.norm(env.data.xpos[b][:2] - ref[:2]))
        yaw_err.append(abs(wrap_angle(np.arctan2(R[1, 0], R[0, 0]) - ref[2])))
    assert info["grip_releases"] == 0 and info["handle_grip"] == [True, True]
    heading = np.array([np.cos(X[0, 5]), np.sin(X[0, 5])])
    assert (env.data.xpos[b][:2] - X[0, :2]) @ heading >= 0.98
    assert max(err) <= 0.05 and max(yaw_err) <= 0.1, (max(err), max(yaw_err))
    assert env.evaluate()["flags"]["box_on_trolley"]


def test_push_is_replanned_where_the_trolley_rolled():
    """``trolley_scenario.replan_push`` from a trolley 15 cm and 0.4 rad off where it stood (the robot standing
    behind where the handle was, the box on the deck): the walk to the handle and the push converge, the robot ends
    behind the handle where the trolley is, and the push's end moves the trolley by the env's push distance along
    its heading at reset (the env's ``trolley_pushed``)."""
    from locoman.planner_agent.primitives import standing_q0
    from locoman.planner_agent.trolley_scenario import PUSH_MARGIN, replan_push

    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    b = env.model.body("trolley").id
    x0, yaw0 = env.data.xpos[b][:2].copy(), 0.0
    yaw = yaw0 + 0.4
    moved = np.r_[x0 + [0.05, 0.14], 0.0]
    trolley = env.scenario.object("trolley")
    deck = moved + [0.0, 0.0, trolley.platform_height + trolley.platform_size[2] / 2 + 1e-3]
    model = G1Symbolic()
    stand = standing_q0(model, x0[0] - 0.85, x0[1], yaw0)
    env.set_robot_configuration(
        G1Symbolic.to_mujoco(stand)[0],
        {"trolley": np.r_[moved, rpy_to_quat((0.0, 0.0, yaw))], "box": np.r_[deck, rpy_to_quat((0.0, 0.0, yaw))]},
    )
    results = replan_push(env, TrajectoryOptimizer(model))
    assert [r.name for r in results] == ["to_handle", "push"]
    assert all(r.plan.solver.status == "Solve_Succeeded" for r in results), [r.plan.solver for r in results]
    X = results[-1].plan.objects["trolley"]
    assert abs(X[0, 5] - yaw) <= 1e-6  # planned from where the trolley is
    pushed = (X[-1, :2] - x0) @ np.array([np.cos(yaw0), np.sin(yaw0)])
    assert pushed >= env.scenario.extras["push_distance"] + PUSH_MARGIN - 1e-4
