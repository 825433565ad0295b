"""Backends that run here (MediaPipe pose, SIFT matching, GrabCut) on scene renders, and clear errors for the
paper's models when their weights or extras are missing."""

from __future__ import annotations

import gymnasium
import mujoco
import numpy as np
import pytest

from locoman.perception.backends import BackendUnavailable
from locoman.perception.backends import foundation as F
from locoman.perception.geometry import Intrinsics, project


def _free_camera(lookat, distance, azimuth, elevation):
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def test_mediapipe_finds_the_g1_as_a_person():
    pytest.importorskip("mediapipe")
    from locoman.perception.backends.mediapipe_pose import MediaPipePose

    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"robot_yaw": 0.0, "randomize_poses": False})
    size = 512
    r = mujoco.Renderer(env.model, size, size)
    r.update_scene(env.data, _free_camera([0, 0, 0.65], 2.4, 180.0, -5.0))  # facing the robot
    image = r.render()
    cams = r.scene.camera
    pos = 0.5 * (np.array(cams[0].pos) + np.array(cams[1].pos))
    fwd, up = np.array(cams[0].forward), np.array(cams[0].up)
    R = np.stack([np.cross(fwd, up), -up, fwd], axis=1)  # world_R_camera (OpenCV)
    f = 0.5 * size / np.tan(np.deg2rad(env.model.vis.global_.fovy) / 2)
    intr = Intrinsics(f, f, (size - 1) / 2, (size - 1) / 2)
    pose = MediaPipePose().estimate(image)
    pairs = (
        ("left_ankle", "left_ankle_pitch_link"),
        ("right_ankle", "right_ankle_pitch_link"),
        ("left_hip", "left_hip_pitch_link"),
        ("right_hip", "right_hip_pitch_link"),
        ("left_knee", "left_knee_link"),
        ("right_knee", "right_knee_link"),
    )
    for kp, body in pairs:
        truth = project(((env.data.body(body).xpos - pos) @ R)[None], intr)[0]
        # Within 40 px on a 512 px image (the G1's joints are not where a human's are), and on the right side.
        assert np.linalg.norm(pose.point_2d(kp) - truth) < 40, kp
    assert pose.point_2d("left_hip")[0] > pose.point_2d("right_hip")[0]  # facing the camera: left on the right
    assert pose.keypoints_3d is not None and pose.keypoints_3d.shape == (len(pose.names), 3)


def test_sift_matcher_finds_correspondences_between_close_views():
    pytest.importorskip("cv2")
    from locoman.perception.backends.classical import SiftMatcher

    env = gymnasium.make("G1BasketRetrieval-v0", render_quality="high").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    size = 320
    r = mujoco.Renderer(env.model, size, size)
    images, masks = [], []
    for az in (200.0, 203.0):
        r.update_scene(env.data, _free_camera([2.4, 0.0, 0.9], 2.6, az, -15.0))
        images.append(r.render().copy())
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        masks.append(
            env.masks_from_geom_ids(np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1))["shelf"]
        )
    ys, xs = np.nonzero(masks[0])
    rng = np.random.default_rng(0)
    pick = rng.choice(len(xs), 30, replace=False)
    query = np.stack([xs[pick], ys[pick]], axis=1).astype(float)
    cand, scores = SiftMatcher().match(images[0], masks[0], images[1], masks[1], query, top_n=5)
    assert cand.shape == (30, 5, 2) and scores.shape == (30, 5)
    assert np.all(np.diff(scores, axis=1) <= 1e-12)  # best first
    # A 3 deg turn moves the shelf by a few pixels: most top-1 matches stay close to their query.
    assert np.median(np.linalg.norm(cand[:, 0] - query, axis=1)) < 25


def test_grabcut_refines_a_loose_box_to_the_object():
    pytest.importorskip("cv2")
    from locoman.perception.backends.classical import GrabCutSegmenter

    env = gymnasium.make("G1Trolley-v0", width=320, height=240, render_quality="high").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    image = env.render_camera("scene")
    truth = env.segmentation("scene")["box"]
    ys, xs = np.nonzero(truth)
    box = (xs.min() - 8, ys.min() - 8, xs.max() + 8, ys.max() + 8)
    mask = GrabCutSegmenter().segment(image, box)
    box_mask = np.zeros_like(truth)
    box_mask[box[1] : box[3], box[0] : box[2]] = True
    iou = lambda a, b: (a & b).sum() / (a | b).sum()  # noqa: E731
    assert iou(mask, truth) > 0.75 and iou(mask, truth) > iou(box_mask, truth)


@pytest.mark.parametrize(
    "factory, env_var",
    [
        (F.FluxGenerator, "LOCOMAN_FLUX_WEIGHTS"),
        (F.Florence2Detector, "LOCOMAN_FLORENCE2_WEIGHTS"),
        (F.Sam2Segmenter, "LOCOMAN_SAM2_CHECKPOINT"),
        (F.Dinov2Matcher, "LOCOMAN_DINOV2_WEIGHTS"),
        (F.WhamPose, "LOCOMAN_WHAM_ROOT"),
    ],
)
def test_paper_models_fail_early_naming_the_weights(factory, env_var, monkeypatch, tmp_path):
    monkeypatch.delenv(env_var, raising=False)
    with pytest.raises(BackendUnavailable, match=env_var):
        factory()
    monkeypatch.setenv(env_var, str(tmp_path / "nowhere"))
    with pytest.raises(BackendUnavailable, match="not found"):
        factory()


def test_metric3d_needs_its_repository(monkeypatch):
    monkeypatch.delenv("LOCOMAN_METRIC3D_REPO", raising=False)
    with pytest.raises(BackendUnavailable, match="LOCOMAN_METRIC3D_REPO"):
        F.Metric3DDepth()
