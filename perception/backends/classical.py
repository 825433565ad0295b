"""Backends that run anywhere: OpenCV descriptor matching and GrabCut mask refinement."""

from __future__ import annotations

import numpy as np

from locoman.perception.backends.base import require


class SiftMatcher:
    """Semantic-correspondence stand-in from SIFT descriptors (OpenCV): each query pixel of image a is
    described at ``scale`` px and compared with descriptors on a ``stride`` grid over image b's mask; the top-N
    by descriptor distance are returned with scores ``1 / (1 + distance / 100)``. Appearance-based, so it needs
    the two views to look alike; the paper uses a semantic model for generated images."""

    def __init__(self, scale: float = 12.0, stride: int = 4):
        self.cv2 = require("cv2", "perception", "the SIFT matcher")
        self.sift = self.cv2.SIFT_create()
        self.scale, self.stride = scale, stride

    def _describe(self, image, uv):
        gray = self.cv2.cvtColor(image, self.cv2.COLOR_RGB2GRAY)
        kps = [self.cv2.KeyPoint(float(u), float(v), self.scale) for u, v in uv]
        kps, desc = self.sift.compute(gray, kps)
        pts = np.array([k.pt for k in kps]) if kps else np.zeros((0, 2))
        return pts, (desc if desc is not None else np.zeros((0, 128), np.float32))

    def match(self, image_a, mask_a, image_b, mask_b, query_uv, top_n: int):
        _, da = self._describe(image_a, np.asarray(query_uv, float))
        ys, xs = np.nonzero(mask_b[:: self.stride, :: self.stride])
        grid = np.stack([xs, ys], axis=1) * self.stride
        pb, db = self._describe(image_b, grid)
        d = np.linalg.norm(da[:, None, :] - db[None], axis=-1)  # (Q, C)
        idx = np.argsort(d, axis=1)[:, :top_n]
        return pb[idx], 1.0 / (1.0 + np.take_along_axis(d, idx, axis=1) / 100.0)


class GrabCutSegmenter:
    """Box-to-mask refinement with OpenCV's GrabCut (the box is usually too loose for lifting, as the paper
    notes about detector boxes)."""

    def __init__(self, iterations: int = 5):
        self.cv2 = require("cv2", "perception", "GrabCut")
        self.iterations = iterations

    def segment(self, image: np.ndarray, box) -> np.ndarray:
        cv2 = self.cv2
        x0, y0, x1, y1 = (int(round(v)) for v in box)
        mask = np.zeros(image.shape[:2], np.uint8)
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        cv2.grabCut(
            cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
            mask,
            (x0, y0, x1 - x0, y1 - y0),
            bgd,
            fgd,
            self.iterations,
            cv2.GC_INIT_WITH_RECT,
        )
        return (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
