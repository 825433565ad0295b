"""Scenario data, geometry that forces long-horizon reasoning, trolley physics and the success predicates."""

from __future__ import annotations

import math

import gymnasium
import mujoco
import numpy as np
import pytest

from locoman.envs import constants as c
from locoman.tasks import BASKET_RETRIEVAL, TROLLEY_PUSHING, get_scenario

from helpers import object_pose, reach_hands, stand_qpos

# ---------------------------------------------------------------------------------------------------------------
# Data.
# ---------------------------------------------------------------------------------------------------------------


def test_paper_grids():
    assert list(BASKET_RETRIEVAL.grid) == [(m, y) for m in (2.5, 5.0) for y in (0.0, 0.6, 1.2)]
    assert len(TROLLEY_PUSHING.grid) == 15
    assert TROLLEY_PUSHING.grid.robot_yaws == (0.0, 0.6, 1.2, -0.6, -1.2)
    assert TROLLEY_PUSHING.grid.box_masses == (2.5, 5.0, 7.5)


def test_subtasks_and_flags():
    assert BASKET_RETRIEVAL.subtask_names == ("box_picked", "box_placed", "on_box", "basket_lifted")
    assert TROLLEY_PUSHING.subtask_names == ("box_picked", "box_on_trolley", "trolley_grasped", "trolley_pushed")
    for scenario in (BASKET_RETRIEVAL, TROLLEY_PUSHING):
        for prompt in scenario.prompts:
            assert prompt.split()[0] in {"pick", "place", "step", "grab", "push"}  # the predicate verb comes first


def test_unknown_names_list_valid_choices():
    with pytest.raises(KeyError, match="valid: .*trolley"):
        get_scenario("kitchen")
    with pytest.raises(KeyError, match="objects: .*basket"):
        BASKET_RETRIEVAL.object("ladder")


def test_box_inertia_is_solid_box():
    box = BASKET_RETRIEVAL.object("box")
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"box_mass": box.mass})
    np.testing.assert_allclose(np.sort(env.model.body_inertia[env.model.body("box").id]), np.sort(box.inertia))


# ---------------------------------------------------------------------------------------------------------------
# Geometry: S1 needs the box as a step, S2's box fits on the trolley, handle height is graspable.
# ---------------------------------------------------------------------------------------------------------------


def _arm_reach(env) -> tuple[float, float]:
    """(max palm distance from the shoulder pitch joint over the arm's joint ranges [m], stand shoulder height)."""
    m = env.model
    d = mujoco.MjData(m)
    d.qpos[: c.NQ_ROBOT] = stand_qpos(0, 0, 0)
    mujoco.mj_kinematics(m, d)
    shoulder = m.body("left_shoulder_pitch_link").id
    shoulder_height = float(d.xpos[shoulder][2])
    arm = [j for j in c.JOINT_NAMES if j.startswith("left_") and ("shoulder" in j or "elbow" in j or "wrist" in j)]
    adr = [m.jnt_qposadr[m.joint(j).id] for j in arm]
    rng = np.random.default_rng(0)
    best = 0.0
    for _ in range(3000):
        d.qpos[adr] = [rng.uniform(*m.jnt_range[m.joint(j).id]) for j in arm]
        mujoco.mj_kinematics(m, d)
        best = max(best, float(np.linalg.norm(d.site_xpos[m.site("left_hand").id] - d.xpos[shoulder])))
    return best, shoulder_height


def test_s1_basket_needs_the_box():
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    arm, shoulder_z = _arm_reach(env)
    grasp = env.grasp_points_world("basket")  # (2, 3)
    box = BASKET_RETRIEVAL.object("box")
    # From the floor (flat-footed, upright, legs straight: the highest shoulder): beyond the arm's reach.
    assert grasp[:, 2].min() - shoulder_z > arm + 0.02
    # Standing on the box at its target: an IK solution puts both palms on the grasp points.
    target = BASKET_RETRIEVAL.subtasks[1].target
    q = stand_qpos(target.pos[0] + 0.05, target.pos[1], 0.0, support_height=box.size[2])
    q, err = reach_hands(env, q, grasp)
    assert err < 0.01, f"basket not reachable from the box: palm error {err:.3f} m"
    # Both soles fit on the box top: the foot contact spheres of the stand pose lie inside its footprint.
    env.set_robot_configuration(q, {"box": object_pose((*target.pos[:2], 0.0), target.yaw)})
    foot_geoms = [
        g
        for g in range(env.model.ngeom)
        if env.model.geom_bodyid[g] in [env.model.body(b).id for b in c.FOOT_BODIES]
        and env.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
    ]
    box_body = env.model.body("box").id
    local = (env.data.geom_xpos[foot_geoms] - env.data.xpos[box_body]) @ env.data.xmat[box_body].reshape(3, 3)
    assert np.all(np.abs(local[:, :2]) < np.asarray(box.size[:2]) / 2)


def test_s2_box_fits_on_trolley_and_handle_is_graspable():
    box, trolley = TROLLEY_PUSHING.object("box"), TROLLEY_PUSHING.object("trolley")
    assert box.size[0] < trolley.platform_size[0] and box.size[1] < trolley.platform_size[1]
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    grasp = env.grasp_points_world("trolley")
    q = stand_qpos(grasp[0, 0] - 0.35, trolley.pos[1], 0.0)
    q, err = reach_hands(env, q, grasp)
    assert err < 0.01, f"handle not graspable standing behind the trolley: palm error {err:.3f} m"


# ---------------------------------------------------------------------------------------------------------------
# Trolley physics: real wheels, rolls along its heading, resists sliding sideways, casters swivel.
# ---------------------------------------------------------------------------------------------------------------


def _push_trolley(direction_local, seconds=1.0, force=30.0):
    """Push the trolley's chassis with ``force`` [N] along a direction fixed in the chassis frame; returns the
    displacement (initial chassis frame), the largest sideways speed of the rear axle's midpoint in the
    current chassis frame [m/s], the final yaw [rad] and the caster swivel angles [rad]."""
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    m, d = env.model, env.data
    body = m.body("trolley").id
    rear = [m.body(f"trolley_rear_{s}_wheel").id for s in ("left", "right")]
    d.qpos[:3] = [-5.0, -5.0, c.STAND_BASE_HEIGHT]  # robot out of the way
    mujoco.mj_forward(m, d)
    start, rot0 = d.xpos[body].copy(), d.xmat[body].reshape(3, 3).copy()
    axle = d.xpos[rear].mean(axis=0)
    max_lateral = 0.0
    for _ in range(int(seconds / m.opt.timestep)):
        rot = d.xmat[body].reshape(3, 3)
        d.xfrc_applied[body, :3] = force * (rot @ np.asarray(direction_local, float))
        mujoco.mj_step(m, d)
        new_axle = d.xpos[rear].mean(axis=0)
        lateral = (new_axle - axle) @ d.xmat[body].reshape(3, 3)[:, 1] / m.opt.timestep
        max_lateral = max(max_lateral, abs(float(lateral)))
        axle = new_axle
    swivel = [d.qpos[m.jnt_qposadr[m.joint(f"trolley_front_{s}_swivel").id]] for s in ("left", "right")]
    yaw = float(np.arctan2(d.xmat[body][3], d.xmat[body][0]))
    return (d.xpos[body] - start) @ rot0, max_lateral, yaw, swivel


def test_trolley_rolls_forward_and_is_nonholonomic():
    forward, lateral_fwd, yaw_fwd, _ = _push_trolley([1, 0, 0])
    assert forward[0] > 0.5  # a 30 N push for 1 s rolls the 8 kg trolley well over half a metre
    assert abs(forward[1]) < 0.01 and abs(yaw_fwd) < 0.01
    # A sideways push turns the trolley about its fixed rear axle: the axle never slides sideways (pure rolling),
    # while the front casters swivel to follow.
    moved, lateral, yaw, swivel = _push_trolley([0, 1, 0])
    assert abs(yaw) > 0.3
    # MuJoCo's soft contacts let a tyre creep a little: bound the slip at 5 cm/s, < 10 % of the chassis speed.
    assert lateral < 0.05 and lateral < 0.1 * np.linalg.norm(moved[:2]), f"rear axle slid at {lateral:.3f} m/s"
    assert max(abs(s) for s in swivel) > 0.3


# ---------------------------------------------------------------------------------------------------------------
# Success predicates: none at reset; each fires in a configuration built to satisfy it.
# ---------------------------------------------------------------------------------------------------------------


def test_no_predicate_fires_at_reset(env_id):
    env = gymnasium.make(env_id).unwrapped
    for seed in range(3):
        _, info = env.reset(seed=seed)
        assert not info["success"]
        assert all(v < 0.5 for v in info["progress"].values())
        assert all(abs(v) < 1e-6 for v in info["flags"].values())


def _held_in_front(env, name, support_height, robot_xy, yaw, lift_to):
    """Robot standing at robot_xy, object ``name`` in the air in front of it, palms on its grasp points."""
    x, y = robot_xy
    ahead = np.array([math.cos(yaw), math.sin(yaw)])
    obj_xy = np.array([x, y]) + 0.30 * ahead
    q = stand_qpos(x, y, yaw, support_height)
    pose = object_pose((*obj_xy, lift_to), yaw)
    env.set_robot_configuration(q, {name: pose})
    q, err = reach_hands(env, q, env.grasp_points_world(name))
    assert err < 0.02, f"IK could not place the palms on {name}: {err:.3f} m"
    env.set_robot_configuration(q, {name: pose})


def test_s1_predicates_fire_in_success_configurations():
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    box = env.scenario.object("box")
    target = env.scenario.subtasks[1].target

    _held_in_front(env, "box", 0.0, (0.0, 0.0), 0.0, lift_to=0.75)
    flags = env.evaluate()["flags"]
    assert flags["box_picked"] == 1.0 and flags["box_placed"] == 0.0

    placed = object_pose((*target.pos[:2], -0.001), target.yaw + math.pi)  # yaw is symmetric modulo pi
    env.set_robot_configuration(stand_qpos(0.5, 0.0, 0.0), {"box": placed})
    flags = env.evaluate()["flags"]
    assert flags["box_placed"] == 1.0 and flags["box_picked"] == 0.0 and flags["on_box"] == 0.0

    on_top = stand_qpos(target.pos[0] + 0.05, target.pos[1], 0.0, support_height=box.size[2] - 0.001)
    env.set_robot_configuration(on_top, {"box": placed})
    result = env.evaluate()
    assert result["flags"]["on_box"] == 1.0 and not result["success"]

    lifted = env.data.qpos[env._obj_qadr["basket"] : env._obj_qadr["basket"] + 7].copy()
    lifted[:3] += [-0.12, 0.0, 0.06]  # lifted off the board and pulled towards the robot
    env.set_robot_configuration(on_top, {"box": placed, "basket": lifted})
    q, err = reach_hands(env, on_top, env.grasp_points_world("basket"))
    assert err < 0.01
    env.set_robot_configuration(q, {"box": placed, "basket": lifted})
    result = env.evaluate()
    assert result["flags"]["basket_lifted"] == 1.0 and result["flags"]["on_box"] == 1.0 and result["success"]

    # The same basket pose without the hands on it is not "lifted" (it is falling).
    env.set_robot_configuration(on_top, {"box": placed, "basket": lifted})
    assert env.evaluate()["flags"]["basket_lifted"] == 0.0


def test_s2_predicates_fire_in_success_configurations():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    sc = env.scenario
    table, trolley = sc.object("table"), sc.object("trolley")

    _held_in_front(env, "box", 0.0, (table.pos[0] - 0.75, table.pos[1]), 0.0, lift_to=table.height + 0.12)
    flags = env.evaluate()["flags"]
    assert flags["box_picked"] == 1.0 and flags["box_on_trolley"] == 0.0

    on_trolley = object_pose((*trolley.pos, trolley.platform_height - 0.001), 0.0)
    env.set_robot_configuration(stand_qpos(0.0, 0.0, 0.0), {"box": on_trolley})
    result = env.evaluate()
    assert result["flags"]["box_on_trolley"] == 1.0 and not result["success"]

    grasp = env.grasp_points_world("trolley")
    q, err = reach_hands(env, stand_qpos(grasp[0, 0] - 0.35, trolley.pos[1], 0.0), grasp)
    assert err < 0.01
    env.set_robot_configuration(q, {"box": on_trolley})
    flags = env.evaluate()["flags"]
    assert flags["trolley_grasped"] == 1.0 and flags["trolley_pushed"] == pytest.approx(0.0, abs=1e-9)

    pushed = 1.05
    box_pushed = on_trolley.copy()
    box_pushed[0] += pushed
    trolley_pushed = np.array([trolley.pos[0] + pushed, trolley.pos[1], 0.0, 1, 0, 0, 0])
    env.set_robot_configuration(stand_qpos(0.0, 0.0, 0.0), {"box": box_pushed, "trolley": trolley_pushed})
    result = env.evaluate()
    assert result["flags"]["trolley_pushed"] == pytest.approx(pushed, abs=1e-9)
    assert result["flags"]["box_on_trolley"] == 1.0 and result["success"]


def test_s2_deck_height_variant_moves_the_deck_and_its_target_in_the_physics():
    env = gymnasium.make("G1Trolley-v0", platform_height=0.45).unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    m, d = env.model, env.data
    deck = m.geom("trolley_platform").id
    assert d.geom_xpos[deck][2] + m.geom_size[deck][2] == pytest.approx(0.45, abs=1e-6)  # the deck's top face
    assert env.scenario.subtasks[1].target.pos[2] == pytest.approx(0.45)
    trolley = env.scenario.object("trolley")
    # The box resting on the raised deck is on the trolley; at that height over the scenario's 0.26 m deck it is not.
    raised = {"box": object_pose((*trolley.pos, 0.45 - 0.001), 0.0)}
    env.set_robot_configuration(stand_qpos(0.0, 0.0, 0.0), raised)
    assert env.evaluate()["flags"]["box_on_trolley"] == 1.0
    default = gymnasium.make("G1Trolley-v0").unwrapped
    default.reset(seed=0, options={"randomize_poses": False})
    assert default.scenario.object("trolley").platform_height == 0.26
    default.set_robot_configuration(stand_qpos(0.0, 0.0, 0.0), raised)
    assert default.evaluate()["flags"]["box_on_trolley"] == 0.0
    with pytest.raises(ValueError, match="platform_height must be in"):
        gymnasium.make("G1Trolley-v0", platform_height=0.9)
