"""The README's S2 filmstrip: plan the trolley scenario from the env's reset state (5 kg box, robot yaw +0.6 rad,
reset seed 0) subtask by subtask, chain the plans and render the kinematic replay at the start and at the end of
each subtask side by side (docs/images/s2_plan.png).

python examples/s2_filmstrip.py [--out docs/images/s2_plan.png]   # ~3 min on 2 cores
"""

import argparse

import gymnasium
import imageio.v3 as iio
import numpy as np

import locoman  # noqa: F401
from locoman.io import atomic_write
from locoman.planner_agent.model import G1Symbolic
from locoman.planner_agent.problem import TrajectoryOptimizer
from locoman.planner_agent.replay import replay_frames
from locoman.planner_agent.trolley_scenario import chain, plan_trolley_scenario

ap = argparse.ArgumentParser()
ap.add_argument("--out", default="docs/images/s2_plan.png")
ap.add_argument("--camera", default="scene")
args = ap.parse_args()

reset = {"box_mass": 5.0, "robot_yaw": 0.6}
env = gymnasium.make("G1Trolley-v0", width=320, height=240).unwrapped
env.reset(seed=0, options=reset)
results = plan_trolley_scenario(env, TrajectoryOptimizer(G1Symbolic()))
for r in results:
    print(f"{r.name}: {r.plan.solver.status}, {r.plan.solver.iterations} iterations, {r.plan.solver.wall_s:.0f} s")
plan = chain([r for r in results if r.plan.solver.success])
ends = {}
for name, _, b in plan.phases:  # "subtask/phase", node range [a, b)
    ends[name.split("/")[0]] = plan.t[min(b, plan.n_nodes) - 1]
times = [0.0, *ends.values()]
env.reset(seed=0, options=reset)
strip = np.concatenate(replay_frames(env, plan, camera=args.camera, times=times), axis=1)
atomic_write(args.out, lambda p: iio.imwrite(p, strip, extension=".png"))
print(f"wrote {args.out}: the start, then the end of {', '.join(ends)} (t = {', '.join(f'{t:.1f}' for t in times)} s)")
