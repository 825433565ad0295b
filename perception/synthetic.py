"""Synthetic contact-transfer data from the MuJoCo scenes, with known ground truth.

For an object of a scenario, :func:`make_trial` renders

* the **scene view** (the env's fixed scene camera: exact RGB-D, intrinsics and pose, the paper's R_s / D_s);
* a **"generated" view** standing in for an LDM image R_g: a camera ``azimuth_deg`` (15-45 deg) away around the
  object (to the side where a depicted person occludes less of it), with an unknown focal length (the true one is
  the paper's heuristic times ``1 +- focal_jitter``; lifting uses the heuristic), and a depth map corrupted like a
  monocular estimate (a global scale error of up to ``depth_scale`` and a smooth multiplicative noise field of
  ``depth_noise`` relative amplitude);
* a **semantic pool** as a correspondence model would return it: for ``n_queries`` pixels sampled on the
  generated mask, ``pool_size`` candidate pixels on the scene mask. With probability ``1 - outlier_rate`` the
  top candidate is the true match (plus ``pixel_noise`` px); otherwise it is wrong, for ``flip_fraction`` of
  the outliers the object's left/right mirror point (the typical failure of semantic features on symmetric
  objects) and a random point on the mask for the rest. The true match stays in the pool at a lower rank;
* the object's **contacts**: where the palms (and for the S1 box, the soles) touch it, on its surface, with
  their pixels in the generated view (``keypoint_noise`` px added end-to-end).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from locoman.envs.cameras import camera_info
from locoman.perception import geometry as G
from locoman.perception.registration import SemanticPool
from locoman.perception.surfaces import ObjectSurface


@dataclass(frozen=True)
class SyntheticConfig:
    """Corruptions of the synthetic "generated" view and of the semantic pool (see module docstring)."""

    size: int = 384  # generated images are square, like the paper's LDM outputs [px]
    azimuth_deg: tuple[float, float] = (15.0, 45.0)
    focal_jitter: float = 0.15
    depth_scale: float = 0.10
    depth_noise: float = 0.02
    depth_noise_cells: int = 5
    n_queries: int = 40
    pool_size: int = 5
    pixel_noise: float = 2.0
    outlier_rate: float = 0.35
    flip_fraction: float = 0.5
    keypoint_noise: float = 5.0

    @classmethod
    def exact(cls) -> SyntheticConfig:
        """No corruption: true focal length = heuristic, exact depth, exact matches, exact keypoints."""
        return cls(
            focal_jitter=0.0, depth_scale=0.0, depth_noise=0.0, pixel_noise=0.0, outlier_rate=0.0, keypoint_noise=0.0
        )


class View(NamedTuple):
    """A rendered view: rgb (H, W, 3); depth (H, W) as measured [m]; mask (H, W) of the object; intrinsics used
    for lifting; world_T_camera (4, 4) (known for the scene view only; ground truth for the generated one)."""

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    intrinsics: G.Intrinsics
    world_T_camera: np.ndarray


class Trial(NamedTuple):
    """A synthetic problem and its ground truth (see :func:`make_trial`)."""

    scene: View
    generated: View
    true_generated_intrinsics: G.Intrinsics
    true_generated_depth: np.ndarray
    pool: SemanticPool
    query_uv: np.ndarray  # (Q, 2) generated-view pixels
    contacts_world: np.ndarray  # (K, 3) true contacts on the surface [m]
    contact_uv: np.ndarray  # (K, 2) their pixels in the generated view, exact
    contact_depth: np.ndarray  # (K,) their measured depth in the generated view [m] (the corrupted true depth)
    candidate_uv: np.ndarray  # (Q, N, 2) the pool's candidate pixels in the scene view
    surface: ObjectSurface
    mirror_world: np.ndarray  # (4, 4) the object's left/right mirror, world frame


def object_contacts(env, name: str) -> np.ndarray:
    """True contacts on object ``name`` (world, on its surface) [m], (K, 3): the palms' grasp points, and for a
    box the subtask uses as a step, the two sole centres on its top face."""
    surface = ObjectSurface(env.model, env.data, name)
    points = [env.grasp_points_world(name)]
    steps = [
        s
        for s in env.scenario.subtasks
        if s.obj == name and "left_foot" in s.contacts and "left_hand" not in s.contacts
    ]
    if steps:
        b = env.model.body(name).id
        top = env.scenario.object(name).size[2]
        local = np.array([[0.0, 0.12, top], [0.0, -0.12, top]])
        points.append(env.data.xpos[b] + local @ env.data.xmat[b].reshape(3, 3).T)
    return surface.closest(np.concatenate(points))[0]


def _object_mask(env, geom_ids: np.ndarray, name: str) -> np.ndarray:
    return env.masks_from_geom_ids(geom_ids)[name]


def _render(model, data, renderer: mujoco.Renderer, camera):
    renderer.update_scene(data, camera)
    rgb = renderer.render().copy()
    renderer.enable_depth_rendering()
    depth = renderer.render().astype(np.float64)
    renderer.disable_depth_rendering()
    renderer.enable_segmentation_rendering()
    seg = renderer.render()
    renderer.disable_segmentation_rendering()
    geom_ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
    return rgb, depth, geom_ids


def _gl_camera_pose(renderer: mujoco.Renderer) -> np.ndarray:
    """world_T_camera (OpenCV) of the last rendered free camera."""
    cams = renderer.scene.camera
    pos = 0.5 * (np.array(cams[0].pos) + np.array(cams[1].pos))
    fwd = np.array(cams[0].forward)
    up = np.array(cams[0].up)
    right = np.cross(fwd, up)
    T = np.eye(4)
    T[:3, :3] = np.stack([right, -up, fwd], axis=1)
    T[:3, 3] = pos
    return T


_RENDERERS: dict[tuple[int, int], mujoco.Renderer] = {}


def _generated_renderer(model: mujoco.MjModel, size: int) -> mujoco.Renderer:
    """A cached square renderer for the generated views of ``model`` (the free camera reads its field of view
    from ``model.vis.global_.fovy`` at every render)."""
    key = (id(model), size)
    if key not in _RENDERERS:
        _RENDERERS[key] = mujoco.Renderer(model, size, size)
    return _RENDERERS[key]


def smooth_noise(rng, shape: tuple[int, int], cells: int, amplitude: float) -> np.ndarray:
    """A smooth random field (H, W) with values in about [-amplitude, amplitude] (bicubic-upsampled grid)."""
    import cv2

    grid = rng.uniform(-amplitude, amplitude, size=(cells, cells)).astype(np.float32)
    return cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC).astype(np.float64)


def make_trial(
    env,
    name: str,
    rng: np.random.Generator,
    cfg: SyntheticConfig | None = None,
    generated_qpos: np.ndarray | None = None,
) -> Trial:
    """One synthetic contact-transfer problem for object ``name`` at the env's current state.

    generated_qpos: robot qpos (36,) shown in the generated view only (a G1 standing in for the depicted
    person); the scene view keeps the current robot state."""
    cfg = cfg or SyntheticConfig()
    m, d = env.model, env.data
    mujoco.mj_forward(m, d)
    surface = ObjectSurface(m, d, name)
    contacts = object_contacts(env, name)

    # Scene view: exact.
    scene_r = env.renderer()
    rgb_s, depth_s, gid_s = _render(m, d, scene_r, "scene")
    info = camera_info(m, d, "scene", env.width, env.height)
    scene = View(
        rgb_s, depth_s, _object_mask(env, gid_s, name), G.Intrinsics.from_K(info.intrinsics), info.world_T_camera
    )

    # Generated view: a free camera around the object's centre, azimuth offset from the scene camera's.
    centre = np.mean([g.pos for g in surface.geoms], axis=0)
    offset = info.world_T_camera[:3, 3] - centre
    dist = float(np.linalg.norm(offset))
    az0 = math.degrees(math.atan2(offset[1], offset[0])) + 180.0  # MuJoCo azimuth looks *from* the camera
    el0 = math.degrees(math.asin(-offset[2] / dist))
    daz = rng.uniform(*cfg.azimuth_deg) * rng.choice([-1.0, 1.0])
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = centre
    cam.distance, cam.azimuth, cam.elevation = dist, az0 + daz, el0
    heuristic = G.Intrinsics.generated_image_heuristic(cfg.size, cfg.size)
    f_true = heuristic.fx * (1.0 + rng.uniform(-cfg.focal_jitter, cfg.focal_jitter))
    fovy = 2 * math.degrees(math.atan(0.5 * cfg.size / f_true))
    old_fovy = m.vis.global_.fovy
    m.vis.global_.fovy = fovy
    gen_r = _generated_renderer(m, cfg.size)
    saved_qpos = d.qpos[: len(generated_qpos)].copy() if generated_qpos is not None else None
    try:
        if generated_qpos is not None:
            d.qpos[: len(generated_qpos)] = generated_qpos
            mujoco.mj_forward(m, d)
        rgb_g, depth_true, gid_g = _render(m, d, gen_r, cam)
        T_gen = _gl_camera_pose(gen_r)
        if generated_qpos is not None:  # the side from which the depicted person hides less of the object
            cam.azimuth = az0 - daz
            other = _render(m, d, gen_r, cam)
            if _object_mask(env, other[2], name).sum() > _object_mask(env, gid_g, name).sum():
                (rgb_g, depth_true, gid_g), T_gen = other, _gl_camera_pose(gen_r)
    finally:
        m.vis.global_.fovy = old_fovy
        if saved_qpos is not None:
            d.qpos[: len(saved_qpos)] = saved_qpos
            mujoco.mj_forward(m, d)
    true_intr = G.Intrinsics(f_true, f_true, (cfg.size - 1) / 2, (cfg.size - 1) / 2)
    scale = 1.0 + rng.uniform(-cfg.depth_scale, cfg.depth_scale)
    field = scale * (1.0 + smooth_noise(rng, depth_true.shape, cfg.depth_noise_cells, cfg.depth_noise))
    depth_g = depth_true * field
    gen = View(rgb_g, depth_g, _object_mask(env, gid_g, name), heuristic, T_gen)

    # Mirror of the object across its own x-z plane (left <-> right).
    b = m.body(name).id
    R, p0 = d.xmat[b].reshape(3, 3), d.xpos[b]
    mirror = np.eye(4)
    mirror[:3, :3] = R @ np.diag([1.0, -1.0, 1.0]) @ R.T
    mirror[:3, 3] = p0 - mirror[:3, :3] @ p0

    # Semantic pool.
    T_scene_inv = G.invert(scene.world_T_camera)
    ys, xs = np.nonzero(gen.mask & (depth_true < 20))
    if len(xs) < cfg.n_queries:
        raise ValueError(f"{name!r} covers only {len(xs)} pixels of the generated view")
    pick = rng.choice(len(xs), size=cfg.n_queries, replace=False)
    query_uv = np.stack([xs[pick], ys[pick]], axis=1).astype(float)
    true_world = G.transform(T_gen, G.lift_pixels(query_uv, depth_true[ys[pick], xs[pick]], true_intr))
    sy, sx = np.nonzero(scene.mask)

    def scene_pixel(world_pts):  # pixels of world points in the scene view, and whether they are visible
        cam_pts = G.transform(T_scene_inv, world_pts)
        uv = G.project(cam_pts, scene.intrinsics)
        ui, vi = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside = (ui >= 0) & (vi >= 0) & (ui < scene.mask.shape[1]) & (vi < scene.mask.shape[0])
        vis = np.zeros(len(uv), bool)
        vis[inside] = scene.mask[vi[inside], ui[inside]] & (
            np.abs(scene.depth[vi[inside], ui[inside]] - cam_pts[inside, 2]) < 0.02
        )
        return uv, vis

    true_uv, visible = scene_pixel(true_world)
    flip_uv, flip_vis = scene_pixel(G.transform(mirror, true_world))
    n = cfg.pool_size
    cand = np.zeros((cfg.n_queries, n, 2))
    for i in range(cfg.n_queries):
        randoms = np.stack([sx, sy], axis=1)[rng.choice(len(sx), size=n)].astype(float)
        row = list(randoms)
        correct = true_uv[i] + rng.normal(0, cfg.pixel_noise, 2) if visible[i] else randoms[0]
        if rng.random() < cfg.outlier_rate or not visible[i]:
            wrong = flip_uv[i] if (rng.random() < cfg.flip_fraction and flip_vis[i]) else randoms[1]
            row[0] = wrong
            row[int(rng.integers(1, n))] = correct  # the true match ranks lower
        else:
            row[0] = correct
        cand[i] = np.stack(row)
    cand[..., 0] = np.clip(cand[..., 0], 0, scene.mask.shape[1] - 1)
    cand[..., 1] = np.clip(cand[..., 1], 0, scene.mask.shape[0] - 1)
    ci, cj = np.round(cand[..., 1]).astype(int), np.round(cand[..., 0]).astype(int)
    valid = scene.mask[ci, cj]
    match_world = G.transform(
        scene.world_T_camera, G.lift_pixels(cand.reshape(-1, 2), scene.depth[ci, cj].ravel(), scene.intrinsics)
    ).reshape(cfg.n_queries, n, 3)
    # Scores as a matcher reports them: a confident top-1, then lower ranks.
    scores = np.concatenate(
        [rng.uniform(0.75, 0.95, (cfg.n_queries, 1)), np.sort(rng.uniform(0.3, 0.65, (cfg.n_queries, n - 1)))[:, ::-1]],
        axis=1,
    )
    qi, qj = query_uv[:, 1].astype(int), query_uv[:, 0].astype(int)
    query_src = G.lift_pixels(query_uv, depth_g[qi, qj], heuristic)
    pool = SemanticPool(query_src, match_world, scores, valid)

    # Contacts in the generated view: exact pixels, measured (corrupted) depth of the contact itself.
    cam_c = G.transform(G.invert(T_gen), contacts)
    contact_uv = G.project(cam_c, true_intr)
    cu = np.clip(np.round(contact_uv).astype(int), 0, cfg.size - 1)
    contact_depth = cam_c[:, 2] * field[cu[:, 1], cu[:, 0]]
    return Trial(
        scene, gen, true_intr, depth_true, pool, query_uv, contacts, contact_uv, contact_depth, cand, surface, mirror
    )


def semantic_top1(trial: Trial, uv_generated: np.ndarray, rng, cfg: SyntheticConfig) -> np.ndarray:
    """The geometry-unaware baseline's correspondence model for arbitrary generated-view pixels: the top-1
    scene pixel, correct (plus pixel noise) with probability 1 - outlier_rate, otherwise flipped or random.
    The true match is the scene pixel of the ground-truth 3D point behind the generated pixel (its contact)."""
    s = trial.scene
    world = trial.contacts_world
    T_inv = G.invert(s.world_T_camera)
    true_uv = G.project(G.transform(T_inv, world), s.intrinsics)
    flip_uv = G.project(G.transform(T_inv, G.transform(trial.mirror_world, world)), s.intrinsics)
    sy, sx = np.nonzero(s.mask)
    out = np.empty_like(true_uv)
    for i in range(len(true_uv)):
        if rng.random() < cfg.outlier_rate:
            if rng.random() < cfg.flip_fraction:
                out[i] = flip_uv[i]
            else:
                k = rng.integers(len(sx))
                out[i] = (sx[k], sy[k])
        else:
            out[i] = true_uv[i] + rng.normal(0, cfg.pixel_noise, 2)
    # Keypoint noise in the generated image moves the query, hence its match, by the same amount (to scale).
    out += uv_generated - trial.contact_uv
    return out
