"""Closest points on a simulated object's surface, from its MuJoCo collision geoms.

The paper projects the transferred contacts onto the closest surface of the simulated object (whose full state
is known) so that contacts do not penetrate it. :class:`ObjectSurface` snapshots the geoms of one body
(boxes, spheres, capsules, cylinders) at the current state and projects world points onto their union's
surface.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

_BOX, _SPHERE, _CAPSULE, _CYLINDER = (
    int(mujoco.mjtGeom.mjGEOM_BOX),
    int(mujoco.mjtGeom.mjGEOM_SPHERE),
    int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_CYLINDER),
)
SUPPORTED = (_BOX, _SPHERE, _CAPSULE, _CYLINDER)


def _closest_on_box(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Closest points on the surface of an axis-aligned box centred at 0 to points p (N, 3)."""
    q = np.clip(p, -half, half)
    inside = np.all(np.abs(p) < half, axis=1)
    if inside.any():  # push interior points to the nearest face
        pi = p[inside]
        gap = half - np.abs(pi)  # (n, 3)
        axis = gap.argmin(axis=1)
        out = pi.copy()
        rows = np.arange(len(pi))
        out[rows, axis] = np.sign(pi[rows, axis] + 1e-300) * half[axis]
        q[inside] = out
    return q


def _closest_on_capsule(p, radius, half_len):
    z = np.clip(p[:, 2], -half_len, half_len)
    axis_pt = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)
    d = p - axis_pt
    n = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where(n > 1e-12, d / np.maximum(n, 1e-12), np.array([1.0, 0, 0]))
    return axis_pt + radius * d


def _closest_on_cylinder(p, radius, half_len):
    r = np.linalg.norm(p[:, :2], axis=1)
    dirs = np.where(r[:, None] > 1e-12, p[:, :2] / np.maximum(r, 1e-12)[:, None], np.array([1.0, 0.0]))
    side = np.concatenate([radius * dirs, np.clip(p[:, 2:], -half_len, half_len)], axis=1)
    cap_xy = np.where((r > radius)[:, None], radius * dirs, p[:, :2])
    cap = np.concatenate([cap_xy, np.sign(p[:, 2:] + 1e-300) * half_len], axis=1)
    use_cap = np.linalg.norm(p - cap, axis=1) < np.linalg.norm(p - side, axis=1)
    return np.where(use_cap[:, None], cap, side)


class _Geom(NamedTuple):
    kind: int
    pos: np.ndarray
    rot: np.ndarray
    size: np.ndarray


class ObjectSurface:
    """The surface of one body's collision geoms at the state in ``data`` (world frame)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, body: str):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            valid = [model.body(i).name for i in range(model.nbody)]
            raise KeyError(f"unknown body {body!r}; valid: {valid}")
        bodies = {b for b in range(model.nbody) if b == bid or _is_descendant(model, b, bid)}
        self.geoms = [
            _Geom(
                int(model.geom_type[g]),
                data.geom_xpos[g].copy(),
                data.geom_xmat[g].reshape(3, 3).copy(),
                model.geom_size[g].copy(),
            )
            for g in range(model.ngeom)
            if model.geom_bodyid[g] in bodies
            and int(model.geom_type[g]) in SUPPORTED
            and (model.geom_contype[g] or model.geom_conaffinity[g])
        ]
        if not self.geoms:
            raise ValueError(f"body {body!r} has no box, sphere, capsule or cylinder collision geoms")

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Closest surface points (N, 3) to world points (N, 3), and their distances (N,) [m]."""
        p = np.atleast_2d(np.asarray(points, float))
        best = np.zeros_like(p)
        best_d = np.full(len(p), np.inf)
        for g in self.geoms:
            local = (p - g.pos) @ g.rot
            if g.kind == _BOX:
                c = _closest_on_box(local, g.size)
            elif g.kind == _SPHERE:
                n = np.linalg.norm(local, axis=1, keepdims=True)
                c = g.size[0] * np.where(n > 1e-12, local / np.maximum(n, 1e-12), np.array([1.0, 0, 0]))
            elif g.kind == _CAPSULE:
                c = _closest_on_capsule(local, g.size[0], g.size[1])
            else:
                c = _closest_on_cylinder(local, g.size[0], g.size[1])
            world = c @ g.rot.T + g.pos
            d = np.linalg.norm(world - p, axis=1)
            better = d < best_d
            best[better], best_d[better] = world[better], d[better]
        return best, best_d


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        body = model.body_parentid[body]
        if body == ancestor:
            return True
    return False
