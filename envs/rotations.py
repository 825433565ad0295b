"""Rotation conventions shared by the packages: quaternions are (w, x, y, z) as in MuJoCo; roll-pitch-yaw
angles compose as ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (the paper's Euler-angle floating base and the keyframes)."""

from __future__ import annotations

import math

import numpy as np


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` [rad] about z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) [rad] of a (w, x, y, z) quaternion with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def rpy_to_quat(rpy: np.ndarray) -> np.ndarray:
    r, p, y = (v / 2 for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )
