"""Geometry-refined semantic correspondences: the sampling-based registration of paper Sec. III-A-2.

Inputs are two object point clouds, the *source* from the generated image R_g (lifted in its own camera
frame with estimated depth and the heuristic intrinsics) and the *target* from the scene camera (world frame),
plus a **semantic pool**: for each of Q query pixels sampled on the source mask, the top-N candidate matches
on the target mask with their scores (from a semantic-correspondence backend), lifted to 3D.

Methods (``RegistrationConfig.method``):

* ``"paper"`` (paper-faithful): 10 iterations; each draws one candidate per query from the pool (from a
  softmax of the scores), solves the rigid transform by SVD, refines it with ICP and keeps the
  transform with the highest geometric overlap between the clouds.
* ``"consensus"`` (improved): RANSAC over minimal 3-query samples drawn from the pool; each hypothesis is
  scored by how many queries have *some* pool candidate within ``consensus_radius`` after the transform
  (semantic agreement), plus the geometric overlap. A left/right-flipped or symmetric pose overlaps the clouds
  as well as the true one, but only the flipped minority of matches agrees with it, so it is rejected. The best
  hypotheses are refit on their agreeing matches and refined with ICP; optionally a similarity (scale) fit
  absorbs the global scale error of monocular depth, and a search over focal-length corrections absorbs the
  error of the heuristic intrinsics of generated images.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from locoman.perception import geometry as G


class SemanticPool(NamedTuple):
    """Query points and their top-N candidate matches, in 3D.

    query_xyz: (Q, 3) source (generated-view camera frame) [m];
    match_xyz: (Q, N, 3) target (world frame) [m], candidates sorted by decreasing score;
    scores: (Q, N) semantic scores (higher is better); valid: (Q, N) bool, False for unusable candidates.
    """

    query_xyz: np.ndarray
    match_xyz: np.ndarray
    scores: np.ndarray
    valid: np.ndarray

    def check(self) -> None:
        q, n = self.scores.shape
        if self.query_xyz.shape != (q, 3) or self.match_xyz.shape != (q, n, 3) or self.valid.shape != (q, n):
            raise ValueError(
                f"inconsistent semantic pool: query_xyz {self.query_xyz.shape}, match_xyz {self.match_xyz.shape}, "
                f"scores {self.scores.shape}, valid {self.valid.shape}; expected (Q, 3), (Q, N, 3), (Q, N), (Q, N)"
            )
        if q < 3:
            raise ValueError(f"the semantic pool needs at least 3 query points, got {q}")

    def top1(self) -> tuple[np.ndarray, np.ndarray]:
        """(query_xyz, best valid candidate) for queries with a valid candidate."""
        idx = np.argmax(np.where(self.valid, self.scores, -np.inf), axis=1)
        keep = self.valid.any(axis=1)
        return self.query_xyz[keep], self.match_xyz[np.arange(len(idx)), idx][keep]


@dataclass(frozen=True)
class RegistrationConfig:
    """Parameters of :func:`register` (lengths in metres).

    iterations: paper method's sampling iterations (the paper uses 10);
    hypotheses: consensus method's minimal-sample hypotheses; refine_top: how many of the best are refined;
    icp_distance: ICP correspondence distance; overlap_radius: a source point overlaps if a target point lies
    within it; consensus_radius: a query agrees if a candidate lies within it; with_scale: similarity instead
    of rigid fit in the consensus method; overlap_weight: weight of the overlap in the consensus score;
    temperature: candidates are drawn from the pool with probabilities softmax(score / temperature);
    focal_corrections: consensus method: candidate ratios k = true focal / lifting focal; each k un-stretches
    the generated cloud by 1/k in x and y (its camera frame) and the best-scoring k is kept, so the returned
    transform is affine (rotation, scale and this stretch); ``(1.0,)`` disables the search.
    """

    method: Literal["paper", "consensus"] = "consensus"
    iterations: int = 10
    hypotheses: int = 150
    refine_top: int = 3
    icp_distance: float = 0.03
    overlap_radius: float = 0.015
    consensus_radius: float = 0.05
    with_scale: bool = True
    overlap_weight: float = 0.5
    focal_corrections: tuple[float, ...] = (0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15)
    temperature: float = 0.1
    seed: int = 0


class RegistrationResult(NamedTuple):
    """target_T_source (4, 4); score of the chosen hypothesis; its overlap (fitness) and agreeing queries."""

    transform: np.ndarray
    score: float
    overlap: float
    agreeing: int
    method: str


METHODS = ("paper", "consensus")


def _agreement(pool: SemanticPool, T: np.ndarray, radius: float) -> np.ndarray:
    """Per query: distance from the transformed query to its nearest valid candidate [m], shape (Q,)."""
    moved = G.transform(T, pool.query_xyz)  # (Q, 3)
    d = np.linalg.norm(pool.match_xyz - moved[:, None, :], axis=-1)
    return np.where(pool.valid, d, np.inf).min(axis=1)


def _draw_candidates(rng, pool: SemanticPool, queries: np.ndarray, temperature: float) -> np.ndarray:
    """One candidate index per query, drawn from a softmax of the (valid) scores at ``temperature``."""
    sc = pool.scores[queries]
    w = np.where(pool.valid[queries], np.exp((sc - sc.max(axis=1, keepdims=True)) / temperature), 0.0)
    w /= w.sum(axis=1, keepdims=True)
    u = rng.random(len(queries))[:, None]
    return np.minimum((np.cumsum(w, axis=1) < u).sum(axis=1), w.shape[1] - 1)


def register(source: np.ndarray, target: np.ndarray, pool: SemanticPool, config: RegistrationConfig | None = None):
    """Estimate ``target_T_source`` aligning the source cloud (N, 3) to the target cloud (M, 3)."""
    cfg = config or RegistrationConfig()
    if cfg.method not in METHODS:
        raise ValueError(f"unknown registration method {cfg.method!r}; valid: {list(METHODS)}")
    pool.check()
    usable = pool.valid.any(axis=1)
    if usable.sum() < 3:
        raise ValueError(f"only {int(usable.sum())} query points have a valid match; registration needs 3")
    pool = SemanticPool(*(a[usable] for a in pool))
    tree = cKDTree(target)
    rng = np.random.default_rng(cfg.seed)
    if cfg.method == "paper":
        return _register_paper(source, target, tree, pool, cfg, rng)
    return _register_consensus(source, target, tree, pool, cfg, rng)


def _register_paper(source, target, tree, pool, cfg, rng) -> RegistrationResult:
    best = None
    queries = np.arange(len(pool.scores))
    for _ in range(cfg.iterations):
        j = _draw_candidates(rng, pool, queries, cfg.temperature)
        T0 = G.rigid_transform_svd(pool.query_xyz, pool.match_xyz[queries, j])
        res = G.icp(source, target, T0, cfg.icp_distance)
        score = G.overlap(source, tree, res.transform, cfg.overlap_radius)
        if best is None or score > best.score:
            agree = int((_agreement(pool, res.transform, cfg.consensus_radius) < cfg.consensus_radius).sum())
            best = RegistrationResult(res.transform, score, score, agree, "paper")
    return best


def _register_consensus(source, target, tree, pool, cfg, rng) -> RegistrationResult:
    best = None
    for k in cfg.focal_corrections:
        # Undo a focal-length error of the lifting intrinsics: the generated cloud is stretched by k in x, y.
        K = np.diag([1.0 / k, 1.0 / k, 1.0, 1.0])
        pool_k = SemanticPool(G.transform(K, pool.query_xyz), pool.match_xyz, pool.scores, pool.valid)
        res = _consensus_fixed_intrinsics(G.transform(K, source), target, tree, pool_k, cfg, rng)
        if best is None or res.score > best.score:
            best = res._replace(transform=res.transform @ K)
    return best


def _consensus_fixed_intrinsics(source, target, tree, pool, cfg, rng) -> RegistrationResult:
    q = len(pool.scores)
    hyps = []
    for _ in range(cfg.hypotheses):
        queries = rng.choice(q, size=3, replace=False)
        j = _draw_candidates(rng, pool, queries, cfg.temperature)
        src, dst = pool.query_xyz[queries], pool.match_xyz[queries, j]
        # A rigid (or mildly scaled) map preserves the triangle's side lengths: reject inconsistent samples early.
        ds = np.linalg.norm(src[[0, 1, 2]] - src[[1, 2, 0]], axis=1)
        dd = np.linalg.norm(dst[[0, 1, 2]] - dst[[1, 2, 0]], axis=1)
        if ds.min() < 0.03 or np.any(np.abs(dd / np.maximum(ds, 1e-9) - 1.0) > 0.25):
            continue
        T = G.rigid_transform_svd(src, dst, with_scale=cfg.with_scale)
        agree = int((_agreement(pool, T, cfg.consensus_radius) < cfg.consensus_radius).sum())
        hyps.append((agree, T))
    if not hyps:  # every sample was degenerate: fall back to all top-1 matches
        src, dst = pool.top1()
        hyps = [(0, G.rigid_transform_svd(src, dst, with_scale=cfg.with_scale))]
    hyps.sort(key=lambda h: -h[0])
    best = None
    for _, T in hyps[: cfg.refine_top]:
        # Refit on the agreeing queries, each with its nearest candidate, then refine with ICP.
        d = _agreement(pool, T, cfg.consensus_radius)
        inl = np.flatnonzero(d < cfg.consensus_radius)
        if len(inl) >= 3:
            moved = G.transform(T, pool.query_xyz[inl])
            dist = np.where(pool.valid[inl], np.linalg.norm(pool.match_xyz[inl] - moved[:, None], axis=-1), np.inf)
            T = G.rigid_transform_svd(pool.query_xyz[inl], pool.match_xyz[inl, dist.argmin(axis=1)], cfg.with_scale)
        T = _icp_keep_scale(source, target, T, cfg)
        agree = int((_agreement(pool, T, cfg.consensus_radius) < cfg.consensus_radius).sum())
        ov = G.overlap(source, tree, T, cfg.overlap_radius)
        score = agree / q + cfg.overlap_weight * ov
        if best is None or score > best.score:
            best = RegistrationResult(T, score, ov, agree, "consensus")
    return best


def _icp_keep_scale(source, target, T, cfg) -> np.ndarray:
    """ICP on the scale-corrected source (the scale from the similarity fit is kept, ICP refines R, t)."""
    s = float(np.cbrt(np.linalg.det(T[:3, :3])))
    S = np.diag([s, s, s, 1.0])
    rigid = T @ np.diag([1 / s, 1 / s, 1 / s, 1.0])
    res = G.icp(G.transform(S, source), target, rigid, cfg.icp_distance)
    return res.transform @ S
