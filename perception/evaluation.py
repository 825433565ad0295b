"""Scoring contact transfer on synthetic trials (used by ``benchmarks/contact_transfer.py`` and the tests)."""

from __future__ import annotations

import numpy as np

from locoman.perception import geometry as G
from locoman.perception.contacts import lift_scene_pixels, transfer_contacts
from locoman.perception.registration import RegistrationConfig, register
from locoman.perception.synthetic import SyntheticConfig, Trial, semantic_top1

METHODS = ("semantic_top1", "paper", "consensus")
MODES = ("registration", "end_to_end")


def clouds(trial: Trial, voxel: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Source (generated view, its camera frame) and target (scene view, world) object clouds: lifted,
    cleaned with statistical outlier removal, voxel-downsampled [m]."""
    src, _ = G.lift_mask(trial.generated.depth, trial.generated.mask, trial.generated.intrinsics)
    src = G.voxel_down(src[G.remove_outliers(src)], voxel)
    tgt, _ = G.lift_mask(trial.scene.depth, trial.scene.mask, trial.scene.intrinsics)
    tgt = G.voxel_down(G.transform(trial.scene.world_T_camera, tgt), voxel)
    return src, tgt


def contact_errors(
    trial: Trial, method: str, rng: np.random.Generator, cfg: SyntheticConfig, seed: int = 0
) -> dict[str, np.ndarray]:
    """Per-contact transfer errors [m] of ``method`` for each mode (registration-only: exact keypoints;
    end-to-end: keypoints with ``cfg.keypoint_noise`` px of noise)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid: {list(METHODS)}")
    noisy_uv = trial.contact_uv + rng.normal(0.0, cfg.keypoint_noise, trial.contact_uv.shape)
    uvs = {"registration": trial.contact_uv, "end_to_end": noisy_uv}
    out = {}
    if method == "semantic_top1":
        for mode, uv in uvs.items():
            match = semantic_top1(trial, uv, rng, cfg)
            s = trial.scene
            got = lift_scene_pixels(match, s.depth, s.intrinsics, s.world_T_camera, trial.surface)
            out[mode] = np.linalg.norm(got - trial.contacts_world, axis=1)
        return out
    src, tgt = clouds(trial)
    T = register(src, tgt, trial.pool, RegistrationConfig(method=method, seed=seed)).transform
    for mode, uv in uvs.items():
        got = transfer_contacts(uv, trial.contact_depth, trial.generated.intrinsics, T, trial.surface)
        out[mode] = np.linalg.norm(got - trial.contacts_world, axis=1)
    return out


def summarize(errors: np.ndarray) -> dict[str, float]:
    """median and p90 [m], and the share within 10 cm [%] of a set of errors."""
    e = np.asarray(errors, float)
    return {
        "median_cm": 100 * float(np.median(e)),
        "p90_cm": 100 * float(np.percentile(e, 90)),
        "within_10cm_pct": 100 * float(np.mean(e < 0.10)),
        "n": int(len(e)),
    }
