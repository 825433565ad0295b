"""Plans to actions: resample a plan at the env's control rate into PD + feed-forward actions and run them open
loop in the physics env (``control_mode="pd_ff"``).

Per control step: ``q_des`` and ``qd_des`` are the plan's joint positions and rates, linearly interpolated;
``tau_ff`` the joint torques of ``consistency.inverse_dynamics`` at the plan's nodes (zero-order hold), i.e.
the torques that realize the planned motion with the planned contact wrenches. The rollout reports the base
(pelvis) position error against the plan over time, whether and when the robot fell, and the objects' final
positions.

Measured (``benchmarks/to_primitives.py``): open loop nothing corrects the floating base, and the G1 falls
1.5-2.3 s into the walk and the step-up (the pick-up, in double support, stays up); ``tracking`` closes the loop
with a whole-body QP.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from locoman.envs import constants as c
from locoman.envs.rotations import rpy_to_quat
from locoman.planner_agent.consistency import inverse_dynamics
from locoman.planner_agent.model import G1Symbolic
from locoman.planner_agent.plan import Plan


class Rollout(NamedTuple):
    t: np.ndarray  # (T,) [s]
    base_error: np.ndarray  # (T,) pelvis position error against the plan [m]
    fell: bool
    fall_time: float | None  # [s]
    object_positions: dict[str, np.ndarray]  # name -> (T, 3) body-frame origins [m]


def plan_to_actions(plan: Plan, ctrl_dt: float, feedforward: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(times (T,), pd_ff actions (T, 87)) sampled every ``ctrl_dt`` [s] over the plan; without
    ``feedforward`` the torque part is zero (pure PD tracking)."""
    times = np.arange(0.0, plan.t[-1] + 1e-9, ctrl_dt)
    tau = inverse_dynamics(plan).joint_torques if feedforward else np.zeros((plan.n_nodes, c.NUM_JOINTS))
    tau[0] = tau[1] if plan.n_nodes > 1 else 0.0  # node 0 has no dynamics step; hold the first torques
    actions = np.zeros((len(times), 3 * c.NUM_JOINTS))
    for k, t in enumerate(times):
        actions[k, : c.NUM_JOINTS] = [np.interp(t, plan.t, plan.q[:, 6 + j]) for j in range(c.NUM_JOINTS)]
        actions[k, c.NUM_JOINTS : 2 * c.NUM_JOINTS] = [
            np.interp(t, plan.t, plan.v[:, 6 + j]) for j in range(c.NUM_JOINTS)
        ]
        node = min(int(np.searchsorted(plan.t, t, side="right")), plan.n_nodes - 1)  # the step being executed
        actions[k, 2 * c.NUM_JOINTS :] = tau[node]
    return times, actions


def execute(env, plan: Plan, settle_s: float = 0.5, feedforward: bool = True) -> Rollout:
    """Run ``plan`` open loop in ``env`` (a ``pd_ff`` env of the plan's scenario, already reset), from the plan's
    initial configuration; then hold the last action for ``settle_s`` [s]."""
    if env.control_mode != "pd_ff":
        raise ValueError(f"execute needs control_mode='pd_ff', the env has {env.control_mode!r}")
    objects = {n: np.concatenate([x[0, :3], rpy_to_quat(x[0, 3:6])]) for n, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0], objects)
    times, actions = plan_to_actions(plan, env.config.ctrl_dt, feedforward)
    hold = int(round(settle_s / env.config.ctrl_dt))
    actions = np.concatenate([actions, np.repeat(actions[-1:], hold, axis=0)])
    times = np.concatenate([times, times[-1] + env.config.ctrl_dt * np.arange(1, hold + 1)])
    base_plan = np.stack([np.interp(np.minimum(times, plan.t[-1]), plan.t, plan.q[:, i]) for i in range(3)], 1)
    errors, positions = [], {n: [] for n in env.movable_object_names}
    fell, fall_time = False, None
    for k, a in enumerate(actions):
        obs, _, terminated, _, info = env.step(a.astype(np.float32))
        errors.append(float(np.linalg.norm(env.data.qpos[:3] - base_plan[k])))
        for n in positions:
            positions[n].append(env.data.xpos[env.model.body(n).id].copy())
        if info["fallen"]:
            fell, fall_time = True, float(times[k])
            break
    n = len(errors)
    return Rollout(times[:n], np.array(errors), fell, fall_time, {k: np.array(v) for k, v in positions.items()})
