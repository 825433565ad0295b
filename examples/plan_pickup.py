"""Plan the pick-up primitive (S2 box from the table), check it and save it.

python examples/plan_pickup.py      # ~25 s on 2 cores
"""

import gymnasium
import numpy as np

import locoman  # noqa: F401
from locoman.planner_agent.consistency import contact_report, dynamics_residual, inverse_dynamics, kinematic_replay
from locoman.planner_agent.model import G1Symbolic
from locoman.planner_agent.pickup import PickupOptimizer, pickup_from_scenario

env = gymnasium.make("G1Trolley-v0").unwrapped
env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
problem, _ = pickup_from_scenario(env)
model = G1Symbolic()
plan = PickupOptimizer(model).solve(problem)  # warm start: the problem's IK keyframes (pre-grasp, grasp, lifted)
print(plan.solver)
print("eq. (1) residual", dynamics_residual(plan, model))
print(contact_report(plan, model, problem.mu))
print("max torque use", np.nanmax(inverse_dynamics(plan).limit_ratio))
print("penetration max [m]", {k: float(v.max()) for k, v in kinematic_replay(env, plan).per_node.items()})
plan.save("pickup.npz")
