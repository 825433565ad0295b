"""Small interfaces for the perception models, and the results they return.

Every backend is a class with one inference method; images are RGB uint8 arrays (H, W, 3), pixels are (u, v) =
(column, row), masks are bool (H, W), depth is metric z-depth [m] (H, W).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np


class BackendUnavailable(RuntimeError):
    """A backend cannot run here: its optional extra is not installed or its weights are missing. The message
    names the extra to install and the environment variable / argument that locates the weights."""


class Detection(NamedTuple):
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 [px]
    score: float
    label: str


class HumanPose(NamedTuple):
    """names: keypoint names (``retarget.HUMAN_KEYPOINTS`` subset); keypoints_2d: (J, 2) [px];
    keypoints_3d: (J, 3) metric, in a frame aligned with the camera (x right, y down, z forward) up to a
    translation, or None; visibility: (J,) in [0, 1]."""

    names: tuple[str, ...]
    keypoints_2d: np.ndarray
    keypoints_3d: np.ndarray | None
    visibility: np.ndarray

    def point_2d(self, name: str) -> np.ndarray:
        return self.keypoints_2d[self._index(name)]

    def points_3d(self) -> dict[str, np.ndarray]:
        if self.keypoints_3d is None:
            return {}
        return dict(zip(self.names, self.keypoints_3d, strict=True))

    def _index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"pose has no keypoint {name!r}; it has {list(self.names)}") from None


@runtime_checkable
class ImageGenerator(Protocol):
    def generate(self, prompt: str, seed: int = 0) -> np.ndarray: ...


@runtime_checkable
class Detector(Protocol):
    def detect(self, image: np.ndarray, text: str) -> list[Detection]: ...


@runtime_checkable
class Segmenter(Protocol):
    def segment(self, image: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray: ...


@runtime_checkable
class DepthEstimator(Protocol):
    def estimate(self, image: np.ndarray, fx: float) -> np.ndarray: ...


@runtime_checkable
class CorrespondenceMatcher(Protocol):
    def match(
        self,
        image_a: np.ndarray,
        mask_a: np.ndarray,
        image_b: np.ndarray,
        mask_b: np.ndarray,
        query_uv: np.ndarray,
        top_n: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Candidates (Q, N, 2) [px] in image b for query pixels (Q, 2) of image a, and scores (Q, N), best
        first."""
        ...


@runtime_checkable
class PoseEstimator(Protocol):
    def estimate(self, image: np.ndarray) -> HumanPose: ...


def weights_path(env_var: str, given: str | os.PathLike | None, what: str, extra: str) -> Path:
    """The local weights folder/file of a model: the argument, else ``$env_var``; a clear error otherwise."""
    path = given or os.environ.get(env_var)
    if not path:
        raise BackendUnavailable(
            f"{what} needs local weights (this machine cannot download them): pass weights=... or set ${env_var} "
            f"to the downloaded folder; install the code with pip install 'locoman[{extra}]'"
        )
    p = Path(path).expanduser()
    if not p.exists():
        raise BackendUnavailable(f"{what} weights not found at {str(p)!r} (from the argument or ${env_var})")
    return p


def require(module: str, extra: str, what: str):
    """Import ``module`` for backend ``what`` or raise :class:`BackendUnavailable` naming the extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise BackendUnavailable(
            f"{what} needs the Python package {module!r} ({e}); pip install 'locoman[{extra}]'"
        ) from e
