"""S1, basket retrieval: ``G1BasketRetrieval-v0``."""

from __future__ import annotations

import math

import numpy as np

from locoman.envs._docs import COMMON_SECTIONS
from locoman.envs.base_env import G1LocoManipEnv, _norm2, _unit
from locoman.tasks.predicates import SceneSnapshot
from locoman.tasks.scenarios import BASKET_RETRIEVAL


class G1BasketRetrievalEnv(G1LocoManipEnv):
    scenario = BASKET_RETRIEVAL

    def _stage_reward_terms(self, stage: int, snap: SceneSnapshot) -> dict[str, float]:
        w = self.config.reward
        lift_h = self.scenario.extras["lift_height"]
        box, basket = snap.object_pos["box"], snap.object_pos["basket"]
        target = np.asarray(self.scenario.subtasks[1].target.pos)
        reach = lift = place = feet = 0.0
        if stage == 0:  # pick up the box
            reach = self._reach_term("box")
            lift = _unit((box[2] - snap.initial_object_pos["box"][2]) / lift_h)
        elif stage == 1:  # carry it to the shelf and put it down
            reach = self._reach_term("box")
            place = math.exp(-_norm2(box[:2] - target[:2]) / 0.5)
        elif stage == 2:  # step on it
            top = box + np.array([0.0, 0.0, self.scenario.object("box").size[2]])
            feet = np.exp(-np.sum(np.square(snap.foot_pos[:, :2] - top[:2])) / 0.1) + float(
                snap.foot_pos[:, 2].min() > top[2]
            )
        else:  # lift the basket while standing on the box
            reach = self._reach_term("basket")
            lift = _unit((basket[2] - snap.initial_object_pos["basket"][2]) / lift_h)
            feet = 1.0 if stage < 4 and snap.foot_pos[:, 2].min() > box[2] + 0.1 else float(stage == 4)
        return {
            "reach": w.reach * reach,
            "lift": w.lift * float(lift),
            "place": w.place * float(place),
            "feet": w.place * feet,
        }


G1BasketRetrievalEnv.__doc__ = (
    """Unitree G1 basket retrieval (paper scenario S1).

    ## Description
    A laundry basket stands on top of a 1.45 m shelf, out of the G1's reach from the floor. A box
    (0.36 x 0.44 x 0.22 m) lies on the floor. The robot must pick the box up, place it in front of the shelf,
    step on it and lift the basket off the shelf. Subtasks and their ``info`` flags:
    ``box_picked`` (box 5 cm above its rest height, clear of the floor, both palms within 6 cm of it),
    ``box_placed`` (box resting on the floor within 10 cm / 0.3 rad of its target, yaw modulo pi),
    ``on_box`` (both feet touch the box, neither the floor), ``basket_lifted`` (basket 5 cm up, clear of the
    shelf, held by both palms). ``info['success']`` is ``basket_lifted``.

    ## Rewards
    The sum of named terms, each in ``info['reward_terms']``: ``alive``, ``upright`` (torso z axis . world z),
    ``progress`` (number of subtasks achieved so far), ``success`` (sparse bonus), ``action_rate`` (penalty on
    the action change) and the dense stage terms ``reach`` (palms to the grasp points of the stage's object),
    ``lift``, ``place`` (box to its target) and ``feet`` (feet over and onto the box). Weights:
    ``EnvConfig.reward``.
"""
    + COMMON_SECTIONS
)
