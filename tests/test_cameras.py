"""Scene camera: intrinsics, pose, metric depth and segmentation against the known scene geometry."""

from __future__ import annotations

import gymnasium
import mujoco
import numpy as np
import pytest

from locoman.envs.cameras import backproject
from locoman.tasks.predicates import box_surface_distance


def _geom_surface_distance(model, data, geom: int, points: np.ndarray) -> np.ndarray | None:
    """Unsigned distance [m] of world points (N, 3) to the surface of a box, sphere or capsule geom."""
    local = (points - data.geom_xpos[geom]) @ data.geom_xmat[geom].reshape(3, 3)
    size = model.geom_size[geom]
    kind = model.geom_type[geom]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return box_surface_distance(local, size)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.abs(np.linalg.norm(local, axis=1) - size[0])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(local[:, 2], -size[1], size[1])
        return np.abs(np.linalg.norm(local - np.stack([0 * z, 0 * z, z], 1), axis=1) - size[0])
    return None


def test_scene_depth_backprojects_onto_object_surfaces(env_id):
    env = gymnasium.make(env_id, render_mode="rgbd_tuple", camera="scene", width=320, height=240).unwrapped
    env.reset(seed=0)
    rgb, depth = env.render()
    assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320) and depth.dtype == np.float32
    info = env.camera_info("scene")
    points = backproject(depth, info.intrinsics, info.world_T_camera)  # (H, W, 3) world
    geom_ids = env.render_geom_ids("scene")
    masks = env.segmentation("scene")
    checked = 0
    for name in (o.name for o in env.scenario.objects):
        mask = masks[name]
        assert mask.sum() > 100, f"{name} hardly visible from the scene camera"
        errors = []
        for g in np.unique(geom_ids[mask]):
            sel = mask & (geom_ids == g)
            dist = _geom_surface_distance(env.model, env.data, int(g), points[sel])
            if dist is not None:
                errors.append(dist)
        errors = np.concatenate(errors)
        checked += len(errors)
        assert np.percentile(errors, 99) < 0.005 and np.median(errors) < 0.002, f"{name}: depth off the surface"
    assert checked > 2000


def test_intrinsics_project_object_centre_inside_its_mask(env_id):
    env = gymnasium.make(env_id, width=320, height=240).unwrapped
    env.reset(seed=0)
    info = env.camera_info("scene")
    K, T = info.intrinsics, info.world_T_camera
    assert K[0, 0] == pytest.approx(
        0.5 * 240 / np.tan(np.deg2rad(env.model.cam_fovy[env.model.camera("scene").id]) / 2)
    )
    box = env.scenario.manipulated_box
    centre = env.data.xpos[env.model.body(box).id] + [0, 0, env.scenario.object(box).size[2] / 2]
    p_cam = T[:3, :3].T @ (centre - T[:3, 3])
    assert p_cam[2] > 0  # in front of the camera
    u, v = (K @ (p_cam / p_cam[2]))[:2]
    assert env.segmentation("scene")[box][int(round(v)), int(round(u))]


def test_track_camera_follows_the_robot(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array", width=160, height=120).unwrapped
    env.reset(seed=0)
    before = env.camera_info("track").world_T_camera[:3, 3].copy()
    env.data.qpos[0] += 1.0
    mujoco.mj_forward(env.model, env.data)
    after = env.camera_info("track").world_T_camera[:3, 3]
    assert after[0] - before[0] == pytest.approx(1.0, abs=0.05)
    assert env.segmentation("track")["robot"].sum() > 200
    assert env.render().shape == (120, 160, 3)
