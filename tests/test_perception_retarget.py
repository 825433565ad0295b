"""IK retargeting onto the G1 with mink: contacts reached, feet placed, limits respected, human angles used."""

from __future__ import annotations

import math

import gymnasium
import mujoco
import numpy as np
import pytest

from locoman.envs import constants as c
from locoman.perception.retarget import (
    Retargeter,
    RetargetTargets,
    q35_to_qpos,
    qpos_to_q35,
)

from helpers import object_pose, reach_hands, stand_qpos

pytest.importorskip("mink")


def _g1_keypoints(model, qpos) -> dict[str, np.ndarray]:
    """ "Human" keypoints read off a G1 configuration (its shoulder, elbow, wrist, hip, knee, ankle joints)."""
    d = mujoco.MjData(model)
    d.qpos[: c.NQ_ROBOT] = qpos
    mujoco.mj_kinematics(model, d)
    kp = {}
    for side in ("left", "right"):
        kp[f"{side}_shoulder"] = d.body(f"{side}_shoulder_yaw_link").xpos.copy()
        kp[f"{side}_elbow"] = d.body(f"{side}_elbow_link").xpos.copy()
        kp[f"{side}_wrist"] = d.body(f"{side}_wrist_roll_link").xpos.copy()
        kp[f"{side}_hip"] = d.body(f"{side}_hip_yaw_link").xpos.copy()
        kp[f"{side}_knee"] = d.body(f"{side}_knee_link").xpos.copy()
        kp[f"{side}_ankle"] = d.body(f"{side}_ankle_pitch_link").xpos.copy()
    return kp


def test_q35_round_trip():
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.normal(size=3), [0.1, -0.2, 2.5], c.STAND_JOINT_POS])
    np.testing.assert_allclose(qpos_to_q35(q35_to_qpos(q)), q, atol=1e-12)


def test_retarget_reaches_box_contacts_from_a_posed_reference():
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    yaw = 0.4
    ahead = np.array([math.cos(yaw), math.sin(yaw)])
    ref = stand_qpos(0.1, -0.2, yaw)
    env.set_robot_configuration(ref, {"box": object_pose((*(np.array([0.1, -0.2]) + 0.3 * ahead), 0.75), yaw)})
    ref, err = reach_hands(env, ref, env.grasp_points_world("box"))
    assert err < 0.01
    box = env.model.body("box").id
    rot = env.data.xmat[box].reshape(3, 3)
    normals = {"left_hand": rot[:, 1], "right_hand": -rot[:, 1]}
    palms = env.grasp_points_world("box")
    hands = {h: (p - c.HAND_SPHERE_RADIUS * normals[h], normals[h]) for h, p in zip(normals, palms, strict=True)}

    r = Retargeter()
    kp = _g1_keypoints(r.model, ref)
    angles = r.human_joint_angles(kp)
    elbow = c.JOINT_NAMES.index("left_elbow_joint")
    assert angles["left_elbow_joint"] == pytest.approx(ref[7 + elbow], abs=0.05)  # flexion table inverts FK
    feet_xy = {f: kp[f"{s}_ankle"][:2] for f, s in (("left_foot", "left"), ("right_foot", "right"))}
    targets = RetargetTargets(
        hands=hands,
        feet={},
        foot_xy=feet_xy,
        support_height={"left_foot": 0.0, "right_foot": 0.0},
        yaw=yaw,
        joint_angles=angles,
    )
    res = r.solve(targets)
    assert max(res.errors.values()) < 0.01, res.errors
    assert res.q35.shape == (35,)
    assert abs(res.q35[5] - yaw) < 0.05
    lo, hi = (np.array([r.model.jnt_range[r.model.joint(j).id][k] for j in c.JOINT_NAMES]) for k in (0, 1))
    assert np.all(res.q35[6:] >= lo - 1e-6) and np.all(res.q35[6:] <= hi + 1e-6)


def test_unknown_joint_in_targets_raises():
    r = Retargeter()
    t = RetargetTargets({}, {}, {"left_foot": np.zeros(2), "right_foot": np.zeros(2)}, {}, 0.0, {"elbow": 1.0})
    with pytest.raises(KeyError, match="valid"):
        r.solve(t)
