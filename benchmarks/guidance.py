"""The paper's collision forms (Sec. IV-E) and keyframe costs (Sec. IV-C) on the primitives.

* ``forms``: the step-up onto the S1 box with the box (swing feet and shins) kept out by each form, eq. (11) hard
  rows, eq. (12) the penalty, eq. (13) the homotopy: status, iterations, the median wall time of ``--repeats``
  solves (a fresh optimizer each: the NLP is built every time), the penetration per timestep (100 Hz kinematic
  replay; max, max at the nodes, mean per shooting node) and eq. (13)'s largest alpha.
* ``keyframes``: the issue's walk (1.5 m, 0.6 rad) with the footsteps fixed or free, and eq. (10) on its final
  stance toward a target 11 cm off the footstep plan (the paper's W_f = 5e2, and 5e4), or eq. (9) at its last node
  toward a base 5 cm lower and pitched 0.1 rad: how far the soles' midpoint ends from the target, the base's height
  and pitch, status and iterations.

    python benchmarks/guidance.py [--cases forms keyframes] [--repeats 3] [--out benchmarks/results/guidance.json]
"""

from __future__ import annotations

import argparse
import dataclasses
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
from locoman.planner_agent.collision import FORMS  # noqa: E402
from locoman.planner_agent.consistency import contact_report, dynamics_residual, kinematic_replay  # noqa: E402
from locoman.planner_agent.keyframes import KeyframeTarget  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import step_up_from_scenario, walk_problem  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402

FEET_TARGET = (1.45, 0.10)  # [m]: the walk's plan ends its soles' midpoint at (1.5, 0)


def run_forms(model, repeats: int) -> list[dict]:
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    rows = []
    for form in FORMS:
        env.reset(seed=0, options={"randomize_poses": False})
        prob = step_up_from_scenario(env, model)
        prob = dataclasses.replace(prob, obstacles=tuple(dataclasses.replace(o, form=form) for o in prob.obstacles))
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            plan = TrajectoryOptimizer(model).solve(prob)
            walls.append(time.perf_counter() - t0)
        env.reset(seed=0, options={"randomize_poses": False})
        rep = kinematic_replay(env, plan)
        at_nodes = np.isin(rep.t_sample, plan.t)
        alpha = plan.parameters["homotopy_alpha"]
        rows.append(
            {
                "form": form,
                "status": plan.solver.status,
                "iterations": plan.solver.iterations,
                "wall_s_median": statistics.median(walls),
                "wall_s": walls,
                "dynamics_residual": dynamics_residual(plan, model),
                **{f"penetration_max_{k}_m": float(v.max()) for k, v in rep.per_sample.items()},
                **{f"penetration_nodes_max_{k}_m": float(v[at_nodes].max()) for k, v in rep.per_sample.items()},
                **{f"penetration_avg_{k}_m": v for k, v in rep.mean.items()},
                "alpha_max": max((float(np.max(a)) for a in alpha.values()), default=None),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def run_keyframes(model) -> list[dict]:
    prob = walk_problem(model, distance=1.5, turn=0.6)
    last = prob.schedule.phases[-1].name
    plain = TrajectoryOptimizer(model).solve(prob)
    z0, pitch0 = float(plain.q[-1, 2]), float(plain.q[-1, 4])
    base = KeyframeTarget(last, base_z=z0 - 0.05, base_rpy=(0.0, pitch0 + 0.1, 0.6))
    feet = KeyframeTarget(last, feet_xy=FEET_TARGET)
    strong = dataclasses.replace(prob.weights, keyframe_foot=5e4)
    variants = {
        "fixed footsteps": (prob, plain),
        "free footsteps, no keyframe": (dataclasses.replace(prob, free_footsteps=True), None),
        "free footsteps, eq. (10) W_f 5e2": (dataclasses.replace(prob, free_footsteps=True, keyframes=(feet,)), None),
        "free footsteps, eq. (10) W_f 5e4": (
            dataclasses.replace(prob, free_footsteps=True, keyframes=(feet,), weights=strong),
            None,
        ),
        "eq. (9) W_b [100, 10]": (dataclasses.replace(prob, keyframes=(base,)), None),
    }
    rows = []
    for name, (p, plan) in variants.items():
        plan = plan or TrajectoryOptimizer(model).solve(p)
        soles = [np.array(model.frame_position(f)(plan.q[-1])).ravel()[:2] for f in ("left_sole", "right_sole")]
        mid = 0.5 * (soles[0] + soles[1])
        rows.append(
            {
                "variant": name,
                "status": plan.solver.status,
                "iterations": plan.solver.iterations,
                "feet_mid_end": mid.tolist(),
                "feet_error_to_target_m": float(np.linalg.norm(mid - FEET_TARGET)),
                "base_z_end_m": float(plan.q[-1, 2]),
                "base_pitch_end_rad": float(plan.q[-1, 4]),
                "base_z_target_m": base.base_z,
                "base_pitch_target_rad": base.base_rpy[1],
                "dynamics_residual": dynamics_residual(plan, model),
                "sole_drift_m": contact_report(plan, model, p.mu).sole_drift,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=["forms", "keyframes"], choices=["forms", "keyframes"])
    ap.add_argument("--repeats", type=int, default=3, help="forms: solves per form (median wall time)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "guidance.json")
    args = ap.parse_args(argv)
    header = {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": sys.version.split()[0],
        "casadi": casadi.__version__,
        "mujoco": mujoco.__version__,
        "locoman": locoman.__version__,
        "repeats": args.repeats,
    }
    out = json.loads(args.out.read_text()) if args.out.exists() else {}  # resume: keep the cases not redone
    out["header"] = header
    model = G1Symbolic()
    t0 = time.perf_counter()
    for case in args.cases:
        out[case] = run_forms(model, args.repeats) if case == "forms" else run_keyframes(model)
        atomic_write(args.out, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=2)))
    print(f"wrote {args.out} ({time.perf_counter() - t0:.0f} s)")
    return out


if __name__ == "__main__":
    main()
