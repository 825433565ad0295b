"""Write a folder of synthetic pipeline inputs (images + sidecars) with ground truth, from the MuJoCo scenes.

For each subtask the G1 itself stands in for the depicted person: it is posed by IK doing the subtask (hands on
the object's grasp points, feet on the floor or on the box; statically balanced, standing square to the grasp and
clear of every other object, see ``_clear_stance``; a pose it cannot reach is an error, not a silent keyframe),
rendered from a "generated" viewpoint 15-45 deg
away from the scene camera with an unknown focal length and corrupted depth (``synthetic.SyntheticConfig``);
its keypoints play the human pose, a simulated semantic pool the matcher. ``truth.json`` records the contacts
and configurations used. ``locoman perceive --images DIR`` then runs the real pipeline on it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np

from locoman.envs import constants as c
from locoman.perception import geometry as G
from locoman.perception.backends.base import HumanPose
from locoman.perception.backends.sidecar import write_pose
from locoman.perception.pipeline import (
    PerceptionConfig,
    make_scene_env,
    outward_normals,
    prepare_scene,
    support_height,
    support_of,
)
from locoman.perception.retarget import FLOOR_REACH_RETARGET, HUMAN_KEYPOINTS, Retargeter, RetargetTargets
from locoman.perception.surfaces import ObjectSurface
from locoman.perception.synthetic import SyntheticConfig, make_trial

# G1 points standing in for the human keypoints: a body origin, or a body/site and an offset in its frame [m].
_G1_POINTS = {
    "nose": ("torso_link", (0.06, 0.0, 0.42)), "left_hand": ("site:left_hand", None),
    "right_hand": ("site:right_hand", None),
    **{f"{s}_{k}": (f"{s}_{b}", off) for s in ("left", "right") for k, b, off in (
        ("shoulder", "shoulder_yaw_link", None), ("elbow", "elbow_link", None), ("wrist", "wrist_roll_link", None),
        ("hip", "hip_yaw_link", None), ("knee", "knee_link", None), ("ankle", "ankle_pitch_link", None),
        ("heel", "ankle_roll_link", (-0.05, 0.0, -0.03)), ("foot_index", "ankle_roll_link", (0.12, 0.0, -0.03)))},
}  # fmt: skip


def g1_keypoints(model, qpos) -> dict[str, np.ndarray]:
    """World positions of the G1 points standing in for :data:`HUMAN_KEYPOINTS` [m]."""
    d = mujoco.MjData(model)
    d.qpos[: c.NQ_ROBOT] = qpos
    mujoco.mj_kinematics(model, d)
    out = {}
    for k, (frame, offset) in _G1_POINTS.items():
        if frame.startswith("site:"):
            pos, rot = d.site(frame[5:]).xpos, d.site(frame[5:]).xmat.reshape(3, 3)
        else:
            pos, rot = d.body(frame).xpos, d.body(frame).xmat.reshape(3, 3)
        out[k] = pos + (rot @ np.asarray(offset) if offset is not None else 0.0)
    return out


DEMONSTRATOR_TOLERANCE = 0.02  # the posed G1's palms and soles from their targets, at most [m]
STANCE_HALF_WIDTH = 0.12  # feet either side of the base [m]
STANDOFF = 0.32  # base behind the grasp points' midpoint, when the floor there is free [m]
FOOT_CLEARANCE = 0.03  # soles to any other object's footprint, at least [m]
_TOE_EXTRA = 0.03  # the foot's toe beyond the sole's contact patch (c.SOLE_PATCH_X) [m]
_KNEE_HEIGHT = 0.5  # objects reaching below this are obstacles for the feet and shins [m]
# An object resting on the floor whose top is below FLOOR_REACH_TOP [m] is picked up the way a person does it: the
# palms FLOOR_GRASP_RAISE [m] above its grasp points (near the top edges of the side faces), the torso bowed from the
# hips (retarget.FLOOR_REACH_RETARGET), the base FLOOR_STANDOFF [m] behind the grasp (the planner's floor pick-up,
# ``primitives.FLOOR_PICKUP``, grasps and stands the same).
FLOOR_REACH_TOP = 0.4
FLOOR_GRASP_RAISE = 0.09
FLOOR_STANDOFF = 0.38


def _footprints(env, exclude: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """World xy bounding rectangles (lo, hi) of the geoms of every scenario object but ``exclude`` that reach
    below :data:`_KNEE_HEIGHT` (a table's legs, the trolley's platform and wheels, a box on the floor) [m]."""
    m, d = env.model, env.data
    out = []
    for obj in env.scenario.objects:
        if obj.name == exclude:
            continue
        root = m.body(obj.name).id
        for g in np.flatnonzero(m.body_rootid[m.geom_bodyid] == root):
            centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
            corners = centre + half * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
            world = d.geom_xpos[g] + corners @ d.geom_xmat[g].reshape(3, 3).T
            if world[:, 2].min() < _KNEE_HEIGHT:
                out.append((world[:, :2].min(axis=0), world[:, :2].max(axis=0)))
    return out


def _clear_stance(
    env, name: str, reach_from: np.ndarray, facing: np.ndarray, standoff0: float = STANDOFF
) -> np.ndarray:
    """The base position ``standoff0`` behind ``reach_from`` along ``facing``, or further back, by 1 cm steps
    up to 0.3 m, until both soles (the contact patch plus the toe) are :data:`FOOT_CLEARANCE` clear of the other
    objects' footprints (a person does not stand inside a trolley); ``ValueError`` if no such stance exists."""
    boxes = _footprints(env, name)
    lateral = np.array([-facing[1], facing[0]])
    u, v = np.meshgrid(np.linspace(c.SOLE_PATCH_X[0], c.SOLE_PATCH_X[1] + _TOE_EXTRA, 9), np.linspace(-0.04, 0.04, 3))
    sole = np.outer(u.ravel(), facing) + np.outer(v.ravel(), lateral)  # sample points of one sole, base frame
    for standoff in standoff0 + 0.01 * np.arange(31):
        base = reach_from - standoff * facing
        points = np.concatenate([base + s * STANCE_HALF_WIDTH * lateral + sole for s in (1, -1)])
        if not any(
            np.any(np.all((points > lo - FOOT_CLEARANCE) & (points < hi + FOOT_CLEARANCE), axis=1)) for lo, hi in boxes
        ):
            return base
    raise ValueError(f"no stance for the person handling {name!r} clears the other objects within 0.3 m")


def on_the_floor(env, name: str) -> bool:
    """Whether object ``name`` rests on the floor with its top below :data:`FLOOR_REACH_TOP` (a floor reach)."""
    aabb = env.model.geom_aabb
    geoms = np.flatnonzero(env.model.geom_bodyid == env.model.body(name).id)
    top = max(env.data.geom_xpos[g][2] + (np.abs(env.data.geom_xmat[g].reshape(3, 3)) @ aabb[g, 3:])[2] for g in geoms)
    return bool(top < FLOOR_REACH_TOP)


def _pose_for(env, subtask, retargeter: Retargeter, floor_retargeter: Retargeter | None = None):
    """IK targets and solution for the G1 doing ``subtask`` in the current scene state; an object
    :func:`on_the_floor` is grasped :data:`FLOOR_GRASP_RAISE` higher, bowed (``floor_retargeter``)."""
    name = subtask.obj
    surface = ObjectSurface(env.model, env.data, name)
    centre = np.mean([g.pos for g in surface.geoms], axis=0)
    hands, feet = {}, {}
    floor = "left_hand" in subtask.contacts and on_the_floor(env, name)
    if floor:
        retargeter = floor_retargeter or Retargeter(FLOOR_REACH_RETARGET)
    if "left_hand" in subtask.contacts:
        palms = env.grasp_points_world(name) + [0.0, 0.0, FLOOR_GRASP_RAISE if floor else 0.0]
        pts = surface.closest(palms)[0]
        for h, p in zip(("left_hand", "right_hand"), pts, strict=True):
            hands[h] = (p, outward_normals(surface, p[None], centre)[0])
    support = support_of(env, subtask)
    support_h = support_height(env, subtask)
    if support != "floor":  # stand on the box, a little forward of its centre (towards the shelf)
        b = env.model.body(support).id
        R, p0 = env.data.xmat[b].reshape(3, 3), env.data.xpos[b]
        top = env.scenario.object(support).size[2]
        local = np.array([[0.05, 0.12, top], [0.05, -0.12, top]])
        pts = p0 + local @ R.T
        feet = {"left_foot": pts[0], "right_foot": pts[1]}
        yaw = math.atan2(R[1, 0], R[0, 0])
        base_xy = pts[:, :2].mean(axis=0)
    else:  # stand on the floor facing the object, the feet clear of every other object
        if hands:  # square to the grasp: the left palm's point on the left (facing the normal of the palms' line)
            left = palms[0, :2] - palms[1, :2]
            facing, reach_from = np.array([left[1], -left[0]]) / np.linalg.norm(left), palms.mean(axis=0)[:2]
        else:  # towards the object from the side the robot starts from
            reach_from = centre[:2]
            facing = reach_from - np.asarray(env.scenario.robot_start, float)
            facing /= np.linalg.norm(facing)
        yaw = math.atan2(facing[1], facing[0])
        base_xy = _clear_stance(env, name, reach_from, facing, FLOOR_STANDOFF if floor else STANDOFF)
    lateral = np.array([-math.sin(yaw), math.cos(yaw)])
    foot_xy = {"left_foot": base_xy + STANCE_HALF_WIDTH * lateral, "right_foot": base_xy - STANCE_HALF_WIDTH * lateral}
    targets = RetargetTargets(hands, feet, foot_xy, {"left_foot": support_h, "right_foot": support_h}, yaw, {})
    return targets, retargeter.solve(targets)


def write_synthetic_inputs(
    task: str,
    folder: str | Path,
    synth: SyntheticConfig | None = None,
    cfg: PerceptionConfig | None = None,
    seed: int = 0,
) -> dict:
    """Write ``<subtask>.png`` and its sidecars for every subtask of ``task`` into ``folder``; returns the truth
    (also written to ``truth.json``)."""
    synth, cfg = synth or SyntheticConfig(), cfg or PerceptionConfig()
    import imageio.v3 as iio

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    env = make_scene_env(task, cfg)
    retargeter = Retargeter(cfg.retarget)
    rng = np.random.default_rng(seed)
    truth = {"task": env.scenario.name, "config": synth.__dict__, "subtasks": {}}
    for subtask in env.scenario.subtasks:
        prepare_scene(env, subtask, cfg.seed)
        targets, ik = _pose_for(env, subtask, retargeter)
        missed = {k: round(100 * e, 1) for k, e in ik.errors.items() if e > DEMONSTRATOR_TOLERANCE}
        if missed:  # a demonstrator that does not reach its contacts would teach a wrong keyframe
            raise ValueError(
                f"the synthetic demonstrator of {env.scenario.name}'s {subtask.name!r} misses its targets by {missed} "
                f"cm (tolerance {100 * DEMONSTRATOR_TOLERANCE:.0f} cm): the G1 cannot take that pose standing where "
                "it is put"
            )
        trial = make_trial(env, subtask.obj, rng, synth, generated_qpos=ik.qpos)
        gen = trial.generated
        iio.imwrite(folder / f"{subtask.name}.png", gen.rgb)
        iio.imwrite(folder / f"{subtask.name}.mask.png", (gen.mask * 255).astype(np.uint8))
        np.save(folder / f"{subtask.name}.depth.npy", gen.depth.astype(np.float32))
        np.savez(
            folder / f"{subtask.name}.pool.npz",
            query_uv=trial.query_uv,
            candidate_uv=trial.candidate_uv,
            scores=trial.pool.scores,
        )
        kp = g1_keypoints(env.model, ik.qpos)
        cam = G.transform(G.invert(gen.world_T_camera), np.array([kp[k] for k in HUMAN_KEYPOINTS]))
        write_pose(
            folder,
            subtask.name,
            HumanPose(
                HUMAN_KEYPOINTS, G.project(cam, trial.true_generated_intrinsics), cam, np.ones(len(HUMAN_KEYPOINTS))
            ),
        )
        # Truth: where the posed G1's palms and soles actually are, on the object's surface.
        surface = ObjectSurface(env.model, env.data, subtask.obj)
        contacts = {h: surface.closest(kp[h][None])[0][0].tolist() for h in targets.hands}
        sole = {"left_foot": "left_foot", "right_foot": "right_foot"}
        d = mujoco.MjData(env.model)
        d.qpos[: c.NQ_ROBOT] = ik.qpos
        mujoco.mj_kinematics(env.model, d)
        contacts.update(
            {f: (d.site(sole[f]).xpos - [0, 0, c.SOLE_HEIGHT_BELOW_FOOT_SITE]).tolist() for f in targets.feet}
        )
        truth["subtasks"][subtask.name] = {
            "object": subtask.obj,
            "contacts": contacts,
            "q35": ik.q35.tolist(),
            "ik_errors_m": ik.errors,
        }
    env.close()
    (folder / "truth.json").write_text(json.dumps(truth, indent=1))
    return truth
