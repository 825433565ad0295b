"""S1 (basket retrieval) planned from the env's reset over the paper's grid: ``basket_scenario.plan_basket_scenario``.

Per cell (box mass x robot yaw, reset seed, poses unrandomized by default; the planner guided by perception's
keyframes with ``--keyframes default`` (the shipped set) or a ``locoman perceive`` file, the terms and contact source
as ``locoman plan`` takes them; ``none``, the default: the planner's own IK keyframes): each subtask's status,
iterations and wall time; for the chain of the converged subtasks, eq. (1)'s residual, the penetration per 100 Hz
sample (max, where it is, and the paper's sum per shooting node), the largest joint torque as a share of its motor's
limit by inverse dynamics (and which joint, in which phase), the pelvis's lowest height, and the env's predicates at
the plan's end (kinematic replay). Resumable (cells already in ``--out`` are skipped; runs side by side share the
file).

    python benchmarks/s1.py [--masses 2.5 5.0] [--yaws 0.0 0.6 1.2] [--until place] [--out FILE.json] [--fresh]
        [--keyframes none|default|FILE] [--keyframe-terms base,foot,warm_start] [--contacts refined|semantic_top1]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from locoman.envs import constants as c  # noqa: E402
from locoman.envs.rotations import rpy_to_quat  # noqa: E402
from locoman.perception.keyframes import CONTACT_SOURCES, KeyframeSet, default_keyframes, with_contacts  # noqa: E402
from locoman.planner_agent.basket_scenario import SUBTASKS, plan_basket_scenario  # noqa: E402
from locoman.planner_agent.consistency import dynamics_residual, inverse_dynamics, kinematic_replay  # noqa: E402
from locoman.planner_agent.keyframes import KeyframeTerms  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley_scenario import chain  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from scenarios import _record, _rows, planner_header  # noqa: E402


def guidance(keyframes: str, terms: str, contacts: str) -> dict:
    """``plan_basket_scenario``'s ``keyframes`` and ``terms`` for the command line's choices ({} for ``none``)."""
    if keyframes == "none":
        return {}
    ks = default_keyframes("basket_retrieval") if keyframes == "default" else KeyframeSet.load(keyframes)
    return {"keyframes": with_contacts(ks, contacts), "terms": KeyframeTerms.parse(terms)}


def run_cell(
    opt: TrajectoryOptimizer, mass: float, yaw: float, seed: int, until: str, randomize: bool, guide: dict, tag: str
) -> dict:
    reset = {"box_mass": mass, "robot_yaw": yaw, "randomize_poses": randomize}
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=seed, options=reset)
    t0 = time.perf_counter()
    results = plan_basket_scenario(env, opt, subtasks=SUBTASKS[: SUBTASKS.index(until) + 1], **guide)
    row = {
        "box_mass": mass,
        "robot_yaw": yaw,
        "seed": seed,
        "randomize_poses": randomize,
        "until": until,
        "keyframes": tag,
        "wall_s": time.perf_counter() - t0,
        "subtasks": [
            {
                "name": r.name,
                "status": r.plan.solver.status,
                "iterations": r.plan.solver.iterations,
                "wall_s": r.plan.solver.wall_s,
            }
            for r in results
        ],
    }
    done = [r for r in results if r.plan.solver.success]
    row["all_converged"] = len(done) == len(results) == SUBTASKS.index(until) + 1
    if not done:
        return row
    plan = chain(done)
    env.reset(seed=seed, options=reset)
    pen = kinematic_replay(env, plan)
    tq = inverse_dynamics(plan)
    ratio = tq.limit_ratio[1:]
    node, joint = np.unravel_index(int(np.nanargmax(ratio)), ratio.shape)
    phase = next((name for name, a, b in plan.phases if a <= node + 1 < b), "")
    env.reset(seed=seed, options=reset)
    objects = {n: np.concatenate([x[-1, :3], rpy_to_quat(x[-1, 3:])]) for n, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[-1])[0], objects)
    ev = env.evaluate()
    row.update(
        {
            "nodes": plan.n_nodes,
            "duration_s": float(plan.t[-1]),
            "residual": dynamics_residual(plan, opt.model),
            "penetration_max_m": {k: float(v.max()) for k, v in pen.per_sample.items()},
            "penetration_max_at": {
                k: _where(plan, float(pen.t_sample[int(np.argmax(v))])) for k, v in pen.per_sample.items()
            },
            "penetration_mean_per_node_m": dict(pen.mean),
            "torque_ratio": float(ratio[node, joint]),
            "torque_joint": c.JOINT_NAMES[joint],
            "torque_phase": phase,
            "pelvis_min_m": float(plan.q[:, 2].min()),
            "flags": {k: float(v) for k, v in ev["flags"].items()},
            "success": bool(ev["success"]),
        }
    )
    return row


def _where(plan, t: float) -> str:
    """``"subtask/phase t s"``: the phase of ``plan`` that holds time ``t`` [s]."""
    phase = next((name for name, a, b in plan.phases if plan.t[a] <= t <= plan.t[min(b, plan.n_nodes - 1)]), "")
    return f"{phase} {t:.2f} s"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--masses", type=float, nargs="+", default=[2.5, 5.0], help="box masses [kg] (the paper's S1)")
    ap.add_argument("--yaws", type=float, nargs="+", default=[0.0, 0.6, 1.2], help="robot yaws [rad] (the paper's)")
    ap.add_argument("--seed", type=int, default=0, help="reset seed")
    ap.add_argument("--randomize", action="store_true", help="the reset's pose randomization on")
    ap.add_argument("--until", default=SUBTASKS[-1], choices=SUBTASKS, help="the last subtask planned per cell")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "s1.json")
    ap.add_argument("--fresh", action="store_true", help="redo the cells already in --out")
    ap.add_argument(
        "--keyframes", default="none", help="none (the IK keyframes), default (the shipped set) or a keyframes JSON"
    )
    ap.add_argument("--keyframe-terms", default="all", help="with --keyframes: base, foot, warm_start (comma list)")
    ap.add_argument("--contacts", default="refined", choices=CONTACT_SOURCES, help="with --keyframes")
    args = ap.parse_args(argv)
    header = {**planner_header(), "subtasks_planned": list(SUBTASKS)}
    opt = TrajectoryOptimizer(G1Symbolic())
    guide = guidance(args.keyframes, args.keyframe_terms, args.contacts)
    tag = "none" if not guide else f"{args.keyframes}; {args.keyframe_terms}; {args.contacts}"
    rows = _rows(args.out)
    for mass, yaw in tqdm([(m, y) for m in args.masses for y in args.yaws], desc="S1 cells", file=sys.stdout):
        key = (mass, yaw, args.seed, args.randomize, args.until, tag)

        def cell(r, key=key):
            return (
                r["box_mass"],
                r["robot_yaw"],
                r["seed"],
                r["randomize_poses"],
                r["until"],
                r.get("keyframes", "none"),
            ) == key

        if not args.fresh and any(cell(r) for r in _rows(args.out)):
            continue  # resume
        row = run_cell(opt, mass, yaw, args.seed, args.until, args.randomize, guide, tag)
        rows = _record(args.out, header, row, cell)
        tqdm.write(f"{mass} kg, yaw {yaw}: {[(s['name'], s['status']) for s in row['subtasks']]} {row['wall_s']:.0f} s")
    for r in rows:
        print(markdown_row(r))
    return {"header": header, "rows": rows}


def markdown_row(r: dict) -> str:
    """The README table's row of a cell."""
    subtasks = "; ".join(
        f"{s['name']} {s['status'].replace('Solve_Succeeded', 'ok')} ({s['iterations']}, {s['wall_s']:.0f} s)"
        for s in r["subtasks"]
    )
    guided = "" if r.get("keyframes", "none") == "none" else f" ({r['keyframes']})"
    if "nodes" not in r:
        return f"| {r['box_mass']} kg, {r['robot_yaw']:+.1f} rad{guided} | {subtasks} | - | - | - | - | - | - |"
    pm, pn = r["penetration_max_m"], r["penetration_mean_per_node_m"]
    pen = ", ".join(f"{k.replace('_', '-')} {1000 * pm[k]:.1f} ({1000 * pn[k]:.1f}) mm" for k in pm)
    flags = ", ".join(k for k, v in r["flags"].items() if v)
    return (
        f"| {r['box_mass']} kg, {r['robot_yaw']:+.1f} rad{guided} | {subtasks} (cell {r['wall_s']:.0f} s) | "
        f"{r['nodes']}, {r['duration_s']:.1f} s | {r['residual']:.1e} | {pen} | {r['torque_ratio']:.2f} "
        f"({r['torque_joint']}, {r['torque_phase']}) | {r['pelvis_min_m']:.2f} m | {flags or 'none'}; "
        f"success {r['success']} |"
    )


if __name__ == "__main__":
    main()
