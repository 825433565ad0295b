"""S2 (trolley pushing) planned from the env's reset state on the paper's grid: box mass x initial robot yaw. Per cell
the env is reset (``seed``, with its pose randomization), :func:`trolley_scenario.plan_trolley_scenario` solves the
subtasks in order (approach, pickup, carry, place, to_handle, push), each from where the previous one ended, until
one does not converge or ``--until``'s subtask is planned. Recorded per subtask: status, iterations, wall time,
nodes; for the chained plan of the converged subtasks: eq. (1) residual, stance drift, friction / CoP use, joint-
torque use (inverse dynamics against the G1 limits; for a cell the torque limits do not allow, the measured ratio
says by how much), penetration per timestep (100 Hz; max and mean per shooting node, per category), the trolley's
rear-axle lateral speed, and the env's own predicates at the chained plan's last node (kinematic replay). Cells are
written to the JSON one by one (atomically, under a file lock: runs side by side each add theirs) and a rerun skips
the cells already there (``--fresh`` redoes them).

    python benchmarks/scenarios.py [--masses 2.5 5.0 7.5] [--yaws 0 0.6 -0.6 1.2 -1.2] [--out ...]
        [--keyframes none|default|FILE] [--keyframe-terms all|base,foot,warm_start] [--contacts refined|semantic_top1]
        [--collisions hard|paper] [--holistic]

Each row records its variant (keyframes, terms, collision forms, holistic); a cell is done once per variant.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import casadi  # noqa: E402
import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import locoman  # noqa: E402
from locoman.envs import constants as c  # noqa: E402
from locoman.envs.rotations import rpy_to_quat  # noqa: E402
from locoman.io import update_json  # noqa: E402
from locoman.perception.keyframes import (  # noqa: E402
    CONTACT_SOURCES,
    KeyframeSet,
    default_keyframes,
    with_contacts,
)
from locoman.planner_agent.collision import SHAPES  # noqa: E402
from locoman.planner_agent.consistency import (  # noqa: E402
    contact_report,
    dynamics_residual,
    inverse_dynamics,
    kinematic_replay,
    support_report,
)
from locoman.planner_agent.keyframes import KeyframeTerms  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley import rear_axle_lateral_speed, rider_friction_use  # noqa: E402
from locoman.planner_agent.trolley_scenario import (  # noqa: E402
    COLLISION_SETS,
    SUBTASKS,
    chain,
    plan_trolley_scenario,
    solve_holistic,
)

# The box-support figures (support_report, rider_friction_use) are measured against this pyramid, inscribed in the
# MJCF's elliptic cone of the box on the table or the deck (WholeBodyProblem.support_mu).
SUPPORT_MU = 0.5


def _torque_use(plan) -> dict:
    """The largest joint torque of the plan's inverse dynamics over its limit, the joint and the subtask (phase
    name prefix) where it is asked for."""
    ratio = inverse_dynamics(plan).limit_ratio
    k, j = np.unravel_index(np.nanargmax(ratio), ratio.shape)
    phase = next((name for name, a, b in plan.phases if a <= k < b), "")
    return {
        "torque_use_max": float(ratio[k, j]),
        "torque_use_joint": c.JOINT_NAMES[j],
        "torque_use_phase": phase,
    }


def run_cell(
    opt: TrajectoryOptimizer,
    mass: float,
    yaw: float,
    seed: int,
    until: str = SUBTASKS[-1],
    keyframes: str = "none",
    terms: str = "all",
    collisions: str = "hard",
    contacts: str = "refined",
    series: bool = False,
    holistic: bool = False,
    held_keep_out: str = "superellipsoid",
    support_mu: float | None = None,
) -> dict:
    """One cell; ``keyframes``: "none" (the IK keyframes), "default" (the shipped set) or a keyframe file, with the
    ``terms`` (``KeyframeTerms.parse``) and its ``contacts`` (``perception.keyframes.CONTACT_SOURCES``);
    ``collisions``: ``trolley_scenario.COLLISION_SETS``. A cell whose planning raises records the error. ``series``:
    also the chained plan's node times and the deepest penetration per node interval, per category
    (``penetration_per_node``). ``holistic``: then the whole scenario as one TO (paper eq. (14),
    ``trolley_scenario.solve_holistic``) from the converged subtasks; the row's figures are its plan's (if it
    converges), ``subtask_chain`` the subtask chain's, ``holistic_solve`` the solve's (status, iterations, wall
    time, objective against the subtasks' sum; absent where the chain stopped before the push: nothing to start
    from). The row's ``holistic`` stays its variant's flag. ``held_keep_out``: the box's keep-out shape while the robot
    handles it (``plan_trolley_scenario``'s); ``support_mu``: the box's support on the table and the deck as eq. (3)'s
    patch with this pyramid (``WholeBodyProblem.support_mu``; None: off); the box-support figures are measured
    against :data:`SUPPORT_MU`."""
    env = gymnasium.make("G1Trolley-v0").unwrapped
    reset = {"box_mass": mass, "robot_yaw": yaw}
    env.reset(seed=seed, options=reset)
    guidance = {}
    if keyframes != "none":
        ks = default_keyframes("trolley") if keyframes == "default" else KeyframeSet.load(keyframes)
        guidance = {"keyframes": with_contacts(ks, contacts), "terms": KeyframeTerms.parse(terms)}
    row = {
        "box_mass": mass,
        "robot_yaw": yaw,
        "seed": seed,
        "until": until,
        **_variant(keyframes, terms, collisions, contacts, holistic, held_keep_out, support_mu),
    }
    t0 = time.perf_counter()
    try:
        results = plan_trolley_scenario(
            env,
            opt,
            subtasks=SUBTASKS[: SUBTASKS.index(until) + 1],
            collisions=collisions,
            held_keep_out=held_keep_out,
            grip={"support_mu": support_mu} if support_mu is not None else None,
            **guidance,
        )
    except ValueError as e:  # e.g. a keyframe whose contacts are not on its object
        return {**row, "error": str(e), "subtasks": [], "converged": [], "all_converged": False}
    wall = time.perf_counter() - t0
    row = {
        **row,
        "wall_s": wall,
        "subtasks": [
            {
                "name": r.name,
                "status": r.plan.solver.status,
                "iterations": r.plan.solver.iterations,
                "wall_s": r.plan.solver.wall_s,
                "nodes": r.plan.n_nodes,
                "torque_use_max": float(np.nanmax(inverse_dynamics(r.plan).limit_ratio)),
            }
            for r in results
        ],
    }
    done = [r for r in results if r.plan.solver.success]
    row["converged"] = [r.name for r in done]
    row["all_converged"] = len(done) == len(SUBTASKS)
    if not done:
        return row
    if holistic and row["all_converged"]:
        held = solve_holistic(done, opt)
        st = held[0].plan.solver
        row["holistic_solve"] = {
            "status": st.status,
            "iterations": st.iterations,
            "wall_s": st.wall_s,
            "build_s": st.build_s,
            "objective": st.objective,
            "subtask_objective": float(sum(r.plan.solver.objective for r in done)),
            "nodes": int(sum(r.plan.n_nodes for r in held)),
        }
        row["subtask_chain"] = _figures(env, opt.model, done, seed, reset)  # the warm start, for comparison
        if st.success:  # else the row's figures stay the subtask chain's
            done = held
    row["figures_of"] = "holistic" if done[0].plan.parameters.get("holistic") else "subtask_chain"
    row.update(_figures(env, opt.model, done, seed, reset, series))
    return row


def planner_header() -> dict:
    """The machine and the versions a planner benchmark ran on (its JSON's header)."""
    return {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "mujoco": mujoco.__version__,
        "locoman": locoman.__version__,
        "linear_solver": "mumps",
    }


def _figures(env, model, done: list, seed: int, reset: dict, series: bool = False) -> dict:
    """The consistency figures of the chained plan of ``done`` (converged subtask results), and the env's own
    predicates at its last node (kinematic replay); ``series``: also the node times and the deepest penetration per
    node interval."""
    plan = chain(done)
    rep = contact_report(plan, model, 0.4)
    env.reset(seed=seed, options=reset)
    pen = kinematic_replay(env, plan)
    row = {
        "chained_nodes": plan.n_nodes,
        "chained_duration_s": float(plan.t[-1]),
        "dynamics_residual": dynamics_residual(plan, model),
        "sole_drift_m": rep.sole_drift,
        "friction_use": rep.friction_use,
        "cop_use": rep.cop_use,
        **_torque_use(plan),
        **{f"penetration_max_{k}_m": float(v.max()) for k, v in pen.per_sample.items()},
        **{f"penetration_avg_{k}_m": v for k, v in pen.mean.items()},
    }
    if series:
        row["node_t_s"] = plan.t.tolist()
        row["penetration_per_node_m"] = {k: v.tolist() for k, v in pen.per_node.items()}
    # the box on the table and on the deck
    supports = [use for r in done for use in support_report(r.plan, SUPPORT_MU).values()]
    if supports:
        row["box_support_friction_use"] = max(f for f, _ in supports)
        row["box_support_cop_use"] = max(cop for _, cop in supports)
    push = [r for r in done if r.problem.trolleys]
    if push:
        t = push[-1].problem.trolleys[0]
        X = np.array(push[-1].plan.parameters["trolley_state"][t.name])[:, :6]
        row["trolley_lateral_speed_max_m_s"] = float(np.abs(rear_axle_lateral_speed(t.model, X)).max())
        placed = next(r for r in done if r.name == "place")
        box = next(iter(placed.plan.objects))  # where the place left the box, in the chassis frame
        cy, sy = np.cos(t.x0[2]), np.sin(t.x0[2])
        at = np.array([[cy, sy], [-sy, cy]]) @ (placed.plan.objects[box][-1, :2] - np.asarray(t.x0[:2]))
        mu = SUPPORT_MU
        row["box_on_deck_friction_use"] = rider_friction_use(X, push[-1].plan.t, tuple(at), mu)
    objects = {n: np.concatenate([x[-1, :3], rpy_to_quat(x[-1, 3:])]) for n, x in plan.objects.items()}
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[-1])[0], objects)
    ev = env.evaluate()
    row["flags_at_end"], row["success_at_end"] = {k: float(v) for k, v in ev["flags"].items()}, bool(ev["success"])
    return row


def _variant(
    keyframes: str,
    terms: str,
    collisions: str,
    contacts: str = "refined",
    holistic: bool = False,
    held_keep_out: str = "superellipsoid",
    support_mu: float | None = None,
) -> dict:
    guided = keyframes != "none"
    return {
        "keyframes": keyframes,
        "keyframe_terms": terms if guided else "none",
        "contacts": contacts if guided else "none",
        "collisions": collisions,
        "holistic": holistic,
        "held_keep_out": held_keep_out,
        "support_mu": support_mu,
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--masses", type=float, nargs="+", default=[2.5, 5.0, 7.5], help="box masses [kg]")
    ap.add_argument("--yaws", type=float, nargs="+", default=[0.0, 0.6, -0.6, 1.2, -1.2], help="robot yaws [rad]")
    ap.add_argument("--seed", type=int, default=0, help="reset seed (pose randomization)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "scenarios.json")
    ap.add_argument("--fresh", action="store_true", help="redo the cells already in --out (their rows are replaced)")
    ap.add_argument("--until", default=SUBTASKS[-1], choices=SUBTASKS, help="the last subtask planned per cell")
    ap.add_argument("--keyframes", default="none", help="none (IK keyframes), default (the shipped set) or a file")
    ap.add_argument("--keyframe-terms", default="all", help="with --keyframes: base,foot,warm_start | all | none")
    ap.add_argument("--collisions", default="hard", choices=COLLISION_SETS, help="the collision forms")
    ap.add_argument("--contacts", default="refined", choices=CONTACT_SOURCES, help="with --keyframes: their contacts")
    ap.add_argument("--holistic", action="store_true", help="then the holistic solve (eq. 14) from the subtasks")
    ap.add_argument(
        "--held-keep-out", default="superellipsoid", choices=SHAPES, help="the held box's keep-out shape (eq. 11)"
    )
    ap.add_argument(
        "--support-mu",
        type=float,
        default=None,
        help="the box's support as eq. (3)'s patch with this friction pyramid (default: off, an upward force and a yaw "
        "moment)",
    )
    args = ap.parse_args(argv)
    variant = _variant(
        args.keyframes,
        args.keyframe_terms,
        args.collisions,
        args.contacts,
        args.holistic,
        args.held_keep_out,
        args.support_mu,
    )
    rows = _rows(args.out)
    header = {**planner_header(), "subtasks": list(SUBTASKS)}
    opt = TrajectoryOptimizer(G1Symbolic())  # one optimizer: solvers are reused across cells of one structure
    cells = [(m, y) for m in args.masses for y in args.yaws]
    for mass, yaw in tqdm(cells, desc="S2 cells", file=sys.stdout):
        cell = lambda r, mass=mass, yaw=yaw: (  # noqa: E731
            r["box_mass"] == mass and r["robot_yaw"] == yaw and r["seed"] == args.seed and _same(r, variant)
        )
        if not args.fresh and any(cell(r) for r in _rows(args.out)):
            continue  # resume: done in an earlier (or a concurrent) run
        row = run_cell(
            opt,
            mass,
            yaw,
            args.seed,
            args.until,
            args.keyframes,
            args.keyframe_terms,
            args.collisions,
            args.contacts,
            holistic=args.holistic,
            held_keep_out=args.held_keep_out,
            support_mu=args.support_mu,
        )
        rows = _record(args.out, header, row, cell)
        r = row
        tqdm.write(
            f"{mass} kg, yaw {yaw}: converged {r['converged']} ({r.get('wall_s', 0.0):.0f} s) {r.get('error', '')}"
        )
    for r in rows:
        print(summary_line(r))
    return {"header": header, "rows": rows}


def _rows(path: Path) -> list[dict]:
    return json.loads(path.read_text())["rows"] if path.exists() else []


def summary_line(r: dict) -> str:
    """One line per row for the terminal: the cell, its variant, each subtask's status, where the chain stopped, and
    the holistic solve where one ran."""
    head = f"{r['box_mass']:4.1f} kg {r['robot_yaw']:+.1f} rad | {_variant_label(r)} | "
    if "error" in r:
        return head + f"error: {r['error']}"
    subtasks = (f"{s['name']} {s['status']} ({s['iterations']} it, {s['wall_s']:.0f} s)" for s in r["subtasks"])
    line = head + ", ".join(subtasks)
    if not r["all_converged"]:
        line += f" | stopped at {r['subtasks'][-1]['name']}"
    if h := r.get("holistic_solve"):
        line += (
            f" | holistic {h['status']} ({h['iterations']} it, {h['wall_s']:.0f} s), objective {h['objective']:.6g}"
            f" (subtasks {h['subtask_objective']:.6g})"
        )
    return line


def _record(path: Path, header: dict, row: dict, same_cell) -> list[dict]:
    """Add ``row`` to the JSON at ``path`` in place of the rows ``same_cell`` matches, under a file lock and
    atomically: runs side by side (e.g. one per box mass, on a machine with cores to spare) each add their cells to
    the file as they finish. Returns the file's rows."""
    out = update_json(
        path, lambda old: {"header": header, "rows": [r for r in old.get("rows", []) if not same_cell(r)] + [row]}
    )
    return out["rows"]


def markdown_rows(rows: list[dict]) -> list[str]:
    """The README's S2 table rows of ``rows`` (one per cell and variant): subtasks, chained plan, figures; a cell
    solved holistically gets two, its subtask chain's figures and then the holistic plan's."""
    out = []
    for r in sorted(rows, key=lambda r: (r["box_mass"], abs(r["robot_yaw"]), -r["robot_yaw"])):
        if "error" in r or not r.get("converged"):
            continue
        if r.get("figures_of") == "holistic" and "subtask_chain" in r:  # the chain first, as it was solved
            out += markdown_rows([{**r, **r["subtask_chain"], "holistic_solve": None, "figures_of": "subtask_chain"}])
        subtasks = "; ".join(
            f"{s['name']} {'ok' if s['status'] == 'Solve_Succeeded' else s['status']} ({s['iterations']}, "
            f"{s['wall_s']:.0f} s)"
            for s in r["subtasks"]
        )
        h = r.get("holistic_solve")
        solve = f"{subtasks} (cell {r['wall_s']:.0f} s)"
        if not r["all_converged"]:  # the figures are the converged subtasks' chain
            last = r["subtasks"][-1]
            solve += (
                f"; stopped at {last['name']}, whose last iterate asks {last['torque_use_max']:.2f} times a torque "
                f"limit; the figures are of {', '.join(r['converged'])}"
            )
        if h:  # the subtasks are on the chain's row above
            solve = (
                f"from the subtask plans above: **holistic** {h['status']} ({h['iterations']}, {h['wall_s']:.0f} s), "
                f"objective {h['objective']:.5g} vs {h['subtask_objective']:.5g}"
            )
        pen = ", ".join(
            f"{k.replace('_', '-')} {1000 * r[f'penetration_max_{k}_m']:.1f} "
            f"({1000 * r[f'penetration_avg_{k}_m']:.1f}) mm"
            for k in ("robot_object", "robot_environment", "self")
        )
        lateral = 100 * r.get("trolley_lateral_speed_max_m_s", float("nan"))
        label = " (holistic)" if r.get("figures_of") == "holistic" else ""
        if r.get("held_keep_out", "superellipsoid") != "superellipsoid":
            label += f", held box {r['held_keep_out']}"
        if r.get("support_mu") is not None:
            label += f", box support eq. (3) mu {r['support_mu']:g}"
        use = f"{r['friction_use']:.2f} / {r['cop_use']:.2f}"
        if "box_support_friction_use" in r:  # the box on the table and the deck; riding the pushed deck
            use += f"; box {r['box_support_friction_use']:.2f} / {r['box_support_cop_use']:.2f}"
        if "box_on_deck_friction_use" in r:
            use += f", pushed {r['box_on_deck_friction_use']:.2f}"
        flags = r["flags_at_end"]
        ends = "".join(f"{k}, " for k in ("box_on_trolley", "trolley_grasped") if flags.get(k))
        out.append(
            f"| {r['box_mass']:.1f} kg, {r['robot_yaw']:+.1f} rad{label} "
            f"| {solve} | {r['chained_nodes']}, {r['chained_duration_s']:.1f} s | {r['dynamics_residual']:.1e} "
            f"| {1000 * r['sole_drift_m']:.1f} mm | {use} "
            f"| {r['torque_use_max']:.2f}{_torque_where(r)} | {pen} | {lateral:.2f} cm/s "
            f"| {ends}trolley_pushed {flags.get('trolley_pushed', 0.0):.2f} m; success {r['success_at_end']} |"
        )
    return out


def _torque_where(row: dict) -> str:
    """The joint and phase of the row's largest torque use, where it exceeds the limit (none in older rows)."""
    if row["torque_use_max"] <= 1.0 or "torque_use_joint" not in row:
        return ""
    return f" ({row['torque_use_joint'].removesuffix('_joint')}, {row['torque_use_phase']})"


def _variant_label(row: dict) -> str:
    v = {k: row.get(k, d) for k, d in _variant("none", "all", "hard").items()}
    return ", ".join(f"{k} {x}" for k, x in v.items())


def _same(row: dict, variant: dict) -> bool:
    """Whether ``row`` was planned with ``variant`` (rows from before variants existed: no keyframes, hard)."""
    return all(row.get(k, _variant("none", "all", "hard")[k]) == v for k, v in variant.items())


if __name__ == "__main__":
    main()
