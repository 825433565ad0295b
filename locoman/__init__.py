"""locoman: long-horizon humanoid loco-manipulation for the Unitree G1.

Importing the package registers the Gymnasium environments ``G1BasketRetrieval-v0`` and ``G1Trolley-v0``
(``gymnasium.make("locoman:G1Trolley-v0")`` imports it for you).

Sub-packages (one per concern, data flows one way): ``locoman.tasks`` (scenario specifications),
``locoman.envs`` (MuJoCo scenes and Gymnasium envs), ``locoman.planner_agent`` (trajectory optimization),
``locoman.perception`` (keyframes from images).
"""

import os

# Headless rendering by default (EGL works on CPU-only machines with Mesa); set MUJOCO_GL yourself to override.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

from locoman.envs.registration import register_envs  # noqa: E402

register_envs()

__all__ = ["__version__", "register_envs"]
