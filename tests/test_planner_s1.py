"""S1 (basket retrieval) planned from the env's reset state (``basket_scenario``)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs import constants as c  # noqa: E402
from locoman.envs.rotations import rpy_to_quat  # noqa: E402
from locoman.planner_agent.basket_scenario import SUBTASKS, plan_basket_scenario  # noqa: E402
from locoman.planner_agent.consistency import dynamics_residual, inverse_dynamics, kinematic_replay  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley_scenario import chain  # noqa: E402

RESET = {"randomize_poses": False, "box_mass": 5.0, "robot_yaw": 0.6}


def _env():
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options=RESET)
    return env


def _flags_at_end(env, plan) -> dict:
    """The env's predicates with the plan's last node set in the scene (a kinematic replay of its end)."""
    env.reset(seed=0, options=RESET)
    objects = {name: np.concatenate([x[-1, :3], rpy_to_quat(x[-1, 3:])]) for name, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[-1])[0], objects)
    return env.evaluate()["flags"]


def test_bad_subtasks_name_the_valid_ones():
    env = _env()
    with pytest.raises(ValueError, match="unknown S1 subtasks"):
        plan_basket_scenario(env, subtasks=("approach", "fly"))
    with pytest.raises(ValueError, match="prefix"):
        plan_basket_scenario(env, subtasks=("pickup",))


def _check(env, plan, model, robot_object: float, self_: float, torque: float, environment: float = 0.005):
    assert dynamics_residual(plan, model) <= 1e-6
    env.reset(seed=0, options=RESET)
    pen = kinematic_replay(env, plan)
    assert pen.per_sample["robot_object"].max() <= robot_object
    assert pen.per_sample["robot_environment"].max() <= environment
    assert pen.per_sample["self"].max() <= self_
    assert np.nanmax(inverse_dynamics(plan).limit_ratio[1:]) <= torque
    assert plan.q[:, 2].min() >= c.MIN_PELVIS_HEIGHT_ABOVE_SUPPORT


def test_s1_walks_to_the_box_and_picks_it_up_from_the_floor():
    """From the reset (5 kg, yaw 0.6 rad): the approach and the floor pick-up, lifting the box 0.8 m as the robot
    stands up (~2 min here), converge; the chained plan holds eq. (1) to 1e-6, keeps the robot out of the box and
    the shelf (1 cm, 5 mm per 100 Hz sample) and off itself (2 cm: a shoulder's roll link against the torso in the
    grasp, where the self-collision spheres do not reach), every joint within 1.05 of its motor by inverse dynamics
    (the waist pitch in the grasp) and the pelvis over the fall height; at its end the env says ``box_picked``."""
    env, model = _env(), G1Symbolic()
    results = plan_basket_scenario(env, TrajectoryOptimizer(model), subtasks=("approach", "pickup"))
    assert [(r.name, r.plan.solver.status) for r in results] == [
        ("approach", "Solve_Succeeded"),
        ("pickup", "Solve_Succeeded"),
    ]
    plan = chain(results)
    _check(env, plan, model, robot_object=0.01, self_=0.02, torque=1.05)
    assert _flags_at_end(env, plan)["box_picked"]


def test_s1_keyframe_guided_approach_and_pickup():
    """AllKeyframe (perception's shipped S1 keyframes, every term on) from the same reset: the approach walks to the
    ``box_picked`` keyframe's stance (moved back to MIN_FLOOR_STANDOFF), the pick-up grasps at its contacts with
    eq. (9) at the grasp's first node and its configuration as that phase's warm start; both converge, the figures of
    the test above hold (the box's bound 1.5 cm, the environment's 1 cm) and the env says ``box_picked``."""
    from locoman.perception.keyframes import default_keyframes
    from locoman.planner_agent.basket_scenario import _s1_guides
    from locoman.planner_agent.primitives import sole_midpoint

    env, model = _env(), G1Symbolic()
    ks = default_keyframes("basket_retrieval")
    results = plan_basket_scenario(env, TrajectoryOptimizer(model), subtasks=("approach", "pickup"), keyframes=ks)
    assert [(r.name, r.plan.solver.status) for r in results] == [
        ("approach", "Solve_Succeeded"),
        ("pickup", "Solve_Succeeded"),
    ]
    guide = _s1_guides(_env(), ks)["box_picked"]
    end = sole_midpoint(model, results[0].plan.q[-1])
    assert np.hypot(end.x - guide.feet_xy[0], end.y - guide.feet_xy[1]) < 1e-6  # the keyframe's stance
    pickup = results[1].problem
    assert [k.phase for k in pickup.keyframes] == ["grasp"]  # eq. (9)
    grips = {g.frame: g.pos for g in pickup.schedule.phases[1].contacts if g.obj == "box"}
    assert abs(grips["left_hand"][0] - guide.contacts["left_hand"][0]) < 1e-9  # the keyframe's contact, along x
    plan = chain(results)
    # Not yet the 1 cm against the box: the keyframe's grasp takes the palms 13 mm into it as they reach; the
    # environment (a swinging sole's scuff on the floor, 7.5 mm) within the 1 cm.
    _check(env, plan, model, robot_object=0.015, self_=0.02, torque=1.05, environment=0.01)
    assert _flags_at_end(env, plan)["box_picked"]


@pytest.mark.slow
def test_s1_end_to_end_succeeds():
    """The whole scenario (~9 min here): the carry to the shelf, the place in front of it, the step onto the box and
    the basket taken off the top board: every subtask converges; over the whole plan the figures of the test above
    hold, with the shelf at most 1 cm into the arms (an elbow over the top board as the basket is gripped); at its
    end the env says ``box_placed``, ``on_box``, ``basket_lifted`` and ``success``."""
    env, model = _env(), G1Symbolic()
    results = plan_basket_scenario(env, TrajectoryOptimizer(model), subtasks=SUBTASKS)
    assert [(r.name, r.plan.solver.status) for r in results] == [(s, "Solve_Succeeded") for s in SUBTASKS]
    plan = chain(results)
    _check(env, plan, model, robot_object=0.01, self_=0.02, torque=1.05, environment=0.01)
    flags = _flags_at_end(env, plan)
    assert flags["box_placed"] and flags["on_box"] and flags["basket_lifted"], flags
    assert env.evaluate()["success"]


def test_s1_keyframes_map_onto_the_chain():
    """The shipped S1 keyframes (perception's output on its synthetic inputs) on the planner's subtasks: the palms'
    contacts on the box's and the basket's side faces 2 cm inside their top edges, the soles' on the placed box's
    top, the place's and step-up's configurations moved with the box to the scenario's target, eq. (10)'s feet on
    the walks that end at them."""
    from locoman.perception.keyframes import default_keyframes
    from locoman.planner_agent.basket_scenario import GRIP_EDGE_MARGIN, MIN_FLOOR_STANDOFF, S1_KEYFRAMES, _s1_guides

    env = _env()
    guides = _s1_guides(env, default_keyframes("basket_retrieval"))
    assert set(guides) == set(S1_KEYFRAMES)
    box = env.scenario.object("box")
    for name in ("box_picked", "box_placed"):
        for hand, p in guides[name].contacts.items():
            assert abs(abs(p[1]) - box.size[1] / 2) < 1e-9 and np.sign(p[1]) == (1 if hand == "left_hand" else -1)
            assert p[2] <= box.size[2] - GRIP_EDGE_MARGIN + 1e-9 and p[2] > box.size[2] / 2  # near the top
    basket = env.scenario.object("basket")
    assert all(p[2] <= basket.size[2] - GRIP_EDGE_MARGIN + 1e-9 for p in guides["basket_lifted"].contacts.values())
    assert all(abs(p[2] - box.size[2]) < 0.01 for p in guides["on_box"].contacts.values())
    target = next(s.target for s in env.scenario.subtasks if s.name == "box_placed")
    feet = np.asarray(guides["on_box"].feet_xy)
    assert np.all(np.abs(feet - target.pos[:2]) < np.asarray(box.size[:2]) / 2)  # over the placed box
    assert all(g.walk == "" for g in guides.values())  # the stances are the walks' goals, not eq. (10)
    behind = env.data.xpos[env.model.body("box").id][0] - guides["box_picked"].feet_xy[0]  # the box faces +x
    assert behind >= MIN_FLOOR_STANDOFF - 1e-9  # perception's stance, 0.30 m behind, moved back out of the box


def test_bad_s1_keyframes_name_the_subtask():
    import dataclasses

    from locoman.perception.keyframes import Contact, KeyframeSet, default_keyframes
    from locoman.planner_agent.basket_scenario import _s1_guides

    env, ks = _env(), default_keyframes("basket_retrieval")

    def changed(subtask, **kw):
        frames = tuple(dataclasses.replace(k, **kw) if k.subtask == subtask else k for k in ks.keyframes)
        return KeyframeSet(ks.scenario, frames)

    with pytest.raises(ValueError, match="keyframes are for 'trolley'"):
        _s1_guides(env, default_keyframes("trolley"))
    kf = ks.by_subtask("box_picked")
    away = tuple(
        Contact(x.end_effector, (x.position[0], x.position[1] + 0.1, x.position[2]), x.object) for x in kf.contacts
    )
    with pytest.raises(ValueError, match="keyframe 'box_picked': the left_hand contact is .* off the surface"):
        _s1_guides(env, changed("box_picked", contacts=away))
    kf = ks.by_subtask("on_box")
    side = tuple(
        Contact(x.end_effector, (x.position[0] - 0.23, x.position[1], 0.1), x.object)
        for x in kf.contacts  # near face
    )
    with pytest.raises(ValueError, match="keyframe 'on_box': the left_foot contact is not on the top of 'box'"):
        _s1_guides(env, changed("on_box", contacts=side))
    kf = ks.by_subtask("basket_lifted")
    missed = {**kf.provenance, "retarget_errors_m": {"left_hand": 0.2}}
    with pytest.raises(ValueError, match="keyframe 'basket_lifted' is infeasible: .* left_hand target by 20.0 cm"):
        _s1_guides(env, changed("basket_lifted", provenance=missed))
