"""Solver speed: the engine before the speed work, casadi's SX virtual machine now, and compiled C, side by side.

Engines (:class:`locoman.planner_agent.transcription.Engine`): ``baseline`` is ``BASELINE_ENGINE``, the engine as
issue 13 measured it (SX VM, no merged subexpressions, plain Hessian, MUMPS's automatic ordering, one BLAS thread
per core); ``vm`` is today's default SX engine (merged subexpressions, symmetric Hessian, QAMD, one BLAS thread);
``compiled`` the same expressions as C. For each primitive: baseline and vm solves (median of ``--repeats``), one
cold compiled solve (empty cache: code generation and gcc in the build time), then warm compiled solves, each in a
new Python process that loads the libraries from the disk cache (median of ``--repeats``). Reported per engine:
wall time of the solve call [s] (problem construction excluded), build [s], IPOPT [s], iterations, seconds per
iteration, objective, and IPOPT's time split per iteration between evaluating the NLP's functions and derivatives
(casadi's timers) and the rest (MUMPS's factorizations and solves, bookkeeping); the speed-ups per iteration of
compiled over vm (whole, and of the evaluations alone) and over baseline, and the most a faster evaluation could
give per iteration (vm's iteration over its part without evaluations); the relative objective
difference between the engines and whether their iteration counts agree. The cache is a fresh temporary directory
unless ``--cache-dir`` is given (it sets ``LOCOMAN_CACHE_DIR``). Writes JSON atomically.

    python benchmarks/solver_speed.py [--primitives walk pickup step_up] [--repeats 3]
    python benchmarks/solver_speed.py --s2-only [--s2-engines baseline vm compiled_cold compiled_warm]
    python benchmarks/solver_speed.py --linear-solvers --cache-dir ~/.cache/locoman/compiled

``--same-optimizer N`` instead solves each primitive N times on one optimizer per engine (vm and compiled; its NLP
built once, as an evaluation grid reuses it) and reports each solve's seconds per iteration, evaluations and the
rest apart: whether repeated solves in one process slow down (``--repeats`` such sequences, each on a new
optimizer, and the median of their last-over-second ratios; default 1 here). It writes only those rows (default
``results/solver_speed_same_optimizer.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi

import locoman
from locoman.io import atomic_write
from locoman.planner_agent import codegen
from locoman.planner_agent.model import G1Symbolic
from locoman.planner_agent.primitives import pickup_from_scenario, step_up_from_scenario, walk_problem
from locoman.planner_agent.problem import TrajectoryOptimizer
from locoman.planner_agent.transcription import BASELINE_ENGINE, Engine

PRIMITIVES = ("walk", "pickup", "step_up")
ENGINES = {
    "baseline": BASELINE_ENGINE,
    "vm": Engine(),
    "compiled": Engine(compiled=True),
    "fatrop": Engine(solver="fatrop"),
    # The same with each fixed variable (start state, final velocity, swing feet's zero wrenches) given 2 mm of room:
    # Fatrop makes lb = ub bounds equality constraints of its stages.
    "fatrop_widened": Engine(solver="fatrop", fixed_width=2e-3),
}
FATROP_MAX_ITER = 100
# IPOPT's linear solvers that this casadi build loads (MUMPS, its default, and SPRAL; the HSL and Pardiso ones need
# libraries that are not on the package index), each under the compiled engine: ``--linear-solvers``.
LINEAR_SOLVERS = {"mumps": "compiled", "spral": "compiled_spral"}
ENGINES["compiled_spral"] = Engine(compiled=True, ipopt=(("linear_solver", "spral"),))


def _problem(name: str, model: G1Symbolic):
    """The primitive's problem as ``locoman plan --primitive NAME`` builds it on shipped defaults."""
    if name == "walk":
        return walk_problem(model, distance=1.5, turn=0.6)
    import gymnasium

    if name == "pickup":
        env = gymnasium.make("G1Trolley-v0").unwrapped
        env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
        return pickup_from_scenario(env, model, avoid_collisions=True)
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    return step_up_from_scenario(env, model)


def _solve(name: str, model: G1Symbolic, engine: str, max_iter: int = 300, optimizer=None) -> dict:
    """One solve of primitive ``name`` with ``optimizer`` (None: a new one of ``engine``, nothing built in memory)."""
    problem = _problem(name, model)
    t0 = time.perf_counter()
    stats = (optimizer or TrajectoryOptimizer(model, ENGINES[engine])).solve(problem, max_iter=max_iter).solver
    return {
        "wall_s": time.perf_counter() - t0,
        "build_s": stats.build_s,
        "ipopt_s": stats.solve_s,
        "iterations": stats.iterations,
        "s_per_iteration": stats.solve_s / max(stats.iterations, 1),
        "objective": stats.objective,
        "status": stats.status,
        "violation": stats.constraint_violation,
        # IPOPT's time split: evaluating the NLP's functions and derivatives (what compiling changes), the rest
        # (its linear algebra, MUMPS, and bookkeeping)
        "eval_s": stats.eval_s,
        "eval_s_per_iteration": stats.eval_s / max(stats.iterations, 1),
        "other_s_per_iteration": (stats.solve_s - stats.eval_s) / max(stats.iterations, 1),
    }


def _warm(name: str) -> dict:
    """A compiled solve in a new process (this script with ``--warm-one``): only the disk cache is shared."""
    done = subprocess.run(
        [sys.executable, __file__, "--warm-one", name], capture_output=True, text=True, check=True, env=os.environ
    )
    return json.loads(done.stdout.strip().split("\n")[-1])


def _median(rows: list[dict]) -> dict:
    rows = sorted(rows, key=lambda r: r["wall_s"])
    return {**rows[len(rows) // 2], "repeats": len(rows), "wall_s_all": [r["wall_s"] for r in rows]}


def run(name: str, model: G1Symbolic, repeats: int = 3, fatrop: bool = False) -> dict:
    """baseline and vm (median of ``repeats``, interleaved), compiled cold (once), compiled warm (median of
    ``repeats`` new processes)."""
    runs = {"baseline": [], "vm": []}
    for _ in range(repeats):
        for engine in runs:
            runs[engine].append(_solve(name, model, engine))
    row = {"primitive": name, **{k: _median(v) for k, v in runs.items()}}
    n0, b0 = codegen.counters["compiled"], len(codegen.builds)
    cold = _solve(name, model, "compiled")
    cold["compiler_runs"] = codegen.counters["compiled"] - n0
    cold["compiles"] = [b._asdict() for b in codegen.builds[b0:]]  # name, C size [bytes], gcc time [s]
    row["compiled_cold"] = cold
    row["compiled_warm"] = _median([_warm(name) for _ in range(repeats)])
    warm, vm, base = row["compiled_warm"], row["vm"], row["baseline"]
    row["speedup_per_iteration"] = vm["s_per_iteration"] / warm["s_per_iteration"]
    row["speedup_per_iteration_vs_baseline"] = base["s_per_iteration"] / warm["s_per_iteration"]
    row["eval_speedup_per_iteration"] = vm["eval_s_per_iteration"] / warm["eval_s_per_iteration"]
    # The most any evaluation speed-up can give per iteration: vm's iteration without its evaluations.
    row["speedup_bound_per_iteration"] = vm["s_per_iteration"] / vm["other_s_per_iteration"]
    row["objective_rel_diff"] = abs(warm["objective"] - vm["objective"]) / abs(vm["objective"])
    row["objective_rel_diff_vs_baseline"] = abs(warm["objective"] - base["objective"]) / abs(base["objective"])
    row["same_iterations"] = warm["iterations"] == vm["iterations"] == cold["iterations"]
    row["same_iterations_as_baseline"] = warm["iterations"] == base["iterations"]
    if fatrop:  # one run each, capped: they do not converge
        for engine in ("fatrop", "fatrop_widened"):
            row[engine] = {**_solve(name, model, engine, FATROP_MAX_ITER), "max_iter": FATROP_MAX_ITER}
    return row


def run_linear_solvers(name: str, model: G1Symbolic, repeats: int) -> dict:
    """Primitive ``name`` on the compiled engine with each of :data:`LINEAR_SOLVERS` (median of ``repeats``,
    interleaved; the libraries from the disk cache): IPOPT's time per iteration outside the evaluations is its
    linear algebra."""
    runs = {solver: [] for solver in LINEAR_SOLVERS}
    for _ in range(repeats):
        for solver, engine in LINEAR_SOLVERS.items():
            runs[solver].append(_solve(name, model, engine))
    return {"primitive": name, **{k: _median(v) for k, v in runs.items()}}


def run_same_optimizer(name: str, model: G1Symbolic, solves: int, repeats: int = 1) -> dict:
    """``solves`` solves of primitive ``name`` on one optimizer per engine (vm, compiled), each row as
    :func:`_solve`'s; and the last solve's evaluation time per iteration over the second's (the first includes the
    NLP's build). With ``repeats`` > 1 the whole sequence is run that many times, each on a new optimizer: the rows
    of the first under ``vm`` / ``compiled``, every sequence under ``vm_runs`` / ``compiled_runs``, the growth of
    each in ``*_eval_growths`` and their median in ``*_eval_growth``."""
    row = {"primitive": name}
    for engine in ("vm", "compiled"):
        sequences = []
        for _ in range(repeats):
            opt = TrajectoryOptimizer(model, ENGINES[engine])
            sequences.append([_solve(name, model, engine, optimizer=opt) for _ in range(solves)])
        row[engine] = sequences[0]
        if repeats > 1:
            row[f"{engine}_runs"] = sequences
        if solves >= 3:
            growths = [runs[-1]["eval_s_per_iteration"] / runs[1]["eval_s_per_iteration"] for runs in sequences]
            row[f"{engine}_eval_growth"] = float(statistics.median(growths))
            if repeats > 1:
                row[f"{engine}_eval_growths"] = growths
    return row


S2_SUBTASKS = ("approach", "pickup", "carry", "place", "to_handle", "push")  # the whole scenario


S2_ENGINES = ("baseline", "vm", "compiled_cold", "compiled_warm")


def run_s2(model: G1Symbolic, mass: float, yaw: float, seed: int, engines=S2_ENGINES) -> dict:
    """One S2 cell (``benchmarks/scenarios.py``'s subtask chain from the env's reset state, :data:`S2_SUBTASKS`)
    with each of ``engines`` (:data:`S2_ENGINES`), one run each: per subtask status, iterations and wall time [s],
    and the cell's wall time. ``compiled_cold`` starts from the benchmark's cache (fresh unless ``--cache-dir``):
    its wall time includes generating and compiling each subtask's node functions; ``compiled_warm`` then solves
    the cell again with a new optimizer that loads them from that cache."""
    import gymnasium

    from locoman.planner_agent.trolley_scenario import plan_trolley_scenario

    row = {"box_mass": mass, "robot_yaw": yaw, "seed": seed, "subtasks": list(S2_SUBTASKS)}
    for engine in engines:
        env = gymnasium.make("G1Trolley-v0").unwrapped
        env.reset(seed=seed, options={"box_mass": mass, "robot_yaw": yaw})
        t0 = time.perf_counter()
        optimizer = TrajectoryOptimizer(model, ENGINES[engine.removesuffix("_cold").removesuffix("_warm")])
        results = plan_trolley_scenario(env, optimizer, subtasks=S2_SUBTASKS)
        row[engine] = {
            "wall_s": time.perf_counter() - t0,
            "subtasks": [
                {"name": r.name, "status": r.plan.solver.status, "iterations": r.plan.solver.iterations,
                 "wall_s": r.plan.solver.wall_s, "objective": r.plan.solver.objective}
                for r in results
            ],
        }  # fmt: skip
    for engine in engines[1:]:
        row[f"speedup_{engine}"] = row[engines[0]]["wall_s"] / row[engine]["wall_s"]
    return row


def markdown_rows(rows: list[dict]) -> list[str]:
    """The README's table rows of :func:`run`'s rows: per engine wall time (build / IPOPT), iterations, seconds per
    iteration; the compiled engine's speed-ups per iteration over vm (whole, evaluations only) and the bound."""

    def cell(e: dict) -> str:
        return (
            f"{e['wall_s']:.1f} ({e['build_s']:.1f} / {e['ipopt_s']:.1f}), {e['iterations']} it, "
            f"{e['s_per_iteration']:.3f} s ({e['eval_s_per_iteration']:.3f} evaluating)"
        )

    out = []
    for r in rows:
        engines = (r[k] for k in ("baseline", "vm", "compiled_cold", "compiled_warm"))
        out.append(
            f"| {r['primitive']} | " + " | ".join(cell(e) for e in engines) + f" | {r['speedup_per_iteration']:.2f}x"
            f" / {r['eval_speedup_per_iteration']:.2f}x / {r['speedup_bound_per_iteration']:.2f}x"
            f" | {r['speedup_per_iteration_vs_baseline']:.2f}x |"
        )
    return out


def _write(path: Path, out: dict) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=2) + "\n"))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--primitives", nargs="+", default=list(PRIMITIVES), choices=PRIMITIVES)
    ap.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="solves per engine, median reported (cold: one; default 3); with --same-optimizer, sequences (default 1)",
    )
    ap.add_argument("--cache-dir", type=Path, default=None, help="compiled-library cache (default: a fresh one)")
    ap.add_argument("--out", type=Path, default=None, help="JSON (default: results/solver_speed.json)")
    ap.add_argument("--same-optimizer", type=int, default=0, metavar="N", help="only N solves on one optimizer each")
    ap.add_argument(
        "--fatrop",
        nargs="*",
        default=["walk"],
        choices=PRIMITIVES,
        help=f"primitives also solved with Fatrop (SX engine, at most {FATROP_MAX_ITER} iterations; default: walk)",
    )
    ap.add_argument(
        "--s2",
        nargs=3,
        type=float,
        metavar=("MASS", "YAW", "SEED"),
        default=[5.0, 0.6, 0],
        help="the S2 cell timed with --s2-engines (box mass [kg], robot yaw [rad], reset seed)",
    )
    ap.add_argument("--no-s2", action="store_true", help="skip the S2 cell")
    ap.add_argument(
        "--s2-only", action="store_true", help="only the S2 cell (default JSON: results/solver_speed_s2.json)"
    )
    ap.add_argument("--s2-engines", nargs="+", default=list(S2_ENGINES), choices=S2_ENGINES, help="the S2 cell's")
    ap.add_argument(
        "--linear-solvers", action="store_true", help="only IPOPT's linear solvers (JSON: solver_speed_linear.json)"
    )
    ap.add_argument("--warm-one", choices=PRIMITIVES, help=argparse.SUPPRESS)  # one warm solve, JSON on stdout
    args = ap.parse_args(argv)
    if args.s2_only and args.no_s2:
        ap.error("--s2-only and --no-s2 exclude each other")
    if args.repeats is None:
        args.repeats = 1 if args.same_optimizer else 3
    if args.warm_one:
        n0 = codegen.counters["compiled"]
        row = _solve(args.warm_one, G1Symbolic(), "compiled")
        print(json.dumps({**row, "compiler_runs": codegen.counters["compiled"] - n0}))
        return row
    os.environ[codegen.CACHE_ENV] = str(args.cache_dir or tempfile.mkdtemp(prefix="locoman-cache-"))
    options = codegen.CompileOptions()
    cc = subprocess.run([options.compiler, "--version"], capture_output=True, text=True).stdout.split("\n")[0]
    header = {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": sys.version.split()[0],
        "casadi": casadi.__version__,
        "locoman": locoman.__version__,
        "compiler": cc,
        "flags": " ".join(options.flags),
        "chunk": options.chunk,
        "cache_dir": os.environ[codegen.CACHE_ENV],
        "engines": {k: repr(v) for k, v in ENGINES.items()},
        "repeats": args.repeats,
    }
    print("# solver_speed  " + "  ".join(f"{k}={v}" for k, v in header.items() if k != "engines"))
    model = G1Symbolic()
    results = Path(__file__).parent / "results"
    if args.linear_solvers:
        rows = [run_linear_solvers(p, model, args.repeats) for p in args.primitives]
        for r in rows:
            for solver in LINEAR_SOLVERS:
                e = r[solver]
                print(
                    f"{r['primitive']:10} {solver:6} {e['status']} {e['iterations']} it, {e['s_per_iteration']:.4f} s "
                    f"per iteration ({e['eval_s_per_iteration']:.4f} evaluating, {e['other_s_per_iteration']:.4f} "
                    f"the rest), objective {e['objective']:.6f}"
                )
        out = {"header": header, "linear_solvers": rows}
        _write(args.out or results / "solver_speed_linear.json", out)
        return out
    if args.same_optimizer:
        header["same_optimizer"] = args.same_optimizer
        rows = [run_same_optimizer(p, model, args.same_optimizer, args.repeats) for p in args.primitives]
        for r in rows:
            for engine in ("vm", "compiled"):
                per = ", ".join(f"{e['eval_s_per_iteration']:.4f}/{e['other_s_per_iteration']:.4f}" for e in r[engine])
                print(f"{r['primitive']:10} {engine:9} eval/other s per iteration, solve by solve: {per}")
                if f"{engine}_eval_growth" in r:
                    growths = r.get(f"{engine}_eval_growths", [r[f"{engine}_eval_growth"]])
                    print(f"{'':10} {engine:9} last/second evaluation per iteration: median "
                          f"{r[f'{engine}_eval_growth']:.2f} of {', '.join(f'{g:.2f}' for g in growths)}")  # fmt: skip
        out = {"header": header, "same_optimizer": rows}
        _write(args.out or results / "solver_speed_same_optimizer.json", out)
        return out
    rows = [] if args.s2_only else [run(p, model, args.repeats, p in args.fatrop) for p in args.primitives]
    print(f"{'primitive':10} {'engine':14} {'wall_s':>8} {'build_s':>8} {'ipopt_s':>8} {'iter':>5} {'s/iter':>7}")
    for r in rows:
        for engine in ("baseline", "vm", "compiled_cold", "compiled_warm", "fatrop", "fatrop_widened"):
            if engine not in r:
                continue
            e = r[engine]
            print(
                f"{r['primitive']:10} {engine:14} {e['wall_s']:8.2f} {e['build_s']:8.2f} {e['ipopt_s']:8.2f} "
                f"{e['iterations']:5d} {e['s_per_iteration']:7.3f}  {e['status']}, objective {e['objective']:.6f}, "
                f"violation {e['violation']:.1e}"
            )
        print(
            f"{'':10} per iteration: compiled {r['speedup_per_iteration']:.2f}x vm (evaluations "
            f"{r['eval_speedup_per_iteration']:.2f}x; at most {r['speedup_bound_per_iteration']:.2f}x with free "
            f"evaluations), {r['speedup_per_iteration_vs_baseline']:.2f}x baseline; "
            f"objective rel. diff {r['objective_rel_diff']:.1e} "
            f"(vs baseline {r['objective_rel_diff_vs_baseline']:.1e}); same iterations: {r['same_iterations']} "
            f"(as baseline: {r['same_iterations_as_baseline']})"
        )
    out = {"header": header, "rows": rows}
    if not args.no_s2:
        mass, yaw, seed = args.s2
        out["s2"] = s2 = run_s2(model, mass, yaw, int(seed), tuple(args.s2_engines))
        for engine in args.s2_engines:
            steps = ", ".join(f"{t['name']} {t['iterations']} it {t['wall_s']:.0f} s" for t in s2[engine]["subtasks"])
            print(f"S2 {mass} kg yaw {yaw} {engine:13} {s2[engine]['wall_s']:7.1f} s  ({steps})")
        for engine in args.s2_engines[1:]:
            print(f"S2 speed-up of {engine} over {args.s2_engines[0]}: {s2[f'speedup_{engine}']:.2f}x")
    _write(args.out or results / ("solver_speed_s2.json" if args.s2_only else "solver_speed.json"), out)
    return out


if __name__ == "__main__":
    main()
