"""The ``locoman`` command line.

locoman envs [--gains] [--layout ENV_ID]     env ids, spaces, control modes, grids, PD gains
locoman render --env G1Trolley-v0 --out scene.png [--camera scene] [--video rollout.mp4 --seconds 4]
locoman cache [--list] [--clear]              the compiled-solver cache: location, entries, clearing
locoman agent --task walk --env ID --mode tracked   the planner agent for one episode of a registered env
locoman eval --env ID --agent planner|ppo:PATH|sac:PATH|bc:PATH|zero|random --grid paper|wide --seeds 3 --out DIR
locoman train --algo ppo|sac --env ID --out DIR [--budget-minutes M]    (bc: --dataset ID)
locoman demos --env ID --agent planner --grid wide --out DATASET_ID [--keep-failures | --keep SUBTASK]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # off-screen rendering without a display

from locoman.io import atomic_write  # noqa: E402

# trolley_scenario.SUBTASKS (tested equal), here without importing the planner's optional dependencies.
S2_SUBTASKS = ("approach", "pickup", "carry", "place", "to_handle", "push")
S1_SUBTASKS = ("approach", "pickup", "carry", "place", "step_up", "basket")  # basket_scenario.SUBTASKS, tested
PUSH_CONTACTS = ("prehensile", "point", "executable")  # --push-contact: trolley_scenario.PUSH_CONTACTS
PUSH_CONTACT_HELP = (
    "the S2 push's palms on the handle: prehensile (the paper's grasp, any wrench), point (the palm spheres on top "
    "of the bar, what the fingerless hands can apply: primitives.POINT_PUSH) or executable (the prehensile grasp "
    "planned for execution, primitives.EXECUTABLE_PUSH; the agent then runs the env with the palms gripping the "
    "handle, handle_grip='prehensile')"
)
GRIPS = ("shipped", "patch", "point")  # --grip: the shipped settings, trolley_scenario.PATCH_GRIP or POINT_GRIP
GRIP_HELP = (
    "how the plans hold the box; shipped: the grip of the published figures; patch: the palms as eq. (3) patches "
    "with the hold's grip and wrist and waist torque bounds (trolley_scenario.PATCH_GRIP); point: the palms as the "
    "model's spheres, point contacts that do not spin on the box (trolley_scenario.POINT_GRIP); both experimental: "
    "README, execution"
)
# transcription.SOLVERS (tested equal): importing it would import casadi, absent from the core install.
SOLVERS = ("ipopt", "fatrop")


def _envs(args: argparse.Namespace) -> int:
    import gymnasium

    from locoman.envs import constants as c
    from locoman.envs.base_env import CONTROL_MODES, RESET_OPTIONS
    from locoman.envs.registration import ENV_IDS, MAX_EPISODE_STEPS

    for env_id in ENV_IDS:
        env = gymnasium.make(env_id)
        u = env.unwrapped
        sc = u.scenario
        print(f"{env_id}  ({sc.name})")
        print(f"  {sc.description}")
        print(f"  observation: Box{u.observation_space.shape} float32; max_episode_steps {MAX_EPISODE_STEPS[env_id]}")
        print(f"  control at {1 / u.config.ctrl_dt:.0f} Hz, physics at {1 / u.config.sim_dt:.0f} Hz")
        for mode in CONTROL_MODES:
            shape = gymnasium.make(env_id, control_mode=mode).action_space.shape
            print(f"  action [{mode}]: Box{shape}")
        print(f"  subtasks: {', '.join(f'{s.name} ({s.prompt!r})' for s in sc.subtasks)}")
        print(f"  grid: box mass {list(sc.grid.box_masses)} kg x robot yaw {list(sc.grid.robot_yaws)} rad")
        print(f"  reset options: {list(RESET_OPTIONS)}")
        if args.layout in (env_id, "all"):
            print("  observation layout:")
            for name, sl, desc in u.observation_layout:
                print(f"    {sl.start:3d}:{sl.stop:<3d} {name:18s} {desc}")
        env.close()
    if args.gains:
        from locoman.envs.g1_model import damping_ratios, load_g1_spec

        zeta = damping_ratios(load_g1_spec().compile())
        print("\nPD gains (envs/constants.py)")
        print(f"  {'joint':28s} {'kp N m/rad':>10s} {'kd N m s/rad':>12s} {'zeta':>6s} {'tau_max N m':>11s}")
        model = load_g1_spec().compile()
        for j, kp, kd, z in zip(c.JOINT_NAMES, c.KP, c.KD, zeta, strict=True):
            tau = model.jnt_actfrcrange[model.joint(j).id, 1]
            print(f"  {j:28s} {kp:10.0f} {kd:12.1f} {z:6.2f} {tau:11.0f}")
    return 0


def _render(args: argparse.Namespace) -> int:
    import gymnasium
    import imageio.v3 as iio
    import numpy as np
    from tqdm import tqdm

    import locoman  # noqa: F401

    env = gymnasium.make(
        args.env,
        render_mode="rgb_array",
        camera=args.camera,
        width=args.width,
        height=args.height,
        render_quality=args.quality or "high",
    )
    env.reset(seed=args.seed)
    out = Path(args.out)
    atomic_write(out, lambda p: iio.imwrite(p, env.render(), extension=out.suffix or ".png"))
    print(f"wrote {out}")
    if args.video:
        env.unwrapped.set_render_quality(args.quality or "fast")
        rng = np.random.default_rng(args.seed)
        frames = [env.render()]
        steps = int(args.seconds / env.unwrapped.config.ctrl_dt)
        for _ in tqdm(range(steps), desc=f"rollout ({args.policy} policy)", unit="step"):
            action = np.zeros(env.action_space.shape, dtype=np.float32)
            if args.policy == "random":
                action = (0.15 * rng.uniform(-1, 1, env.action_space.shape)).astype(np.float32)
            _, _, terminated, truncated, _ = env.step(action)
            frames.append(env.render())
            if terminated or truncated:
                break
        video = Path(args.video)
        fps = env.metadata["render_fps"]
        atomic_write(video, lambda p: iio.imwrite(p, np.stack(frames), fps=fps, extension=video.suffix or ".mp4"))
        print(f"wrote {video} ({len(frames)} frames at {fps} fps)")
    env.close()
    return 0


def _prompts(args: argparse.Namespace) -> int:
    from locoman.perception.pipeline import resolve_task
    from locoman.perception.prompts import scenario_prompts
    from locoman.tasks import get_scenario

    for name, prompt in scenario_prompts(get_scenario(resolve_task(args.task))).items():
        print(f"{name}: {prompt}")
    return 0


def _perceive(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from locoman.perception.pipeline import PerceptionConfig, load_observations, perceive, resolve_task
    from locoman.perception.registration import RegistrationConfig
    from locoman.perception.synthetic import SyntheticConfig

    task = resolve_task(args.task)
    folder = Path(args.images)
    if args.make_synthetic:
        from locoman.perception.synthetic_inputs import write_synthetic_inputs

        write_synthetic_inputs(task, folder, SyntheticConfig(outlier_rate=args.outliers), seed=args.seed)
        print(f"wrote synthetic inputs and truth.json to {folder}")
    cfg = PerceptionConfig(registration=RegistrationConfig(method=args.method, seed=args.seed))
    keyframes = perceive(task, load_observations(folder, task), cfg)
    out = keyframes.save(args.out)
    truth_file = folder / "truth.json"
    truth = json.loads(truth_file.read_text())["subtasks"] if truth_file.is_file() else {}
    print(
        f"{'subtask':16s} {'contacts':34s} {'agree':>7s} {'overlap':>7s} {'IK err cm':>9s}"
        + ("  contact err cm (vs truth.json)" if truth else "")
    )
    for k in keyframes.keyframes:
        reg = k.provenance["registration"]
        ik = 100 * max(k.provenance["retarget_errors_m"].values())
        line = (
            f"{k.subtask:16s} {', '.join(c.end_effector for c in k.contacts):34s} "
            f"{reg['agreeing']:>3d}/{reg['queries']:<3d} {reg['overlap']:7.2f} {ik:9.1f}"
        )
        if k.subtask in truth:
            t = truth[k.subtask]["contacts"]
            errs = [100 * np.linalg.norm(np.subtract(c.position, t[c.end_effector])) for c in k.contacts]
            line += "  " + " ".join(f"{e:.1f}" for e in errs)
        print(line)
    print(f"wrote {out}")
    return 0


def _plan(args: argparse.Namespace) -> int:
    import gymnasium

    import locoman  # noqa: F401
    from locoman.planner_agent.model import G1Symbolic

    model = G1Symbolic()
    from locoman.planner_agent import primitives
    from locoman.planner_agent.problem import TrajectoryOptimizer
    from locoman.planner_agent.transcription import Engine

    if args.task == "trolley":
        return _plan_trolley(args, model)
    if args.task == "basket_retrieval":
        return _plan_basket(args, model)
    print(f"building the {args.primitive} NLP and solving with IPOPT (MUMPS) ...", flush=True)
    if args.primitive in ("pickup", "push"):
        env_id, reset = "G1Trolley-v0", {"randomize_poses": False, "box_mass": args.box_mass}
    else:
        env_id, reset = "G1BasketRetrieval-v0", {"randomize_poses": False}
    env = gymnasium.make(env_id, width=args.width, height=args.height).unwrapped
    env.reset(seed=args.seed, options=reset)
    if args.primitive == "pickup":
        problem = primitives.pickup_from_scenario(env, model, avoid_collisions=not args.no_collisions)
    elif args.primitive == "walk":  # planned as the agent executes it (AgentConfig: step timing, CoP margin)
        from locoman.planner_agent.agent import AgentConfig

        walking = AgentConfig().walking
        problem = primitives.walk_problem(model, distance=args.distance or 1.5, turn=args.turn, **walking)
    elif args.primitive == "push":
        handle = {"point": primitives.POINT_PUSH, "executable": primitives.EXECUTABLE_PUSH}.get(args.push_contact, {})
        problem = primitives.push_from_scenario(env, model, distance=args.distance or 1.0, **handle)
    else:
        problem = primitives.step_up_from_scenario(env, model)
    engine = Engine(compiled=args.compiled, solver=args.solver)
    plan = TrajectoryOptimizer(model, engine).solve(problem, max_iter=args.max_iter, verbose=args.verbose)
    plan.scenario = env.scenario.name
    return _report_and_save(args, env, env_id, reset, model, plan, problem.mu)


def _plan_trolley(args: argparse.Namespace, model) -> int:
    """S2 from the env's reset state (with its pose randomization): the subtasks in order, then one chained plan."""
    import gymnasium

    from locoman.planner_agent.problem import TrajectoryOptimizer
    from locoman.planner_agent.transcription import Engine
    from locoman.planner_agent.trolley_scenario import SUBTASKS, chain, plan_trolley_scenario, solve_holistic

    env_id, reset = "G1Trolley-v0", {"box_mass": args.box_mass, "robot_yaw": args.yaw}
    env = gymnasium.make(env_id, width=args.width, height=args.height).unwrapped
    env.reset(seed=args.seed, options=reset)
    until = args.until or SUBTASKS[-1]
    if until not in SUBTASKS:
        print(f"--until {until} is not an S2 subtask; choose one of {', '.join(SUBTASKS)}")
        return 2
    subtasks = SUBTASKS[: SUBTASKS.index(until) + 1]
    print(
        f"S2 from the reset state ({args.box_mass} kg, yaw {args.yaw} rad): subtasks {', '.join(subtasks)}", flush=True
    )

    from tqdm import tqdm

    bars: dict[str, tqdm] = {}

    def on_iteration(it):  # one bar per subtask: IPOPT iterations, objective, constraint violation
        if it.problem not in bars:
            bars[it.problem] = tqdm(total=args.max_iter, desc=f"  {it.problem}", unit="it", leave=False)
        bars[it.problem].update(1)
        bars[it.problem].set_postfix(objective=f"{it.objective:.4g}", violation=f"{it.violation:.1e}")

    def progress(name, plan):
        if name in bars:
            bars.pop(name).close()
        s = plan.solver
        print(
            f"  {name}: {s.status} after {s.iterations} iterations, {s.wall_s:.1f} s ({plan.n_nodes} nodes)", flush=True
        )

    guidance = _guidance(args, "trolley")
    opt = TrajectoryOptimizer(model, Engine(compiled=args.compiled, solver=args.solver))
    results = plan_trolley_scenario(
        env,
        opt,
        subtasks=subtasks,
        progress=progress,
        max_iter=args.max_iter,
        on_iteration=on_iteration,
        grip=_grip(args.grip),
        push_contact=args.push_contact,
        **guidance,
    )
    done = [r for r in results if r.plan.solver.success]
    if not done:
        print("no subtask converged: nothing to save")
        return 1
    holistic = args.holistic and len(done) == len(subtasks) > 1
    if holistic:
        objective = sum(r.plan.solver.objective for r in done)
        print(f"holistic solve (eq. 14) from the {len(done)} subtask plans (objective {objective:.6g})", flush=True)
        held = solve_holistic(done, opt, max_iter=args.max_iter, on_iteration=on_iteration)
        progress("holistic", held[0].plan)
        if held[0].plan.solver.success:
            done = held
        else:
            print("  the holistic solve did not converge: saving the subtask plans' chain (exit code 1)")
    plan = chain(done)
    env.reset(seed=args.seed, options=reset)
    code = _report_and_save(args, env, env_id, reset, model, plan, 0.4)
    holistic_failed = holistic and not plan.parameters.get("holistic", False)
    return code if len(done) == len(subtasks) and not holistic_failed else 1


def _guidance(args: argparse.Namespace, scenario: str) -> dict:
    """``--keyframes`` / ``--contacts`` / ``--keyframe-terms`` as a scenario planner's ``keyframes`` and ``terms``
    ({} without ``--keyframes``)."""
    if args.keyframes is None:
        return {}
    from locoman.perception.keyframes import KeyframeSet, default_keyframes, with_contacts
    from locoman.planner_agent.keyframes import KeyframeTerms

    keyframes = default_keyframes(scenario) if args.keyframes == "default" else KeyframeSet.load(args.keyframes)
    keyframes = with_contacts(keyframes, args.contacts)
    guidance = {"keyframes": keyframes, "terms": KeyframeTerms.parse(args.keyframe_terms)}
    names = ", ".join(k.subtask for k in keyframes.keyframes)
    print(f"  keyframes {args.keyframes} ({names}), {args.contacts} contacts, terms {guidance['terms']}")
    return guidance


def _plan_basket(args: argparse.Namespace, model) -> int:
    """S1 from the env's reset state: the subtasks in order (``basket_scenario.SUBTASKS``), then one chained plan."""
    import gymnasium

    from locoman.planner_agent.basket_scenario import plan_basket_scenario
    from locoman.planner_agent.problem import TrajectoryOptimizer
    from locoman.planner_agent.transcription import Engine
    from locoman.planner_agent.trolley_scenario import chain

    until = args.until or S1_SUBTASKS[-1]
    if until not in S1_SUBTASKS:
        print(f"--until {until} is not an S1 subtask; choose one of {', '.join(S1_SUBTASKS)}")
        return 2
    trolley_only = {
        "--holistic": args.holistic,
        "--grip": args.grip != "shipped",
        "--push-contact": args.push_contact != "prehensile",
    }
    if any(trolley_only.values()):
        given = ", ".join(k for k, v in trolley_only.items() if v)
        print(f"{given}: for --task trolley only (S1 plans subtask by subtask, with the floor grip)")
        return 2
    env_id, reset = "G1BasketRetrieval-v0", {"box_mass": args.box_mass, "robot_yaw": args.yaw}
    env = gymnasium.make(env_id, width=args.width, height=args.height).unwrapped
    env.reset(seed=args.seed, options=reset)
    subtasks = S1_SUBTASKS[: S1_SUBTASKS.index(until) + 1]
    print(f"S1 from the reset state ({args.box_mass} kg, yaw {args.yaw} rad): subtasks {', '.join(subtasks)}")

    def progress(name, plan):
        s = plan.solver
        print(f"  {name}: {s.status} after {s.iterations} iterations, {s.wall_s:.1f} s ({plan.n_nodes} nodes)")

    guidance = _guidance(args, "basket_retrieval")
    opt = TrajectoryOptimizer(model, Engine(compiled=args.compiled, solver=args.solver))
    results = plan_basket_scenario(env, opt, subtasks=subtasks, progress=progress, max_iter=args.max_iter, **guidance)
    done = [r for r in results if r.plan.solver.success]
    if not done:
        print("no subtask converged: nothing to save")
        return 1
    plan = chain(done)
    env.reset(seed=args.seed, options=reset)
    code = _report_and_save(args, env, env_id, reset, model, plan, 0.4)
    return code if len(done) == len(subtasks) else 1


def _report_and_save(args, env, env_id: str, reset: dict, model, plan, mu: float) -> int:
    """Print the plan's solver and consistency figures, save it, optionally execute it and render a video;
    the exit code is 1 if IPOPT did not converge or the robot fell."""
    import imageio.v3 as iio
    import numpy as np

    from locoman.planner_agent.consistency import contact_report, dynamics_residual, inverse_dynamics, kinematic_replay

    s = plan.solver
    print(
        f"{s.status} after {s.iterations} iterations, {s.wall_s:.1f} s ({s.n_variables} variables, "
        f"{s.n_constraints} constraints); constraint violation {s.constraint_violation:.1e}"
    )
    rep = contact_report(plan, model, mu)
    pen = kinematic_replay(env, plan)
    tq = inverse_dynamics(plan)
    print(
        f"eq. (1) residual {dynamics_residual(plan, model):.1e}; sole drift {1000 * rep.sole_drift:.2f} mm; "
        f"friction use {rep.friction_use:.2f}; CoP use {rep.cop_use:.2f}; torque use {np.nanmax(tq.limit_ratio):.2f}"
        + ("" if np.isnan(rep.swing_clearance) else f"; swing clearance {100 * rep.swing_clearance:.1f} cm")
    )
    print(
        "penetration per timestep (100 Hz), max [mm]: "
        + ", ".join(f"{k} {1000 * v.max():.1f}" for k, v in pen.per_node.items())
        + "; mean per node [mm]: "
        + ", ".join(f"{k} {1000 * v:.2f}" for k, v in pen.mean.items())
    )
    for name, state in plan.parameters.get("trolley_state", {}).items():  # eq. (7a) at the nodes and half-way
        from locoman.planner_agent.trolley import TrolleyModel, rear_axle_lateral_speed

        X = np.asarray(state)[:, :6]
        speed = rear_axle_lateral_speed(TrolleyModel.from_env(env, name), np.vstack([X, 0.5 * (X[1:] + X[:-1])]))
        pushed = (X[-1, :2] - X[0, :2]) @ [np.cos(X[0, 2]), np.sin(X[0, 2])]
        print(
            f"{name}: pushed {pushed:.3f} m along its heading; "
            f"rear-axle lateral speed <= {100 * np.abs(speed).max():.2f} cm/s"
        )
    out = plan.save(args.out)
    print(f"wrote {out}" + ("" if s.success else " (IPOPT did not converge: the last iterate is kept)"))
    frames, fell = [], False
    if args.execute:  # closed loop in physics: the whole-body tracking QP at 500 Hz
        from locoman.planner_agent.tracking import FIXED_FOOTSTEP_GAINS, WALKING_GAINS, track, tracking_env

        tenv = tracking_env(env_id, width=args.width, height=args.height)
        tenv.reset(seed=args.seed, options=reset)

        def monitor(t: float, e) -> None:
            if args.video and t >= len(frames) / 25.0:  # 25 frames per second of simulated time
                frames.append(e.render_camera(args.camera))

        print("executing in physics (tracking QP, torque control at 500 Hz) ...", flush=True)
        # Dynamic walks: WALKING_GAINS (S2: its planned footsteps, as the agent); the quasi-static plans the defaults.
        plan_of = "trolley" if args.task == "trolley" else args.primitive
        gains = {"walk": WALKING_GAINS, "trolley": FIXED_FOOTSTEP_GAINS}.get(plan_of)
        r = track(tenv, plan, gains=gains, monitor=monitor)
        fell = r.fell
        carried = "".join(
            f"; {n} up {100 * (r.object_positions[n][-1, 2] - r.object_positions[n][0, 2]):.1f} cm at the end"
            for n in plan.objects
        )
        fall = f"fell at {r.fall_time:.2f} s" if r.fell else "no fall"
        print(f"{fall}; CoM within {100 * r.com_error.max():.1f} cm of the plan{carried}")
    elif args.video:
        from locoman.planner_agent.replay import replay_frames

        frames = replay_frames(env, plan, fps=25.0, camera=args.camera)
    if args.video:
        video = Path(args.video)
        atomic_write(video, lambda p: iio.imwrite(p, np.stack(frames), fps=25, extension=video.suffix or ".mp4"))
        print(f"wrote {video} ({len(frames)} frames" + (", physics)" if args.execute else ", kinematic replay)"))
    return 0 if s.success and not fell else 1


def _cache(args: argparse.Namespace) -> int:
    from locoman.planner_agent import codegen

    entries = codegen.list_cache()
    print(f"{codegen.cache_dir()}: {len(entries)} compiled libraries, {sum(e.size for e in entries) / 1e6:.1f} MB")
    if args.list:
        for e in entries:
            print(f"  {e.key}  {e.size / 1e6:8.2f} MB")
    if args.clear:
        print(f"deleted {codegen.clear_cache()} libraries")
    return 0


def _grip(name: str) -> dict:
    """``--grip``: the trolley task's grip settings (``plan_trolley_scenario``'s ``grip``)."""
    from locoman.planner_agent.trolley_scenario import PATCH_GRIP, POINT_GRIP

    return {"shipped": {}, "patch": dict(PATCH_GRIP), "point": dict(POINT_GRIP)}[name]


def _agent(args: argparse.Namespace) -> int:
    """One episode of a registered env with the planner agent, through gymnasium's loop."""
    import imageio.v3 as iio
    import numpy as np

    import locoman  # noqa: F401
    from locoman.evaluation.episode import run_episode
    from locoman.planner_agent.agent import AgentConfig, PlannerAgent, make_env

    if args.settings == "executable":
        chosen = {"--grip": args.grip != "shipped", "--push-contact": args.push_contact != "prehensile"}
        if any(chosen.values()):
            given = ", ".join(k for k, v in chosen.items() if v)
            print(f"{given}: with --settings planner only (--settings executable sets the grip and the push)")
            return 2
        config = AgentConfig.executable(until=args.until) if args.task == "trolley" else AgentConfig()
    else:
        config = AgentConfig(until=args.until, grip=tuple(_grip(args.grip).items()), push_contact=args.push_contact)
    gripped = args.task == "trolley" and config.push_contact == "executable"
    grip = {"handle_grip": "prehensile"} if gripped else {}
    env = make_env(args.env, args.mode, width=args.width, height=args.height, **grip)
    agent = PlannerAgent(args.task, args.mode, config=config, cache_dir=args.cache)
    obs, _ = env.reset(seed=args.seed, options={"box_mass": args.box_mass, "robot_yaw": args.yaw})
    print(f"planning {args.task} from the reset state of {args.env} (seed {args.seed}, yaw {args.yaw} rad) ...")
    plan = agent.reset(env)
    print(f"plan: {agent.plan_status}{' (cached)' if agent.plan_cached else ''}, {plan.t[-1]:.1f} s")
    frames = []

    def record(u) -> None:  # 25 frames per simulated second
        if args.video and agent.time >= len(frames) / 25.0:
            frames.append(u.render_camera(args.camera))

    # A push re-planned at its start runs past the first plan's end: then until the env ends the episode.
    replans = args.task == "trolley" and config.replan_push and config.until == "push"
    max_s = None if replans else float(plan.t[-1]) + args.settle
    ep = run_episode(env, agent, obs, max_s=max_s, on_step=record)
    end = agent.plan.q[-1]  # the plan executed last (a re-planned push's)
    err = np.hypot(ep.base[0] - end[0], ep.base[1] - end[1])
    print(
        f"{ep.failure or 'no failure'} after {ep.sim_s:.2f} s; success {ep.success}; "
        f"subtasks done {ep.subtasks_reached}; "
        f"pelvis {100 * err:.1f} cm from the plan's end; {1000 * ep.act_s:.2f} ms per act, real-time factor "
        f"{ep.real_time_factor:.2f}"
    )
    if args.video:
        video = Path(args.video)
        atomic_write(video, lambda p: iio.imwrite(p, np.stack(frames), fps=25, extension=video.suffix or ".mp4"))
        print(f"wrote {video} ({len(frames)} frames)")
    return 0 if not ep.failure else 1


def _cells(args: argparse.Namespace):
    from locoman.envs.registration import scenario_of
    from locoman.evaluation.grid import grid_cells

    cells = grid_cells(scenario_of(args.env), args.grid, args.seeds)
    # seed-major: every (mass, yaw) pair once before the next seed, so a cut run (--limit) still spans the grid
    cells = sorted(cells, key=lambda cell: (cell.seed, cell.box_mass, cell.robot_yaw))
    return cells[: args.limit] if args.limit else cells


def _eval(args: argparse.Namespace) -> int:
    """An evaluation grid: every --agent on every cell, resumable; prints the success table."""
    import locoman  # noqa: F401
    from locoman.envs.registration import scenario_of
    from locoman.evaluation.report import markdown_table
    from locoman.evaluation.runner import evaluate

    cells = _cells(args)
    cache = "" if args.cache == "none" else args.cache
    summary = evaluate(args.env, args.agent, cells, args.out, args.workers, args.max_s, cache, progress=True)
    print(markdown_table(summary, scenario_of(args.env).subtask_names))
    base = Path(args.out) / args.env
    print(f"records in {base}/<agent>/, table {base}/summary.md, plot {base}/cells.png")
    for agent, s in summary.items():
        for err in s["errors"]:
            print(f"{agent} error: {err}", file=sys.stderr)
    return 0


def _train(args: argparse.Namespace) -> int:
    """Train an RL baseline (PPO, SAC) on an env, or behaviour cloning on a demonstrations dataset."""
    import locoman  # noqa: F401

    if args.algo == "bc":
        from locoman.learning.bc import BCConfig, train_bc

        if not args.dataset:
            print("--algo bc needs --dataset ID (a Minari dataset of `locoman demos`)", file=sys.stderr)
            return 2
        out = train_bc(BCConfig(args.dataset, args.out, epochs=args.epochs, seed=args.seed))
    else:
        from locoman.learning.rl import TrainConfig, train

        cfg = TrainConfig(
            args.algo,
            args.env,
            args.out,
            timesteps=args.timesteps,
            budget_minutes=args.budget_minutes,
            n_envs=args.n_envs,
            seed=args.seed,
        )
        out = train(cfg)
    print(f"wrote {out} (run.json, curve.png); evaluate it with: locoman eval --agent {args.algo}:{out}")
    return 0


def _demos(args: argparse.Namespace) -> int:
    """Record an agent's episodes over a grid as a Minari dataset."""
    import locoman  # noqa: F401

    if args.root:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(args.root).resolve())
    from locoman.learning.demos import KEEP_ALL, datasets_root, record_demos, replay

    keep = KEEP_ALL if args.keep_failures else args.keep
    ds = record_demos(args.env, args.agent, _cells(args), args.out, keep, args.work, args.workers, args.max_s)
    if ds is None:
        print(f"no episode kept ({keep}); the recorded episodes stay in the work folder", file=sys.stderr)
        return 1
    print(f"dataset {args.out}: {ds.total_episodes} episodes, {ds.total_steps} steps, in {datasets_root()}")
    if args.check_replay:
        env = ds.recover_environment()
        replays = [replay(ds, i, env) for i in range(ds.total_episodes)]
        ok = sum(r.reproduced for r in replays)
        print(
            f"replay: {ok}/{len(replays)} episodes reproduce their success and stage; largest observation "
            f"difference {max(r.max_obs_error for r in replays):.2e}"
        )
    return 0


def _add_grid_args(p: argparse.ArgumentParser, env_ids) -> None:
    from locoman.evaluation.grid import GRIDS

    p.add_argument("--env", required=True, choices=list(env_ids), help="env id")
    p.add_argument("--grid", default="paper", choices=GRIDS, help="paper: Sec. V's grid; wide: Scenario.wide_grid")
    p.add_argument("--seeds", type=int, default=3, help="reset seeds per (box mass, yaw) cell (the pose noise)")
    p.add_argument("--limit", type=int, default=None, help="run only the first N episodes (seed-major order)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--max-s", type=float, default=None, help="cut episodes after this simulated time [s]")


def build_parser() -> argparse.ArgumentParser:
    from locoman.envs import constants as c
    from locoman.envs.registration import ENV_IDS

    ap = argparse.ArgumentParser(
        prog="locoman",
        description="Long-horizon loco-manipulation for the Unitree G1: MuJoCo Gymnasium envs for the paper's "
        "basket-retrieval (S1) and trolley-pushing (S2) scenarios.",
        epilog="Rendering is off-screen (MUJOCO_GL=egl unless set). Docs: README.md.",
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("envs", help="list env ids, spaces, control modes, subtasks, grids (and PD gains)")
    p.add_argument("--gains", action="store_true", help="also print kp, kd, damping ratio and torque limit per joint")
    p.add_argument("--layout", metavar="ENV_ID", choices=[*ENV_IDS, "all"], help="print an env's observation layout")
    p.set_defaults(func=_envs)

    p = sub.add_parser("render", help="render a scene to an image (and optionally a short rollout video)")
    p.add_argument("--env", required=True, choices=list(ENV_IDS), help="env id")
    p.add_argument("--out", required=True, help="image file to write (.png, .jpg)")
    p.add_argument("--camera", default=c.TRACK_CAMERA, choices=list(c.CAMERAS), help="camera (default: track)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument(
        "--quality",
        choices=["fast", "high"],
        help="high: shadows + antialiasing, ~10x slower on a CPU (default: high for the image, fast for the video)",
    )
    p.add_argument("--seed", type=int, default=0, help="reset seed")
    p.add_argument("--video", metavar="FILE", help="also write a rollout video (.mp4 or .gif)")
    p.add_argument("--seconds", type=float, default=4.0, help="rollout length [s] (default 4)")
    p.add_argument(
        "--policy",
        default="random",
        choices=["random", "zero"],
        help="rollout actions: small random joint-target offsets, or zero (stand)",
    )
    p.set_defaults(func=_render)

    tasks = ["basket_retrieval", "trolley", "basket", "s1", "s2"]
    p = sub.add_parser("prompts", help="print the image-generation prompts of a scenario's subtasks")
    p.add_argument("--task", required=True, choices=tasks)
    p.set_defaults(func=_prompts)

    p = sub.add_parser(
        "perceive",
        help="extract keyframes (contacts + G1 configurations) from one image per subtask",
        description="Keyframes from images (paper Sec. III-A). DIR holds <subtask>.png per subtask with sidecar "
        "files: <subtask>.mask.png, .depth.npy, .pool.npz, .pose.json (see locoman.perception.backends.sidecar; "
        "produce them with the model backends or --make-synthetic).",
    )
    p.add_argument("--task", required=True, choices=tasks)
    p.add_argument("--images", required=True, metavar="DIR", help="folder with <subtask>.png and sidecars")
    p.add_argument("--out", required=True, help="keyframes JSON to write (atomically)")
    p.add_argument("--method", default="consensus", choices=["consensus", "paper"], help="registration method")
    p.add_argument(
        "--make-synthetic",
        action="store_true",
        help="first render synthetic inputs with ground truth (truth.json) into DIR from the scene",
    )
    p.add_argument("--outliers", type=float, default=0.35, help="synthetic inputs: semantic outlier rate")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_perceive)

    p = sub.add_parser(
        "plan", help="solve a trajectory-optimization primitive, or a scenario's subtasks, and save the plan (.npz)"
    )
    p.add_argument(
        "--task",
        choices=["trolley", "basket_retrieval"],
        help="plan scenario S2 (trolley) or S1 (basket_retrieval) from the env's reset state (--box-mass, --yaw, "
        "--seed) subtask by subtask, chained into one plan, instead of a --primitive",
    )
    p.add_argument("--yaw", type=float, default=0.0, help="--task: the robot's initial yaw [rad]")
    p.add_argument(
        "--until",
        default=None,
        choices=list(dict.fromkeys(S2_SUBTASKS + S1_SUBTASKS)),
        help="--task: the last subtask to plan (default: the task's last; trolley: "
        f"{', '.join(S2_SUBTASKS)}; basket_retrieval: {', '.join(S1_SUBTASKS)})",
    )
    p.add_argument(
        "--grip",
        default="shipped",
        choices=GRIPS,
        help="--task: " + GRIP_HELP,
    )
    p.add_argument("--push-contact", default="prehensile", choices=PUSH_CONTACTS, help=PUSH_CONTACT_HELP)
    p.add_argument(
        "--keyframes",
        default=None,
        help="--task: perception's keyframes that guide the subtasks (a `locoman perceive` file, or 'default' for "
        "the shipped set); none: the IK keyframes only",
    )
    p.add_argument(
        "--keyframe-terms",
        default="all",
        help="--task with --keyframes: which keyframe terms to use, a comma list of base (eq. 9), foot (eq. 10), "
        "warm_start (or all, none)",
    )
    p.add_argument(
        "--contacts",
        default="refined",
        choices=["refined", "semantic_top1"],
        help="--task with --keyframes: the keyframes' contacts, from the geometry-refined registration or the top-1 "
        "semantic matches (geometry-unaware: the paper's naive baseline)",
    )
    p.add_argument(
        "--holistic",
        action="store_true",
        help="--task: then solve the whole scenario as one TO (paper eq. 14) from the converged subtask plans, the "
        "stops between subtasks released (several minutes more); its plan is saved if it converges",
    )
    p.add_argument("--max-iter", type=int, default=300, help="IPOPT iterations per problem (subtask) at most")
    p.add_argument(
        "--primitive",
        default="pickup",
        choices=["pickup", "walk", "step_up", "push"],
        help="pickup: lift the S2 box 0.2 m off the table in double support (~30 s); walk: --distance forward "
        "with a --turn on planned footsteps (~25 s); step_up: onto the S1 box and back down (~50 s); push: grasp "
        "the S2 trolley's handle and push it --distance along its heading (~25 s)",
    )
    p.add_argument("--distance", type=float, default=None, help="walk: forward distance [m] (1.5); push: 1.0")
    p.add_argument("--turn", type=float, default=0.6, help="walk: heading change [rad]")
    p.add_argument("--out", required=True, help="plan file to write (.npz + JSON header)")
    p.add_argument("--box-mass", type=float, default=5.0, help="pickup: box mass [kg]")
    p.add_argument(
        "--no-collisions", action="store_true", help="pickup: drop the eq. (11) keep-out constraints (box, table top)"
    )
    p.add_argument(
        "--execute",
        action="store_true",
        help="then execute the plan in physics with the tracking QP and report falls, CoM error and object lift "
        "(exit code 1 on a fall)",
    )
    p.add_argument(
        "--video", metavar="FILE", help="render the kinematic replay, or the physics rollout with --execute (.mp4)"
    )
    p.add_argument("--camera", default="track", choices=list(c.CAMERAS))
    p.add_argument("--width", type=int, default=640, help="video width [px]")
    p.add_argument("--height", type=int, default=480, help="video height [px]")
    p.add_argument("--verbose", action="store_true", help="print IPOPT's iteration log")
    p.add_argument(
        "--compiled",
        action="store_true",
        help="evaluate the NLP's node functions as compiled C (cached on disk, see `locoman cache`: the first "
        "build compiles for minutes, later runs load it)",
    )
    p.add_argument(
        "--solver",
        default="ipopt",
        choices=SOLVERS,
        help="NLP solver: ipopt (MUMPS; the reference) or fatrop (casadi's plugin, a Riccati recursion over the "
        "nodes; SX engine only, measured not to converge on the G1 problems: see benchmarks/solver_speed.py)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_plan)

    p = sub.add_parser(
        "cache", help="show (and clear) the cache of compiled solver functions ($LOCOMAN_CACHE_DIR overrides it)"
    )
    p.add_argument("--list", action="store_true", help="list the cached libraries")
    p.add_argument("--clear", action="store_true", help="delete the cached libraries")
    p.set_defaults(func=_cache)

    from locoman.planner_agent.agent import MODES, TASKS

    p = sub.add_parser(
        "agent",
        help="run one episode of a registered env with the planner agent (plans from the reset state, cached)",
        description="The planner agent in a registered env: it plans --task from the env's reset state (or loads "
        "the cached plan of that state) and acts through gymnasium's loop until the env terminates (a failure: "
        "fallen, box_dropped, trolley_tipped, trolley_stuck) or the plan plus --settle seconds have passed (the "
        "trolley task with the executable settings, whose push is re-planned at its start: until the env ends the "
        "episode, on success, a failure or its 120 s limit). "
        "Exit code 1 on a failure.",
    )
    p.add_argument("--task", default="walk", choices=TASKS, help="walk: 1.5 m + 0.6 rad; trolley: S2 up to --until")
    p.add_argument(
        "--env", default="G1BasketRetrieval-v0", choices=list(ENV_IDS), help="env id (trolley: G1Trolley-v0)"
    )
    p.add_argument(
        "--mode",
        default="tracked",
        choices=MODES,
        help="open_loop: the plan as pd_ff actions at 50 Hz; tracked: the whole-body tracking QP at 500 Hz",
    )
    p.add_argument("--until", default="push", choices=S2_SUBTASKS, help="trolley: the last subtask planned")
    p.add_argument(
        "--settings",
        default="executable",
        choices=("executable", "planner"),
        help="trolley: executable, the settings S2 executes with (planner_agent.agent.AgentConfig.executable: the "
        "point grip on the box, short brisk carry steps, an upright place, the push made for the env's handle grip "
        "and re-planned where the trolley stands); planner, the planner's defaults with --grip and --push-contact",
    )
    p.add_argument(
        "--grip",
        default="shipped",
        choices=GRIPS,
        help="trolley, --settings planner: " + GRIP_HELP,
    )
    p.add_argument(
        "--push-contact",
        default="prehensile",
        choices=PUSH_CONTACTS,
        help="trolley, --settings planner: " + PUSH_CONTACT_HELP,
    )
    p.add_argument("--box-mass", type=float, default=5.0, help="reset option box_mass [kg]")
    p.add_argument("--yaw", type=float, default=0.0, help="reset option robot_yaw [rad]")
    p.add_argument("--seed", type=int, default=0, help="reset seed (the pose noise)")
    p.add_argument("--settle", type=float, default=1.0, help="seconds run after the plan's end")
    p.add_argument(
        "--cache", default=None, help="plan cache folder (default $LOCOMAN_PLAN_CACHE or ~/.cache/locoman/plans)"
    )
    p.add_argument("--video", metavar="FILE", help="write the episode as a 25 fps video (.mp4)")
    p.add_argument("--camera", default="track", choices=list(c.CAMERAS))
    p.add_argument("--width", type=int, default=640, help="video width [px]")
    p.add_argument("--height", type=int, default=480, help="video height [px]")
    p.set_defaults(func=_agent)

    agents_help = (
        "planner (S2: the trolley task; planner:walk, planner:trolley:carry ...), ppo:PATH, sac:PATH, bc:PATH "
        "(a `locoman train` run folder), zero, random"
    )
    p = sub.add_parser(
        "eval",
        help="evaluate agents over a scenario's grid (box mass x yaw x seed): success per subtask, 95 %% intervals",
        description="Every --agent on every cell of the grid in the registered env (each in its control mode). "
        "Writes one JSON record per episode (success, the time each subtask latched, return, failure, wall time), "
        "then summary.md/.json (success per subtask and overall with Wilson 95 % intervals) and cells.png. "
        "Resumable: finished episodes are skipped; an episode that raised is recorded and retried by a rerun.",
    )
    _add_grid_args(p, ENV_IDS)
    p.add_argument("--agent", required=True, action="append", help=f"repeat for several: {agents_help}")
    p.add_argument("--out", default="results/eval", help="results folder (default results/eval)")
    p.add_argument("--cache", default=None, help="planner plan cache folder (default ~/.cache/locoman/plans; none)")
    p.set_defaults(func=_eval)

    p = sub.add_parser(
        "train",
        help="train an RL baseline (stable-baselines3 PPO, SAC) or behaviour cloning (bc, from demonstrations)",
        description="PPO/SAC on a registered env (position mode, VecNormalize, TensorBoard logs in OUT/tb, "
        "checkpoints in OUT/checkpoints; a rerun resumes from the newest), stopping at --timesteps or "
        "--budget-minutes of wall time. bc: a torch MLP fit to a Minari dataset's actions (--dataset).",
    )
    p.add_argument("--algo", required=True, choices=["ppo", "sac", "bc"])
    p.add_argument("--env", default="G1Trolley-v0", choices=list(ENV_IDS), help="env id (ppo, sac)")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--timesteps", type=int, default=1_000_000, help="env steps at most (ppo, sac)")
    p.add_argument("--budget-minutes", type=float, default=None, help="wall-clock budget [min] (ppo, sac)")
    p.add_argument("--n-envs", type=int, default=1, help="parallel envs (ppo, sac)")
    p.add_argument("--dataset", help="bc: the Minari dataset id")
    p.add_argument("--epochs", type=int, default=50, help="bc: training epochs")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_train)

    p = sub.add_parser(
        "demos",
        help="record an agent's episodes over a grid as a Minari dataset (demonstrations for imitation)",
        description="Runs --agent on the grid like `locoman eval` (resumable, episodes kept in --work) and writes "
        "the Minari dataset --out from the successful episodes (--keep SUBTASK: those that reached it; "
        "--keep-failures: all), with each episode's reset seed and options and the env spec, so "
        "minari.load_dataset(ID).recover_environment() rebuilds the env.",
    )
    _add_grid_args(p, ENV_IDS)
    p.add_argument("--agent", default="planner", help=agents_help)
    p.add_argument("--out", required=True, help="Minari dataset id, e.g. locoman/trolley/planner-v0")
    p.add_argument("--keep", default="success", help="success (default), all, or a subtask name")
    p.add_argument("--keep-failures", action="store_true", help="keep every episode (--keep all)")
    p.add_argument("--root", help="Minari datasets folder (default $MINARI_DATASETS_PATH or ~/.minari/datasets)")
    p.add_argument("--work", help="recorded-episodes folder (default ~/.cache/locoman/demos)")
    p.add_argument("--check-replay", action="store_true", help="then replay every episode and report")
    p.set_defaults(func=_demos)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, KeyError, FileNotFoundError) as e:  # bad input: the message names it and the valid choices
        print(f"locoman {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
