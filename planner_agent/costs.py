"""Table I of the paper: the stagewise cost weights, with the paper's values as defaults.

Each TO problem extends :class:`TableIWeights` with its own (documented) terms; all are frozen dataclasses, so
``dataclasses.replace(weights, slack=1e4)`` makes a variant and a weights object can key a solver cache.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TableIWeights:
    """Stance phase (``L_st``), walking phase (``L_wk``), common regularization (``L_reg``) and slack penalty."""

    # L_st
    com_over_feet: float = 5e2  # c_all - (r_lf,xy + r_rf,xy) / 2
    leg_symmetry: float = 3e2  # [q_p^l - q_p^r; q_r^l; q_r^r; q_y^l + q_y^r; q_k^l - q_k^r]
    foot_yaw_symmetry: float = 1e2  # R_lf,x - R_rf,x
    stance_base_pose: float = 1e1  # [pitch, yaw - yaw_ref]
    # L_wk
    foot_clearance: float = 2e3  # r_sw,z - z_ref
    leg_roll: float = 1e1  # [q_r^l, q_r^r]
    walk_base_pose: float = 1e2  # [pitch, yaw - yaw_ref]
    # L_reg
    force: float = 1e-6  # [f_i; tau_i] for all contacts
    base_lin_vel: float = 1e-1
    base_ang_vel: float = 1.0
    leg_vel: float = 5e-1
    arm_vel: float = 1.0
    arm_posture: float = 1.0
    base_height: float = 1e2  # r_base,z - z_ref
    timestep: float = 1e2  # dt - dt_nominal
    # L_slack
    slack: float = 1e5  # slacks of eqs. (2a) and (4)
