"""The planar trolley model (eq. (1), eq. (7) chassis) against MuJoCo: mass properties from the compiled model,
the same 1 s push in MuJoCo physics and in ``simulate``, and the casadi stage rows on the numeric trajectory."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np
import pytest

cs = pytest.importorskip("casadi")

from locoman.envs import constants as c  # noqa: E402
from locoman.envs.scene import object_joint_name  # noqa: E402
from locoman.planner_agent.trolley import (  # noqa: E402
    NH,
    NODE0_ROWS,
    NX,
    STAGE_ROWS,
    TrolleyModel,
    rear_axle_lateral_speed,
    rider_friction_use,
    simulate,
    state_from_data,
)
from locoman.tasks.scenarios import S2_TROLLEY  # noqa: E402

PUSH_S = 1.0  # [s]


@pytest.fixture(scope="module")
def env():
    e = gym.make("G1Trolley-v0").unwrapped
    e.reset(seed=0, options={"randomize_poses": False})
    yield e
    e.close()


@pytest.fixture(scope="module")
def trolley(env) -> TrolleyModel:
    return TrolleyModel.from_env(env)


def _straight(t: float) -> tuple[float, float]:
    return 12.5, 12.5  # 25 N along the heading, split over the two grasp points [N]


def _turn_rolling(t: float) -> tuple[float, float]:
    return (12.5, 12.5) if t < 0.3 else (15.0, 10.0)  # roll straight, then steer right (left hand pushes harder)


def _turn_from_rest(t: float) -> tuple[float, float]:
    return 15.0, 10.0


def _box_on_deck(env, at=(0.1, 0.05)) -> tuple[float, np.ndarray, float]:
    """Sets the S2 box at rest on the deck, centred at chassis (x, y) ``at`` [m]; returns its (mass, world (x, y),
    yaw inertia) as ``with_load`` / ``push_from_scenario(load=)`` take them."""
    m, d = env.model, env.data
    box = env.scenario.object(env.scenario.manipulated_box)
    bid = m.body(box.name).id
    tid = m.body(S2_TROLLEY.name).id
    R = d.xmat[tid].reshape(3, 3)
    xy = d.xpos[tid][:2] + R[:2, :2] @ np.asarray(at)
    adr = m.jnt_qposadr[m.joint(object_joint_name(box.name)).id]
    d.qpos[adr : adr + 3] = [*xy, S2_TROLLEY.platform_height + 1e-4]  # the body origin is the bottom face's centre
    d.qpos[adr + 3 : adr + 7] = [1.0, 0.0, 0.0, 0.0]
    d.qvel[m.jnt_dofadr[m.joint(object_joint_name(box.name)).id] :][:6] = 0.0
    mujoco.mj_forward(m, d)
    return float(m.body_mass[bid]), xy.copy(), float(m.body_inertia[bid][2])


def _mujoco_push(env, model: TrolleyModel, profile, box_on_deck: bool = False):
    """Push the trolley for PUSH_S in MuJoCo physics with forces (left, right) = profile(t) [N] along its heading
    at the grasp points; the G1 stands at its reset pose under its stand-pose PD targets; ``box_on_deck``: the S2
    box rides the deck (:func:`_box_on_deck`). Returns the planar states (T+1, 6) and whether any robot geom touched
    the trolley."""
    m, d = env.model, env.data
    env.reset(seed=0, options={"randomize_poses": False})
    if box_on_deck:
        _box_on_deck(env)
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, model.name)
    robot_root = m.body_rootid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, c.PELVIS_BODY)]
    G = np.asarray(model.grasp_points)
    X, touched = [state_from_data(model, m, d)], False
    for k in range(round(PUSH_S / m.opt.timestep)):
        R = d.xmat[bid].reshape(3, 3)
        d.qfrc_applied[:] = 0.0
        for g, f in zip(G, profile(k * m.opt.timestep), strict=True):
            mujoco.mj_applyFT(m, d, R @ [f, 0.0, 0.0], np.zeros(3), d.xpos[bid] + R @ g, bid, d.qfrc_applied)
        mujoco.mj_step(m, d)
        roots = m.body_rootid[m.geom_bodyid[d.contact.geom[: d.ncon]]]  # (ncon, 2)
        touched |= bool(np.any((roots == bid).any(1) & (roots == robot_root).any(1)))
        X.append(state_from_data(model, m, d))
    return np.array(X), touched


def _model_push(model: TrolleyModel, x0, profile, dt: float):
    def force_fn(t, x):
        fl, fr = profile(t - dt)  # the force applied over the step into node k
        e = np.array([np.cos(x[2]), np.sin(x[2]), 0.0])
        return np.array([fl * e, fr * e])

    return simulate(model, x0, force_fn, dt, round(PUSH_S / dt))


def test_mass_properties_from_mjcf(env, trolley):
    m = env.model
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, S2_TROLLEY.name)
    assert trolley.mass == pytest.approx(m.body_subtreemass[bid])
    assert trolley.mass == pytest.approx(S2_TROLLEY.mass, abs=0.1)  # + rims and caster forks
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    R = d.xmat[bid].reshape(3, 3)
    com = R.T @ (d.subtree_com[bid] - d.xpos[bid])
    np.testing.assert_allclose([*trolley.com, trolley.com_height], com, atol=1e-9)
    # The free joint's yaw entry of the joint-space inertia: the subtree's composite inertia about the origin.
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    yaw_dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, object_joint_name(S2_TROLLEY.name))] + 5
    assert trolley.yaw_inertia + trolley.mass * np.sum(np.square(trolley.com)) == pytest.approx(M[yaw_dof, yaw_dof])
    # Spin inertia: the spin joints' diagonal (wheel inertia about the axle + armature), over r^2.
    hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    spin = [j for j in hinges if m.body_rootid[m.jnt_bodyid[j]] == bid and abs(m.jnt_axis[j][2]) < 0.5]
    assert len(spin) == len(trolley.wheel_spin_mass) == 4
    dofs = m.jnt_dofadr[spin]
    np.testing.assert_allclose(sorted(trolley.wheel_spin_mass), sorted(M[dofs, dofs] / S2_TROLLEY.wheel_radius**2))
    assert trolley.fixed_axle == (True, True, False, False)
    np.testing.assert_allclose(trolley.rear_axle, [-S2_TROLLEY.platform_size[0] / 2 + S2_TROLLEY.wheel_inset, 0.0])
    np.testing.assert_allclose(trolley.grasp_points, S2_TROLLEY.handle_grasp_points())


@pytest.mark.parametrize(
    ("profile", "pos_tol", "yaw_tol"),
    [(_straight, 0.02, 0.02), (_turn_rolling, 0.02, 0.02), (_turn_from_rest, 0.03, 0.02)],
    ids=["straight", "turn_rolling", "turn_from_rest"],
)
def test_push_matches_mujoco(env, trolley, profile, pos_tol, yaw_tol):
    """Measured (dt = SIM_DT): straight 0.64 cm, 0 rad; rolling then turning 0.72 cm, 0.005 rad; turning from rest
    1.96 cm, 0.014 rad: the casters start straight and need ~0.2 s to swing to the turn's ~0.12 rad, and until then
    they resist the yaw like fixed wheels (the model's casters are aligned: hence the looser 3 cm there)."""
    X_mj, touched = _mujoco_push(env, trolley, profile)
    assert not touched, "the G1 touched the trolley"
    ro = _model_push(trolley, X_mj[0], profile, env.model.opt.timestep)
    assert np.linalg.norm(X_mj[-1, :2] - ro.x[-1, :2]) < pos_tol
    assert abs(X_mj[-1, 2] - ro.x[-1, 2]) < yaw_tol
    assert X_mj[-1, 0] - X_mj[0, 0] > 1.0  # a real push: over 1 m in 1 s
    if profile is not _straight:
        assert abs(X_mj[-1, 2]) > 0.1  # and a real turn
    # Eq. (7a) holds in MuJoCo's physics too (soft contacts: the rear axle creeps sideways at ~4 mm/s).
    assert np.max(np.abs(rear_axle_lateral_speed(trolley, X_mj))) < 0.01
    assert np.max(np.abs(rear_axle_lateral_speed(trolley, ro.x))) < 1e-12


def test_push_with_the_box_on_the_deck_matches_mujoco(env, trolley):
    """The S2 box riding the deck (issue 10: the box on the trolley once placed): the loaded model
    (``with_load``) follows MuJoCo's push of trolley and box within 2 cm, where the empty trolley's model, pushed
    by the same forces, overshoots by far more (lighter by the box's mass); the box needs a fraction of its friction
    to keep up (``rider_friction_use``) and does not slide in physics. Measured with the reset's 7.5 kg box: 0.45 cm
    loaded, 60 cm empty, friction use 0.32."""
    env.reset(seed=0, options={"randomize_poses": False})
    mass, xy, izz = _box_on_deck(env)
    tid = env.model.body(S2_TROLLEY.name).id
    R = env.data.xmat[tid].reshape(3, 3)
    at = R[:2, :2].T @ (xy - env.data.xpos[tid][:2])
    loaded = trolley.with_load(mass, tuple(at), izz)
    assert loaded.mass == pytest.approx(trolley.mass + mass)
    X_mj, touched = _mujoco_push(env, trolley, _straight, box_on_deck=True)
    assert not touched
    box = env.model.body(env.scenario.manipulated_box).id
    on_deck = env.data.xpos[box][:2] - X_mj[-1, :2]
    ride = _model_push(loaded, X_mj[0], _straight, env.model.opt.timestep)
    empty = _model_push(trolley, X_mj[0], _straight, env.model.opt.timestep)
    err = np.linalg.norm(X_mj[-1, :2] - ride.x[-1, :2])
    assert err < 0.02
    assert np.linalg.norm(X_mj[-1, :2] - empty.x[-1, :2]) > 10 * err
    cy, sy = np.cos(X_mj[-1, 2]), np.sin(X_mj[-1, 2])
    assert np.linalg.norm(on_deck - np.array([[cy, -sy], [sy, cy]]) @ at) < 0.005  # it rode along, did not slide
    use = rider_friction_use(ride.x, ride.t, tuple(at), 0.5)
    assert 0.05 < use < 1.0
    with pytest.raises(ValueError, match="mass must be > 0"):
        trolley.with_load(0.0, (0.0, 0.0), 0.0)


def test_ideal_wheels_overshoot(env, trolley):
    """Without the MJCF's wheel spin inertia and damping (the paper's ideal eq. (7b)) the model runs ~23 cm ahead
    of MuJoCo after the 25 N, 1 s push: the wheel terms are what make it agree."""
    X_mj, _ = _mujoco_push(env, trolley, _straight)
    ideal = dataclasses.replace(trolley, wheel_spin_mass=(0.0,) * 4, wheel_damping=(0.0,) * 4)
    ro = _model_push(ideal, X_mj[0], _straight, 0.01)
    assert ro.x[-1, 0] - X_mj[-1, 0] > 0.15


def test_stage_rows_on_simulated_trajectory(trolley):
    dt = 0.02
    ro = _model_push(trolley, np.array([1.3, 0.8, 0.4, 0.0, 0.0, 0.0]), _turn_from_rest, dt)
    F = trolley.stage_function()
    assert F.size1_out(0) == len(STAGE_ROWS)
    res = [
        np.asarray(F(ro.x[k], ro.x[k - 1], ro.h[k], ro.h[k - 1], ro.f_handles[k].ravel(), ro.f_lat[k], dt, 0.0))
        for k in range(1, len(ro.t))
    ]
    assert np.max(np.abs(res)) <= 1e-9
    r0 = np.asarray(F(ro.x[0], np.zeros(NX), ro.h[0], np.zeros(NH), np.zeros(6), 0.0, dt, 0.0)).ravel()
    assert np.max(np.abs(r0[list(NODE0_ROWS)])) <= 1e-12
    assert np.max(np.abs(ro.f_lat)) > 1.0  # the axle does take a lateral force in the turn


def test_stage_rows_linear_in_previous_node(trolley):
    """The structure ``SeparableNLP`` checks: d rows / d node k-1 constant (no products with any variable)."""
    x, xp, f = cs.SX.sym("x", NX), cs.SX.sym("xp", NX), cs.SX.sym("f", 6)
    h, hp = cs.SX.sym("h", NH), cs.SX.sym("hp", NH)
    fl, dt, tz = cs.SX.sym("fl"), cs.SX.sym("dt"), cs.SX.sym("tz")
    g = trolley.stage_rows(x, xp, h, hp, f, fl, dt, tz)
    prev, node_k = cs.vertcat(xp, hp), cs.vertcat(x, h, f, fl, dt, tz)
    assert cs.jacobian(cs.jacobian(g, prev), cs.vertcat(node_k, prev)).nnz() == 0
    assert cs.jacobian(g, prev).nnz() > 0 and cs.jacobian(cs.jacobian(g, x), x).nnz() > 0
    assert cs.jacobian(g, prev)[list(NODE0_ROWS), :].nnz() == 0


def test_grasp_points_world(trolley):
    x = np.array([0.3, -0.2, 0.7, 0.0, 0.0, 0.0])
    xs = cs.SX.sym("x", NX)
    pts = cs.Function("g", [xs], [cs.horzcat(*trolley.grasp_points_world_sx(xs)).T])
    np.testing.assert_allclose(np.asarray(pts(x)), trolley.grasp_points_world(x), atol=1e-12)
    g = np.asarray(trolley.grasp_points)
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(trolley.grasp_points_world(x), axis=0)), np.linalg.norm(g[1] - g[0])
    )
