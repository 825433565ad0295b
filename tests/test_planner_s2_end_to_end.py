"""S2 end to end from the env's reset state (5 kg box, robot yaw +0.6 rad, reset seed 0): approach, pick-up,
carry, place, walk to the handle, push, each subtask solved on the one builder and chained into one plan that the
env's own predicates accept at its end (box on the trolley, trolley grasped and pushed >= 1 m)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs.constants import HAND_SPHERE_RADIUS  # noqa: E402
from locoman.envs.rotations import rpy_to_quat  # noqa: E402
from locoman.planner_agent.collision import ARM_SPHERES, COLLISION_SPHERES  # noqa: E402
from locoman.planner_agent.consistency import contact_report, dynamics_residual, kinematic_replay  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.problem import HANDS, TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley import TrolleyModel, rear_axle_lateral_speed, rider_friction_use  # noqa: E402
from locoman.planner_agent.trolley_scenario import RELEASE_SLIP, SUBTASKS, chain, plan_trolley_scenario  # noqa: E402

RESET = {"box_mass": 5.0, "robot_yaw": 0.6}


@pytest.fixture(scope="module")
def solved():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options=RESET)
    model = G1Symbolic()
    results = plan_trolley_scenario(env, TrajectoryOptimizer(model))
    return env, model, results, chain([r for r in results if r.plan.solver.success])


def test_every_subtask_converges(solved):
    env, model, results, plan = solved
    assert [(r.name, r.plan.solver.status) for r in results] == [(s, "Solve_Succeeded") for s in SUBTASKS]


def test_chained_plan_is_dynamically_consistent(solved):
    env, model, results, plan = solved
    assert dynamics_residual(plan, model) <= 1e-6  # eq. (1), across the five junctions too
    rep = contact_report(plan, model, 0.4)
    assert rep.sole_drift <= 0.003 and rep.friction_use <= 1 + 1e-6 and rep.cop_use <= 1 + 1e-6
    push = next(r for r in results if r.name == "push")
    trolley = push.problem.trolleys[0]
    X = np.array(push.plan.parameters["trolley_state"][trolley.name])[:, :6]
    assert np.max(np.abs(rear_axle_lateral_speed(trolley.model, X))) <= 0.01  # eq. (7a) at the nodes [m/s]
    # The box on the deck during the push: its mass in the trolley's, where the place left it, within its friction
    # there (the pyramid inscribed in the MJCF's cone, as WholeBodyProblem.support_mu documents).
    place = next(r for r in results if r.name == "place")
    box = place.problem.objects[0]
    assert trolley.model.mass == pytest.approx(TrolleyModel.from_env(env).mass + box.mass)
    x0 = np.asarray(trolley.x0)
    R0, R1 = (np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]]) for y in (x0[2], X[-1, 2]))
    on_deck = R0.T @ (place.plan.objects[box.name][-1, :2] - x0[:2])  # chassis frame
    np.testing.assert_allclose(R1.T @ (plan.objects[box.name][-1, :2] - X[-1, :2]), on_deck, atol=1e-6)
    assert rider_friction_use(X, push.plan.t, tuple(on_deck), 0.5) <= 1.0


def test_penetration_per_timestep(solved):
    """Replayed at 100 Hz, the issue's figures: every category within 1 cm at every sample, robot vs objects within
    2 mm on average per shooting node (the sum over the samples over the node count)."""
    env, model, results, plan = solved
    env.reset(seed=0, options=RESET)
    rep = kinematic_replay(env, plan)
    for category in ("robot_object", "robot_environment", "self"):
        assert rep.per_sample[category].max() <= 0.01, category
    assert rep.mean["robot_object"] <= 0.002


def test_the_palms_let_go_away_from_the_faces(solved):
    """The place's release rows, measured on its plan: over the first interval after the grip each palm moves away
    from the face it held (never into it) and slides at most RELEASE_SLIP along it, relative to the box."""
    env, model, results, plan = solved
    place = next(r for r in results if r.name == "place")
    k = place.problem.phase_nodes("release")[0]
    set_down = next(ph for ph in place.problem.schedule.phases if ph.name == "set_down")  # the grip let go of
    grips = {s.frame: np.asarray(s.pos) for s in set_down.contacts if s.obj == "box"}
    box = place.plan.objects["box"]
    yaw = box[k, 5]
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    assert sorted(grips) == ["left_hand", "right_hand"]
    for hand, pos in grips.items():
        palm = [np.asarray(model.frame_position(hand)(place.plan.q[j])).ravel() - box[j, :3] for j in (k - 1, k)]
        step, n = palm[1] - palm[0], R @ (pos / np.linalg.norm(pos))
        assert step @ n >= -1e-6, hand
        assert np.linalg.norm(step - (step @ n) * n) <= RELEASE_SLIP + 1e-6, hand


def test_the_place_ends_where_the_walk_to_the_handle_may_start(solved):
    """The place's last node is the walk to the handle's first, which keeps the arms, palms and torso out of the
    handle frame and the box from there on: every such sphere of the robot is outside each of that walk's fixed
    obstacles there (the scaled penetration of eq. 11 >= 0), so that walk can start feasible."""
    env, model, results, plan = solved
    place, walk = (next(r for r in results if r.name == name) for name in ("place", "to_handle"))
    q = place.plan.q[-1]
    np.testing.assert_allclose(walk.plan.q[0], q, atol=1e-9)

    def world(body, offset):
        R, r = (np.array(f(q)) for f in (model.frame_rotation(body), model.frame_position(body)))
        return r.ravel() + R @ np.asarray(offset)

    spheres = {
        "upper_body": [(world(b, o), r) for b, o, r in COLLISION_SPHERES],
        "arms": [(world(b, o), r) for b, o, r in ARM_SPHERES],
        "palms": [(np.array(model.frame_position(f)(q)).ravel(), HAND_SPHERE_RADIUS) for f in HANDS],
    }
    checked = [ob.name for ob in walk.problem.obstacles if not ob.attached_to and set(ob.parts) & set(spheres)]
    assert "trolley_handle" in checked and "box" in checked, checked
    for ob in walk.problem.obstacles:
        for part in set(ob.parts) & set(spheres):
            for point, radius in spheres[part]:
                local, centre = ob.local(point)
                assert float(ob.penetration(local, centre, radius)) >= -1e-6, (ob.name, part, point)


def test_env_predicates_at_the_end(solved):
    """The last node replayed kinematically: the env says the box is on the trolley, the trolley is grasped and
    pushed by its ``push_distance`` (1 m), and the task succeeded."""
    env, model, results, plan = solved
    env.reset(seed=0, options=RESET)
    objects = {name: np.concatenate([x[-1, :3], rpy_to_quat(x[-1, 3:])]) for name, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[-1])[0], objects)
    ev = env.evaluate()
    flags = ev["flags"]
    assert flags["box_on_trolley"] and flags["trolley_grasped"] and flags["trolley_pushed"] >= 1.0, flags
    assert ev["success"], flags


@pytest.fixture(scope="module")
def holistic(solved):
    from locoman.planner_agent.trolley_scenario import solve_holistic

    env, model, results, _ = solved
    held = solve_holistic(results, TrajectoryOptimizer(model))
    return held, chain(held)


@pytest.mark.slow
def test_holistic_solve_from_the_subtasks(solved, holistic):
    """Paper eq. (14) from the subtask plans (~6 min on 2 cores): it converges below the subtasks' summed
    objective, and its chained plan is consistent, within 1 cm per sample but for the robot-object category (next
    test), and the env's success at its end."""
    env, model, results, _ = solved
    held, plan = holistic
    assert held[0].plan.solver.status == "Solve_Succeeded"
    assert held[0].plan.solver.objective < sum(r.plan.solver.objective for r in results)
    assert plan.parameters["holistic"] and plan.solver.iterations == held[0].plan.solver.iterations
    assert dynamics_residual(plan, model) <= 1e-6
    rep = contact_report(plan, model, 0.4)
    assert rep.sole_drift <= 0.003 and rep.friction_use <= 1 + 1e-6 and rep.cop_use <= 1 + 1e-6
    env.reset(seed=0, options=RESET)
    pen = kinematic_replay(env, plan)
    for category in ("robot_environment", "self"):
        assert pen.per_sample[category].max() <= 0.01, category
    assert pen.mean["robot_object"] <= 0.002
    env.reset(seed=0, options=RESET)
    objects = {name: np.concatenate([x[-1, :3], rpy_to_quat(x[-1, 3:])]) for name, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[-1])[0], objects)
    assert env.evaluate()["success"]


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 10: the holistic plan's right elbow reaches 11.2 mm into the held box's corner in the carry, where "
    "eq. (11)'s order-8 superellipsoid lets a 4.5 cm sphere 10 mm in (collision.superellipsoid_error)",
)
def test_holistic_robot_object_penetration_within_1cm(solved, holistic):
    env, model, results, _ = solved
    env.reset(seed=0, options=RESET)
    assert kinematic_replay(env, holistic[1]).per_sample["robot_object"].max() <= 0.01
