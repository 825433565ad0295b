"""The ``locoman`` command line."""

from __future__ import annotations

import imageio.v3 as iio
import pytest

from locoman.cli import main
from locoman.envs import constants as c
from locoman.planner_agent.plan import Plan


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("envs", "render", "prompts", "perceive"):
        assert cmd in out


def test_parser_needs_only_the_core_install():
    """``locoman --help`` / ``render`` run on the core install (quick start command 1): building the parser
    imports none of the optional extras' packages; the solver names it offers are the engine's."""
    import subprocess
    import sys

    code = (
        "import sys; from locoman.cli import build_parser; build_parser(); "
        "print(sorted(m for m in ('casadi', 'torch', 'minari', 'dm_env', 'open3d', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
    pytest.importorskip("casadi")
    from locoman.cli import SOLVERS
    from locoman.planner_agent.transcription import SOLVERS as ENGINE_SOLVERS

    assert SOLVERS == ENGINE_SOLVERS


def test_envs_prints_spaces_and_gains(capsys):
    assert main(["envs", "--gains", "--layout", "G1Trolley-v0"]) == 0
    out = capsys.readouterr().out
    assert "G1BasketRetrieval-v0" in out and "Box(87,)" in out and "trolley_pushed" in out
    assert all(j in out for j in c.JOINT_NAMES)
    assert "97:101 progress" in out


def test_render_writes_image_and_video(tmp_path, capsys):
    img, vid = tmp_path / "s.png", tmp_path / "r.mp4"
    args = [
        "render",
        "--env",
        "G1Trolley-v0",
        "--out",
        str(img),
        "--width",
        "96",
        "--height",
        "64",
        "--quality",
        "fast",
        "--video",
        str(vid),
        "--seconds",
        "0.2",
    ]
    assert main(args) == 0
    assert iio.imread(img).shape == (64, 96, 3)
    assert iio.imread(vid).shape[0] == 11  # first frame + 10 steps
    with pytest.raises(SystemExit):
        main(["render", "--env", "G1Kitchen-v0", "--out", str(img)])
    assert "invalid choice" in capsys.readouterr().err


def test_prompts(capsys):
    assert main(["prompts", "--task", "trolley"]) == 0
    assert "pushing the trolley forward" in capsys.readouterr().out


def test_plan_solves_executes_and_renders_the_walk(tmp_path, capsys):
    """``locoman plan --execute --video``: the walk solved and saved, executed in physics by the tracking QP
    without a fall (exit code 0), and the physics rollout written as a 25 fps video of the plan and the second
    of holding after it."""
    pytest.importorskip("casadi")
    plan, vid = tmp_path / "walk.npz", tmp_path / "walk.mp4"
    args = ["plan", "--primitive", "walk", "--out", str(plan), "--execute", "--video", str(vid)]
    rc = main([*args, "--width", "96", "--height", "64"])
    out = capsys.readouterr().out
    assert "Solve_Succeeded" in out and plan.exists()
    assert rc == 0 and "no fall" in out, out
    seconds = Plan.load(plan).t[-1] + 1.0  # the plan, then 1 s holding its end
    frames = iio.imread(vid)
    assert frames.shape[1:] == (64, 96, 3) and abs(len(frames) - 25 * seconds) <= 3


def test_plan_task_trolley_until_approach(tmp_path, capsys):
    """``locoman plan --task trolley``: S2 from the reset state, here only its first subtask (the walk from the
    reset pose and yaw to the box): converged, saved with the subtask's phases, exit code 0."""
    pytest.importorskip("casadi")
    out_file = tmp_path / "s2.npz"
    rc = main(["plan", "--task", "trolley", "--yaw", "-0.6", "--until", "approach", "--out", str(out_file)])
    out = capsys.readouterr().out
    assert rc == 0 and "approach: Solve_Succeeded" in out, out
    plan = Plan.load(out_file)
    assert plan.phases[0][0] == "approach/start"
    assert plan.parameters["subtasks"][0][:2] == ["approach", "Solve_Succeeded"]
    assert abs(plan.q[0, 5] - (-0.6)) < 1e-9  # from the reset pose


@pytest.mark.slow
def test_plan_task_trolley_holistic(tmp_path, capsys):
    """``--holistic``: the approach and the pick-up, then both as one problem (eq. 14, ~3 min): converged, the saved
    plan is the holistic one (its one solve counted once), exit code 0."""
    pytest.importorskip("casadi")
    out_file = tmp_path / "s2.npz"
    argv = ["plan", "--task", "trolley", "--until", "pickup", "--holistic", "--out", str(out_file)]
    rc = main(argv)
    out = capsys.readouterr().out
    assert rc == 0 and "holistic: Solve_Succeeded" in out, out
    plan = Plan.load(out_file)
    assert plan.parameters["holistic"] and [s[0] for s in plan.parameters["subtasks"]] == ["approach", "pickup"]


def _keyframe_argv(tmp_path) -> list[str]:
    return [
        "plan",
        "--task",
        "trolley",
        "--until",
        "approach",
        "--out",
        str(tmp_path / "s2.npz"),
        "--keyframes",
        "default",
    ]


def test_plan_names_bad_keyframe_terms(tmp_path, capsys):
    pytest.importorskip("casadi")
    assert main([*_keyframe_argv(tmp_path), "--keyframe-terms", "base,knee"]) == 2
    assert "unknown keyframe terms ['knee']" in capsys.readouterr().err


@pytest.mark.slow
def test_plan_task_trolley_with_keyframes(tmp_path, capsys):
    """``--keyframes default --keyframe-terms foot``: the approach's footsteps are free and its final stance has
    eq. (10) toward the box_picked keyframe; it converges (~1 min; the S2 keyframe test covers the same guidance)."""
    pytest.importorskip("casadi")
    out_file = tmp_path / "s2.npz"
    rc = main([*_keyframe_argv(tmp_path), "--keyframe-terms", "foot"])
    out = capsys.readouterr().out
    assert rc == 0 and "approach: Solve_Succeeded" in out and "base=False, foot=True, warm_start=False" in out, out
    assert Plan.load(out_file).parameters["subtasks"][0][:2] == ["approach", "Solve_Succeeded"]


def test_agent_runs_an_episode_and_names_the_failure(tmp_path, capsys):
    """``locoman agent``: the walk planned from the reset state (cached in --cache), executed open loop (the mode
    that falls: exit code 1, the env's failure named) with a 25 fps video up to the fall; the S2 subtask list the
    CLI offers is the planner's, and so are its push contacts."""
    pytest.importorskip("casadi")
    from locoman.cli import PUSH_CONTACTS, S2_SUBTASKS
    from locoman.planner_agent.trolley_scenario import PUSH_CONTACTS as PLANNER_PUSH_CONTACTS
    from locoman.planner_agent.trolley_scenario import SUBTASKS

    assert S2_SUBTASKS == SUBTASKS and PUSH_CONTACTS == PLANNER_PUSH_CONTACTS
    vid = tmp_path / "agent.mp4"
    args = ["agent", "--task", "walk", "--mode", "open_loop", "--yaw", "-0.6", "--cache", str(tmp_path / "plans")]
    rc = main([*args, "--video", str(vid), "--width", "96", "--height", "64"])
    out = capsys.readouterr().out
    assert rc == 1 and "plan: Solve_Succeeded" in out and "fallen after " in out, out
    seconds = float(out.split("fallen after ")[1].split(" s")[0])
    assert 0.5 < seconds < 5.0 and len(list((tmp_path / "plans").glob("walk-*.npz"))) == 1
    frames = iio.imread(vid)
    assert frames.shape[1:] == (64, 96, 3) and abs(len(frames) - 25 * seconds) <= 2


def test_grip_option_and_bad_grip_settings(capsys):
    """``--grip patch`` is ``trolley_scenario.PATCH_GRIP``, an unknown ``--grip`` is refused with the choices,
    and a grip setting that is not a problem setting is an error naming the valid ones (before any planning)."""
    pytest.importorskip("casadi")
    import gymnasium

    from locoman.cli import _grip
    from locoman.planner_agent.agent import AgentConfig, PlannerAgent
    from locoman.planner_agent.primitives import pickup_from_scenario
    from locoman.planner_agent.trolley_scenario import PATCH_GRIP, POINT_GRIP, plan_trolley_scenario

    assert _grip("patch") == PATCH_GRIP and _grip("point") == POINT_GRIP and _grip("shipped") == {}
    with pytest.raises(SystemExit):
        main(["agent", "--task", "trolley", "--grip", "firm"])
    assert "invalid choice: 'firm'" in capsys.readouterr().err
    # the executable settings choose the grip and the push themselves (before any planning)
    assert main(["agent", "--task", "trolley", "--grip", "patch"]) == 2
    assert "--grip: with --settings planner only" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["plan", "--primitive", "push", "--push-contact", "hook", "--out", "x.npz"])
    err = capsys.readouterr().err
    assert "invalid choice: 'hook'" in err and "prehensile" in err and "point" in err
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="grip_squeeze.*not WholeBodyProblem settings.*grip_patch"):
        plan_trolley_scenario(env, grip={"grip_squeeze": 30.0})
    with pytest.raises(ValueError, match="'mu'.*set by the scenario.*grip_patch"):
        plan_trolley_scenario(env, grip={"mu": 0.5})
    with pytest.raises(ValueError, match="carry_max_step must be a positive step length"):
        plan_trolley_scenario(env, carry_max_step=0.0)
    with pytest.raises(ValueError, match="carry_step_duration must be a positive duration"):
        plan_trolley_scenario(env, carry_step_duration=-0.5)
    with pytest.raises(ValueError, match=r"place_waist_torque must be in \(0, 45.0\] N m, got 60"):
        plan_trolley_scenario(env, place_waist_torque=60.0)
    with pytest.raises(ValueError, match=r"place_standoff must be in \[0.2, 0.5\] m, got 0.1"):
        plan_trolley_scenario(env, place_standoff=0.1)
    with pytest.raises(ValueError, match=r"deck_inset must be in \[0, 0.1\] m, got -0.01"):
        plan_trolley_scenario(env, deck_inset=-0.01)
    with pytest.raises(ValueError, match=r"place_lower_s must be in \[1, 6\] s, got 0.5"):
        plan_trolley_scenario(env, place_lower_s=0.5)
    with pytest.raises(ValueError, match=r"place_release_s must be in \[0.5, 4\] s, got 0.2"):
        plan_trolley_scenario(env, place_release_s=0.2)
    with pytest.raises(ValueError, match=r"place_own_com must be in \(0, 1\] \(of the sole's half length\), got 1.5"):
        plan_trolley_scenario(env, place_own_com=1.5)
    with pytest.raises(
        ValueError, match=r"push_contact must be one of \['prehensile', 'point', 'executable'\], got 'hook'"
    ):
        plan_trolley_scenario(env, push_contact="hook")
    with pytest.raises(
        ValueError, match=r"unknown push_contact 'hook'; valid: \['prehensile', 'point', 'executable'\]"
    ):
        PlannerAgent("trolley", "tracked", config=AgentConfig(push_contact="hook"))
    with pytest.raises(ValueError, match=r"place_tilt_margin needs place_upright and a margin in \[0, 1.0\) rad"):
        plan_trolley_scenario(env, place_tilt_margin=0.25)  # without place_upright
    with pytest.raises(ValueError, match=r"place_tilt_margin needs place_upright.*got 1.2"):
        plan_trolley_scenario(env, place_upright=True, place_tilt_margin=1.2)
    with pytest.raises(ValueError, match=r"upright_tilt_margin must be in \[0, 1.0\) rad.*got -0.1"):
        pickup_from_scenario(env, upright_tilt_margin=-0.1)
    with pytest.raises(ValueError, match="arm_torque_ratio is a fraction > 0"):
        pickup_from_scenario(env, arm_torque_ratio=0.0)
    with pytest.raises(ValueError, match="leg_torque_ratio is a fraction > 0"):
        pickup_from_scenario(env, leg_torque_ratio=-1.0)
    # the palms above the side faces' centres, in the box frame from its bottom (its body origin)
    size = env.scenario.object(env.scenario.manipulated_box).size
    up = pickup_from_scenario(env, grasp_height=0.05).schedule.phases[-1].contact("left_hand").pos
    centre = pickup_from_scenario(env).schedule.phases[-1].contact("left_hand").pos
    assert up[2] - centre[2] == pytest.approx(0.05) and centre[2] == pytest.approx(0.0)
    assert up[1] == pytest.approx(size[1] / 2 + c.HAND_SPHERE_RADIUS)
    with pytest.raises(ValueError, match="grip_patch is a half side >= 0"):
        pickup_from_scenario(env, grip_patch=-0.01)
    with pytest.raises(ValueError, match="grasp_height.*grasp_points given"):
        pickup_from_scenario(env, grasp_height=0.05, grasp_points={"left_hand": (0, 0, 0), "right_hand": (0, 0, 0)})


def test_plan_basket_retrieval_checks_its_options(capsys):
    """``locoman plan --task basket_retrieval``: the subtasks it offers are the planner's
    (``basket_scenario.SUBTASKS``); an S2-only subtask or S2-only settings are refused (exit code 2) with the valid
    choices, before any solve."""
    pytest.importorskip("casadi")
    from locoman.cli import S1_SUBTASKS
    from locoman.planner_agent.basket_scenario import SUBTASKS

    assert S1_SUBTASKS == SUBTASKS
    base = ["plan", "--task", "basket_retrieval", "--out", "unused.npz"]
    assert main([*base, "--until", "push"]) == 2
    assert "not an S1 subtask; choose one of approach, pickup, carry, place, step_up, basket" in capsys.readouterr().out
    assert main([*base, "--holistic", "--grip", "point"]) == 2
    assert "--holistic, --grip: for --task trolley only" in capsys.readouterr().out
    # S1's keyframes are taken, their terms checked before any solve
    assert main([*base, "--keyframes", "default", "--keyframe-terms", "base,feet"]) == 2
    assert "unknown keyframe terms ['feet']" in capsys.readouterr().err
    assert main(["plan", "--task", "trolley", "--until", "basket", "--out", "unused.npz"]) == 2
    assert "not an S2 subtask; choose one of approach, pickup, carry, place, to_handle, push" in capsys.readouterr().out
