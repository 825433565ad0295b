"""Trajectory-optimization primitives: problem size, IPOPT iterations, wall time and consistency figures.

Primitives: ``walk`` (1.5 m forward with a 0.6 rad turn on planned footsteps), ``step_up`` (onto the S1 box and
back down), ``pickup`` (S2: lift the 5 kg box from the table by 0.2 m in double support) with and without the
eq. (11) keep-out constraints and with the palms as point contacts that do not spin on the box
(``trolley_scenario.POINT_GRIP``), and the paper's S2 box-mass grid {2.5, 5.0, 7.5} kg solved with one built solver
(problem data are NLP parameters). For each variant, the median over ``--repeats`` solves (each builds the NLP
from scratch) of the wall time, then the figures of the last solve: variables, constraints, iterations, time per
iteration, eq. (1) residual, stance-sole drift, friction and CoP use, swing clearance, joint-torque use, the
kinematic-replay penetration (max, sum and average over shooting nodes) per category, and the physics
execution: open loop (``execution.execute``) and with the tracking QP (``tracking.track``), the time of the
fall (None: no fall), the largest pelvis and CoM errors before it, the largest wrist pitch / yaw motor torque and,
for the pick-ups, how far the box really rose (its highest point, and where it is 1 s after the hold), tracked
with the held box in the QP (the tracker's default) and with the plan's palm wrenches as fixed forces
(``TrackingGains(box_in_qp=False)``). Writes JSON.

    python benchmarks/to_primitives.py [--repeats 3] [--out benchmarks/results/to_primitives.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import casadi  # noqa: E402
import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import locoman  # noqa: E402
from locoman.io import atomic_write  # noqa: E402
from locoman.planner_agent.consistency import (  # noqa: E402
    contact_report,
    dynamics_residual,
    inverse_dynamics,
    kinematic_replay,
)
from locoman.planner_agent.execution import execute  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import pickup_from_scenario, step_up_from_scenario, walk_problem  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.tracking import TrackingGains, track, tracking_env  # noqa: E402
from locoman.planner_agent.trolley_scenario import POINT_GRIP  # noqa: E402

VARIANTS = {
    "walk": {},
    "step_up": {},
    "pickup": {"avoid_collisions": True},
    "pickup-no-collisions": {"avoid_collisions": False},
    "pickup-point-grip": {"avoid_collisions": True, **POINT_GRIP},
}
ENV_OF = {"walk": "G1BasketRetrieval-v0", "step_up": "G1BasketRetrieval-v0"}


def _solve(name: str, env, model, options: dict):
    if name == "walk":
        problem = walk_problem(model, distance=1.5, turn=0.6)
    elif name == "step_up":
        problem = step_up_from_scenario(env, model)
    else:
        problem = pickup_from_scenario(env, model, **options)
    return problem, TrajectoryOptimizer(model).solve(problem)  # a fresh optimizer: each solve builds its NLP


def _execution(env_id: str, plan, reset: dict) -> dict:
    out = {}
    env = gymnasium.make(env_id, control_mode="pd_ff").unwrapped
    env.reset(seed=0, options=reset)
    r = execute(env, plan)
    out["open_loop_fall_s"], out["open_loop_base_error_max_m"] = r.fall_time, float(r.base_error.max())
    env = tracking_env(env_id)
    env.reset(seed=0, options=reset)
    wrists = [env.model.actuator(f"{s}_wrist_{j}_joint").id for s in ("left", "right") for j in ("pitch", "yaw")]
    wrist_torque = [np.zeros(4)]
    r = track(env, plan, monitor=lambda t, e: wrist_torque.append(np.abs(e.data.actuator_force[wrists])))
    out["tracked_wrist_torque_max_nm"] = float(np.max(wrist_torque))  # wrist pitch / yaw motors, limit 5 N m
    out["tracked_fall_s"], out["tracked_base_error_max_m"] = r.fall_time, float(r.base_error.max())
    out["tracked_com_error_max_m"] = float(r.com_error.max())
    if plan.objects:  # how far the box really rose in physics (the plan's lift is box_lift_m)
        name = next(iter(plan.objects))
        z = r.object_positions[name][:, 2]
        out["tracked_box_lift_m"] = float(z.max() - z[0])
        out["tracked_box_lift_end_m"] = float(z[-1] - z[0])  # still carried 1 s after the hold
        # The same with the plan's palm wrenches as fixed forces instead of the held box in the QP.
        env.reset(seed=0, options=reset)
        r = track(env, plan, TrackingGains(box_in_qp=False))
        z = r.object_positions[name][:, 2]
        out["tracked_plan_wrenches_fall_s"] = r.fall_time
        out["tracked_plan_wrenches_box_lift_m"] = float(z.max() - z[0])
        out["tracked_plan_wrenches_box_lift_end_m"] = float(z[-1] - z[0])
    return out


def run_variant(name: str, options: dict, repeats: int) -> dict:
    env_id = ENV_OF.get(name, "G1Trolley-v0")
    reset = {"randomize_poses": False} if name in ENV_OF else {"randomize_poses": False, "box_mass": 5.0}
    env = gymnasium.make(env_id).unwrapped
    env.reset(seed=0, options=reset)
    model = G1Symbolic()
    walls, plan, problem = [], None, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        problem, plan = _solve(name, env, model, options)
        walls.append(time.perf_counter() - t0)
    s = plan.solver
    contacts = contact_report(plan, model, problem.mu)
    torques = inverse_dynamics(plan)
    pen = kinematic_replay(env, plan)
    return {
        "primitive": name,
        "status": s.status,
        "success": s.success,
        "variables": s.n_variables,
        "constraints": s.n_constraints,
        "iterations": s.iterations,
        "wall_s_median": statistics.median(walls),
        "build_s": s.build_s,
        "ipopt_s": s.solve_s,
        "s_per_iteration": s.solve_s / max(s.iterations, 1),
        "dynamics_residual": dynamics_residual(plan, model),
        "sole_drift_m": contacts.sole_drift,
        "friction_use": contacts.friction_use,
        "cop_use": contacts.cop_use,
        "swing_clearance_m": contacts.swing_clearance,
        "torque_use_max": float(np.nanmax(torques.limit_ratio)),
        "box_lift_m": float(plan.objects["box"][-1, 2] - plan.objects["box"][0, 2]) if plan.objects else 0.0,
        "duration_s": float(plan.t[-1]),
        **_execution(env_id, plan, reset),
        **{f"penetration_max_{k}_m": float(v.max()) for k, v in pen.per_node.items()},
        **{f"penetration_sum_{k}_m": v for k, v in pen.total.items()},
        **{f"penetration_avg_{k}_m": v for k, v in pen.mean.items()},
    }


def run_mass_grid(masses=(2.5, 5.0, 7.5)) -> list[dict]:
    """The paper's S2 box masses with one solver: the NLP is built once (problem data are parameters)."""
    env = gymnasium.make("G1Trolley-v0").unwrapped
    model = G1Symbolic()
    optimizer = TrajectoryOptimizer(model)
    rows = []
    for mass in masses:
        env.reset(seed=0, options={"randomize_poses": False, "box_mass": mass})
        plan = optimizer.solve(pickup_from_scenario(env, model))
        s = plan.solver
        rows.append(
            {
                "box_mass": mass,
                "status": s.status,
                "iterations": s.iterations,
                "build_s": s.build_s,
                "ipopt_s": s.solve_s,
                "dynamics_residual": dynamics_residual(plan, model),
                "torque_use_max": float(np.nanmax(inverse_dynamics(plan).limit_ratio)),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "to_primitives.json")
    args = ap.parse_args(argv)
    header = {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": sys.version.split()[0],
        "casadi": casadi.__version__,
        "mujoco": mujoco.__version__,
        "locoman": locoman.__version__,
        "repeats": args.repeats,
        "linear_solver": "mumps",
    }
    print("# to_primitives  " + "  ".join(f"{k}={v}" for k, v in header.items()))
    rows = [run_variant(v, VARIANTS[v], args.repeats) for v in args.variants]
    cols = [
        "primitive",
        "status",
        "variables",
        "constraints",
        "iterations",
        "wall_s_median",
        "build_s",
        "ipopt_s",
        "s_per_iteration",
        "dynamics_residual",
        "sole_drift_m",
        "friction_use",
        "cop_use",
        "swing_clearance_m",
        "torque_use_max",
        "box_lift_m",
        "penetration_max_robot_object_m",
        "penetration_max_robot_environment_m",
        "penetration_max_self_m",
        "penetration_avg_robot_object_m",
        "duration_s",
        "open_loop_fall_s",
        "tracked_fall_s",
        "tracked_com_error_max_m",
        "tracked_box_lift_m",
        "tracked_box_lift_end_m",
        "tracked_wrist_torque_max_nm",
        "tracked_plan_wrenches_fall_s",
        "tracked_plan_wrenches_box_lift_m",
        "tracked_plan_wrenches_box_lift_end_m",
    ]
    for r in rows:
        shown = [c for c in cols if c in r]
        print("\n".join(f"  {c:36s} {r[c]:.3g}" if isinstance(r[c], float) else f"  {c:36s} {r[c]}" for c in shown))
        print(flush=True)
        print()
    grid = run_mass_grid()
    print("| box mass [kg] | status | iterations | build [s] | IPOPT [s] | eq. (1) residual | torque use |")
    print("|---|---|---|---|---|---|---|")
    for r in grid:
        print(
            f"| {r['box_mass']} | {r['status']} | {r['iterations']} | {r['build_s']:.1f} | {r['ipopt_s']:.1f} | "
            f"{r['dynamics_residual']:.1e} | {r['torque_use_max']:.2f} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(
        args.out,
        lambda tmp: Path(tmp).write_text(json.dumps({"header": header, "rows": rows, "mass_grid": grid}, indent=2)),
    )
    print(f"wrote {args.out}")
    return {"header": header, "rows": rows, "mass_grid": grid}


if __name__ == "__main__":
    main()
