"""S2 from the env's reset state: approach (walk from the reset pose and yaw to the box) and pick-up, each solved
on the one builder and chained into one physically consistent plan that the env's own predicates accept."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs.rotations import rpy_to_quat  # noqa: E402
from locoman.planner_agent.consistency import contact_report, dynamics_residual, kinematic_replay  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley_scenario import chain, plan_trolley_scenario  # noqa: E402

from helpers import assert_penetration_within  # noqa: E402

YAW = 0.6  # one of the paper's S2 initial yaws [rad]


@pytest.fixture(scope="module")
def solved():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=3, options={"box_mass": 5.0, "robot_yaw": YAW})  # with the reset's pose noise
    start = env.data.qpos.copy()
    model = G1Symbolic()
    results = plan_trolley_scenario(env, TrajectoryOptimizer(model), subtasks=("approach", "pickup"))
    return env, model, start, results, chain(results)


def test_subtasks_converge_from_the_reset_state(solved):
    env, model, start, results, plan = solved
    assert [r.name for r in results] == ["approach", "pickup"]
    for r in results:
        assert r.plan.solver.status == "Solve_Succeeded", (r.name, r.plan.solver)
    np.testing.assert_allclose(G1Symbolic.to_mujoco(plan.q[0])[0], start[:36], atol=1e-9)  # the env's reset pose


def test_chained_plan_is_consistent(solved):
    env, model, start, results, plan = solved
    assert plan.n_nodes == sum(r.plan.n_nodes for r in results) - (len(results) - 1)  # junctions shared
    assert np.all(np.diff(plan.t) > 0)
    assert dynamics_residual(plan, model) <= 1e-6  # eq. (1) across the junction too
    rep = contact_report(plan, model, 0.4)
    assert rep.sole_drift <= 0.003 and rep.friction_use <= 1 + 1e-6 and rep.cop_use <= 1 + 1e-6
    env.reset(seed=3, options={"box_mass": 5.0, "robot_yaw": YAW})
    assert_penetration_within(kinematic_replay(env, plan), plan)


def test_env_predicate_box_picked(solved):
    """Replayed kinematically at its last node: the env says the box is picked (held by both palms, off the
    table)."""
    env, model, start, results, plan = solved
    env.reset(seed=3, options={"box_mass": 5.0, "robot_yaw": YAW})
    box = plan.objects["box"][-1]
    env.set_robot_configuration(
        G1Symbolic.to_mujoco(plan.q[-1])[0], {"box": np.concatenate([box[:3], rpy_to_quat(box[3:])])}
    )
    assert env.evaluate()["flags"]["box_picked"]


def test_the_handle_obstacle_holds_the_handle_and_its_posts():
    """The to-handle walk's keep-out box for the arms contains the handle bar and both posts (capsule ends and
    radius) at the reset's trolley pose."""
    import mujoco

    from locoman.planner_agent.trolley_scenario import _handle_obstacle, _yaw
    from locoman.tasks.spec import TrolleyObject

    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=3, options={"box_mass": 5.0, "robot_yaw": YAW})
    trolley = next(o for o in env.scenario.objects if isinstance(o, TrolleyObject))
    m, d = env.model, env.data
    ob = _handle_obstacle(trolley, d.xpos[m.body(trolley.name).id][:2], _yaw(env, trolley.name))
    lo, hi = np.subtract(ob.centre, ob.half), np.add(ob.centre, ob.half)
    mujoco.mj_forward(m, d)
    for part in ("handle", "post_left", "post_right"):
        g = m.geom(f"{trolley.name}_{part}").id
        radius, half_length = m.geom_size[g][:2]
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        for end in (d.geom_xpos[g] + half_length * axis, d.geom_xpos[g] - half_length * axis):
            assert np.all(end - radius >= lo) and np.all(end + radius <= hi), (part, end, lo, hi)
    assert "arms" in ob.parts and "palms" in ob.parts


def test_the_legs_keep_out_of_the_deck_and_wheels_but_may_reach_under_the_deck():
    """``legs_under_deck``: the deck slab's keep-out (the planner's measure) holds the platform geom's corners and
    each wheel's holds its tyre sphere wherever its caster swivels (the wheel trails its swivel axis); a toe sphere
    (radius 2 cm, on the floor) 8 cm under the deck's edge, midway along the trolley's side, is clear of all of
    them, where the platform's whole volume (the default) holds it."""
    import mujoco

    from locoman.planner_agent.trolley_scenario import _platform_obstacles, _yaw
    from locoman.tasks.spec import TrolleyObject

    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=3, options={"box_mass": 5.0, "robot_yaw": YAW})
    trolley = next(o for o in env.scenario.objects if isinstance(o, TrolleyObject))
    m, d = env.model, env.data
    mujoco.mj_forward(m, d)
    t_pos, t_yaw = d.xpos[m.body(trolley.name).id][:2], _yaw(env, trolley.name)
    slab, *wheels = _platform_obstacles(trolley, t_pos, t_yaw, under_deck=True)
    (volume,) = _platform_obstacles(trolley, t_pos, t_yaw, under_deck=False)

    def inside(ob, point, radius=0.0) -> bool:  # by the planner's own keep-out measure (< 0: penetrating)
        return float(ob.penetration(*ob.local(np.asarray(point, float)), radius)) < 0.0

    g = m.geom(f"{trolley.name}_platform").id
    R, size = d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
    for signs in np.ndindex(2, 2, 2):
        corner = d.geom_xpos[g] + R @ ((2 * np.array(signs) - 1) * size)
        assert inside(slab, corner), corner
    assert len(wheels) == 4
    for name in ("rear_left", "rear_right", "front_left", "front_right"):
        tyre = m.geom(f"{trolley.name}_{name}_tyre").id
        radius = m.geom_size[tyre][0]
        axis_body = m.body(f"{trolley.name}_{name}_caster").id if "front" in name else None
        if axis_body is None:
            positions = [d.geom_xpos[tyre]]
        else:  # the wheel at any swivel angle about the caster's vertical axis
            axis, trail = d.xpos[axis_body], np.linalg.norm(d.geom_xpos[tyre][:2] - d.xpos[axis_body][:2])
            positions = [axis + [trail * np.cos(a), trail * np.sin(a), d.geom_xpos[tyre][2] - axis[2]] for a in
                         np.linspace(0, 2 * np.pi, 12, endpoint=False)]  # fmt: skip
        assert all(any(inside(w, p, radius) for w in wheels) for p in positions), name
    side = np.array([-np.sin(t_yaw), np.cos(t_yaw), 0.0])  # the trolley's left, in the world
    edge = np.array([*t_pos, 0.0]) - (trolley.platform_size[1] / 2) * side  # midway along its right side
    toe = edge + 0.08 * side + [0.0, 0.0, 0.02]
    assert not any(inside(ob, toe, 0.02) for ob in (slab, *wheels))
    assert inside(volume, toe, 0.02)
