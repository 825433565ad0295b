"""PlannerAgent in the registered envs: planning from the reset state, the plan cache, gymnasium's loop through
the SB3-style ``predict``, the env's failure termination, and bad arguments."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")

from locoman.envs import constants as c  # noqa: E402
from locoman.evaluation.episode import run_episode  # noqa: E402
from locoman.planner_agent.agent import AgentConfig, PlannerAgent, make_env  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.tasks.predicates import wrap_angle  # noqa: E402

ENV = "G1BasketRetrieval-v0"
# A turned start with the reset's pose noise; the walk (1.5 m along the start heading, then 0.6 rad more) stays
# clear of the S1 box and shelf (at +0.6 rad it would end on the box: the walk task plans no obstacles).
RESET = {"robot_yaw": -0.6, "randomize_poses": True}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("plans")


def test_bad_arguments_raise(cache):
    with pytest.raises(ValueError, match="unknown task 'dance'.*'walk'"):
        PlannerAgent("dance")
    with pytest.raises(ValueError, match="unknown mode 'closed'.*'tracked'"):
        PlannerAgent("walk", mode="closed")
    with pytest.raises(ValueError, match="until.*'carry'"):
        PlannerAgent("trolley", config=AgentConfig(until="fly"))
    env = gymnasium.make(ENV)  # position control: neither mode's
    env.reset(seed=0)
    with pytest.raises(ValueError, match="control_mode 'torque'.*make_env"):
        PlannerAgent("walk", "tracked", cache_dir=cache).reset(env)
    with pytest.raises(ValueError, match="scenario 'basket_retrieval'"):
        PlannerAgent("trolley", "open_loop", cache_dir=cache).reset(make_env(ENV, "open_loop"))
    with pytest.raises(RuntimeError, match="reset"):
        PlannerAgent("walk").act(None)
    executable = PlannerAgent("trolley", "tracked", AgentConfig(push_contact="executable"), cache_dir=cache)
    with pytest.raises(ValueError, match="handle_grip='prehensile'"):  # checked before planning
        executable.reset(make_env("G1Trolley-v0", "tracked"))


def test_trolley_task_defaults_to_the_settings_s2_executes_with():
    """The trolley task's default config is ``AgentConfig.executable`` (what ``benchmarks/execution.py --cases
    s2_replan`` tracks), tracked with ``tracking.S2_GAINS``; explicit fields still win; the walk task keeps the
    field defaults (the planner's)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from execution import REPLAN_CARRY, UPRIGHT_GRIP

    from locoman.planner_agent.tracking import S2_GAINS

    executable = AgentConfig.executable()
    assert executable == AgentConfig(grip=tuple(UPRIGHT_GRIP.items()), **REPLAN_CARRY)
    assert PlannerAgent("trolley").config == executable and PlannerAgent("walk").config == AgentConfig()
    assert AgentConfig.executable(until="carry").until == "carry" and executable.push_contact == "executable"
    assert executable.place_upright and not AgentConfig().place_upright
    phases = dict(S2_GAINS.phases)  # the place leans on the box on the deck; the gripped push, stiff, on its nodes
    assert phases["place/release"].box_support_in_qp and phases["place/release"].w_torso > 0
    assert phases["push"].com_dcm_k is None and not phases["push"].swing_spline and phases["push"].trolley_in_qp


def test_open_loop_episode_plans_from_the_reset_and_ends_by_the_envs_termination(cache):
    env = make_env(ENV, "open_loop")
    obs, _ = env.reset(seed=1, options=RESET)
    reset_q = G1Symbolic.from_mujoco(env.unwrapped.data.qpos[: c.NQ_ROBOT].copy())
    agent = PlannerAgent("walk", "open_loop", cache_dir=cache)
    plan = agent.reset(env)
    assert agent.plan_converged and not agent.plan_cached
    np.testing.assert_allclose(plan.q[0], reset_q, atol=1e-6)  # the plan starts where the env is: no teleport
    goal_yaw = -0.6 + AgentConfig().turn
    assert abs(wrap_angle(plan.q[-1, 5] - goal_yaw)) < 0.05
    ep = run_episode(env, agent, obs)
    # Open loop nothing corrects the floating base: it falls in the first steps, and the env's own termination
    # ends the episode with the failure named.
    assert ep.failure == "fallen" and not ep.truncated and ep.sim_s < plan.t[-1]
    # The same reset state again: the plan comes from the cache, identical.
    obs, _ = env.reset(seed=1, options=RESET)
    again = PlannerAgent("walk", "open_loop", cache_dir=cache)
    np.testing.assert_array_equal(again.reset(env).q, plan.q)
    assert again.plan_cached
    action, state = again.predict(obs, None, np.array([True]), deterministic=True)
    assert state is None and env.action_space.contains(action)
    # A given plan must start where the env is: from another reset heading it is refused.
    env.reset(seed=1, options={"robot_yaw": 0.0})
    with pytest.raises(ValueError, match="from the env's reset pelvis"):
        PlannerAgent("walk", "open_loop", plan=plan).reset(env)


def test_tracked_walk_from_the_reset_reaches_its_goal_through_gymnasiums_loop(cache):
    """The issue's walk figure, in the default run: tracked from the env's reset (no teleport), through
    ``predict`` and gymnasium's loop, 1.5 m + 0.6 rad, no fall, ending within 10 cm / 0.1 rad of the plan's end."""
    env = make_env(ENV, "tracked")
    obs, _ = env.reset(seed=1, options=RESET)
    agent = PlannerAgent("walk", "tracked", cache_dir=cache)  # the open-loop test's plan, from the cache
    plan = agent.reset(env)
    assert agent.plan_cached
    ep = run_episode(env, agent, obs, max_s=float(plan.t[-1]) + 1.0)
    assert ep.failure == "" and ep.truncated  # ended by max_s, not by a fall
    assert np.hypot(ep.base[0] - plan.q[-1, 0], ep.base[1] - plan.q[-1, 1]) < 0.10
    assert abs(wrap_angle(ep.base[2] - plan.q[-1, 5])) < 0.10
    walked = np.hypot(ep.base[0] - plan.q[0, 0], ep.base[1] - plan.q[0, 1])
    assert walked > 1.3  # it really walked (the plan's 1.5 m are between the soles' midpoints)


@pytest.mark.parametrize("side", [1.0, -1.0], ids=["left", "right"])
def test_tracked_walk_steps_out_of_a_sideways_push(cache, side):
    """40 N on the pelvis for 0.1 s, sideways in the first single support (the left sole swinging): the footstep
    adaptation carries the walk on to its goal. Without it (session 22's walking gains) the same push fells it."""
    from locoman.envs.disturbances import PelvisPush
    from locoman.planner_agent.tracking import FIXED_FOOTSTEP_GAINS, WALKING_GAINS

    yaw = RESET["robot_yaw"]
    push = 40.0 * side * np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    ends = {}
    for name, gains in (("stepping", WALKING_GAINS), ("fixed", FIXED_FOOTSTEP_GAINS)):
        env = PelvisPush(make_env(ENV, "tracked"), push, start_s=0.0)
        obs, _ = env.reset(seed=1, options=RESET)
        agent = PlannerAgent("walk", "tracked", cache_dir=cache, gains=gains)
        plan = agent.reset(env)
        _, a, b = next(p for p in plan.phases if p[0].startswith("step"))
        env.start_s = float(0.5 * (plan.t[a] + plan.t[b]))
        ends[name] = (run_episode(env, agent, obs, max_s=float(plan.t[-1]) + 1.0), plan)
    ep, plan = ends["stepping"]
    assert ep.failure == "" and ep.truncated
    assert np.hypot(ep.base[0] - plan.q[-1, 0], ep.base[1] - plan.q[-1, 1]) < 0.10
    assert ends["fixed"][0].failure == "fallen"


def test_plan_cache_key_follows_the_planner_source(monkeypatch):
    """A cached plan is keyed on the source of the modules that shape plans: the same reset with other planner
    code looks for another file (the cache never serves a plan made by other code)."""
    from locoman.planner_agent import agent as agent_module

    env = make_env(ENV, "open_loop")
    env.reset(seed=1, options=RESET)
    agent = PlannerAgent("walk", "open_loop")
    key = agent._key(env.unwrapped)
    assert agent._key(env.unwrapped) == key and len(agent_module.planner_fingerprint()) == 16
    monkeypatch.setattr(agent_module, "planner_fingerprint", lambda: "0" * 16)
    assert agent._key(env.unwrapped) != key
