"""S2, trolley pushing: ``G1Trolley-v0``."""

from __future__ import annotations

import math

from locoman.envs._docs import COMMON_SECTIONS
from locoman.envs.base_env import G1LocoManipEnv, _norm2, _unit
from locoman.tasks.predicates import SceneSnapshot, pushed_distance
from locoman.tasks.scenarios import TROLLEY_PUSHING, trolley_pushing


class G1TrolleyEnv(G1LocoManipEnv):
    scenario = TROLLEY_PUSHING

    def __init__(self, *args, platform_height: float | None = None, **kwargs):
        """``platform_height`` [m]: the trolley's deck this high (None: the paper scenario's 0.26 m;
        ``tasks.scenarios.trolley_pushing``); the other arguments are :class:`G1LocoManipEnv`'s."""
        self.scenario = trolley_pushing(platform_height)
        super().__init__(*args, **kwargs)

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

    ## Rewards
    The sum of named terms, each in ``info['reward_terms']``: ``alive``, ``upright``, ``progress``,
    ``success`` (sparse bonus), ``action_rate`` and the dense stage terms ``reach`` (palms to the box's sides or
    the handle), ``lift`` and ``place`` (box over the platform, then the pushed fraction). Weights:
    ``EnvConfig.reward``.
"""
    + COMMON_SECTIONS
)
