"""The paper's experiments (Sec. V) re-made on locoman's S2: each a set of planner variants solved per grid cell.

* ``pipeline_vs_naive`` (Sec. V-A): the full pipeline, perception's refined contacts with its keyframe
  configurations (eqs. 9-10 and the warm start), against the naive baseline, the contacts only;
* ``contact_transfer`` (Sec. V-B): the refined contacts against the top-1 semantic matches (geometry-unaware),
  both with the keyframe terms; the contact errors against the synthetic scene's ground truth;
* ``keyframe_ablation`` (Sec. V-C): AllKeyframe, NoKeyframe (= the naive baseline), and each of the base cost
  (eq. 9), the foot cost (eq. 10) and the keyframe warm start removed; ``planner_ik`` beside them: no perception
  at all, the planner's own IK keyframes on the env's grasp points;
* ``wide_grid``: AllKeyframe on the scenario's wider grid, with the reset randomization over ``--seeds`` seeds.

Each (variant, cell) is one :func:`scenarios.run_cell` (the S2 chain from the env's reset, its consistency per
timestep, the env's predicates), written to the JSON as it finishes (atomically); a rerun skips those already
there. Per experiment, over the grid's cells with runs in the JSON (this run's and earlier ones), a table (printed
and in the JSON's ``summary``) and a PNG: subtasks converged and iterations per cell, the penetration per shooting
node over the plan's time for the first cell (the paper's figures), and for the contact transfer the contact
errors. S1 is not planned yet (issue 11), so each experiment
is S2's alone; the JSON says so.

    python benchmarks/paper_experiments.py [--experiments ...] [--grid paper|cell] [--masses ...] [--yaws ...]
        [--seeds 3] [--out FILE]
    python benchmarks/paper_experiments.py --quick     # 2 runs: AllKeyframe and NoKeyframe, one cell, the approach
    python benchmarks/paper_experiments.py --report    # no solving: the summaries and PNGs from the JSON's runs
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from scenarios import planner_header, run_cell  # noqa: E402
from tqdm import tqdm  # noqa: E402

from locoman.io import atomic_write  # noqa: E402
from locoman.perception.keyframes import default_keyframes  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley_scenario import SUBTASKS  # noqa: E402
from locoman.tasks.scenarios import TROLLEY_PUSHING  # noqa: E402

# Variant name -> run_cell's guidance arguments.
VARIANTS = {
    "AllKeyframe": {"keyframes": "default", "terms": "all", "contacts": "refined"},
    "NoKeyframe": {"keyframes": "default", "terms": "none", "contacts": "refined"},  # contacts only: naive
    "no_base": {"keyframes": "default", "terms": "foot,warm_start", "contacts": "refined"},
    "no_foot": {"keyframes": "default", "terms": "base,warm_start", "contacts": "refined"},
    "no_warm_start": {"keyframes": "default", "terms": "base,foot", "contacts": "refined"},
    "semantic_top1": {"keyframes": "default", "terms": "all", "contacts": "semantic_top1"},
    "planner_ik": {"keyframes": "none", "terms": "all", "contacts": "refined"},
}
EXPERIMENTS = {
    "pipeline_vs_naive": ("AllKeyframe", "NoKeyframe"),
    "contact_transfer": ("AllKeyframe", "semantic_top1"),
    "keyframe_ablation": ("AllKeyframe", "NoKeyframe", "no_base", "no_foot", "no_warm_start", "planner_ik"),
    "wide_grid": ("AllKeyframe",),
}
CELL = (5.0, 0.6)  # the cell the tests plan (box mass [kg], robot yaw [rad])
QUICK = {"experiments": ("keyframe_ablation",), "variants": ("AllKeyframe", "NoKeyframe"), "until": "approach"}


def cells_of(experiment: str, grid: str, seeds: int) -> list[tuple[float, float, int]]:
    """(box mass, robot yaw, reset seed) of ``experiment``'s cells: the wide grid with ``seeds`` seeds for
    ``wide_grid``, else ``grid`` ("paper": the paper's grid, "cell": :data:`CELL`) at seed 0."""
    if experiment == "wide_grid":
        g = TROLLEY_PUSHING.wide_grid
        return [(m, y, s) for m in g.box_masses for y in g.robot_yaws for s in range(seeds)]
    if grid == "cell":
        return [(*CELL, 0)]
    g = TROLLEY_PUSHING.grid
    return [(m, y, 0) for m in g.box_masses for y in g.robot_yaws]


def contact_errors() -> dict[str, dict[str, dict[str, float]]]:
    """Per subtask and hand, the shipped keyframes' contacts (``refined``) and the top-1 semantic matches
    (``semantic_top1``) against the ground truth of the synthetic inputs they were perceived from [cm]."""
    from locoman.perception.synthetic_inputs import write_synthetic_inputs

    with tempfile.TemporaryDirectory() as folder:
        truth = write_synthetic_inputs("trolley", folder)["subtasks"]
    out = {}
    for kf in default_keyframes("trolley").keyframes:
        true = truth[kf.subtask]["contacts"]
        top1 = kf.provenance["semantic_top1_contacts"]
        out[kf.subtask] = {
            c.end_effector: {
                "refined": 100 * float(np.linalg.norm(np.subtract(c.position, true[c.end_effector]))),
                "semantic_top1": 100 * float(np.linalg.norm(np.subtract(top1[c.end_effector], true[c.end_effector]))),
            }
            for c in kf.contacts
        }
    return out


def _key(row: dict) -> tuple:
    return row["variant"], row["box_mass"], row["robot_yaw"], row["seed"], row["until"]


def summarize(rows: list[dict], variants, cells, until: str) -> list[dict]:
    """Per variant over ``cells``: cells with every subtask converged, subtasks converged, total iterations, and
    the chained plans' penetration per timestep (the deepest, and the mean per shooting node, robot-object)."""
    by = {_key(r): r for r in rows}
    out = []
    for v in variants:
        got = [by[k] for m, y, s in cells if (k := (v, m, y, s, until)) in by]
        n_sub = SUBTASKS.index(until) + 1
        out.append(
            {
                "variant": v,
                "cells": len(got),
                "all_converged": sum(len(r["converged"]) == n_sub for r in got),
                "subtasks_converged": [len(r["converged"]) for r in got],
                "iterations": [sum(s["iterations"] for s in r["subtasks"]) for r in got],
                "failed_at": [
                    next((f"{s['name']}: {s['status']}" for s in r["subtasks"] if s["status"] != "Solve_Succeeded"), "")
                    or r.get("error", "")
                    for r in got
                ],
                "penetration_max_robot_object_m": [r.get("penetration_max_robot_object_m") for r in got],
                "penetration_avg_robot_object_m": [r.get("penetration_avg_robot_object_m") for r in got],
                "penetration_max_self_m": [r.get("penetration_max_self_m") for r in got],
                "wall_s": [r.get("wall_s") for r in got],
            }
        )
    return out


def plot(experiment: str, rows: list[dict], variants, cells, until: str, path: Path, errors: dict | None) -> None:
    """The experiment's figure: subtasks converged and iterations per cell and variant, the penetration per node
    over time in the first cell, and (contact transfer) the contact errors; written atomically to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {_key(r): r for r in rows}
    labels = [f"{m:g} kg\n{y:+.1f} rad" + (f"\ns{s}" if s else "") for m, y, s in cells]
    n = 4 if errors else 3
    fig, ax = plt.subplots(1, n, figsize=(5.2 * n, 4.2))
    width = 0.8 / len(variants)
    x = np.arange(len(cells))
    for i, v in enumerate(variants):
        got = [by.get((v, m, y, s, until)) for m, y, s in cells]
        ax[0].bar(x + i * width, [len(r["converged"]) if r else 0 for r in got], width, label=v)
        ax[1].bar(x + i * width, [sum(s["iterations"] for s in r["subtasks"]) if r else 0 for r in got], width)
        first = got[0]
        if first and "penetration_per_node_m" in first:
            deepest = np.max(np.array(list(first["penetration_per_node_m"].values())), axis=0)
            ax[2].plot(first["node_t_s"], 1000 * deepest, lw=1, label=v)
    for a, title in zip(ax[:2], ("subtasks converged", "iterations (all subtasks)"), strict=True):
        a.set_xticks(x + width * (len(variants) - 1) / 2, labels, fontsize=7)
        a.set_title(title)
    ax[0].axhline(SUBTASKS.index(until) + 1, color="k", lw=0.5)
    ax[0].legend(fontsize=7)
    m, y, s = cells[0]
    ax[2].set(title=f"penetration per node, {m:g} kg {y:+.1f} rad", xlabel="plan time [s]", ylabel="deepest [mm]")
    if ax[2].lines:
        ax[2].legend(fontsize=7)
    if errors:
        names = [f"{st}\n{h.split('_')[0]}" for st, hands in errors.items() for h in hands]
        for i, src in enumerate(("refined", "semantic_top1")):
            vals = [e[src] for hands in errors.values() for e in hands.values()]
            ax[3].bar(np.arange(len(vals)) + 0.4 * i, vals, 0.4, label=src)
        ax[3].set_xticks(np.arange(len(names)) + 0.2, names, fontsize=6)
        ax[3].set(title="contact error vs ground truth", ylabel="[cm]")
        ax[3].legend(fontsize=7)
    fig.suptitle(f"S2, {experiment} ({until} planned last)")
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS), choices=list(EXPERIMENTS))
    ap.add_argument("--grid", default="paper", choices=("paper", "cell"), help="cells of the first three experiments")
    ap.add_argument("--seeds", type=int, default=3, help="reset seeds per wide-grid cell")
    ap.add_argument("--masses", type=float, nargs="+", help="only these box masses of the grid [kg]")
    ap.add_argument("--yaws", type=float, nargs="+", help="only these robot yaws of the grid [rad]")
    ap.add_argument("--until", default=SUBTASKS[-1], choices=SUBTASKS, help="the last subtask planned per cell")
    ap.add_argument("--quick", action="store_true", help="smoke run: AllKeyframe and NoKeyframe, one cell, approach")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "paper_experiments.json")
    ap.add_argument("--report", action="store_true", help="solve nothing: the summaries and PNGs from --out's runs")
    args = ap.parse_args(argv)
    experiments = QUICK["experiments"] if args.quick else tuple(args.experiments)
    until = QUICK["until"] if args.quick else args.until
    grid = "cell" if args.quick else args.grid

    def keep(cell) -> bool:
        return (args.masses is None or cell[0] in args.masses) and (args.yaws is None or cell[1] in args.yaws)

    variants = {e: QUICK["variants"] if args.quick else EXPERIMENTS[e] for e in experiments}
    plans = {e: (variants[e], [c for c in cells_of(e, grid, args.seeds) if keep(c)]) for e in experiments}
    previous = json.loads(args.out.read_text()) if args.out.exists() else {}
    rows = previous.get("rows", [])
    done = {_key(r) for r in rows}
    header = {**planner_header(), "scenarios": {"S2": "planned", "S1": "not planned yet (issue 11): no S1 rows"}}
    errors = previous.get("contact_errors_cm")
    if "contact_transfer" in experiments and errors is None:
        errors = contact_errors()
    todo = list(dict.fromkeys((v, c) for vs, cs in plans.values() for v in vs for c in cs))
    todo = [(v, c) for v, c in todo if (v, *c, until) not in done and not args.report]  # resume: earlier runs kept
    opt = TrajectoryOptimizer(G1Symbolic())
    t_start = time.perf_counter()

    def save():
        out = {"header": header, "rows": rows, "contact_errors_cm": errors, "summary": summary}
        atomic_write(args.out, lambda p: Path(p).write_text(json.dumps(out, indent=1)))

    summary = previous.get("summary", {})
    for v, (m, y, s) in tqdm(todo, desc="paper experiments", unit="run", file=sys.stdout):
        try:
            row = run_cell(opt, m, y, s, until, series=True, **VARIANTS[v], collisions="hard")
        except Exception as e:  # a run that crashes is recorded and the grid goes on (run_cell records bad keyframes)
            row = {"box_mass": m, "robot_yaw": y, "seed": s, "until": until, "error": f"{type(e).__name__}: {e}"}
            row.update({"subtasks": [], "converged": [], "all_converged": False})
        rows.append({"variant": v, **row})
        save()
        tqdm.write(f"{v} {m:g} kg {y:+.1f} rad seed {s}: converged {row['converged']} ({row.get('wall_s', 0):.0f} s)")
    done = {_key(r) for r in rows}
    for e, (names, _) in plans.items():  # over every cell of the grid with runs: this run's and earlier ones
        cells = [c for c in cells_of(e, grid, args.seeds) if any((v, *c, until) in done for v in names)]
        summary[e] = {"until": until, "cells": cells, "variants": summarize(rows, names, cells, until)}
        path = args.out.with_name(f"{args.out.stem}_{e}.png")
        plot(e, rows, names, cells, until, path, errors if e == "contact_transfer" else None)
        for s in summary[e]["variants"]:
            pen = [p for p in s["penetration_max_robot_object_m"] if p is not None]
            print(
                f"{e:18s} {s['variant']:14s} all converged {s['all_converged']}/{s['cells']}, subtasks "
                f"{s['subtasks_converged']}, iterations {s['iterations']}, robot-object penetration max "
                f"{1000 * max(pen) if pen else float('nan'):.1f} mm"
            )
    header["wall_s_this_run"] = time.perf_counter() - t_start
    save()
    return {"header": header, "rows": rows, "summary": summary}


if __name__ == "__main__":
    main()
