"""The paper's scene camera (R_s, D_s): RGB-D, intrinsics, pose and object masks, lifted to a point cloud.

python examples/scene_rgbd.py --env G1Trolley-v0 --out scene_cloud.npz
"""

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import locoman  # noqa: E402,F401
from locoman.envs.cameras import backproject  # noqa: E402

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("--env", default="G1Trolley-v0")
ap.add_argument("--out", default="scene_cloud.npz")
args = ap.parse_args()

env = gymnasium.make(args.env, render_mode="rgbd_tuple", camera="scene", width=640, height=480)
env.reset(seed=0)
rgb, depth = env.render()
cam = env.unwrapped.camera_info("scene")
masks = env.unwrapped.segmentation("scene")
points = backproject(depth, cam.intrinsics, cam.world_T_camera)  # (H, W, 3), world frame [m]
clouds = {name: points[mask] for name, mask in masks.items() if name not in ("floor", "robot")}
for name, cloud in clouds.items():
    print(f"{name:8s} {len(cloud):6d} points, centroid {cloud.mean(axis=0).round(3)} m")
np.savez_compressed(
    args.out,
    rgb=rgb,
    depth=depth,
    K=cam.intrinsics,
    world_T_camera=cam.world_T_camera,
    **{f"cloud_{k}": v for k, v in clouds.items()},
)
print(f"wrote {args.out}")
