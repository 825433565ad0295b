"""S2, trolley pushing: ``G1Trolley-v0``."""

from __future__ import annotations

import math
from typing import Any

import mujoco

from locoman.envs import handle_grip as hg
from locoman.envs._docs import COMMON_SECTIONS
from locoman.envs.base_env import G1LocoManipEnv, _norm2, _unit
from locoman.tasks.predicates import SceneSnapshot, pushed_distance
from locoman.tasks.scenarios import TROLLEY_PUSHING, trolley_pushing


class G1TrolleyEnv(G1LocoManipEnv):
    scenario = TROLLEY_PUSHING

    def __init__(self, *args, platform_height: float | None = None, handle_grip: str = "none", **kwargs):
        """``platform_height`` [m]: the trolley's deck this high (None: the paper scenario's 0.26 m;
        ``tasks.scenarios.trolley_pushing``); ``handle_grip``: ``"none"`` (the palm spheres on the bar, their
        friction only) or ``"prehensile"`` (a palm that touches the bar grips it, :mod:`envs.handle_grip`); the
        other arguments are :class:`G1LocoManipEnv`'s."""
        if handle_grip not in hg.HANDLE_GRIPS:
            raise ValueError(f"unknown handle_grip {handle_grip!r}; valid: {list(hg.HANDLE_GRIPS)}")
        self.scenario = trolley_pushing(platform_height)
        self.handle_grip = handle_grip
        self._grip: hg.HandleGrip | None = None
        super().__init__(*args, **kwargs)
        if handle_grip == "prehensile":
            self._grip = hg.HandleGrip(self.model, "trolley", "trolley_handle")

    # The handle grip (envs.handle_grip) -------------------------------------------------------------------------
    def _extend_spec(self, spec: mujoco.MjSpec) -> None:
        if self.handle_grip == "prehensile":
            hg.add_grip_welds(spec, "trolley")

    def _reset_task(self) -> None:
        if self._grip is not None:
            self._grip.reset(self.data)

    def _after_physics(self) -> None:
        if self._grip is not None:
            self._grip.update(self.data)

    def _on_teleport(self) -> None:
        if self._grip is not None:
            self._grip.release(self.data)

    def _task_state(self) -> dict[str, Any]:
        if self._grip is None:
            return {}
        return {"grip_poses": self._grip.poses(), "grip_releases": self._grip.releases, "grip_armed": self._grip.armed}

    def _set_task_state(self, state: dict[str, Any]) -> None:
        if self._grip is not None and state:
            self._grip.set_poses(state["grip_poses"])
            self._grip.releases = int(state["grip_releases"])
            self._grip.armed = state["grip_armed"]

    @property
    def handle_held(self) -> tuple[bool, bool]:
        """Whether the (left, right) palm grips the handle now (always false with ``handle_grip="none"``)."""
        if self._grip is None:
            return (False, False)
        left, right = self._grip.held(self.data).tolist()
        return (left, right)

    def _info(self, flags, terms, failure, success) -> dict[str, Any]:
        info = super()._info(flags, terms, failure, success)
        info["handle_grip"] = list(self.handle_held)  # [left, right] palm grips the handle
        info["grip_releases"] = self._grip.releases if self._grip is not None else 0
        return info

    def _stage_reward_terms(self, stage: int, snap: SceneSnapshot) -> dict[str, float]:
        w = self.config.reward
        lift_h = self.scenario.extras["lift_height"]
        box, trolley = snap.object_pos["box"], snap.object_pos["trolley"]
        reach = lift = place = 0.0
        if stage == 0:  # pick the box up from the table
            reach = self._reach_term("box")
            lift = _unit((box[2] - snap.initial_object_pos["box"][2]) / lift_h)
        elif stage == 1:  # put it on the trolley
            reach = self._reach_term("box")
            place = math.exp(-_norm2(box[:2] - trolley[:2]) / 0.5)
        elif stage >= 2:  # grasp the handle, then push
            reach = self._reach_term("trolley")
            if stage >= 3:
                place = _unit(pushed_distance(snap, "trolley") / self.scenario.extras["push_distance"])
        return {"reach": w.reach * reach, "lift": w.lift * float(lift), "place": w.place * float(place)}


G1TrolleyEnv.__doc__ = (
    """Unitree G1 trolley pushing (paper scenario S2).

    ## Description
    A box (0.30 x 0.36 x 0.24 m) stands on a 0.72 m table; a trolley (8 kg, platform 0.70 x 0.50 m at 0.26 m,
    handle at 0.88 m) stands nearby on four real wheels: the rear wheels spin about fixed axles, the front
    wheels sit on free swivel casters, so the trolley rolls along its heading and cannot slide sideways. The
    robot must move the box onto the trolley, grasp the handle and push the trolley 1 m forward. Subtasks and
    their ``info`` values: ``box_picked`` (box 5 cm up, clear of the table, both palms within 6 cm),
    ``box_on_trolley`` (box touches the platform, centred over it, off the floor), ``trolley_grasped`` (both
    palms within 6 cm of the handle), ``trolley_pushed`` (a distance: displacement along the trolley's initial
    heading [m]; achieved at 1 m). ``info['success']``: box on the trolley and trolley pushed >= 1 m.
    ``gymnasium.make("G1Trolley-v0", platform_height=0.45)`` raises the deck (the box's target with it): a variant
    for the planner's execution in physics (``benchmarks/execution.py --cases s2_deck``), not the paper's scene.
    ``gymnasium.make("G1Trolley-v0", handle_grip="prehensile")`` lets the fingerless hands grip the handle (a palm
    that touches the bar is welded to it up to the grip's strength, :mod:`envs.handle_grip`; ``info["handle_grip"]``
    and ``info["grip_releases"]`` report it): the paper's prehensile handle grasp, for the planner's gripped push.

    ## Rewards
    The sum of named terms, each in ``info['reward_terms']``: ``alive``, ``upright``, ``progress``,
    ``success`` (sparse bonus), ``action_rate`` and the dense stage terms ``reach`` (palms to the box's sides or
    the handle), ``lift`` and ``place`` (box over the platform, then the pushed fraction). Weights:
    ``EnvConfig.reward``.
"""
    + COMMON_SECTIONS
)
