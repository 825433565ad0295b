"""The baselines against the planner on S2: PPO and SAC for the same wall-clock budget, behaviour cloning from the
planner's demonstrations, zero and random actions, all evaluated with ``locoman eval`` on the paper's grid.

Steps (each resumes: training from its newest checkpoint, evaluation and recording per episode):

1. ``train``: PPO and SAC (``learning.rl``, rl-zoo3-style hyperparameters, position mode at 50 Hz, one env, one
   core each at a time) on ``G1Trolley-v0`` for ``--budget-minutes`` of wall time each; learning curves.
2. ``demos``: the planner (tracked) on the paper grid's seed-0 cells that ``locoman eval --agent planner`` has
   run into ``--out`` (their plans are in the plan cache), recorded as a Minari dataset keeping the episodes that
   reached ``--keep`` (by default ``box_picked``: no planner episode completes S2 yet); every kept episode is
   replayed from its recorded reset and actions (the replay check).
3. ``bc``: behaviour cloning on that dataset (``learning.bc``).
4. ``eval``: ``locoman eval`` of ppo, sac, bc, zero and random on the paper grid (``--seeds``; bc is evaluated on
   held-out seeds >= 1, the demonstrations being seed 0), beside the planner's records when ``--out`` holds them.

Writes ``benchmarks/results/baselines.json`` (header: machine, versions, budget; the summary table per agent) and
the learning curves ``baselines_<algo>.png``. The runs themselves go to ``--runs`` (not in git).

    python benchmarks/baselines.py [--steps train demos bc eval] [--budget-minutes 20] [--seeds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
from importlib.metadata import version
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import locoman  # noqa: E402,F401
from locoman.evaluation.grid import grid_cells  # noqa: E402
from locoman.evaluation.runner import evaluate  # noqa: E402
from locoman.io import atomic_write  # noqa: E402
from locoman.tasks.scenarios import TROLLEY_PUSHING  # noqa: E402

ENV_ID = "G1Trolley-v0"
HERE = Path(__file__).parent / "results"
DATASET = "locoman/trolley/planner-paper-v0"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", nargs="+", default=["train", "demos", "bc", "eval"])
    ap.add_argument("--budget-minutes", type=float, default=20.0, help="wall-clock training budget per algorithm")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--keep", default="box_picked", help="the demonstrations kept: success, all or a subtask")
    ap.add_argument("--runs", default="results/baselines", help="training runs, recorded episodes, datasets")
    ap.add_argument("--out", default=str(HERE / "eval"), help="evaluation records (the planner's are there too)")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    runs = Path(args.runs)
    os.environ.setdefault("MINARI_DATASETS_PATH", str((runs / "datasets").resolve()))
    result_file = HERE / "baselines.json"
    result = json.loads(result_file.read_text()) if result_file.exists() else {}
    result["header"] = {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": platform.python_version(),
        **{p: version(p) for p in ("stable_baselines3", "torch", "minari", "mujoco", "locoman")},
        "env_id": ENV_ID,
        "budget_minutes": args.budget_minutes,
        "seeds": args.seeds,
        "keep": args.keep,
    }
    cells = grid_cells(TROLLEY_PUSHING, "paper", args.seeds)
    if "train" in args.steps:
        from locoman.learning.rl import TrainConfig, train

        for algo in ("ppo", "sac"):
            out = train(TrainConfig(algo, ENV_ID, str(runs / algo), budget_minutes=args.budget_minutes))
            shutil.copyfile(out / "curve.png", HERE / f"baselines_{algo}.png")
            run = json.loads((out / "run.json").read_text())
            result[algo] = {k: run[k] for k in ("timesteps_done", "wall_s", "hyperparameters")}
    if "demos" in args.steps:
        from locoman.evaluation.grid import Cell
        from locoman.evaluation.runner import load_records
        from locoman.learning.demos import record_demos

        # the seed-0 cells the planner was evaluated on (benchmarks/results/eval): their plans are cached
        planned = {Cell(**r["cell"]) for r in load_records(args.out, ENV_ID, "planner") if not r.get("error")}
        demo_cells = [c for c in cells if c.seed == 0 and c in planned]
        ds = record_demos(ENV_ID, "planner", demo_cells, DATASET, args.keep, runs / "episodes", args.workers)
        replays = []
        if ds is not None:  # the replay check: recorded actions from the recorded reset, in the recovered env
            from locoman.learning.demos import replay

            env = ds.recover_environment()
            replays = [replay(ds, i, env) for i in range(ds.total_episodes)]
        result["demos"] = {
            "dataset": DATASET,
            "recorded": len(demo_cells),
            "kept": 0 if ds is None else ds.total_episodes,
            "steps": 0 if ds is None else ds.total_steps,
            "replay_reproduced": sum(r.reproduced for r in replays),
            "replay_max_obs_error": max((r.max_obs_error for r in replays), default=None),
        }
    if "bc" in args.steps and result.get("demos", {}).get("kept"):
        from locoman.learning.bc import BCConfig, train_bc

        out = train_bc(BCConfig(DATASET, str(runs / "bc")))
        run = json.loads((out / "run.json").read_text())
        result["bc"] = {"transitions": run["transitions"], "final_loss": {k: v[-1] for k, v in run["loss"].items()}}
    if "eval" in args.steps:
        agents = [f"ppo:{runs / 'ppo'}", f"sac:{runs / 'sac'}", "zero", "random"]
        summary = evaluate(ENV_ID, agents, cells, args.out, args.workers)
        if (runs / "bc" / "run.json").exists():
            held_out = [c for c in cells if c.seed >= 1]
            summary |= evaluate(ENV_ID, [f"bc:{runs / 'bc'}"], held_out, args.out, args.workers)
        result["eval"] = summary
    atomic_write(result_file, lambda p: Path(p).write_text(json.dumps(result, indent=1)))
    print(json.dumps({k: v for k, v in result.items() if k != "eval"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
