"""Perception's keyframes guiding the S2 subtasks (eqs. 9-10 and the warm start), and their checks."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest

pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs.constants import HAND_SPHERE_RADIUS  # noqa: E402
from locoman.perception.keyframes import (  # noqa: E402
    Contact,
    KeyframeError,
    KeyframeSet,
    default_keyframes,
    with_contacts,
)
from locoman.planner_agent.keyframes import KeyframeTerms, perceived_pose  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.trolley_scenario import _keyframe_guides, plan_trolley_scenario  # noqa: E402

RESET = {"box_mass": 5.0, "robot_yaw": 0.6}


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make("G1Trolley-v0").unwrapped
    e.reset(seed=0, options=RESET)
    return e


def _replace_keyframe(ks: KeyframeSet, subtask: str, **changes) -> KeyframeSet:
    frames = tuple(dataclasses.replace(k, **changes) if k.subtask == subtask else k for k in ks.keyframes)
    return KeyframeSet(ks.scenario, frames)


def test_bad_keyframes_are_named(env):
    ks = default_keyframes("trolley")
    kf = ks.by_subtask("box_picked")
    centre = np.asarray(kf.provenance["object_pose"][:3])

    def outward(p, by=0.10):  # horizontally away from the box's centre
        d = (np.asarray(p) - centre) * [1.0, 1.0, 0.0]
        return tuple(np.asarray(p) + by * d / np.linalg.norm(d))

    off = tuple(Contact(c.end_effector, outward(c.position), c.object) for c in kf.contacts)
    with pytest.raises(ValueError, match=r"keyframe 'box_picked': the left_hand contact is \d+\.\d cm off .* 'box'"):
        _keyframe_guides(env, _replace_keyframe(ks, "box_picked", contacts=off), 1.0)
    missed = {**kf.provenance, "retarget_errors_m": {"left_hand": 0.2, "right_hand": 0.0}}
    with pytest.raises(ValueError, match="keyframe 'box_picked' is infeasible: .* left_hand target by 20.0 cm"):
        _keyframe_guides(env, _replace_keyframe(ks, "box_picked", provenance=missed), 1.0)
    old = {k: v for k, v in kf.provenance.items() if k != "object_pose"}
    with pytest.raises(ValueError, match="no object_pose"):
        _keyframe_guides(env, _replace_keyframe(ks, "box_picked", provenance=old), 1.0)
    grasped = ks.by_subtask("trolley_grasped")
    swapped = tuple(
        Contact("right_hand" if c.end_effector == "left_hand" else "left_hand", c.position, c.object)
        for c in grasped.contacts
    )
    with pytest.raises(ValueError, match="'trolley_grasped': the left hand's contact is not left of the right"):
        _keyframe_guides(env, _replace_keyframe(ks, "trolley_grasped", contacts=swapped), 1.0)
    deck = env.scenario.object("trolley").platform_height  # on the trolley's deck, not its handle
    then = perceived_pose(grasped)
    side = {"left_hand": 0.1, "right_hand": -0.1}
    on_deck = tuple(
        Contact(c.end_effector, tuple(then.to_world([0.0, side[c.end_effector], deck])), c.object)
        for c in grasped.contacts
    )
    with pytest.raises(ValueError, match="'trolley_grasped': the left_hand contact is not on the handle"):
        _keyframe_guides(env, _replace_keyframe(ks, "trolley_grasped", contacts=on_deck), 1.0)
    naive = with_contacts(ks, "semantic_top1")  # the naive baseline's contacts, from the provenance
    for k, n in zip(ks.keyframes, naive.keyframes, strict=True):
        top1 = k.provenance["semantic_top1_contacts"]
        assert [c.position for c in n.contacts] == [tuple(top1[c.end_effector]) for c in k.contacts]
    with pytest.raises(KeyframeError, match="unknown contact source 'best'"):
        with_contacts(ks, "best")
    with pytest.raises(ValueError, match="unknown keyframe terms \\['knee'\\]"):
        KeyframeTerms.parse("base,knee")
    assert KeyframeTerms.parse("base,warm_start") == KeyframeTerms(True, False, True)
    assert KeyframeTerms.parse("none") == KeyframeTerms(False, False, False)


def test_keyframes_move_with_their_objects(env):
    """The keyframes' desired feet keep their place relative to the object: the pushed keyframe, given the
    grasped one's stance and object pose, is the grasped one moved by the push (1 m along the trolley's heading).
    The shipped pushed and grasped keyframes, two perceptions of that stance, agree within 12 cm (measured: 10.9)."""
    ks = default_keyframes("trolley")
    grasped = ks.by_subtask("trolley_grasped")
    same = _replace_keyframe(ks, "trolley_pushed", **{k: getattr(grasped, k) for k in ("contacts", "provenance")})
    same = _replace_keyframe(same, "trolley_pushed", foot_positions_in_object=grasped.foot_positions_in_object)
    yaw = float(np.arctan2(*env.data.xmat[env.model.body("trolley").id].reshape(3, 3)[[1, 0], 0]))
    for distance in (1.0, 1.5):
        g = _keyframe_guides(env, same, distance)
        moved = np.subtract(g["trolley_pushed"].feet_xy, g["trolley_grasped"].feet_xy)
        np.testing.assert_allclose(moved, distance * np.array([np.cos(yaw), np.sin(yaw)]), atol=1e-9)
    g = _keyframe_guides(env, ks, 1.0)
    moved = np.subtract(g["trolley_pushed"].feet_xy, g["trolley_grasped"].feet_xy)
    assert np.linalg.norm(moved - [np.cos(yaw), np.sin(yaw)]) < 0.12


def test_keyframes_guide_the_approach_and_pickup(env):
    """AllKeyframe on S2's first two subtasks: both converge; the approach, its footsteps free, ends with the soles'
    midpoint nearer the box_picked keyframe's than its footstep plan put it (9.1 cm away): by >= 5 mm at the paper's
    W_f (measured 8 mm; the walk in ``benchmarks/guidance.py`` shows how weak 5e2 is in locoman's cost scaling); the
    pick-up has eq. (9) at its last node."""
    env.reset(seed=0, options=RESET)
    model = G1Symbolic()
    ks = default_keyframes("trolley")
    target = np.asarray(_keyframe_guides(env, ks, 1.0)["box_picked"].feet_xy)
    res = plan_trolley_scenario(env, TrajectoryOptimizer(model), subtasks=("approach", "pickup"), keyframes=ks)
    assert [r.plan.solver.status for r in res] == ["Solve_Succeeded"] * 2
    approach, pickup = res
    assert approach.problem.free_footsteps and approach.problem.keyframes[0].feet_xy == tuple(target)
    planned = approach.problem.schedule.sole_targets()
    mid_plan = 0.5 * sum(np.asarray(planned[f][-1][0].pos[:2]) for f in ("left_sole", "right_sole"))
    q_end = approach.plan.q[-1]
    mid = 0.5 * sum(np.array(model.frame_position(f)(q_end)).ravel()[:2] for f in ("left_sole", "right_sole"))
    assert np.linalg.norm(mid - target) < np.linalg.norm(mid_plan - target) - 0.005
    (base,) = pickup.problem.keyframes
    assert base.phase == "hold" and base.at == "last" and base.base_z is not None
    # The keyframe's hand contacts are the pick-up's grasp points: each palm centre one palm radius out of the
    # side face at the contact (box frame, from its centre).
    box = env.scenario.object("box")
    contacts = _keyframe_guides(env, ks, 1.0)["box_picked"].contacts
    for spec in pickup.problem.schedule.phases[-1].contacts:
        if spec.obj == "box":
            point = np.asarray(contacts[spec.frame]) - [0.0, 0.0, box.size[2] / 2]
            side = 1.0 if spec.frame == "left_hand" else -1.0
            np.testing.assert_allclose(spec.pos, point + [0.0, side * HAND_SPHERE_RADIUS, 0.0], atol=1e-9)
