"""The README pictures: each scene from the tracking camera and the scene camera, with the scene camera's
depth and object masks.

    python examples/render_scenes.py --out docs/images
"""

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium  # noqa: E402
import imageio.v3 as iio  # noqa: E402
import matplotlib  # noqa: E402
import numpy as np  # noqa: E402

import locoman  # noqa: E402,F401

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("--out", default="docs/images")
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

for env_id, name in (("G1BasketRetrieval-v0", "basket_retrieval"), ("G1Trolley-v0", "trolley")):
    env = gymnasium.make(env_id, width=480, height=360, render_quality="high").unwrapped
    env.reset(seed=0, options={"robot_yaw": 0.0, "randomize_poses": False})
    track = env.render_camera("track")
    rgb, depth = env.render_camera("scene", "rgbd_tuple")
    env.set_render_quality("fast")
    masks = env.segmentation("scene")
    d = np.where(depth < 20, depth, np.nan)
    dn = (d - np.nanmin(d)) / (np.nanmax(d) - np.nanmin(d))
    depth_rgb = (matplotlib.colormaps["viridis"](np.nan_to_num(dn, nan=1.0))[..., :3] * 255).astype(np.uint8)
    seg = np.zeros_like(rgb)
    palette = matplotlib.colormaps["tab10"]
    for i, mask in enumerate(m for name, m in masks.items() if name != "floor"):
        seg[mask] = (np.array(palette(i)[:3]) * 255).astype(np.uint8)
    top = np.concatenate([track, rgb], axis=1)
    bottom = np.concatenate([depth_rgb, seg], axis=1)
    iio.imwrite(out / f"{name}.png", np.concatenate([top, bottom], axis=0))
    print(f"wrote {out / f'{name}.png'}  (masks: {[k for k in masks if k != 'floor']})")
    env.close()
