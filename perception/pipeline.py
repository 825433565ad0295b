"""Keyframes from images: the perception pipeline of paper Sec. III-A, one generated image per subtask.

For each subtask (in order):

1. **Scene side** (R_s, D_s): the env's scene camera renders the object at its state for the subtask (at its
   target placement for placing subtasks: the paper assumes the target location and yaw are given); depth,
   intrinsics and the object's mask come from the simulator.
2. **Generated side** (R_g): the object's mask (detector + segmenter), metric depth (monocular estimator),
   the paper's heuristic intrinsics; both clouds are lifted, cleaned and voxel-downsampled.
3. **Semantic pool** from the correspondence matcher, lifted to 3D; **registration** (``RegistrationConfig``:
   the paper's sampler or the consensus score) gives ``world_T_generated``.
4. **Contacts**: the subtask's end effectors (hand centres, feet) from the human pose, lifted with the
   generated depth, transformed and projected onto the object's surface.
5. **Retargeting** to a G1 configuration (``retarget``), with the human's foot positions, hip heading and knee /
   elbow angles; foot heights come from the task (on the box for stepping subtasks, else the floor). A human bowing
   more than :data:`BOW_LEAN` (the hips-to-shoulders line from the vertical, forward) gives the torso's pitch too,
   the pelvis free to pitch (``retarget.FLOOR_REACH_RETARGET``'s torso weight): held level, the G1 reaching a box on
   the floor squats to 18 cm; its roll stays held (free, the perceived feet 6 cm off the grasp's centre line rolled
   it 0.32 rad).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from locoman.envs import constants as c
from locoman.perception import geometry as G
from locoman.perception.backends.base import HumanPose
from locoman.perception.keyframes import Contact, Keyframe, KeyframeSet
from locoman.perception.registration import RegistrationConfig, SemanticPool, register
from locoman.perception.retarget import (
    FLOOR_REACH_RETARGET,
    KEYFRAME_RETARGET,
    RetargetConfig,
    Retargeter,
    RetargetTargets,
)
from locoman.perception.surfaces import ObjectSurface
from locoman.tasks.spec import BoxObject, Subtask

# The human's torso lean [rad] above which the keyframe's IK follows it (step 5).
BOW_LEAN = 0.3
ENV_IDS = {"basket_retrieval": "G1BasketRetrieval-v0", "trolley": "G1Trolley-v0"}
TASK_ALIASES = {
    "basket": "basket_retrieval",
    "basket_retrieval": "basket_retrieval",
    "s1": "basket_retrieval",
    "trolley": "trolley",
    "s2": "trolley",
}


@dataclass(frozen=True)
class PerceptionConfig:
    """voxel: cloud downsampling [m]; scene_size: scene render (width, height) [px]; seed: scene reset seed;
    retarget: the keyframes' IK (``retarget.KEYFRAME_RETARGET``: statically balanced, started from the human's
    joint angles)."""

    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    retarget: RetargetConfig = KEYFRAME_RETARGET
    voxel: float = 0.01
    scene_size: tuple[int, int] = (480, 360)
    seed: int = 0


class GeneratedObservation(NamedTuple):
    """What the generated image of one subtask yields: image (H, W, 3), object mask (H, W), metric depth
    (H, W) [m], the semantic pool in pixels (query_uv (Q, 2), candidate_uv (Q, N, 2) in the scene image,
    scores (Q, N)) and the human pose."""

    image: np.ndarray
    mask: np.ndarray
    depth: np.ndarray
    query_uv: np.ndarray
    candidate_uv: np.ndarray
    scores: np.ndarray
    pose: HumanPose


def resolve_task(task: str) -> str:
    try:
        return TASK_ALIASES[task.lower()]
    except KeyError:
        raise KeyError(f"unknown task {task!r}; valid: {sorted(TASK_ALIASES)}") from None


def make_scene_env(task: str, cfg: PerceptionConfig | None = None):
    cfg = cfg or PerceptionConfig()
    import gymnasium

    import locoman  # noqa: F401

    w, h = cfg.scene_size
    return gymnasium.make(ENV_IDS[resolve_task(task)], width=w, height=h).unwrapped


def prepare_scene(env, subtask: Subtask, seed: int = 0) -> None:
    """The scene state a subtask's image is registered against: the reset state (no pose noise) with every
    placement of the subtasks up to and including this one applied (the paper assumes the target location and
    yaw of placed objects are given)."""
    env.reset(seed=seed, options={"randomize_poses": False, "robot_yaw": 0.0})
    names = env.scenario.subtask_names
    placed = {}
    for s in env.scenario.subtasks[: names.index(subtask.name) + 1]:
        if s.target is not None:
            t = s.target
            placed[t.object] = np.array([*t.pos, math.cos(t.yaw / 2), 0.0, 0.0, math.sin(t.yaw / 2)])
    if placed:
        env.set_robot_configuration(env.data.qpos[: c.NQ_ROBOT].copy(), placed)


def scene_view(env, name: str):
    """(rgb, depth, object mask, intrinsics, world_T_camera) of the scene camera (ground truth from MuJoCo)."""
    rgb, depth = env.render_camera("scene", "rgbd_tuple")
    info = env.camera_info("scene")
    return (
        rgb,
        depth.astype(np.float64),
        env.segmentation("scene")[name],
        G.Intrinsics.from_K(info.intrinsics),
        info.world_T_camera,
    )


def _pixels_depth(depth: np.ndarray, uv: np.ndarray) -> np.ndarray:
    h, w = depth.shape
    u = np.clip(np.round(uv[..., 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(uv[..., 1]).astype(int), 0, h - 1)
    return depth[v, u]


def outward_normals(surface: ObjectSurface, points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Approximate outward normals at surface points: from a probe pushed out of the object's centre."""
    probe = points + 0.05 * (points - centre) / np.linalg.norm(points - centre, axis=1, keepdims=True)
    closest, _ = surface.closest(probe)
    n = probe - closest
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)


def perceive_subtask(
    env, subtask: Subtask, obs: GeneratedObservation, retargeter: Retargeter, cfg: PerceptionConfig | None = None
) -> Keyframe:
    """One keyframe from one generated image (see the module docstring for the steps)."""
    cfg = cfg or PerceptionConfig()
    t0 = time.perf_counter()
    name = subtask.obj
    prepare_scene(env, subtask, cfg.seed)
    _, depth_s, mask_s, intr_s, T_s = scene_view(env, name)
    h, w = obs.mask.shape
    intr_g = G.Intrinsics.generated_image_heuristic(w, h)

    src, _ = G.lift_mask(obs.depth, obs.mask, intr_g)
    if len(src) < 50:
        raise ValueError(f"{subtask.name}: the object's mask in the generated image has only {len(src)} valid pixels")
    src = G.voxel_down(src[G.remove_outliers(src)], cfg.voxel)
    tgt, _ = G.lift_mask(depth_s, mask_s, intr_s)
    tgt = G.voxel_down(G.transform(T_s, tgt), cfg.voxel)
    q_xyz = G.lift_pixels(obs.query_uv, _pixels_depth(obs.depth, obs.query_uv), intr_g)
    cand = obs.candidate_uv
    m_xyz = G.transform(T_s, G.lift_pixels(cand.reshape(-1, 2), _pixels_depth(depth_s, cand).ravel(), intr_s))
    valid = mask_s[
        np.clip(np.round(cand[..., 1]).astype(int), 0, mask_s.shape[0] - 1),
        np.clip(np.round(cand[..., 0]).astype(int), 0, mask_s.shape[1] - 1),
    ]
    pool = SemanticPool(q_xyz, m_xyz.reshape(*cand.shape[:2], 3), obs.scores, valid)
    reg = register(src, tgt, pool, cfg.registration)

    # Contacts of the subtask's end effectors, and the human's feet and heading, in the world frame.
    surface = ObjectSurface(env.model, env.data, name)
    centre = np.mean([g.pos for g in surface.geoms], axis=0)
    pose = obs.pose

    kp_cam = keypoints_in_camera(pose, obs.depth, intr_g, obs.mask)

    def world(keypoint: str) -> np.ndarray:
        return G.transform(reg.transform, kp_cam[keypoint][None])[0]

    contacts, hands, feet = [], {}, {}

    def foot_point(side: str) -> np.ndarray:  # sole centre: between heel and toe when both are known
        parts = [f"{side}_heel", f"{side}_foot_index"]
        if all(n in kp_cam for n in parts):
            return np.mean([world(n) for n in parts], axis=0)
        return world(f"{side}_ankle")

    def top1(ee: str) -> np.ndarray:
        """The geometry-unaware transfer (the paper's naive baseline): the top-1 semantic match of the pool's
        query nearest to the end effector's pixel, on the object's surface."""
        names = [ee] if ee.endswith("_hand") else [f"{ee.split('_')[0]}_{k}" for k in ("heel", "foot_index")]
        uv = np.mean([pose.point_2d(n) for n in names], axis=0)
        order = np.argsort(np.linalg.norm(obs.query_uv - uv, axis=1))
        i = next((int(i) for i in order if pool.valid[i].any()), int(order[0]))
        j = int(np.argmax(np.where(pool.valid[i], pool.scores[i], -np.inf)))  # the best-scored usable candidate
        return surface.closest(pool.match_xyz[i, j][None])[0][0]

    top1_contacts = {}
    for ee in subtask.contacts:
        point = world(ee) if ee.endswith("_hand") else foot_point(ee.split("_")[0])
        p = surface.closest(point[None])[0][0]
        if ee.endswith("_foot") and name != support_of(env, subtask):
            continue  # feet on the floor are not object contacts
        contacts.append(Contact(ee, tuple(map(float, p)), name))
        top1_contacts[ee] = [float(v) for v in top1(ee)]
        if ee.endswith("_hand"):
            hands[ee] = (p, outward_normals(surface, p[None], centre)[0])
        else:
            feet[ee] = p
    support = support_height(env, subtask)
    foot_xy = {f"{s}_foot": foot_point(s)[:2] for s in ("left", "right")}
    hip_line = world("left_hip") - world("right_hip")
    yaw = math.atan2(hip_line[1], hip_line[0]) - math.pi / 2
    trunk = sum(world(f"{s}_shoulder") - world(f"{s}_hip") for s in ("left", "right"))
    lean = math.atan2(float(trunk[:2] @ [math.cos(yaw), math.sin(yaw)]), float(trunk[2]))
    if lean > BOW_LEAN:  # a bowing human: the torso's pitch retargeted, the pelvis free to pitch with it
        level = float(retargeter.cfg.pelvis_orientation_cost)  # its roll and yaw held as before
        bow = {"torso_pitch": lean, "torso_cost": FLOOR_REACH_RETARGET.torso_cost}
        bow["pelvis_orientation_cost"] = (level, 0.0, level)
        retargeter = retargeter.with_config(dataclasses.replace(retargeter.cfg, **bow))
    targets = RetargetTargets(
        hands,
        feet,
        foot_xy,
        {"left_foot": support, "right_foot": support},
        yaw,
        retargeter.human_joint_angles(pose.points_3d()),
    )
    ik = retargeter.solve(targets)

    # Desired foot positions in the object's frame (the paper's keyframe foot cost).
    b = env.model.body(name).id
    R, p0 = env.data.xmat[b].reshape(3, 3), env.data.xpos[b]
    d = mujoco.MjData(retargeter.model)
    d.qpos[:] = ik.qpos
    mujoco.mj_kinematics(retargeter.model, d)
    feet_obj = {
        f: tuple(map(float, (d.site(s).xpos - p0) @ R))
        for f, s in zip(("left_foot", "right_foot"), c.FOOT_SITES, strict=True)
    }
    provenance = {
        "registration": {
            "method": reg.method,
            "score": reg.score,
            "overlap": reg.overlap,
            "agreeing": reg.agreeing,
            "queries": int(len(obs.query_uv)),
        },
        "object_pose": [*map(float, p0), math.atan2(R[1, 0], R[0, 0])],  # the object's body frame: x y z [m], yaw
        "semantic_top1_contacts": top1_contacts,  # end effector -> world point [m]: the naive baseline's contacts
        "retarget_errors_m": ik.errors,
        "retarget_iterations": ik.iterations,
        "wall_s": time.perf_counter() - t0,
    }
    return Keyframe(subtask.name, tuple(map(float, ik.q35)), tuple(contacts), feet_obj, provenance)


def keypoints_in_camera(
    pose: HumanPose,
    depth: np.ndarray,
    intr: G.Intrinsics,
    object_mask: np.ndarray | None = None,
    tolerance: float = 0.08,
) -> dict[str, np.ndarray]:
    """3D keypoints in the generated camera frame [m], each lifted with the depth at its pixel.

    A hidden keypoint (a hand behind the box or behind the person's own body) reads the occluder's depth. When
    the pose backend gives metric 3D keypoints, the skeleton is fitted to the lifted keypoints robustly (scale
    and translation, trimmed least squares), and keypoints that are on the object's mask (the mask holds only
    the object's visible pixels) or disagree with the fitted skeleton by more than ``tolerance`` [m] take the
    skeleton's position instead."""
    uv = pose.keypoints_2d
    d = _pixels_depth(depth, uv)
    valid = np.isfinite(d) & (d > 0)
    lifted = G.lift_pixels(uv, np.where(valid, d, 1.0), intr)
    hidden = ~valid
    if object_mask is not None:
        h, w = object_mask.shape
        inside = (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] < w) & (uv[:, 1] < h)
        rows, cols = np.clip(uv[:, 1].astype(int), 0, h - 1), np.clip(uv[:, 0].astype(int), 0, w - 1)
        hidden |= inside & object_mask[rows, cols]
    if pose.keypoints_3d is None or hidden.sum() > len(uv) - 3:
        return dict(zip(pose.names, lifted, strict=True))
    k = pose.keypoints_3d
    use = ~hidden
    for _ in range(4):  # trimmed fit of lifted ~ s k + t
        kc, lc = k[use] - k[use].mean(axis=0), lifted[use] - lifted[use].mean(axis=0)
        scale = float(np.sum(kc * lc) / max(np.sum(kc * kc), 1e-12))
        t = lifted[use].mean(axis=0) - scale * k[use].mean(axis=0)
        res = np.linalg.norm(lifted - (scale * k + t), axis=1)
        use = ~hidden & (res <= max(2.0 * np.median(res[~hidden]), 0.02))
    skeleton = scale * k + t
    replace = hidden | (res > tolerance)
    return dict(zip(pose.names, np.where(replace[:, None], skeleton, lifted), strict=True))


def support_of(env, subtask: Subtask) -> str:
    """The object the feet stand on in a subtask ("floor" unless the subtask steps on or stands on a box)."""
    stepping = [s for s in env.scenario.subtasks if "left_foot" in s.contacts]
    names = env.scenario.subtask_names
    first_step = min((names.index(s.name) for s in stepping), default=len(names))
    if names.index(subtask.name) >= first_step and isinstance(env.scenario.object(stepping[0].obj), BoxObject):
        return stepping[0].obj
    return "floor"


def support_height(env, subtask: Subtask) -> float:
    support = support_of(env, subtask)
    if support == "floor":
        return 0.0
    box = env.scenario.object(support)
    target = next((s.target for s in env.scenario.subtasks if s.obj == support and s.target is not None), None)
    return (target.pos[2] if target else box.pos[2]) + box.size[2]


def perceive(
    task: str,
    observations: dict[str, GeneratedObservation],
    cfg: PerceptionConfig | None = None,
    progress: bool = True,
) -> KeyframeSet:
    """Keyframes for every subtask with an observation (subtask name -> :class:`GeneratedObservation`)."""
    cfg = cfg or PerceptionConfig()
    from tqdm import tqdm

    env = make_scene_env(task, cfg)
    scenario = env.scenario
    unknown = sorted(set(observations) - set(scenario.subtask_names))
    if unknown:
        raise KeyError(f"no subtasks {unknown} in {scenario.name}; subtasks: {list(scenario.subtask_names)}")
    retargeter = Retargeter(cfg.retarget)
    frames = []
    todo = [s for s in scenario.subtasks if s.name in observations]
    for subtask in tqdm(todo, desc="keyframes", unit="subtask", disable=not progress):
        frames.append(perceive_subtask(env, subtask, observations[subtask.name], retargeter, cfg))
    env.close()
    return KeyframeSet(scenario.name, tuple(frames))


def load_observations(folder: str | Path, task: str) -> dict[str, GeneratedObservation]:
    """Read ``DIR/<subtask>.png`` and its sidecar files (``backends.sidecar``) for every subtask present."""
    import imageio.v3 as iio

    from locoman.perception.backends import sidecar as S
    from locoman.tasks import get_scenario

    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"image folder {str(folder)!r} does not exist")
    scenario = get_scenario(resolve_task(task))
    out = {}
    for name in scenario.subtask_names:
        img = folder / f"{name}.png"
        if not img.is_file():
            continue
        q, cand, scores = S.read_pool(folder, name)
        out[name] = GeneratedObservation(
            np.asarray(iio.imread(img))[..., :3],
            S.read_mask(folder, name),
            S.read_depth(folder, name),
            q,
            cand,
            scores,
            S.read_pose(folder, name),
        )
    if not out:
        raise FileNotFoundError(
            f"no subtask images in {folder}; expected files named {[f'{n}.png' for n in scenario.subtask_names]}"
        )
    return out
