"""Execution in physics: the planner agent in the registered envs, open loop and tracked, from the env's reset.

Cases (each planned once from its reset state by ``PlannerAgent``, the plan cached in ``--cache``, by default
the agent's cache):

* ``walk``: the walk primitive (1.5 m forward along the reset heading, turning 0.6 rad) in
  ``G1BasketRetrieval-v0`` reset with the pose noise, ``--seeds`` resets at the headings ``WALK_YAWS``. Per mode: the
  failure ("" none), when, and the pelvis's final position and heading error against the plan's end (target:
  within 10 cm / 0.1 rad, no fall) after ``SETTLE_S`` of holding.
* ``ablation``: the tracked walk (seed 0) with the plan's walk settings or the tracker's gains changed one at a
  time from the agent's (``AgentConfig``: 0.5 s steps of at most 0.25 m, CoP within 30 % of the sole;
  ``tracking.WALKING_GAINS``): ``walk_problem``'s 0.6 s steps, the full sole patch, the tracker's default
  (stiff CoM, node-interpolated swing) gains, and each walking gain off in turn.
* ``push``: the tracked walk with a push on the pelvis (``envs.disturbances.PelvisPush``, 0.1 s, forwards and
  to either side of the reset heading, at the first single support's middle, while the left sole swings): per
  direction, which of ``--forces`` [N] it survives (no fall, ending within the walk's tolerances);
  ``push_no_stepping``: the same with ``tracking.FIXED_FOOTSTEP_GAINS``, the walking gains without the footstep
  adaptation (the trolley task's, below); ``push_ablation``: 40 N to either side with each of the walking gains'
  footstep adaptation, CoM spline and CoP margin undone in turn.
* ``carry`` / ``s2``: scenario S2 (``G1Trolley-v0``, 5 kg, yaw 0.6) planned up to the carry (walk to the box,
  pick it up, carry it to the trolley) and whole (the box onto the trolley, the push): tracked and open loop,
  the failure, the subtasks reached (the env's latched flags) and ``info["success"]``; while both palms touch the
  box, its largest tilt, how far it slid between the palms, and the wrists' pitch and yaw torques (largest, and
  the share of those steps with one at its limit).
* ``carry_held``: the carry's plan tracked with the held box in the tracker's QP (``TrackingGains.box_in_qp``,
  off in the agent's ``WALKING_GAINS``): its dynamics, the palm forces as variables, the arm torques bounded.
* ``carry_grip``: the carry planned with ``trolley_scenario.PATCH_GRIP`` (eq. (3) for the palms' patches, the
  hold's grip, wrist and waist torque bounds).
* ``carry_stepping``: the carry (shipped grip) and ``carry_point`` tracked with the footstep adaptation
  (``tracking.WALKING_GAINS``; the trolley task's walks keep their planned footsteps, ``FIXED_FOOTSTEP_GAINS``).
* ``carry_short``: ``carry_point`` planned with the carry's steps within 15 cm (``AgentConfig.carry_max_step``; the
  carry falls in its first long strides), tracked with the planned footsteps and with the footstep adaptation.
* ``carry_brisk``: ``carry_short`` with 0.5 s steps (``AgentConfig.carry_step_duration``, as the agent's walks;
  the carry's default is 0.8 s), tracked with ``POINT_CARRY_GAINS`` and with the palms' spin tied to the box's
  (``SPIN_CARRY_GAINS``: ``TrackingGains.w_grip_spin``); ``s2_brisk``: the whole S2 so, open loop and tracked with
  ``SPIN_CARRY_GAINS``; ``carry_turn`` / ``s2_turn``: the same with the box turning with the robot in the carry
  (``AgentConfig.carry_turn``, ``trolley_scenario.CARRY_TURN``); ``s2_place``: ``s2_turn`` with the place's waist
  bound at 35 N m (``AgentConfig.place_waist_torque``; ``trolley_scenario.PLACE_WAIST_TORQUE`` is 45), tracked with
  ``SPIN_CARRY_GAINS`` and with the palms' friction and torsion sharing one budget in the QP (``CONE_CARRY_GAINS``:
  ``TrackingGains.grip_cone_coupled``, as in MuJoCo's elliptic cone); ``s2_upright``: ``s2_turn`` with the palms'
  whole attitude fixed on the box (``WholeBodyProblem.grip_roll``) and the holding arms' static torques within 0.75
  of their limits (``arm_torque_ratio``) and the place out of the env's fall predicate (``AgentConfig.place_upright``,
  ``WholeBodyProblem.upright``), tracked with ``SPIN_CARRY_GAINS``; ``s2_lowered``: ``s2_upright`` with the toes
  allowed under the deck (``AgentConfig.legs_under_deck``), the placing stance nearer the box (``place_standoff``
  0.27 m) and the box lowered over 3 s along a minimum-jerk reference height (``place_lower_s``, ``place_ramp``);
  ``s2_squat``: ``s2_lowered`` with the place's torso 0.25 rad within the fall tilt (``place_tilt_margin``) and the
  waist's static torques within 40 N m (``place_waist_torque``): the box set down from a squat; ``s2_thighs``:
  ``s2_squat`` with the thighs' tops kept out of the torso (``place_thighs``); ``s2_squat_box``: ``s2_squat``'s plan
  tracked with the held box's pose task at a tenth of its weight (``TrackingGains.w_box`` 10); ``s2_deck``:
  the trolley's deck 0.45 m high (``platform_height``; 0.26 m in the scenario), ``s2_squat``'s settings less
  ``legs_under_deck`` and ``place_standoff``; ``s2_deck_torso``: ``s2_deck`` tracked with the torso's attitude as a
  task (``TrackingGains.w_torso`` 100); ``s2_squat_light``: ``s2_squat`` with the 2.5 kg box; ``s2_handhold``:
  ``s2_squat`` with the robot's own CoM over its soles in the release (``place_own_com`` 0.5) and a 1.6 s release
  (``place_release_s``), tracked in the place
  with the gripped box at rest as a handhold in the QP, every motor and joint range as QP rows, and the torso's
  attitude as a task in the set-down and the release (``HANDHOLD_GAINS``); ``s2_handhold_light``: ``s2_handhold``
  with the 2.5 kg box; ``s2_squat_handhold``: ``s2_squat``'s plan tracked with ``HANDHOLD_GAINS`` (the tracker's
  part of ``s2_handhold`` alone); ``s2_handhold_yaw``: ``s2_handhold`` on the cell whose robot starts turned by
  -0.6 rad.
* ``carry_point``: the carry planned with ``trolley_scenario.POINT_GRIP`` (point contacts that do not spin on the
  box) and wrists at 2.5 N m, the palms 5 cm above the box's centre, ``carry_momentum``; tracked with the held box
  in the QP (``POINT_CARRY_GAINS``).

* ``s2_handhold_point``: ``s2_handhold`` with the push planned on the palm spheres' point contacts
  (``AgentConfig.push_contact="point"``) and its palm wrenches applied only while the palms touch.
* ``trolley_push``: the push primitive alone (1 m, the 5 kg box on the deck), planned with the paper's prehensile
  handle grasp and with the palm spheres' point contacts on top of the bar (``primitives.POINT_PUSH``), tracked from the
  plan's first configuration with ``WALKING_GAINS`` and with the palm wrenches applied only while the palms touch:
  the fall, the trolley's travel, its path and heading errors and the palms' contact with the handle.
* ``trolley_grip``: the push primitive planned with ``primitives.EXECUTABLE_PUSH`` and tracked with the default
  gains in ``G1Trolley-v0(handle_grip="prehensile")`` (the palms grip the handle, ``envs.handle_grip``; the trolley
  in the tracker's QP) from ``--grip-seeds`` resets, and its ablation (``GRIP_ABLATION``): the same figures and the
  grips that slipped.
* ``s2_grip``: ``s2_handhold`` with the push made for execution (``AgentConfig.push_contact="executable"``) in
  ``G1Trolley-v0(handle_grip="prehensile")``, the push tracked with ``tracking.gripped_push``'s gains;
  ``s2_replan``: and the walk to the handle and the push re-planned at the push's start where the trolley is
  (``AgentConfig.replan_push``; together ``AgentConfig.executable``, the agent's default), run until the env ends the
  episode, in the cells ``--cells MASS:YAW ...``: one row per cell, merged into ``--out`` as each cell ends (under a
  lock: runs over other cells may share the file) with the code's fingerprint (``agent.episode_fingerprint``); a
  rerun skips the cells the file holds a row of made by the same code. The S2 rows also give the trolley's offset
  from its reset pose (distance, heading change) when the place ends and at the end, and the first time the robot
  touched it other than with its palms (``_TrolleyMonitor``).

Also the agent's median wall time per ``predict`` and the episode's real-time factor (simulated / wall seconds
of the control loop; planning excluded) on this machine. Writes JSON.

    python benchmarks/execution.py [--cases walk ablation push push_no_stepping push_ablation carry carry_held
        carry_grip carry_point carry_stepping carry_short carry_brisk carry_turn s2 s2_brisk
        s2_turn s2_place s2_upright s2_lowered s2_squat
        s2_thighs s2_squat_box s2_deck s2_deck_torso s2_squat_light s2_handhold s2_handhold_light
        s2_squat_handhold s2_handhold_yaw trolley_push trolley_grip s2_grip s2_replan s2_handhold_point] [--seeds 3]
        [--grip-seeds 4] [--cells 5.0:0.6 ...]
        [--out FILE.json]
    python benchmarks/execution.py --table s2_replan --out FILE.json   # the README's table of those rows
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import casadi  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import locoman  # noqa: E402
from locoman.envs import constants as c  # noqa: E402
from locoman.envs.base_env import EnvConfig  # noqa: E402
from locoman.envs.disturbances import PelvisPush  # noqa: E402
from locoman.envs.rotations import rpy_to_quat  # noqa: E402
from locoman.evaluation.episode import run_episode  # noqa: E402
from locoman.io import update_json  # noqa: E402
from locoman.planner_agent.agent import (  # noqa: E402
    AgentConfig,
    PlannerAgent,
    default_cache_dir,
    episode_fingerprint,
    make_env,
)
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import EXECUTABLE_PUSH, POINT_PUSH, push_from_scenario  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.tracking import (  # noqa: E402
    FIXED_FOOTSTEP_GAINS,
    S2_CARRY_GAINS,
    S2_GAINS,
    S2_PLACE_GAINS,
    WALKING_GAINS,
    PlanTracker,
    TrackingGains,
    tracking_env,
)
from locoman.planner_agent.trolley_scenario import PATCH_GRIP, POINT_GRIP  # noqa: E402
from locoman.tasks.predicates import wrap_angle  # noqa: E402
from locoman.tasks.spec import TrolleyObject  # noqa: E402

SETTLE_S = 1.0  # [s] held after the plan's end before the final pose is measured
S2_EPISODE_S = 120.0  # [s] the S2 episodes' step limit
WALK_TOLERANCE = (0.10, 0.10)  # [m], [rad]: the target for the walk's end
CASES = (
    "walk",
    "ablation",
    "push",
    "push_no_stepping",
    "push_ablation",
    "carry",
    "carry_held",
    "carry_grip",
    "carry_point",
    "carry_stepping",
    "carry_short",
    "carry_brisk",
    "carry_turn",
    "s2",
    "s2_brisk",
    "s2_turn",
    "s2_place",
    "s2_upright",
    "s2_lowered",
    "s2_squat",
    "s2_thighs",
    "s2_squat_box",
    "s2_deck",
    "s2_deck_torso",
    "s2_squat_light",
    "s2_handhold",
    "s2_handhold_light",
    "s2_squat_handhold",
    "s2_handhold_yaw",
    "trolley_push",
    "trolley_grip",
    "s2_grip",
    "s2_replan",
    "s2_handhold_point",
)
# carry_point: the palms as point contacts that do not spin on the box (POINT_GRIP), the wrists' static torques
# within half their 5 N m, the grasp 5 cm above the box's centre, the carry's angular-momentum terms; tracked with
# the held box in the QP and the palm spheres' torsional friction (0.02 m, constants.HAND_FRICTION).
POINT_CARRY_GRIP = POINT_GRIP | {"wrist_torque_max": 2.5}
POINT_CARRY = {"grasp_height": 0.05, "carry_momentum": True}
POINT_CARRY_GAINS = dataclasses.replace(FIXED_FOOTSTEP_GAINS, box_in_qp=True, grip_torsion=c.HAND_FRICTION[1])
POINT_CARRY_STEPPING = dataclasses.replace(WALKING_GAINS, box_in_qp=True, grip_torsion=c.HAND_FRICTION[1])
SHORT_CARRY = POINT_CARRY | {"carry_max_step": 0.15}  # carry_short: carry_point's plan with steps of 15 cm at most
BRISK_CARRY = SHORT_CARRY | {"carry_step_duration": 0.5}  # carry_brisk: and 0.5 s steps, as the agent's walks
TURN_CARRY = BRISK_CARRY | {"carry_turn": True}  # carry_turn: and the box turning with the robot (CARRY_TURN)
# The palms spin with the box about the grasp line in the QP (TrackingGains.w_grip_spin), as torsional friction does.
SPIN_CARRY_GAINS = S2_CARRY_GAINS  # POINT_CARRY_GAINS with w_grip_spin 1000
# s2_place: the place's waist bound lowered (its bow saturated the waist pitch motor), and the palms' friction and
# torsion as one budget in the QP (TrackingGains.grip_cone_coupled).
PLACE_CARRY = TURN_CARRY | {"place_waist_torque": 35.0}
CONE_CARRY_GAINS = dataclasses.replace(SPIN_CARRY_GAINS, grip_cone_coupled=True)
# s2_upright: the palms' whole attitude fixed on the box (``grip_roll``: a palm sphere turned about a tangent of the
# face rolls along it) and each holding arm's static torques within 0.75 of its motors' limits (``arm_torque_ratio``;
# the tracker holds the arms within 0.9); the place out of the env's fall predicate (``place_upright``).
UPRIGHT_GRIP = POINT_CARRY_GRIP | {"grip_roll": True, "arm_torque_ratio": 0.75}
UPRIGHT_CARRY = TURN_CARRY | {"place_upright": True}
# s2_lowered: s2_upright with the toes allowed under the deck's edge (the legs kept out of the deck slab and wheels,
# ``legs_under_deck``), the placing stance 0.27 m from the box (0.35: the pick-up's), and the box lowered over 3 s
# along a minimum-jerk reference height (``place_lower_s``, ``place_ramp``; with the deck's height as the reference
# at every node the plan drops the box 0.2 m in the first 0.25 s and the tracked waist pitch saturates).
LOWERED_CARRY = UPRIGHT_CARRY | {
    "legs_under_deck": True,
    "place_standoff": 0.27,
    "place_lower_s": 3.0,
    "place_ramp": True,
}
# s2_squat: s2_lowered with the place's torso 0.25 rad within the env's fall tilt (``place_tilt_margin``; 0.1 before)
# and the waist's static torques within 40 N m (45): the box set down from a squat (pelvis at 0.40 m) instead of a bow
# that saturated the tracked waist pitch motor.
SQUAT_CARRY = LOWERED_CARRY | {"place_tilt_margin": 0.25, "place_waist_torque": 40.0}
# s2_thighs: s2_squat with the thighs' tops kept out of the torso (``place_thighs``): its squat, hip pitch at the
# -2.53 rad limit, pressed the left thigh 3-6 mm into the torso mesh at the set-down (MuJoCo, at the plan's nodes).
THIGHS_CARRY = SQUAT_CARRY | {"place_thighs": True}
# s2_squat_box: s2_squat's plan tracked with the held box's pose task at a tenth of its weight (TrackingGains.w_box
# 10 instead of 100): at 100 it pulls the torso forward of the plan's as the box is lowered.
SQUAT_BOX_GAINS = dataclasses.replace(SPIN_CARRY_GAINS, w_box=10.0)
# s2_deck: the trolley's deck at DECK_HEIGHT instead of 0.26 m (``G1Trolley-v0``'s ``platform_height``), with
# s2_squat's settings less the toes under the deck and the nearer stance (with them the carry to the raised deck
# stops at its iteration limit): on the 0.26 m deck the plan's static waist pitch torque is at its 40 N m bound for
# the 3 s the box is lowered, and the tracked waist pitch motor at the G1's 50 N m.
DECK_HEIGHT = 0.45
DECK_CARRY = {k: v for k, v in SQUAT_CARRY.items() if k not in ("legs_under_deck", "place_standoff")}
# s2_deck_torso: s2_deck tracked with the torso's attitude as a task (TrackingGains.w_torso): in s2_deck the tracked
# torso leans further than the plan's as the plan bows (the waist does not bend back as far as the plan's).
TORSO_GAINS = dataclasses.replace(SPIN_CARRY_GAINS, w_torso=100.0)
# s2_handhold: s2_squat's plan with the robot's own CoM within half the soles' half length of their midpoint in the
# release (``place_own_com``; s2_squat lets go with it 6.4 cm behind, beyond the tracker's CoP margin, and falls back
# when the release's planned momentum is not met) and the release over 1.6 s instead of 0.8 (``place_release_s``),
# tracked in the place with the gripped box on the deck as a
# handhold (``box_support_in_qp``: the plan leans on it, its own CoM 9 cm behind the soles in the set-down), every
# motor and joint range in the QP (clipped after it, the waist pitch collapsed to its range at 50 N m), and the
# torso's attitude in the set-down and the release (with it in the lowering too, the torso leans beyond the fall tilt
# there; without it, the tracked waist bends back to its range as the robot stands up, and the robot falls back).
HANDHOLD_CARRY = SQUAT_CARRY | {"place_own_com": 0.5, "place_release_s": 1.6}
HANDHOLD_GAINS = S2_PLACE_GAINS

# s2_handhold_point: s2_handhold with the push planned on the palm spheres' point contacts (``push_contact``), the
# push's palm wrenches applied only while the palms touch.
HANDHOLD_POINT_CARRY = HANDHOLD_CARRY | {"push_contact": "point"}
# s2_grip: s2_handhold with the push made for execution (AgentConfig.push_contact="executable"), in the env whose
# palms grip the handle (handle_grip="prehensile"), the push tracked with tracking.gripped_push's gains.
GRIP_CARRY = HANDHOLD_CARRY | {"push_contact": "executable"}
REPLAN_CARRY = GRIP_CARRY | {"replan_push": True}  # s2_replan: and the push re-planned where the trolley is
GRIP_GAINS_S2 = S2_GAINS  # gripped_push(HANDHOLD_GAINS)
HANDHOLD_POINT_GAINS = dataclasses.replace(
    HANDHOLD_GAINS,
    phases=(*HANDHOLD_GAINS.phases, ("push", dataclasses.replace(SPIN_CARRY_GAINS, felt_hand_wrenches=True))),
)


def _walk_episode(mode: str, seed: int, cache: Path, force=None, config=None, gains=None, yaw: float = 0.0) -> dict:
    env = make_env("G1BasketRetrieval-v0", mode)
    agent = PlannerAgent("walk", mode, config=config, cache_dir=cache, gains=gains)
    if force is not None:
        env = PelvisPush(env, force, start_s=0.0)
    obs, _ = env.reset(seed=seed, options={"robot_yaw": yaw})
    plan = agent.reset(env)
    if force is not None:  # the push acts in the middle of the first single support
        name, a, b = next(p for p in plan.phases if p[0].startswith("step"))
        env.start_s = float(0.5 * (plan.t[a] + plan.t[b]))
    ep = run_episode(env, agent, obs, max_s=float(plan.t[-1]) + SETTLE_S)
    yaw_end = float(plan.q[-1, 5])
    pos_err = float(np.hypot(ep.base[0] - plan.q[-1, 0], ep.base[1] - plan.q[-1, 1]))
    yaw_err = abs(wrap_angle(ep.base[2] - yaw_end))
    reached = not ep.failure and pos_err <= WALK_TOLERANCE[0] and yaw_err <= WALK_TOLERANCE[1]
    return {
        "mode": mode,
        "seed": seed,
        "robot_yaw": yaw,
        "failure": ep.failure,
        "end_s": ep.sim_s,
        "plan_s": float(plan.t[-1]),
        "plan_status": agent.plan_status,
        "final_position_error_m": pos_err,
        "final_yaw_error_rad": yaw_err,
        "reached": reached,
        "act_ms": 1000 * ep.act_s,
        "real_time_factor": ep.real_time_factor,
    }


WALK_YAWS = (0.0, -0.6, -1.2, 0.3)  # [rad] reset headings whose walks stay clear of the S1 box and shelf


def run_walk(seeds: int, cache: Path) -> list[dict]:
    """Resets ``seed`` = 0 .. seeds - 1 at the headings :data:`WALK_YAWS` in turn (the pose noise is a translation,
    under which physics and plan are invariant: the heading is what varies the rollout)."""
    rows = []
    for mode in ("open_loop", "tracked"):
        for s in range(seeds):
            rows.append(_walk_episode(mode, s, cache, yaw=WALK_YAWS[s % len(WALK_YAWS)]))
    return rows


ABLATIONS = {
    "agent (0.5 s steps, CoP 30 %, WALKING_GAINS)": ({}, None),
    "0.6 s steps of 0.3 m": ({"step_duration": 0.6, "max_step": 0.3}, None),
    "CoP on the full sole": ({"cop_margin": 1.0}, None),
    "the tracker's default gains": ({}, TrackingGains()),
    "no DCM gains": ({}, dataclasses.replace(WALKING_GAINS, com_dcm_k=None)),
    "no swing splines": ({}, dataclasses.replace(WALKING_GAINS, swing_spline=False, step_adjust=None)),
    "no footstep adaptation": ({}, dataclasses.replace(WALKING_GAINS, step_adjust=None)),
    "FIXED_FOOTSTEP_GAINS (the walking gains before the adaptation)": ({}, FIXED_FOOTSTEP_GAINS),
    "no CoM spline": ({}, dataclasses.replace(WALKING_GAINS, com_spline=False)),
    "CoP on 60 % of the patch": ({}, dataclasses.replace(WALKING_GAINS, cop_margin=0.6)),
}
# The push ablation: the walking gains, and each of the footstep adaptation's three changes undone alone.
PUSH_ABLATIONS = {"WALKING_GAINS": WALKING_GAINS} | {
    name: ABLATIONS[name][1] for name in ("no footstep adaptation", "no CoM spline", "CoP on 60 % of the patch")
}


def run_push_ablation(cache: Path, force: float = 40.0) -> list[dict]:
    rows = []
    for name, gains in PUSH_ABLATIONS.items():
        for direction in ("left", "right"):
            r = _walk_episode("tracked", 0, cache, force=force * np.array(PUSHES[direction]), gains=gains)
            rows.append({"variant": name, "direction": direction, "force_n": force, **r})
    return rows


def run_ablation(cache: Path) -> list[dict]:
    rows = []
    for name, (settings, gains) in ABLATIONS.items():
        r = _walk_episode("tracked", 0, cache, config=AgentConfig(**settings), gains=gains)
        rows.append({"variant": name, **r})
    return rows


PUSHES = {"front": (1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0)}  # seed 0 faces +x


def run_push(forces: list[float], cache: Path, gains=None) -> list[dict]:
    rows = []
    for direction, axis in PUSHES.items():
        for f in forces:
            r = _walk_episode("tracked", 0, cache, force=f * np.array(axis), gains=gains)
            rows.append({"direction": direction, "force_n": f, **r})
    return rows


def _scenario_episode(
    mode: str,
    until: str,
    cache: Path,
    grip: dict | None = None,
    gains=None,
    deck: float | None = None,
    box_mass: float = 5.0,
    yaw: float = 0.6,
    handle_grip: str = "none",
    to_the_end: bool = False,
    **settings,
) -> dict:
    """One S2 episode (the cell of ``box_mass`` [kg] and robot ``yaw`` [rad]); ``deck``: the trolley's deck height [m]
    (None: the scenario's); ``handle_grip``: the env's; ``to_the_end``: run until the env ends the episode
    (success, a failure, its step limit) rather than for the plan's duration (a re-planned push runs longer);
    ``settings``: further :class:`AgentConfig` fields (``grasp_height``, ``carry_momentum``)."""
    # The registered 60 s episode is shorter than the S2 plans (91 s): room for the whole plan.
    steps = round(S2_EPISODE_S / (EnvConfig().sim_dt if mode == "tracked" else EnvConfig().ctrl_dt))
    env = make_env("G1Trolley-v0", mode, platform_height=deck, max_episode_steps=steps, handle_grip=handle_grip)
    config = AgentConfig(until=until, grip=tuple((grip or {}).items()), **settings)
    agent = PlannerAgent("trolley", mode, config=config, cache_dir=cache, gains=gains)
    obs, _ = env.reset(seed=0, options={"box_mass": box_mass, "robot_yaw": yaw})
    plan = agent.reset(env)
    monitor, trolley = _GripMonitor(env.unwrapped, plan), _TrolleyMonitor(env.unwrapped, plan)

    def on_step(e) -> None:
        monitor(e)
        trolley(e)

    ep = run_episode(env, agent, obs, max_s=None if to_the_end else float(plan.t[-1]) + SETTLE_S, on_step=on_step)
    return {
        "mode": mode,
        "until": until,
        "grip": grip or {},
        "box_in_qp": bool(gains is not None and gains.box_in_qp),
        "step_adjust": None if gains is None else gains.step_adjust,
        **({"settings": settings, "grip_torsion": gains.grip_torsion} if settings else {}),
        **({"w_grip_spin": gains.w_grip_spin, "grip_cone_coupled": gains.grip_cone_coupled} if gains else {}),
        **({"w_box": gains.w_box, "w_torso": gains.w_torso} if gains else {}),
        **({"deck_m": deck} if deck is not None else {}),
        **({"handle_grip": handle_grip} if handle_grip != "none" else {}),
        "box_mass": box_mass,
        "robot_yaw": yaw,
        "plan_status": agent.plan_status,
        "plan_subtasks": plan.parameters.get("subtasks"),
        "plan_s": float(plan.t[-1]),
        "plan_set_down": _set_down(plan, env.unwrapped.model),  # None: no place in the plan
        "failure": ep.failure,
        "end_s": ep.sim_s,
        "subtasks_reached": ep.subtasks_reached,
        "success": ep.success,
        "trolley_pushed_m": float(ep.info["flags"]["trolley_pushed"]),  # at the end, before a push: rolled away
        "act_ms": 1000 * ep.act_s,
        "real_time_factor": ep.real_time_factor,
        **({"replans": agent.replans} if agent.replans else {}),
        **monitor.summary(),
        **trolley.summary(),
    }


# trolley_push: the push primitive's two handle contacts.
TROLLEY_PUSHES = ("prehensile", "point")
PUSH_SETTLE_S = 2.0  # [s] held after the push plan's end
PUSH_BOX_MASS = 5.0  # [kg] the box on the deck


def _push_setup(seed: int, handle_grip: str = "none"):
    """A tracking env of ``G1Trolley-v0`` reset at ``seed`` (seed 0: without the pose noise) with the 5 kg box on
    the trolley's deck at its centre: (env, reset options, trolley spec, box spec, the box's deck position, the load
    of :func:`primitives.push_from_scenario`)."""
    env = tracking_env("G1Trolley-v0", handle_grip=handle_grip).unwrapped
    reset = {"randomize_poses": seed > 0, "box_mass": PUSH_BOX_MASS}
    env.reset(seed=seed, options=reset)
    trolley = next(o for o in env.scenario.objects if isinstance(o, TrolleyObject))
    box = next(o for o in env.scenario.objects if o.name == env.scenario.manipulated_box)
    deck = env.data.xpos[env.model.body(trolley.name).id].copy()
    deck[2] = trolley.platform_height + trolley.platform_size[2] / 2 + 1e-3  # the deck's top, the box's origin
    load = (PUSH_BOX_MASS, tuple(deck[:2]), PUSH_BOX_MASS * (box.size[0] ** 2 + box.size[1] ** 2) / 12)
    return env, reset, trolley, box, deck, load


def _push_episode(env, seed: int, reset: dict, plan, gains, trolley, box, deck) -> dict:
    """Track the push ``plan`` in ``env`` from its first configuration (the box on the deck) to its end and
    ``PUSH_SETTLE_S`` after: the fall, the trolley's travel along its initial heading, its largest path and heading
    errors against the plan, the share of control steps with both palms on the handle (touching it, or gripping it
    with ``handle_grip="prehensile"``), the grips that slipped, the time per control step."""
    env.reset(seed=seed, options=reset)
    X = plan.objects[trolley.name]
    objects = {n: np.concatenate([x[0, :3], rpy_to_quat(x[0, 3:6])]) for n, x in plan.objects.items()}
    objects[box.name] = np.concatenate([deck, rpy_to_quat((0.0, 0.0, 0.0))])
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0], objects)
    tracker = PlanTracker(env, plan, gains)
    b = env.model.body(trolley.name).id
    palms = [env.model.geom(g).id for g in c.HAND_GEOMS]
    bar = env.model.geom(f"{trolley.name}_handle").id
    on_bar, path_err, yaw_err, act_s, fall = [], [], [], [], None
    heading = np.array([np.cos(X[0, 5]), np.sin(X[0, 5])])
    times = np.arange(0.0, plan.t[-1] + PUSH_SETTLE_S, env.config.ctrl_dt)
    t_loop = time.perf_counter()
    for t in times:
        t_act = time.perf_counter()
        tau = tracker.torques(min(t, plan.t[-1]))
        act_s.append(time.perf_counter() - t_act)
        _, _, _, _, info = env.step((tau / env.torque_limit).astype(np.float32))
        pairs = {frozenset((con.geom1, con.geom2)) for con in env.data.contact[: env.data.ncon]}
        held = info["handle_grip"]
        on_bar.append(all(frozenset((p, bar)) in pairs or g for p, g in zip(palms, held, strict=True)))
        te = min(t + env.config.ctrl_dt, plan.t[-1])
        ref = np.array([np.interp(te, plan.t, X[:, i]) for i in (0, 1, 5)])
        R = env.data.xmat[b].reshape(3, 3)
        path_err.append(float(np.linalg.norm(env.data.xpos[b][:2] - ref[:2])))
        yaw_err.append(abs(float(wrap_angle(np.arctan2(R[1, 0], R[0, 0]) - ref[2]))))
        if info["fallen"]:
            fall = float(t)
            break
    wall = time.perf_counter() - t_loop
    flags = env.evaluate()["flags"]
    return {
        "fell": fall is not None,
        "fall_s": fall,
        "trolley_pushed_m": float((env.data.xpos[b][:2] - X[0, :2]) @ heading),
        "box_on_trolley": bool(flags["box_on_trolley"]),
        "max_path_error_m": max(path_err),
        "max_heading_error_rad": max(yaw_err),
        "palms_on_handle": float(np.mean(on_bar)),
        "grip_releases": int(info["grip_releases"]),
        "act_ms": 1000 * float(np.median(act_s)),
        "real_time_factor": len(on_bar) * env.config.ctrl_dt / wall,
    }


def run_trolley_push() -> list[dict]:
    """The push primitive alone (1 m, the box on the deck: the trolley's dynamics carry it) planned from the
    unrandomized S2 reset's trolley and tracked in physics from the plan's first configuration, per handle contact
    (:data:`TROLLEY_PUSHES`: the prehensile grasp, ``primitives.POINT_PUSH``) and per tracking gains (the walking
    gains, with the palm wrenches applied only while the palms touch), on the palm spheres (``handle_grip="none"``)."""
    model = G1Symbolic()
    felt = dataclasses.replace(WALKING_GAINS, felt_hand_wrenches=True)
    rows = []
    for contact in TROLLEY_PUSHES:
        settings = POINT_PUSH if contact == "point" else {}
        env, reset, trolley, box, deck, load = _push_setup(0)
        problem = push_from_scenario(env, model, distance=1.0, load=load, **settings)
        t0 = time.perf_counter()
        plan = TrajectoryOptimizer(model).solve(problem)
        solve_s = time.perf_counter() - t0
        for label, gains in (("WALKING_GAINS", WALKING_GAINS), ("WALKING_GAINS, felt_hand_wrenches", felt)):
            rows.append(
                {
                    "handle_contact": contact,
                    "settings": {k: v for k, v in settings.items() if k != "handle_contact"},
                    "gains": label,
                    "plan_status": plan.solver.status,
                    "plan_solve_s": solve_s,
                    "plan_s": float(plan.t[-1]),
                    **_push_episode(env, 0, reset, plan, gains, trolley, box, deck),
                }
            )
    return rows


# trolley_grip: the executable push with the env's prehensile grip, per reset, and its ablation (seed 0): each of
# EXECUTABLE_PUSH's settings back at push_from_scenario's default, the palm spheres without the grip, the walking
# gains instead of the default ones, the trolley out of the tracker's QP.
GRIP_ABLATION = (
    ("EXECUTABLE_PUSH", {}, "prehensile", "TrackingGains()"),
    ("handle_force 0 (the paper's weights)", {"weights": None}, "prehensile", "TrackingGains()"),
    ("CoP on the full sole", {"cop_margin": None}, "prehensile", "TrackingGains()"),
    ("0.6 s steps", {"step_duration": None}, "prehensile", "TrackingGains()"),
    ("time steps within 50 %", {"dt_scale": None}, "prehensile", "TrackingGains()"),
    ("no grip (palm spheres)", {}, "none", "TrackingGains()"),
    ("WALKING_GAINS", {}, "prehensile", "WALKING_GAINS"),
    ("trolley not in the QP", {}, "prehensile", "trolley_in_qp=False"),
)
GRIP_GAINS = {
    "TrackingGains()": TrackingGains(),
    "WALKING_GAINS": WALKING_GAINS,
    "trolley_in_qp=False": TrackingGains(trolley_in_qp=False),
}


def run_trolley_grip(seeds: int) -> list[dict]:
    """The push primitive (1 m, the 5 kg box on the deck) planned with :data:`primitives.EXECUTABLE_PUSH` and
    tracked with the default gains in ``G1Trolley-v0(handle_grip="prehensile")`` from ``seeds`` resets (seed 0
    without the pose noise, the others with it), then the ablation :data:`GRIP_ABLATION` at seed 0."""
    model = G1Symbolic()
    runs = [(0, *GRIP_ABLATION[0])] + [(seed, *GRIP_ABLATION[0]) for seed in range(1, seeds)]
    runs += [(0, *variant) for variant in GRIP_ABLATION[1:]]
    plans: dict = {}
    rows = []
    for seed, label, undo, grip, gains in runs:
        settings = {k: v for k, v in EXECUTABLE_PUSH.items() if k not in undo}
        env, reset, trolley, box, deck, load = _push_setup(seed, grip)
        key = (seed, tuple(sorted(undo)))
        if key not in plans:
            problem = push_from_scenario(env, model, distance=1.0, load=load, **settings)
            t0 = time.perf_counter()
            plans[key] = (TrajectoryOptimizer(model).solve(problem), time.perf_counter() - t0)
        plan, solve_s = plans[key]
        row = {
            "variant": label,
            "seed": seed,
            "handle_grip": grip,
            "gains": gains,
            "plan_status": plan.solver.status,
            "plan_solve_s": solve_s,
            "plan_s": float(plan.t[-1]),
            **_push_episode(env, seed, reset, plan, GRIP_GAINS[gains], trolley, box, deck),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def _set_down(plan, model) -> dict | None:
    """What the plan does in the place's set-down (the deck takes the box's weight from the palms): the pelvis's
    height [m] and pitch [rad] at its first and last node, the waist pitch's and the left hip pitch's smallest values
    [rad] (negative: bent back; flexed), and at its first node how far the robot's own CoM (without the box) is ahead
    of the midpoint of the ankle roll links along the pelvis's heading [m] (negative: behind the feet); over the
    lowering before it, the largest static waist pitch torque [N m] of its nodes (:func:`_static_torque`)."""
    phase = next(((a, b) for name, a, b in plan.phases if name == "place/set_down"), None)
    if phase is None:
        return None
    a, b = phase[0], min(phase[1], len(plan.t)) - 1  # the phase's nodes a .. b
    q = plan.q
    d = mujoco.MjData(model)
    d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(q[a])[0]
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    feet = np.mean([d.xpos[model.body(f"{side}_ankle_roll_link").id] for side in ("left", "right")], axis=0)
    heading = np.array([np.cos(q[a, 5]), np.sin(q[a, 5])])
    waist, hip = (6 + c.JOINT_NAMES.index(f"{n}_joint") for n in ("waist_pitch", "left_hip_pitch"))
    lower = next((range(a, b) for name, a, b in plan.phases if name == "place/lower"), range(0))
    return {
        "lower_waist_static_max_nm": max(
            (abs(_static_torque(model, plan, k, "waist_pitch_joint")) for k in lower), default=None
        ),
        "t_s": [float(plan.t[a]), float(plan.t[b])],
        "pelvis_z_m": [float(q[a, 2]), float(q[b, 2])],
        "pelvis_pitch_rad": [float(q[a, 4]), float(q[b, 4])],
        "pelvis_pitch_max_rad": float(q[a : b + 1, 4].max()),
        "waist_pitch_min_rad": float(q[a : b + 1, waist].min()),
        "left_hip_pitch_min_rad": float(q[a : b + 1, hip].min()),
        "robot_com_ahead_of_feet_m": float(heading @ (d.subtree_com[1][:2] - feet[:2])),
    }


def _static_torque(model, plan, k: int, joint: str) -> float:
    """The torque [N m] at ``joint`` that holds the plan's node ``k`` still against gravity and the plan's palm
    wrenches (MuJoCo's bias forces at zero velocity less the palms' Jacobians transposed times the wrenches)."""
    d = mujoco.MjData(model)
    d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(plan.q[k])[0]
    mujoco.mj_forward(model, d)
    tau = d.qfrc_bias.copy()
    for site, hand in zip(c.HAND_SITES, ("left_hand", "right_hand"), strict=True):
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, d, jp, jr, model.site(site).id)
        tau -= jp.T @ plan.forces[hand][k] + jr.T @ plan.moments[hand][k]
    return float(tau[model.jnt_dofadr[model.joint(joint).id]])


class _TrolleyMonitor:
    """The trolley against its reset pose: its planar offset (distance [m], heading change [rad]) when the plan's
    place ends and at the episode's end, and the first time a robot body other than the palms touches it [s]
    (None: never; the palms grip its handle, the rest of the robot is planned clear of it)."""

    def __init__(self, env, plan):
        m = env.model
        self.body = m.body(next(o.name for o in env.scenario.objects if isinstance(o, TrolleyObject))).id
        self.robot = m.body_rootid[m.body(c.PELVIS_BODY).id]
        self.palms = [m.geom(g).id for g in c.HAND_GEOMS]
        ends = [float(plan.t[b - 1]) for name, _, b in plan.phases if name.startswith("place/")]
        self.place_end_s = max(ends) if ends else None
        self.start = self.last = self._pose(env.data)
        self.at_place_end, self.touched = None, None

    def _pose(self, d) -> tuple[np.ndarray, float]:
        R = d.xmat[self.body].reshape(3, 3)
        return d.xpos[self.body][:2].copy(), float(np.arctan2(R[1, 0], R[0, 0]))

    def _offset(self, pose) -> list[float]:
        return [float(np.linalg.norm(pose[0] - self.start[0])), abs(float(wrap_angle(pose[1] - self.start[1])))]

    def __call__(self, env) -> None:
        m, d = env.model, env.data
        self.last = self._pose(d)
        if self.at_place_end is None and self.place_end_s is not None and d.time >= self.place_end_s:
            self.at_place_end = self._offset(self.last)
        if self.touched is None and d.ncon:
            geoms = d.contact.geom[: d.ncon]  # (ncon, 2)
            roots = m.body_rootid[m.geom_bodyid[geoms]]
            robot = (roots == self.robot) & ~np.isin(geoms, self.palms)
            if np.any(robot[:, ::-1] & (roots == self.body)):  # a robot geom (not a palm) against the trolley
                self.touched = float(d.time)

    def summary(self) -> dict:
        return {
            "trolley_off_place_end": self.at_place_end,  # [m, rad]; None: the place not reached
            "trolley_off_end": self._offset(self.last),  # [m, rad]
            "robot_touched_trolley_s": self.touched,
        }


class _GripMonitor:
    """The box in the palms while both palm spheres touch it: its largest tilt (angle of its z axis from the
    vertical [deg], ``predicates.TIP_ANGLE`` ends the episode), how far it slid down between the palms [m]
    (its height above the palms' midpoint, first grasped sample minus the lowest), how far each palm (left, right)
    moved on the box (its sphere's centre in the box's frame, the farthest from the first grasped sample [m]), and
    the wrists' pitch and yaw motor torques: the largest [N m] and the share of the samples with one within 1 % of
    its limit; the waist pitch motor's share of those samples within 1 % of its limit and the first time it got
    there [s]; and while the box is lowered (gripped, before it first touches the trolley) the waist pitch motor's
    median torque magnitude [N m] and the largest error of the
    torso's tilt from the vertical against the plan's (tracked minus planned [rad], positive: leaning further) and of
    the waist pitch joint (tracked minus planned [rad], positive: bent further forward), the plan's by forward
    kinematics of its configuration interpolated at the sample's time."""

    def __init__(self, env, plan):
        m = env.model
        self.plan, self._scratch = plan, mujoco.MjData(m)
        trolley = next(o.name for o in env.scenario.objects if isinstance(o, TrolleyObject))
        self.torso, self.trolley = m.body("torso_link").id, m.body(trolley).id
        self.place_s = next((float(plan.t[a]) for name, a, _ in plan.phases if name.startswith("place/")), np.inf)
        self.waist_q = 7 + c.JOINT_NAMES.index("waist_pitch_joint")
        self.lowering, self.lowering_waist, self.landed = [], [], False
        self.box = m.body(env.scenario.manipulated_box).id
        self.palms = [m.geom(g).id for g in c.HAND_GEOMS]
        wrists = [n for n in c.JOINT_NAMES if "wrist_pitch" in n or "wrist_yaw" in n]
        self.wrists = [m.actuator(n).id for n in wrists]
        self.wrist_limit = np.array([m.jnt_actfrcrange[m.joint(n).id, 1] for n in wrists])
        self.waist = m.actuator("waist_pitch_joint").id
        self.waist_limit = float(m.jnt_actfrcrange[m.joint("waist_pitch_joint").id, 1])
        self.tilt, self.heights, self.wrist, self.on_box, self.waist_at = 0.0, [], [], [], []

    def __call__(self, env) -> None:
        m, d = env.model, env.data
        touching = set()
        for con in d.contact[: d.ncon]:
            for a, b in ((con.geom1, con.geom2), (con.geom2, con.geom1)):
                if a in self.palms and m.geom_bodyid[b] == self.box:
                    touching.add(a)
        if len(touching) < 2:
            return
        self.landed = self.landed or any(
            self.box in (m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2])
            and self.trolley in (m.body_rootid[m.geom_bodyid[con.geom1]], m.body_rootid[m.geom_bodyid[con.geom2]])
            for con in d.contact[: d.ncon]
        )
        if not self.landed and d.time >= self.place_s:
            q = np.array([np.interp(d.time, self.plan.t, self.plan.q[:, i]) for i in range(self.plan.q.shape[1])])
            ref = self._scratch
            ref.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(q)[0]
            mujoco.mj_kinematics(m, ref)
            tilt = [float(np.arccos(np.clip(x.xmat[self.torso][8], -1.0, 1.0))) for x in (d, ref)]
            self.lowering.append((tilt[0] - tilt[1], float(d.qpos[self.waist_q] - ref.qpos[self.waist_q])))
            self.lowering_waist.append(abs(float(d.actuator_force[self.waist])))
        self.tilt = max(self.tilt, float(np.degrees(np.arccos(np.clip(d.xmat[self.box][8], -1.0, 1.0)))))
        self.heights.append(float(d.xpos[self.box][2] - np.mean([d.geom_xpos[g][2] for g in self.palms])))
        self.wrist.append(np.abs(d.actuator_force[self.wrists]))
        R = d.xmat[self.box].reshape(3, 3)
        self.on_box.append([R.T @ (d.geom_xpos[g] - d.xpos[self.box]) for g in self.palms])
        if abs(d.actuator_force[self.waist]) >= 0.99 * self.waist_limit:
            self.waist_at.append(float(d.time))

    def summary(self) -> dict:
        if not self.heights:
            return {
                "grip_max_tilt_deg": self.tilt,
                "grip_slide_m": None,
                "palm_slide_m": None,
                "wrist_max_nm": None,
                "wrist_at_limit": None,
                "waist_pitch_at_limit": None,
                "waist_pitch_limit_first_s": None,
                "lowering_torso_tilt_error_max_rad": None,
                "lowering_waist_pitch_error_max_rad": None,
                "lowering_waist_torque_median_nm": None,
            }
        wrist, on_box = np.array(self.wrist), np.array(self.on_box)
        return {
            "grip_max_tilt_deg": self.tilt,
            "grip_slide_m": self.heights[0] - min(self.heights),
            "palm_slide_m": np.max(np.linalg.norm(on_box - on_box[0], axis=2), axis=0).tolist(),
            "wrist_max_nm": float(wrist.max()),
            "wrist_at_limit": float(np.mean(np.any(wrist >= 0.99 * self.wrist_limit, axis=1))),
            "waist_pitch_at_limit": len(self.waist_at) / len(self.heights),
            "waist_pitch_limit_first_s": self.waist_at[0] if self.waist_at else None,
            **dict(
                zip(
                    ("lowering_torso_tilt_error_max_rad", "lowering_waist_pitch_error_max_rad"),
                    (float(e[np.argmax(np.abs(e))]) for e in np.array(self.lowering).T)
                    if self.lowering
                    else (None, None),
                    strict=True,
                )
            ),
            "lowering_waist_torque_median_nm": float(np.median(self.lowering_waist)) if self.lowering_waist else None,
        }


def run_scenario(until: str, cache: Path, grip: dict | None = None) -> list[dict]:
    return [_scenario_episode(mode, until, cache, grip) for mode in ("open_loop", "tracked")]


def _s2_replan(mass: float, yaw: float, cache: Path) -> dict:
    return _scenario_episode(
        "tracked",
        "push",
        cache,
        UPRIGHT_GRIP,
        GRIP_GAINS_S2,
        box_mass=mass,
        yaw=yaw,
        handle_grip="prehensile",
        to_the_end=True,
        **REPLAN_CARRY,
    )


# The cases run per S2 cell (``--cells``): each cell's row replaces that cell's in the results file as soon as it
# ends, under a lock (runs over different cells may share the file), keyed on the code an episode depends on.
CELL_CASES = {"s2_replan": _s2_replan}


def run_cells(case: str, cells, header: dict, path: Path, cache: Path) -> None:
    """Run ``case`` in ``cells`` [(box mass, robot yaw)], skipping those ``path`` already holds a row of made by
    this code (``agent.episode_fingerprint``), merging each new row into ``path`` as it ends."""
    code = episode_fingerprint()
    done = json.loads(path.read_text()).get(case, []) if path.exists() else []
    for mass, yaw in tqdm(cells, desc=case, unit="cell"):
        if any((r["box_mass"], r["robot_yaw"], r.get("code")) == (mass, yaw, code) for r in done):
            print(f"  {case}: {mass} kg, {yaw} rad: done (this code), kept", flush=True)
            continue
        row = CELL_CASES[case](mass, yaw, cache) | {"code": code}
        print(f"  {case}: " + ", ".join(f"{k}={v}" for k, v in row.items() if not isinstance(v, (dict, list))))
        update_json(path, lambda out, row=row: _with_cell(out, case, row, header))


def _with_cell(out: dict, case: str, row: dict, header: dict) -> dict:
    """``out`` (the results file's object) with ``row`` in place of its cell's row of ``case``."""
    rows = [r for r in out.get(case, []) if (r["box_mass"], r["robot_yaw"]) != (row["box_mass"], row["robot_yaw"])]
    out = {"header": header, **out, case: sorted([*rows, row], key=lambda r: (r["box_mass"], r["robot_yaw"]))}
    out.setdefault("case_headers", {})[case] = header
    return out


def _subtask(name: str, status: str, iters: int) -> str:
    return f"{name} `{status}` ({iters} it)"


def cell_table(rows: list[dict]) -> str:
    """The README's Markdown table of a per-cell case's ``rows`` (``s2_replan``): the plan from the reset (a
    restarted subtask's iterations counted over both solves), the re-planning at the push's start, the episode's
    end, the subtasks the env latched, its success, the lowering's largest torso-tilt and waist-pitch errors
    against the plan (tracked minus planned) and the agent's time per ``act`` and real-time factor."""
    counts = {4: "four", 5: "five", 6: "six"}
    lines = [
        "| cell | plan (from the reset; iterations of a restarted subtask counted over both solves) "
        '| re-planned at the push\'s start | episode | subtasks latched | `info["success"]` '
        "| lowering: torso tilt / waist pitch error [rad] | per `act` [ms] / real-time factor |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        subs = r["plan_subtasks"]
        failed = next((s for s in subs if s[1] != "Solve_Succeeded"), None)
        plan = (
            f"{_subtask(*failed[:3])}: the chain stops there"
            if failed
            else f"all {counts.get(len(subs), len(subs))} converge"
        )
        restarted = [f"{s[0]} ({s[2]} it in all)" for s in subs if s[3]]
        plan += (f"; restarted: {', '.join(restarted)}" if restarted else "") + f", {r['plan_s']:.1f} s"
        replans = []
        for rp in r.get("replans", []):
            off = f"at {rp['t_s']:.1f} s, {rp['trolley_offset_m']:.2f} m / {rp['trolley_offset_rad']:.2f} rad off"
            done = ", ".join(_subtask(*s[:3]) for s in rp["subtasks"]) if rp["replanned"] else "kept"
            replans.append(f"{off}: {done}")
        if r["success"]:
            end = f"success at {r['end_s']:.1f} s"
        elif r["failure"]:
            end = f"`{r['failure']}` at {r['end_s']:.1f} s"
        else:
            end = f"truncated (the time limit) at {r['end_s']:.1f} s"
        tilt, waist = r["lowering_torso_tilt_error_max_rad"], r["lowering_waist_pitch_error_max_rad"]
        lowering = "-" if tilt is None else f"{tilt:+.2f} / {waist:+.2f}"
        lines.append(
            f"| {r['box_mass']} kg, {r['robot_yaw']:+.1f} rad | {plan} | {'; '.join(replans) or '-'} | {end} "
            f"| {', '.join(f'`{s}`' for s in r['subtasks_reached']) or '-'} "
            f"| {'**True**' if r['success'] else 'False'} | {lowering} "
            f"| {r['act_ms']:.2f} / {r['real_time_factor']:.2f} |"
        )
    return "\n".join(lines)


def _cell(text: str) -> tuple[float, float]:
    """``"MASS:YAW"`` -> (box mass [kg], robot yaw [rad])."""
    try:
        mass, yaw = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a cell is MASS:YAW, e.g. 5.0:-0.6; got {text!r}") from None
    return mass, yaw


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--seeds", type=int, default=4, help="walk: resets per mode (headings WALK_YAWS in turn)")
    ap.add_argument("--grip-seeds", type=int, default=4, help="trolley_grip: resets of the executable push")
    ap.add_argument(
        "--cells",
        nargs="+",
        type=_cell,
        default=[(5.0, 0.6)],
        metavar="MASS:YAW",
        help="s2_replan: the S2 cells, box mass [kg] : robot yaw [rad] (default: 5.0:0.6)",
    )
    ap.add_argument("--forces", type=float, nargs="+", default=[20.0, 40.0, 60.0, 80.0, 120.0], help="push: [N]")
    ap.add_argument("--cache", type=Path, default=default_cache_dir(), help="plan cache (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "execution.json")
    ap.add_argument(
        "--table",
        choices=list(CELL_CASES),
        help="print the README's Markdown table of this per-cell case from --out and exit (runs nothing)",
    )
    args = ap.parse_args(argv)
    if args.table:
        if not args.out.exists():
            ap.error(f"--table reads --out, which does not exist: {args.out}")
        rows = json.loads(args.out.read_text()).get(args.table)
        if not rows:
            ap.error(f"{args.out} holds no {args.table!r} rows; run --cases {args.table} --cells ... first")
        print(cell_table(rows))
        return {}
    header = {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": sys.version.split()[0],
        "casadi": casadi.__version__,
        "mujoco": mujoco.__version__,
        "locoman": locoman.__version__,
        "seeds": args.seeds,
        "settle_s": SETTLE_S,
    }
    print("# execution  " + "  ".join(f"{k}={v}" for k, v in header.items()), flush=True)
    path = args.out

    def save(case: str, rows: list[dict]) -> dict:
        """``case``'s ``rows`` into the file under its lock, with this run's versions (a resumed file mixes runs);
        the other cases there (a resumed file's, or those of a run beside this one) are kept."""
        return update_json(
            path,
            lambda old: {
                **old,
                "header": header,
                case: rows,
                "case_headers": {**old.get("case_headers", {}), case: header},
            },
        )

    runs = {
        "trolley_grip": lambda: run_trolley_grip(args.grip_seeds),
        "walk": lambda: run_walk(args.seeds, args.cache),
        "ablation": lambda: run_ablation(args.cache),
        "push": lambda: run_push(args.forces, args.cache),
        "push_no_stepping": lambda: run_push(args.forces, args.cache, FIXED_FOOTSTEP_GAINS),
        "push_ablation": lambda: run_push_ablation(args.cache),
        "carry": lambda: run_scenario("carry", args.cache),
        "carry_held": lambda: [
            _scenario_episode(
                "tracked", "carry", args.cache, gains=dataclasses.replace(FIXED_FOOTSTEP_GAINS, box_in_qp=True)
            )
        ],
        "carry_grip": lambda: run_scenario("carry", args.cache, PATCH_GRIP),
        "carry_point": lambda: [
            _scenario_episode("tracked", "carry", args.cache, POINT_CARRY_GRIP, POINT_CARRY_GAINS, **POINT_CARRY)
        ],
        "carry_stepping": lambda: [
            _scenario_episode("tracked", "carry", args.cache, gains=WALKING_GAINS),
            _scenario_episode("tracked", "carry", args.cache, POINT_CARRY_GRIP, POINT_CARRY_STEPPING, **POINT_CARRY),
        ],
        "carry_short": lambda: [
            _scenario_episode("tracked", "carry", args.cache, POINT_CARRY_GRIP, gains, **SHORT_CARRY)
            for gains in (POINT_CARRY_GAINS, POINT_CARRY_STEPPING)
        ],
        "carry_brisk": lambda: [
            _scenario_episode("tracked", "carry", args.cache, POINT_CARRY_GRIP, gains, **BRISK_CARRY)
            for gains in (POINT_CARRY_GAINS, SPIN_CARRY_GAINS)
        ],
        "s2": lambda: run_scenario("push", args.cache),
        "carry_turn": lambda: [
            _scenario_episode("tracked", "carry", args.cache, POINT_CARRY_GRIP, SPIN_CARRY_GAINS, **TURN_CARRY)
        ],
        "s2_turn": lambda: [
            _scenario_episode(mode, "push", args.cache, POINT_CARRY_GRIP, SPIN_CARRY_GAINS, **TURN_CARRY)
            for mode in ("open_loop", "tracked")
        ],
        "s2_place": lambda: [
            _scenario_episode("tracked", "push", args.cache, POINT_CARRY_GRIP, gains, **PLACE_CARRY)
            for gains in (SPIN_CARRY_GAINS, CONE_CARRY_GAINS)
        ],
        "s2_upright": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, SPIN_CARRY_GAINS, **UPRIGHT_CARRY)
        ],
        "s2_squat": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, SPIN_CARRY_GAINS, **SQUAT_CARRY)
        ],
        "s2_thighs": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, SPIN_CARRY_GAINS, **THIGHS_CARRY)
        ],
        "s2_squat_box": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, SQUAT_BOX_GAINS, **SQUAT_CARRY)
        ],
        "s2_deck": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, SPIN_CARRY_GAINS, DECK_HEIGHT, **DECK_CARRY)
        ],
        "s2_deck_torso": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, TORSO_GAINS, DECK_HEIGHT, **DECK_CARRY)
        ],
        "s2_squat_light": lambda: [
            _scenario_episode(
                "tracked", "push", args.cache, UPRIGHT_GRIP, SPIN_CARRY_GAINS, box_mass=2.5, **SQUAT_CARRY
            )
        ],
        "s2_handhold": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, HANDHOLD_GAINS, **HANDHOLD_CARRY)
        ],
        "s2_grip": lambda: [
            _scenario_episode(
                "tracked", "push", args.cache, UPRIGHT_GRIP, GRIP_GAINS_S2, handle_grip="prehensile", **GRIP_CARRY
            )
        ],
        "s2_handhold_point": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, HANDHOLD_POINT_GAINS, **HANDHOLD_POINT_CARRY)
        ],
        "s2_squat_handhold": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, HANDHOLD_GAINS, **SQUAT_CARRY)
        ],
        "s2_handhold_yaw": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, HANDHOLD_GAINS, yaw=-0.6, **HANDHOLD_CARRY)
        ],
        "s2_handhold_light": lambda: [
            _scenario_episode(
                "tracked", "push", args.cache, UPRIGHT_GRIP, HANDHOLD_GAINS, box_mass=2.5, **HANDHOLD_CARRY
            )
        ],
        "s2_lowered": lambda: [
            _scenario_episode("tracked", "push", args.cache, UPRIGHT_GRIP, SPIN_CARRY_GAINS, **LOWERED_CARRY)
        ],
        "trolley_push": run_trolley_push,
        "s2_brisk": lambda: [
            _scenario_episode(mode, "push", args.cache, POINT_CARRY_GRIP, SPIN_CARRY_GAINS, **BRISK_CARRY)
            for mode in ("open_loop", "tracked")
        ],
    }
    out: dict = {}
    for case in args.cases:
        if case in CELL_CASES:  # one row per cell, merged into the file as each ends
            run_cells(case, args.cells, header, path, args.cache)
            out = json.loads(path.read_text())
            continue
        rows = runs[case]()
        for r in rows:
            shown = (f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items())
            print(f"  {case}: " + ", ".join(shown), flush=True)
        out = save(case, rows)
    print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
