"""Contact constraints shared by the TO problems: the patch wrench cone of eq. (3)."""

from __future__ import annotations

import casadi as cs

from locoman.planner_agent.model import SOLE_HALF_SIZE


def patch_cone(R, force, moment, mu: float, half_size=SOLE_HALF_SIZE) -> cs.SX:
    """Eq. (3) for a square patch with orientation ``R`` (world), world ``force`` [N] and ``moment`` [N m] at its
    centre: the 11 rows (all >= 0) f_z, linearized friction pyramid, CoP inside the patch (half sizes ``X``,
    ``Y`` [m]) and torsional friction, in the patch frame."""
    X, Y = half_size
    fl, tl = R.T @ force, R.T @ moment
    return cs.vertcat(
        fl[2],
        mu * fl[2] - fl[0],
        mu * fl[2] + fl[0],
        mu * fl[2] - fl[1],
        mu * fl[2] + fl[1],
        X * fl[2] - tl[1],
        X * fl[2] + tl[1],
        Y * fl[2] - tl[0],
        Y * fl[2] + tl[0],
        mu * cs.fmax(X, Y) * fl[2] - tl[2],
        mu * cs.fmax(X, Y) * fl[2] + tl[2],
    )
