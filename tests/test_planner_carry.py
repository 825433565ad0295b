"""The S2 carry executed in physics, in the default run (issue 12's "the walk and the carry executed without a
fall"): the shipped plan of S2's first three subtasks (``tests/data/make_s2_carry_plan.py``: walk to the table, pick
the 5 kg box up, carry it to the trolley) tracked by ``PlannerAgent`` from ``G1Trolley-v0``'s reset, with the
gains of ``benchmarks/execution.py --cases s2_lowered``."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "data"))

import make_s2_carry_plan as shipped  # noqa: E402
from execution import SPIN_CARRY_GAINS  # noqa: E402 (benchmarks/, put on the path by make_s2_carry_plan)

from locoman.envs import constants as c  # noqa: E402
from locoman.evaluation.episode import run_episode  # noqa: E402
from locoman.planner_agent.agent import PlannerAgent, make_env  # noqa: E402
from locoman.planner_agent.plan import Plan  # noqa: E402
from locoman.planner_agent.tracking import PlanTracker  # noqa: E402


@pytest.fixture(scope="module")
def plan():
    return Plan.load(shipped.PLAN)


class _Held:
    """Per step: whether both palm spheres touch the box, and the box's tilt from upright [deg]."""

    def __init__(self, env):
        m = env.model
        self.box = m.body(env.scenario.manipulated_box).id
        self.palms = {m.geom(g).id for g in c.HAND_GEOMS}
        self.both, self.tilt = [], 0.0

    def __call__(self, env):
        m, d = env.model, env.data
        touching = {
            a
            for con in d.contact[: d.ncon]
            for a, b in ((con.geom1, con.geom2), (con.geom2, con.geom1))
            if a in self.palms and m.geom_bodyid[b] == self.box
        }
        self.both.append(len(touching) == 2)
        self.tilt = max(self.tilt, float(np.degrees(np.arccos(np.clip(d.xmat[self.box][8], -1.0, 1.0)))))


def test_tracked_carry_brings_the_5kg_box_to_the_trolley_without_a_fall(plan):
    env = make_env("G1Trolley-v0", "tracked")
    obs, _ = env.reset(seed=shipped.SEED, options=shipped.RESET)
    u = env.unwrapped
    box = u.model.body(u.scenario.manipulated_box).id
    start = u.data.xpos[box].copy()
    agent = PlannerAgent("trolley", "tracked", config=shipped.CONFIG, plan=plan, gains=SPIN_CARRY_GAINS)
    agent.reset(env)
    assert agent.plan_converged and [s[0] for s in plan.parameters["subtasks"]] == ["approach", "pickup", "carry"]
    held = _Held(u)
    ep = run_episode(env, agent, obs, max_s=float(plan.t[-1]) + 1.0, on_step=held)
    assert ep.failure == "" and ep.truncated  # ended by max_s: no fall, the box neither dropped nor tipped
    assert ep.subtask_s["box_picked"] is not None
    end = u.data.xpos[box]
    planned = plan.objects[u.scenario.manipulated_box][-1, :3]
    carried = float(np.hypot(*(end - start)[:2]))
    assert carried > 1.5, f"the box moved {carried:.2f} m"  # carried from the table to the trolley
    assert np.linalg.norm(end[:2] - planned[:2]) < 0.10  # where the plan brings it
    assert end[2] > start[2] + 0.05  # still lifted above the table's height
    assert all(held.both[-500:])  # in both palms through the last second
    assert held.tilt < 20.0


def test_phase_gains_apply_to_their_phases_and_name_what_is_wrong(plan):
    """``TrackingGains.phases``: a subtask's gains over the intervals into its phases' nodes, the base gains
    elsewhere; an unknown phase and a change of a setting fixed at the tracker's start are refused, named."""
    stiff = dataclasses.replace(SPIN_CARRY_GAINS, w_box=1000.0)
    gains = dataclasses.replace(SPIN_CARRY_GAINS, phases=(("carry", stiff),))
    per_interval = PlanTracker._phase_gains(plan, gains)
    carry = [(a, b) for name, a, b in plan.phases if name.startswith("carry/")]
    first, last = carry[0][0], carry[-1][1]
    assert all(g is stiff for g in per_interval[first:last])
    assert all(g is gains for g in per_interval[:first] + per_interval[last:])
    with pytest.raises(ValueError, match=r"'place' is not a phase or subtask of the plan: \['approach'"):
        PlanTracker._phase_gains(plan, dataclasses.replace(gains, phases=(("place", stiff),)))
    moved = dataclasses.replace(stiff, box_in_qp=False)
    with pytest.raises(ValueError, match=r"'carry' changes \['box_in_qp'\]"):
        PlanTracker._phase_gains(plan, dataclasses.replace(gains, phases=(("carry", moved),)))
