"""The Gymnasium envs: API conformance, determinism, state, rewards, control modes, falls and bad input."""

from __future__ import annotations

import warnings

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from locoman.envs import constants as c
from locoman.envs.base_env import EnvConfig


def make(env_id, **kw):
    return gymnasium.make(env_id, **kw)


def test_gymnasium_check_env_no_warnings(env_id):
    env = make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_gymnasium_check_env_with_rendering(env_id):
    env = make(env_id, render_mode="rgb_array", width=96, height=64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_stable_baselines3_check_env(env_id):
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_env_checker.check_env(env.unwrapped, warn=True)
    env.close()


def _rollout(env, seed, steps=40):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, reward, *_ = env.step(env.action_space.sample() * 0.3)
        out.append(np.append(obs, reward))
    return out


def test_same_seed_same_rollout(env_id):
    a, b = make(env_id), make(env_id)
    ra, rb = _rollout(a, 7), _rollout(b, 7)
    for x, y in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(x, y)
    rc = _rollout(a, 8)
    assert not np.array_equal(ra[0], rc[0]), "a different seed must give a different initial state"


def test_reset_options_are_applied(env_id):
    env = make(env_id).unwrapped
    _, info = env.reset(seed=0, options={"box_mass": 2.5, "robot_yaw": 0.6, "randomize_poses": False})
    assert info["box_mass"] == 2.5 and info["robot_yaw"] == 0.6
    box = env.model.body(env.scenario.manipulated_box).id
    assert env.model.body_mass[box] == pytest.approx(2.5)
    quat = env.data.qpos[3:7]
    assert 2 * np.arctan2(quat[3], quat[0]) == pytest.approx(0.6)
    _, info = env.reset(seed=1, options={"box_mass": (3.0, 4.0), "robot_yaw": (-0.1, 0.1)})
    assert 3.0 <= info["box_mass"] <= 4.0 and -0.1 <= info["robot_yaw"] <= 0.1
    grid_masses = set()
    for s in range(12):
        grid_masses.add(env.reset(seed=s)[1]["box_mass"])
    assert grid_masses <= set(env.scenario.grid.box_masses) and len(grid_masses) > 1


def test_get_set_state_restores_trajectory(env_id):
    env = make(env_id).unwrapped
    env.reset(seed=3, options={"box_mass": 2.5})
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(30, *env.action_space.shape))
    for a in actions[:10]:
        env.step(a)
    state = env.get_state()
    first = [env.step(a)[0] for a in actions[10:]]
    env.reset(seed=99, options={"box_mass": 5.0})  # change everything, including the box mass
    env.set_state(state)
    assert env.model.body_mass[env.model.body(env.scenario.manipulated_box).id] == pytest.approx(2.5)
    second = [env.step(a)[0] for a in actions[10:]]
    for x, y in zip(first, second, strict=True):
        np.testing.assert_array_equal(x, y)


def test_reward_is_sum_of_terms(env_id):
    env = make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(20):
        _, reward, terminated, _, info = env.step(env.action_space.sample() * 0.2)
        assert reward == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        assert set(info["reward_terms"]) >= {"alive", "upright", "progress", "success", "action_rate", "reach"}
        if terminated:
            break


def test_stands_five_seconds_under_zero_action(env_id):
    env = make(env_id)
    obs, _ = env.reset(seed=0, options={"randomize_poses": False, "robot_yaw": 0.0})
    start = obs[:3].copy()
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(250):  # 5 s at 50 Hz
        obs, _, terminated, truncated, info = env.step(zero)
        assert not terminated and not truncated, f"fell: {info}"
    assert np.linalg.norm(obs[:3] - start) < 0.02  # pelvis moved less than 2 cm
    assert obs[2] > 0.75


def test_fall_terminates_without_truncation(env_id):
    env = make(env_id, control_mode="torque")  # zero torque: the G1 collapses
    env.reset(seed=0)
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(np.zeros(c.NUM_JOINTS))
        if terminated:
            break
    assert terminated and not truncated and info["fallen"] and info["failure"] == "fallen"


def _latched(env, *subtasks: str):
    """``env``'s state with the named subtask flags latched (as if they had been achieved)."""
    state = env.unwrapped.get_state()
    for name in subtasks:
        state.progress[env.unwrapped.scenario.subtask_names.index(name)] = 1.0
    env.unwrapped.set_state(state)


def _zero_step(env):
    return env.step(np.zeros(env.action_space.shape))


def test_dropped_box_terminates(env_id):
    env = make(env_id)
    env.reset(seed=0, options={"randomize_poses": False})
    u = env.unwrapped
    box = u.scenario.manipulated_box
    u.set_robot_configuration(u.data.qpos[: c.NQ_ROBOT].copy(), {box: [0.5, -1.5, 0.2, 1, 0, 0, 0]})
    for _ in range(30):  # not picked up yet: a box on the floor is no failure
        _, _, terminated, _, info = _zero_step(env)
    assert not terminated and info["failure"] == ""
    _latched(env, "box_picked")
    state = u.get_state()
    _, _, terminated, _, info = _zero_step(env)
    assert terminated and info["failure"] == "box_dropped" and not info["fallen"]
    # Set down on its placement target (the subtask that has one: S1's box_placed, on the floor in front of the
    # shelf; S2's on the trolley) it is placed, not dropped.
    placing = next(t for t in u.scenario.subtasks if t.target is not None)
    u.set_state(state)
    u.set_robot_configuration(u.data.qpos[: c.NQ_ROBOT].copy(), {box: [*placing.target.pos, 1, 0, 0, 0]})
    for _ in range(5):
        _, _, terminated, _, info = _zero_step(env)
    assert not terminated and info["failure"] == "" and info[placing.name] == 1.0


def test_tipped_and_stuck_trolley_terminate():
    env = make("G1Trolley-v0", config=EnvConfig(stuck_s=0.5))
    env.reset(seed=0, options={"randomize_poses": False})
    _latched(env, "trolley_grasped")
    steps = 0
    while steps < 40:  # 0.8 s at 50 Hz: the grasped trolley has not moved for 0.5 s by step 26
        _, _, terminated, _, info = _zero_step(env)
        steps += 1
        if terminated:
            break
    assert info["failure"] == "trolley_stuck" and 0.5 <= steps * 0.02 <= 0.6
    env.reset(seed=0, options={"randomize_poses": False})
    u = env.unwrapped
    tilted = [*u.data.xpos[u.model.body("trolley").id][:2], 0.3, np.cos(0.4), np.sin(0.4), 0, 0]  # 0.8 rad roll
    u.set_robot_configuration(u.data.qpos[: c.NQ_ROBOT].copy(), {"trolley": tilted})
    _, _, terminated, _, info = _zero_step(env)
    assert terminated and info["failure"] == "trolley_tipped"


def test_time_limit_truncates(env_id):
    env = gymnasium.make(env_id, max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
    assert truncated and not terminated


def test_pd_ff_mode_is_exact_pd_plus_feedforward(env_id):
    env = make(env_id, control_mode="pd_ff").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    n = c.NUM_JOINTS
    q_des = c.STAND_JOINT_POS + rng.uniform(-0.05, 0.05, n)
    qd_des = rng.uniform(-0.5, 0.5, n)
    tau_ff = rng.uniform(-2, 2, n)
    env.data.ctrl[:] = env._action_to_ctrl(np.concatenate([q_des, qd_des, tau_ff]))
    mujoco.mj_forward(env.model, env.data)
    q, qd = env.data.qpos[env._jq], env.data.qvel[env._jv]
    expected = np.clip(c.KP * (q_des - q) + c.KD * (qd_des - qd) + tau_ff, -env.torque_limit, env.torque_limit)
    np.testing.assert_allclose(env.data.actuator_force, expected, atol=1e-9)


def test_pd_ff_with_zero_feedforward_matches_position_mode(env_id):
    pos, pdff = make(env_id).unwrapped, make(env_id, control_mode="pd_ff").unwrapped
    pos.reset(seed=4)
    pdff.reset(seed=4)
    a = np.random.default_rng(2).uniform(-0.2, 0.2, c.NUM_JOINTS)
    q_des = np.clip(c.STAND_JOINT_POS + pos.config.action_scale * a, pos.joint_range[:, 0], pos.joint_range[:, 1])
    for _ in range(10):
        o1 = pos.step(a)[0]
        o2 = pdff.step(np.concatenate([q_des, np.zeros(2 * c.NUM_JOINTS)]))[0]
    np.testing.assert_allclose(o1, o2, atol=1e-5)


def test_torque_mode_applies_scaled_torque(env_id):
    env = make(env_id, control_mode="torque").unwrapped
    env.reset(seed=0)
    a = np.linspace(-1, 1, c.NUM_JOINTS)
    env.data.ctrl[:] = env._action_to_ctrl(a)
    mujoco.mj_forward(env.model, env.data)
    np.testing.assert_allclose(env.data.actuator_force, a * env.torque_limit, atol=1e-9)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros(5), "shape"),
        (np.full(29, np.nan), "NaN"),
        (np.r_[np.zeros(28), np.inf], "NaN or inf"),
    ],
)
def test_bad_actions_raise(env_id, bad, match):
    env = make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(bad)


def test_bad_options_and_arguments_raise(env_id):
    env = make(env_id)
    with pytest.raises(ValueError, match="valid: .*box_mass"):
        env.reset(options={"box_weight": 3})
    with pytest.raises(ValueError, match="box_mass"):
        env.reset(options={"box_mass": -1.0})
    with pytest.raises(ValueError, match="low <= high"):
        env.reset(options={"robot_yaw": (1.0, 0.0)})
    with pytest.raises(ValueError, match="valid: .*position"):
        make(env_id, control_mode="velocity")
    with pytest.raises(ValueError, match="valid: .*rgb_array"):
        make(env_id, render_mode="rgb")
    with pytest.raises(ValueError, match="valid: .*scene"):
        make(env_id, camera="top")
    with pytest.raises(ValueError, match="multiple of sim_dt"):
        make(env_id, config=EnvConfig(ctrl_dt=0.015, sim_dt=0.002))


def test_observation_layout_matches_state(env_id):
    env = make(env_id).unwrapped
    obs, _ = env.reset(seed=5)
    layout = {name: sl for name, sl, _ in env.observation_layout}
    assert layout["progress"].stop == env.observation_space.shape[0]
    np.testing.assert_allclose(obs[layout["base_pos"]], env.data.qpos[:3], atol=1e-6)
    np.testing.assert_allclose(obs[layout["joint_pos"]], env.data.qpos[env._jq], atol=1e-6)
    for name in env._object_names:
        np.testing.assert_allclose(obs[layout[f"{name}_pos"]], env.data.xpos[env.model.body(name).id], atol=1e-6)


def test_palm_grip_holds_a_box_without_creeping():
    """The env's contact settings (cone, impratio, no-slip iterations, the palm sphere's friction) hold a 5 kg box
    between two palm spheres pressed with 47 N each, its centre of mass 2 cm off the grasp line (about 1 N m of
    torsion, half of what the palms' torsional friction holds): it turns by less than 1 deg in 3 s. (MuJoCo's soft
    friction alone lets it creep 5.6 deg.)"""
    env = gymnasium.make("G1Trolley-v0").unwrapped
    m = env.model
    hand = m.geom(c.HAND_GEOMS[0]).id
    radius, (slide, spin, roll) = float(m.geom_size[hand][0]), m.geom_friction[hand]
    cone = "elliptic" if m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else "pyramidal"
    palm = (
        f'<geom type="sphere" size="{radius}" friction="{slide} {spin} {roll}" condim="{m.geom_condim[hand]}" '
        f'priority="{m.geom_priority[hand]}"/>'
    )
    xml = f"""<mujoco><option timestep="{m.opt.timestep}" cone="{cone}" impratio="{m.opt.impratio}"
      noslip_iterations="{m.opt.noslip_iterations}"/><worldbody>
      <body name="left" mocap="true" pos="0 -0.22 0.5">{palm}</body>
      <body name="right" mocap="true" pos="0 0.22 0.5">{palm}</body>
      <body name="box" pos="0.02 0 0.5"><freejoint/><geom type="box" size="0.15 0.18 0.12" mass="5"/></body>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    box, f6, depth = model.body("box").id, np.zeros(6), 0.0
    for _ in range(round(3.0 / model.opt.timestep)):  # press each palm in until it pushes with 47 N
        normal = 0.0
        for i in range(data.ncon):
            mujoco.mj_contactForce(model, data, i, f6)
            normal += f6[0] / data.ncon
        depth += 1e-6 * (47.0 - normal) if data.ncon else 2e-5
        data.mocap_pos[0][1], data.mocap_pos[1][1] = -0.22 + depth, 0.22 - depth
        mujoco.mj_step(model, data)
    R = data.xmat[box].reshape(3, 3)
    assert data.ncon == 2 and abs(normal - 47.0) < 1.0
    assert np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))) < 1.0
