"""The symbolic G1 (adam + casadi) against MuJoCo's own kinematics and momentum, at random configurations."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

pytest.importorskip("adam")
pytest.importorskip("casadi")

from locoman.envs import constants as c  # noqa: E402
from locoman.planner_agent.model import CONTACT_FRAMES, NQ, G1Symbolic, euler_rate_matrix, rpy_matrix  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return G1Symbolic()


def _random_state(m, rng):
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    q = np.concatenate([rng.normal(0, 0.5, 3), rng.uniform(-1.2, 1.2, 3), rng.uniform(lo, hi)])
    v = rng.normal(0, 1.0, NQ)
    return q, v


def test_conversions_round_trip(model):
    rng = np.random.default_rng(0)
    q, _ = _random_state(model.mj_model, rng)
    qpos, _ = model.to_mujoco(q)
    np.testing.assert_allclose(model.from_mujoco(qpos), q, atol=1e-12)
    # Euler-rate matrix: omega from finite differences of R.
    dt = 1e-7
    rpy, rate = q[3:6], rng.normal(size=3)
    dR = (rpy_matrix(rpy + dt * rate) - rpy_matrix(rpy - dt * rate)) / (2 * dt)
    W = dR @ rpy_matrix(rpy).T
    np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], euler_rate_matrix(rpy) @ rate, atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_kinematics_com_and_momentum_match_mujoco(model, seed):
    m = model.mj_model
    d = mujoco.MjData(m)
    q, v = _random_state(m, np.random.default_rng(seed))
    d.qpos[:], d.qvel[:] = model.to_mujoco(q, v)
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    for body in ("pelvis", "torso_link", c.FOOT_BODIES[0], c.HAND_BODIES[1]):
        np.testing.assert_allclose(np.array(model.frame_position(body)(q)).ravel(), d.body(body).xpos, atol=1e-8)
        np.testing.assert_allclose(np.array(model.frame_rotation(body)(q)), d.body(body).xmat.reshape(3, 3), atol=1e-8)
    for site, frame in zip(c.HAND_SITES, ("left_hand", "right_hand"), strict=True):
        np.testing.assert_allclose(np.array(model.frame_position(frame)(q)).ravel(), d.site(site).xpos, atol=1e-8)
    np.testing.assert_allclose(np.array(model.com(q)).ravel(), d.subtree_com[1], atol=1e-8)
    h = np.array(model.momentum(q, v)).ravel()
    np.testing.assert_allclose(h[:3], model.mass * d.subtree_linvel[1], atol=1e-8)
    np.testing.assert_allclose(h[3:], d.subtree_angmom[1], atol=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_static_joint_torques_are_mujocos_jacobian_transpose(model, seed):
    """tau = J^T [f; m] at the palm, against mj_jac, for the right arm's joints at a random state."""
    m = model.mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    q, _ = _random_state(m, rng)
    d.qpos[:] = model.to_mujoco(q)[0]
    mujoco.mj_forward(m, d)
    joints = tuple(j for j in c.JOINT_NAMES if j.startswith("right_") and ("wrist" in j or "elbow" in j))
    f, moment = rng.normal(0, 20, 3), rng.normal(0, 1, 3)
    tau = np.array(model.static_joint_torques("right_hand", joints)(q, f, moment)).ravel()
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jp, jr, d.site(c.HAND_SITES[1]).xpos, m.body(c.HAND_BODIES[1]).id)
    dofs = [m.jnt_dofadr[m.joint(j).id] for j in joints]
    np.testing.assert_allclose(tau, jp[:, dofs].T @ f + jr[:, dofs].T @ moment, atol=1e-9)
    with pytest.raises(KeyError, match="valid"):
        model.static_joint_torques("right_hand", ("right_wrist_twist",))


@pytest.mark.parametrize("seed", range(3))
def test_gravity_torques_are_mujocos_gravity_force(model, seed):
    """tau = m g dz_com/dq_j against MuJoCo's bias force at rest (gravity alone), for the waist joints."""
    m = model.mj_model
    d = mujoco.MjData(m)
    q, _ = _random_state(m, np.random.default_rng(seed))
    d.qpos[:] = model.to_mujoco(q)[0]
    mujoco.mj_forward(m, d)  # qvel = 0: qfrc_bias is the generalized gravity force
    joints = ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
    tau = np.array(model.gravity_torques(joints)(q)).ravel()
    dofs = [m.jnt_dofadr[m.joint(j).id] for j in joints]
    assert np.abs(d.qfrc_bias[dofs]).max() > 1.0  # a configuration that loads the waist
    np.testing.assert_allclose(tau, d.qfrc_bias[dofs], atol=1e-8)


def test_sole_frame_is_the_centre_of_the_foot_contact_spheres(model):
    m = model.mj_model
    d = mujoco.MjData(m)
    q, _ = _random_state(m, np.random.default_rng(9))
    d.qpos[:] = model.to_mujoco(q)[0]
    mujoco.mj_kinematics(m, d)
    for frame, body in (("left_sole", c.FOOT_BODIES[0]), ("right_sole", c.FOOT_BODIES[1])):
        b = m.body(body).id
        spheres = [
            g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        ]
        assert len(spheres) == 4
        centre = d.geom_xpos[spheres].mean(axis=0) - m.geom_size[spheres[0], 0] * d.xmat[b].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(np.array(model.frame_position(frame)(q)).ravel(), centre, atol=1e-8)


def test_unknown_frame_lists_valid_names(model):
    with pytest.raises(KeyError, match="left_sole"):
        model.frame_position("left_toe")
    assert set(CONTACT_FRAMES) == {"left_sole", "right_sole", "left_hand", "right_hand"}
