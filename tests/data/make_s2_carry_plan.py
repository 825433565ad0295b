"""Regenerates ``s2_carry_5kg.npz``, the plan that ``tests/test_planner_carry.py`` executes: S2's first three
subtasks (walk to the table, pick up the 5 kg box, carry it to the trolley) planned from ``G1Trolley-v0``'s reset
(seed 0, robot yaw +0.6 rad, the reset's pose randomization) with the settings of ``benchmarks/execution.py --cases
s2_lowered``. The test checks the tracker, not the planner (the planner's own tests plan S2): a shipped plan keeps
the default run from planning for minutes, and regenerating it after a planner change is this one command.

    python tests/data/make_s2_carry_plan.py
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "benchmarks"))

import execution  # noqa: E402

from locoman.planner_agent.agent import AgentConfig, PlannerAgent, make_env  # noqa: E402

PLAN = HERE / "s2_carry_5kg.npz"
RESET = {"box_mass": 5.0, "robot_yaw": 0.6}
SEED = 0
CONFIG = AgentConfig(until="carry", grip=tuple(execution.UPRIGHT_GRIP.items()), **execution.LOWERED_CARRY)

if __name__ == "__main__":
    env = make_env("G1Trolley-v0", "tracked")
    env.reset(seed=SEED, options=RESET)
    agent = PlannerAgent("trolley", "tracked", config=CONFIG, cache_dir=False)
    plan = agent.reset(env)
    if not agent.plan_converged:
        raise SystemExit(f"the carry plan did not converge ({agent.plan_status}): not written")
    print("wrote", plan.save(PLAN), f"{plan.t[-1]:.1f} s, {len(plan.t)} nodes")
