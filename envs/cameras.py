"""Pinhole models of MuJoCo cameras, in the OpenCV convention perception code expects.

Camera frame (OpenCV): x right, y down, z forward (MuJoCo cameras look along their -z with y up). Pixel (u, v)
has its centre at integer coordinates, u along image columns, v along rows, row 0 at the top of the image.
Depth images are metric z-depth along the optical axis [m] (MuJoCo's linearized depth buffer).
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


class CameraInfo(NamedTuple):
    """intrinsics K (3, 3) [px]; world_T_camera (4, 4) pose of the OpenCV camera frame in the world [m]."""

    name: str
    width: int
    height: int
    intrinsics: np.ndarray
    world_T_camera: np.ndarray


def camera_info(model: mujoco.MjModel, data: mujoco.MjData, name: str, width: int, height: int) -> CameraInfo:
    """Intrinsics and current pose of camera ``name`` rendered at ``width`` x ``height`` (needs ``mj_forward``
    or a step to have run so that ``data.cam_xpos`` is current)."""
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if cam_id < 0:
        valid = [model.camera(i).name for i in range(model.ncam)]
        raise KeyError(f"unknown camera {name!r}; valid: {valid}")
    fovy = np.deg2rad(model.cam_fovy[cam_id])
    f = 0.5 * height / np.tan(0.5 * fovy)
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = data.cam_xmat[cam_id].reshape(3, 3) @ _MJ_TO_CV
    T[:3, 3] = data.cam_xpos[cam_id]
    return CameraInfo(name, width, height, K, T)


def backproject(depth: np.ndarray, K: np.ndarray, world_T_camera: np.ndarray | None = None) -> np.ndarray:
    """Points (H, W, 3) from a z-depth image (H, W) [m]; in the camera frame, or in the world frame when
    ``world_T_camera`` is given."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    pts = np.stack([x, y, depth], axis=-1)
    if world_T_camera is not None:
        pts = pts @ world_T_camera[:3, :3].T + world_T_camera[:3, 3]
    return pts
