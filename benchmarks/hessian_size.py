"""Size of the walk's node Hessian in SX instructions, per derivative setting of the engine (``Engine.cse``,
``Engine.symmetric_hessian``): what the SX virtual machine executes and gcc compiles per node and iteration.
Counts, not timings (deterministic for a casadi version). Writes JSON atomically.

    python benchmarks/hessian_size.py [--out benchmarks/results/hessian_size.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import casadi as cs

import locoman
from locoman.io import atomic_write
from locoman.planner_agent.model import G1Symbolic
from locoman.planner_agent.primitives import walk_problem
from locoman.planner_agent.problem import TrajectoryOptimizer, _Structure
from locoman.planner_agent.transcription import Engine, node_expressions


def hessian_instructions(F_l: cs.Function, F_g: cs.Function, engine: Engine) -> int:
    """SX instructions of the node Hessian of the Lagrangian (upper triangle) as :class:`SeparableNLP` builds it."""
    w, wp, p, l_expr, g_expr = node_expressions(F_l, F_g, engine)
    sigma, lam = cs.SX.sym("sigma"), cs.SX.sym("lam", g_expr.shape[0])
    grad = cs.gradient(sigma * l_expr + cs.dot(lam, g_expr), w)
    H = cs.jacobian(grad, w, {"symmetric": True}) if engine.symmetric_hessian else cs.jacobian(grad, w)
    return cs.Function("h", [w, wp, p, sigma, lam], [cs.triu(H)]).n_instructions()


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "hessian_size.json")
    args = ap.parse_args(argv)
    model = G1Symbolic()
    opt = TrajectoryOptimizer(model)
    F_l, F_g, _ = opt.stage_functions(_Structure.of(walk_problem(model, distance=1.5, turn=0.6)))
    rows = []
    for cse in (False, True):
        for symmetric in (False, True):
            n = hessian_instructions(F_l, F_g, Engine(cse=cse, symmetric_hessian=symmetric))
            rows.append({"cse": cse, "symmetric_hessian": symmetric, "instructions": n})
            print(f"cse={cse!s:5} symmetric={symmetric!s:5} {n / 1e6:.2f} M SX instructions")
    out = {"header": {"casadi": cs.__version__, "locoman": locoman.__version__, "problem": "walk"}, "rows": rows}
    atomic_write(args.out, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=2) + "\n"))
    return out


if __name__ == "__main__":
    main()
