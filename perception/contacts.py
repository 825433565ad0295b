"""Transfer of hand and foot contacts from a generated image to the scene (paper Sec. III-A-2, last step).

A contact keypoint (u, v) of the generated image is lifted with its depth and the generated image's
intrinsics, mapped by the registration's ``world_T_generated`` and projected onto the closest surface of the
simulated object, so that the contact does not penetrate it.
"""

from __future__ import annotations

import numpy as np

from locoman.perception import geometry as G
from locoman.perception.surfaces import ObjectSurface


def transfer_contacts(
    uv: np.ndarray,
    depth: np.ndarray,
    intrinsics: G.Intrinsics,
    world_T_generated: np.ndarray,
    surface: ObjectSurface | None = None,
) -> np.ndarray:
    """World contacts (K, 3) [m] from generated-view pixels (K, 2) with depths (K,) [m]."""
    world = G.transform(world_T_generated, G.lift_pixels(uv, depth, intrinsics))
    return surface.closest(world)[0] if surface is not None else world


def lift_scene_pixels(
    uv: np.ndarray,
    depth_image: np.ndarray,
    intrinsics: G.Intrinsics,
    world_T_camera: np.ndarray,
    surface: ObjectSurface | None = None,
) -> np.ndarray:
    """World points (K, 3) of scene-view pixels (K, 2), read from the scene depth image; optionally projected
    onto the object's surface. The geometry-unaware baseline maps contacts this way from their top-1 match."""
    h, w = depth_image.shape
    ui = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    vi = np.clip(np.round(uv[:, 1]).astype(int), 0, h - 1)
    world = G.transform(world_T_camera, G.lift_pixels(uv, depth_image[vi, ui], intrinsics))
    return surface.closest(world)[0] if surface is not None else world
