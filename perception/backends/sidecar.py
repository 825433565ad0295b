"""Backends that read results saved next to each image (``DIR/<subtask>.<kind>``), so that models run elsewhere
(a GPU machine, another tool) or ground truth rendered from the MuJoCo scenes (``perception.synthetic``) feed the
pipeline. Files for subtask ``s``:

* ``s.png``: the generated image R_g;
* ``s.mask.png``: the object's mask (non-zero = object);
* ``s.depth.npy``: metric depth (H, W) float [m];
* ``s.pool.npz``: ``query_uv`` (Q, 2), ``candidate_uv`` (Q, N, 2) in the scene image, ``scores`` (Q, N);
* ``s.pose.json``: ``names``, ``keypoints_2d`` (J, 2) [px], ``keypoints_3d`` (J, 3) [m] or null, ``visibility``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from locoman.perception.backends.base import HumanPose


class SidecarError(FileNotFoundError):
    """A sidecar file is missing or malformed; the message names the file and its expected content."""


def _need(path: Path, what: str) -> Path:
    if not path.is_file():
        raise SidecarError(f"missing {path} ({what}); see locoman.perception.backends.sidecar for the layout")
    return path


def read_mask(folder: Path, subtask: str) -> np.ndarray:
    import imageio.v3 as iio

    m = iio.imread(_need(folder / f"{subtask}.mask.png", "object mask"))
    return (m[..., 0] if m.ndim == 3 else m) > 0


def read_depth(folder: Path, subtask: str) -> np.ndarray:
    d = np.load(_need(folder / f"{subtask}.depth.npy", "metric depth [m]"))
    if d.ndim != 2:
        raise SidecarError(f"{folder / f'{subtask}.depth.npy'} must hold an (H, W) array, got {d.shape}")
    return d.astype(np.float64)


def read_pool(folder: Path, subtask: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    z = np.load(_need(folder / f"{subtask}.pool.npz", "semantic pool: query_uv, candidate_uv, scores"))
    try:
        q, c, s = z["query_uv"], z["candidate_uv"], z["scores"]
    except KeyError as e:
        raise SidecarError(f"{folder / f'{subtask}.pool.npz'} lacks {e}; needs query_uv, candidate_uv, scores") from e
    if c.shape[:1] != q.shape[:1] or c.shape[:2] != s.shape or q.shape[1:] != (2,):
        raise SidecarError(f"inconsistent pool shapes {q.shape}, {c.shape}, {s.shape}: need (Q,2), (Q,N,2), (Q,N)")
    return q, c, s


def read_pose(folder: Path, subtask: str) -> HumanPose:
    path = _need(folder / f"{subtask}.pose.json", "human pose keypoints")
    data = json.loads(path.read_text())
    try:
        kp3 = data.get("keypoints_3d")
        return HumanPose(
            tuple(data["names"]),
            np.asarray(data["keypoints_2d"], float),
            None if kp3 is None else np.asarray(kp3, float),
            np.asarray(data.get("visibility", [1.0] * len(data["names"])), float),
        )
    except KeyError as e:
        raise SidecarError(f"{path} lacks {e}; needs names and keypoints_2d") from e


def write_pose(folder: Path, subtask: str, pose: HumanPose) -> None:
    data = {
        "names": list(pose.names),
        "keypoints_2d": pose.keypoints_2d.tolist(),
        "keypoints_3d": None if pose.keypoints_3d is None else pose.keypoints_3d.tolist(),
        "visibility": pose.visibility.tolist(),
    }
    (folder / f"{subtask}.pose.json").write_text(json.dumps(data, indent=1))
