"""Keyframe guidance of the trajectory optimization (paper Sec. IV-C): what a keyframe asks of a schedule.

A :class:`KeyframeTarget` pins one keyframe to a phase of a :class:`phases.Schedule`:

* eq. (9), the base cost at the keyframe's node (the phase's first or last node):
  ``L_kf^b = W_b [(r_base,z - r^kf_base,z)^2, ||Theta - Theta^kf||^2]``, ``W_b = [100, 10]`` (the paper's,
  :class:`problem.WholeBodyWeights` ``keyframe_base_height`` / ``keyframe_base_orientation``); ``Theta`` is the
  base roll, pitch, yaw of the 35-D configuration [rad];
* eq. (10), the foot cost on every node of that phase, which must be a double support:
  ``L_kf^f = W_f ||(r_lf,xy + r_rf,xy) / 2 - r_f^des||^2``, ``W_f = 5e2`` (``keyframe_foot``). It needs the
  footsteps as decision variables (``WholeBodyProblem.free_footsteps``); the footstep plan is their initial guess.

The subtask-like warm start (Sec. IV-C-2) is the problem's ``q_guess``, which the primitives build from keyframes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KEYFRAME_NODES = ("first", "last")


@dataclass(frozen=True)
class KeyframeTarget:
    """One keyframe on phase ``phase``: at its ``at`` node (:data:`KEYFRAME_NODES`) the base height ``base_z`` [m]
    and orientation ``base_rpy`` (roll, pitch, yaw) [rad] (eq. 9; None: no base term); over the whole phase the
    soles' midpoint at ``feet_xy`` (world) [m] (eq. 10; None: no foot term)."""

    phase: str
    base_z: float | None = None
    base_rpy: tuple[float, float, float] | None = None
    feet_xy: tuple[float, float] | None = None
    at: str = "last"

    def __post_init__(self):
        if self.at not in KEYFRAME_NODES:
            raise ValueError(f"keyframe on {self.phase!r}: at must be one of {list(KEYFRAME_NODES)}, got {self.at!r}")
        if (self.base_z is None) != (self.base_rpy is None):
            raise ValueError(f"keyframe on {self.phase!r}: eq. (9) needs both base_z and base_rpy, or neither")
        if self.base_rpy is not None and len(self.base_rpy) != 3:
            raise ValueError(f"keyframe on {self.phase!r}: base_rpy is (roll, pitch, yaw), got {self.base_rpy}")
        if self.feet_xy is not None and len(self.feet_xy) != 2:
            raise ValueError(f"keyframe on {self.phase!r}: feet_xy is (x, y), got {self.feet_xy}")
        values = [*(self.base_rpy or ()), *(self.feet_xy or ()), *(() if self.base_z is None else (self.base_z,))]
        if not np.all(np.isfinite(values)):
            raise ValueError(f"keyframe on {self.phase!r}: non-finite values {values}")

    @classmethod
    def from_configuration(cls, phase: str, q, feet_xy=None, at: str = "last") -> KeyframeTarget:
        """The keyframe of a 35-D configuration ``q`` (base xyz, roll pitch yaw, joints), as eq. (9) reads it."""
        q = np.asarray(q, float)
        return cls(phase, float(q[2]), tuple(float(v) for v in q[3:6]), None if feet_xy is None else tuple(feet_xy), at)
