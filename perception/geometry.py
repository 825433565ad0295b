"""2D-to-3D lifting, point-cloud cleaning, rigid transforms and ICP (paper Sec. III-A-2, steps 2-3).

Camera convention (OpenCV): x right, y down, z forward; pixel (u, v) = (column, row) with centres at integer
coordinates. Depth images are metric z-depth [m]. Transforms are 4x4 homogeneous matrices ``a_T_b`` mapping
points in frame b to frame a.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Intrinsics(NamedTuple):
    """Pinhole intrinsics [px]."""

    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray) -> Intrinsics:
        K = np.asarray(K, float)
        if K.shape != (3, 3):
            raise ValueError(f"K must be 3x3, got shape {K.shape}")
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))

    @classmethod
    def generated_image_heuristic(cls, width: int, height: int) -> Intrinsics:
        """The paper's intrinsics for LDM images: focal lengths = the image resolution (fx = width, fy =
        height) and principal point = half the focal lengths (a ~53 deg field of view)."""
        return cls(float(width), float(height), width / 2.0, height / 2.0)


def lift_pixels(uv: np.ndarray, depth: np.ndarray | float, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points (N, 3) [m] of pixels ``uv`` (N, 2) at z-depths ``depth`` (N,) [m]."""
    uv = np.atleast_2d(np.asarray(uv, float))
    z = np.broadcast_to(np.asarray(depth, float), (len(uv),))
    x = (uv[:, 0] - intr.cx) / intr.fx * z
    y = (uv[:, 1] - intr.cy) / intr.fy * z
    return np.stack([x, y, z], axis=1)


def lift_mask(depth: np.ndarray, mask: np.ndarray, intr: Intrinsics, max_depth: float = 20.0):
    """Camera-frame points (N, 3) [m] and their pixels (N, 2) for the valid depths inside ``mask`` (H, W)."""
    if depth.shape != mask.shape:
        raise ValueError(f"depth {depth.shape} and mask {mask.shape} must have the same shape")
    valid = mask & np.isfinite(depth) & (depth > 0) & (depth < max_depth)
    v, u = np.nonzero(valid)
    uv = np.stack([u, v], axis=1).astype(float)
    return lift_pixels(uv, depth[v, u], intr), uv


def project(points_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels (N, 2) of camera-frame points (N, 3)."""
    p = np.atleast_2d(points_cam)
    return np.stack([intr.fx * p[:, 0] / p[:, 2] + intr.cx, intr.fy * p[:, 1] / p[:, 2] + intr.cy], axis=1)


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``T`` (4, 4) applied to points (N, 3)."""
    return np.asarray(points) @ T[:3, :3].T + T[:3, 3]


def invert(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def rigid_transform_svd(src: np.ndarray, dst: np.ndarray, with_scale: bool = False) -> np.ndarray:
    """Least-squares ``dst_T_src`` from corresponding points (N, 3), N >= 3 (Kabsch / Umeyama via SVD).

    With ``with_scale`` the upper 3x3 block is ``s R`` (a similarity; Umeyama 1991), which absorbs a global
    depth-scale error of a monocular depth estimate."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"need matching (N >= 3, 3) point arrays, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(b.T @ a / len(src))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / np.mean(np.sum(a * a, axis=1))) if with_scale else 1.0
    T = np.eye(4)
    T[:3, :3] = s * R
    T[:3, 3] = mu_d - s * R @ mu_s
    return T


def _o3d():
    try:
        import open3d as o3d
    except OSError as e:  # pragma: no cover - depends on the machine
        raise ImportError(
            f"open3d failed to load ({e}); on Debian/Ubuntu install its system library: apt-get install libusb-1.0-0"
        ) from e
    return o3d


def to_o3d(points: np.ndarray):
    o3d = _o3d()
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.asarray(points, float))
    return pc


def remove_outliers(points: np.ndarray, nb_neighbors: int = 20, std_ratio: float = 2.0) -> np.ndarray:
    """Indices of the points kept by open3d's statistical outlier removal (mean neighbour distance within
    ``std_ratio`` standard deviations)."""
    if len(points) <= nb_neighbors:
        return np.arange(len(points))
    _, kept = to_o3d(points).remove_statistical_outlier(nb_neighbors=nb_neighbors, std_ratio=std_ratio)
    return np.asarray(kept, dtype=np.int64)


def voxel_down(points: np.ndarray, voxel: float) -> np.ndarray:
    """Voxel-grid subsampling (open3d) [m]."""
    return np.asarray(to_o3d(points).voxel_down_sample(voxel).points)


class IcpResult(NamedTuple):
    transform: np.ndarray  # (4, 4) refined dst_T_src
    fitness: float  # fraction of source points with a target point within max_distance
    inlier_rmse: float  # [m]


def icp(
    src: np.ndarray, dst: np.ndarray, init: np.ndarray, max_distance: float = 0.03, iterations: int = 30
) -> IcpResult:
    """Point-to-point ICP (open3d) refining ``init`` (dst_T_src, rigid)."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    res = reg.registration_icp(
        to_o3d(src),
        to_o3d(dst),
        max_distance,
        np.asarray(init, float),
        reg.TransformationEstimationPointToPoint(),
        reg.ICPConvergenceCriteria(max_iteration=iterations),
    )
    return IcpResult(np.asarray(res.transformation), float(res.fitness), float(res.inlier_rmse))


def overlap(src: np.ndarray, dst_tree, T: np.ndarray, radius: float) -> float:
    """Fraction of ``T``-transformed source points with a destination point within ``radius`` [m]
    (``dst_tree``: a ``scipy.spatial.cKDTree`` of the destination cloud)."""
    d, _ = dst_tree.query(transform(T, src), distance_upper_bound=radius)
    return float(np.mean(np.isfinite(d)))
