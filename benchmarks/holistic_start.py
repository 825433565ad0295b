"""The holistic solve's start (paper eq. (14) from the subtask plans, Sec. IV-C-2): three IPOPT settings, same run.

One S2 cell (``--mass``, ``--yaw``; the env's reset of ``--seed``, pose noise on, as in ``scenarios.py``) is
planned as its subtask chain up to ``--until`` (``trolley_scenario.plan_trolley_scenario``, the planner's own
keyframes). From the same converged subtask plans, ``trolley_scenario.solve_holistic`` then solves the chain as one
TO with each start setting:

* ``ipopt_defaults``: IPOPT's own initial point handling (``bound_push`` and ``bound_frac`` 1e-2, ``mu_init``
  0.1), as the subtasks are solved: the warm start is pushed 1e-2 into its bounds' interior;
* ``holistic_ipopt``: ``problem.HOLISTIC_IPOPT``, the shipped setting (pushes of 1e-8, the barrier from 1e-5);
* ``multipliers``: ``HOLISTIC_IPOPT`` and the subtasks' multipliers (``multipliers=True``, IPOPT's
  ``warm_start_init_point``).

Each ``--repeats`` times (the iterations are deterministic, the wall times are not: medians are reported). Per
setting: IPOPT's status, iterations, the median wall time of the solve (IPOPT with its derivative evaluations)
and of the build, the objective against the subtasks' summed objective, and the constraint violation. Writes JSON.

    python benchmarks/holistic_start.py [--mass 5.0] [--yaw 0.6] [--until pickup] [--repeats 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from scenarios import planner_header  # noqa: E402

import locoman.envs  # noqa: E402, F401  (registers the envs)
from locoman.io import atomic_write  # noqa: E402
from locoman.planner_agent.problem import HOLISTIC_IPOPT, TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley_scenario import SUBTASKS, plan_trolley_scenario, solve_holistic  # noqa: E402

# IPOPT's defaults of the options HOLISTIC_IPOPT sets (the subtasks' own solves leave them at these).
IPOPT_DEFAULTS = {"bound_push": 1e-2, "bound_frac": 1e-2, "mu_init": 0.1}
SETTINGS = {
    "ipopt_defaults": {"ipopt": IPOPT_DEFAULTS, "multipliers": False},
    "holistic_ipopt": {"ipopt": None, "multipliers": False},
    "multipliers": {"ipopt": None, "multipliers": True},
}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mass", type=float, default=5.0, help="box mass [kg]")
    ap.add_argument("--yaw", type=float, default=0.6, help="robot yaw at the reset [rad]")
    ap.add_argument("--seed", type=int, default=0, help="the env's reset seed")
    ap.add_argument("--until", default="pickup", choices=SUBTASKS, help="the last subtask of the chain")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--max-iter", type=int, default=300)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "holistic_start.json")
    args = ap.parse_args(argv)
    if args.until == SUBTASKS[0]:
        ap.error(f"--until needs at least two subtasks, e.g. {SUBTASKS[1]!r}")
    header = {
        **planner_header(),
        "cell": {"box_mass": args.mass, "robot_yaw": args.yaw, "seed": args.seed, "until": args.until},
        "repeats": args.repeats,
        "holistic_ipopt": HOLISTIC_IPOPT,
    }
    print("# holistic_start  " + "  ".join(f"{k}={v}" for k, v in header.items()), flush=True)
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=args.seed, options={"box_mass": args.mass, "robot_yaw": args.yaw})
    opt = TrajectoryOptimizer()
    t0 = time.perf_counter()
    results = plan_trolley_scenario(env, opt, subtasks=SUBTASKS[: SUBTASKS.index(args.until) + 1])
    chain_s = time.perf_counter() - t0
    subtasks = [
        {
            "name": r.name,
            "status": r.plan.solver.status,
            "iterations": r.plan.solver.iterations,
            "nodes": r.plan.n_nodes,
        }
        for r in results
    ]
    print(f"subtasks ({chain_s:.0f} s): {subtasks}", flush=True)
    out = {"header": header, "subtasks": subtasks, "chain_s": chain_s, "settings": {}}
    if not all(r.plan.solver.success for r in results):
        out["error"] = "a subtask did not converge: no holistic solve"
    else:
        subtask_objective = float(sum(r.plan.solver.objective for r in results))
        out["subtask_objective"] = subtask_objective
        for name, setting in SETTINGS.items():
            runs = []
            for _ in range(args.repeats):
                st = solve_holistic(results, opt, max_iter=args.max_iter, **setting)[0].plan.solver
                runs.append(st)
                print(f"  {name}: {st.status}, {st.iterations} it, solve {st.solve_s:.1f} s", flush=True)
            out["settings"][name] = {
                "status": [st.status for st in runs],
                "iterations": [st.iterations for st in runs],
                "solve_s_median": float(np.median([st.solve_s for st in runs])),
                "build_s_median": float(np.median([st.build_s for st in runs])),
                "objective": runs[0].objective,
                "objective_vs_subtasks": runs[0].objective / subtask_objective - 1.0,
                "constraint_violation": runs[0].constraint_violation,
            }
    atomic_write(args.out, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=1)))
    print("| start | status | iterations | solve [s] (median) | build [s] | objective vs subtasks |")
    print("|---|---|---|---|---|---|")
    for name, s in out["settings"].items():
        print(
            f"| {name} | {s['status'][0]} | {s['iterations'][0]} | {s['solve_s_median']:.1f} | "
            f"{s['build_s_median']:.1f} | {100 * s['objective_vs_subtasks']:+.2f} % |"
        )
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
