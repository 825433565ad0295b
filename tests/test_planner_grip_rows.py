"""The rows and bounds the builder gives a gripped box that rests (a grasp, a set-down), and the keep-out checks
between the nodes: read from the transcription of the pick-up primitive and of schedules made from its phases,
without solving."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs import constants as c  # noqa: E402
from locoman.planner_agent.collision import (  # noqa: E402
    ARM_SPHERES,
    THIGH_SPHERES,
    THIGH_TORSO_KEEP_OUT,
    WRIST_THIGH_PAIRS,
    self_collision_terms,
)
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.phases import Schedule  # noqa: E402
from locoman.planner_agent.primitives import pickup_from_scenario  # noqa: E402
from locoman.planner_agent.problem import (  # noqa: E402
    RESTING_GRIP_DRAG,
    TrajectoryOptimizer,
    WholeBodyProblem,
    _Structure,
)


@pytest.fixture(scope="module")
def pickup():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    model = G1Symbolic()
    return pickup_from_scenario(env, model), TrajectoryOptimizer(model)


def _transcribe(opt: TrajectoryOptimizer, prob: WholeBodyProblem):
    info = opt.stage_functions(_Structure.of(prob))[2]
    node_rows, P, lbw, ubw = opt._nodes(prob, info)
    return info, node_rows, lbw, ubw


def _vertical_share(prob, info, lbw, ubw, phase: str) -> np.ndarray:
    """Per node of ``phase``: the middle of the left palm's vertical force bounds over its weight share [1]."""
    z = info["W"]["w_left_hand"].start + 2
    share = prob.objects[0].mass * 9.81 / 2
    nodes = prob.phase_nodes(phase)
    return -0.5 * (lbw[z, nodes] + ubw[z, nodes]) / share


def test_a_grasp_takes_the_weight_up_and_a_set_down_hands_it_back(pickup):
    prob, opt = pickup
    info, _, lbw, ubw = _transcribe(opt, prob)
    np.testing.assert_allclose(_vertical_share(prob, info, lbw, ubw, "grasp"), [0.25, 0.5, 0.75])
    # The same phases in the placing order: carried (lift), then resting in the palms (grasp), then let go (reach).
    ph = {p.name: p for p in prob.schedule.phases}
    place = dataclasses.replace(prob, schedule=Schedule((ph["lift"], ph["grasp"], ph["reach"])), q_guess=None)
    info, _, lbw, ubw = _transcribe(opt, place)
    np.testing.assert_allclose(_vertical_share(place, info, lbw, ubw, "grasp"), [0.75, 0.5, 0.25])


def test_the_drag_bound_follows_the_box_yaw(pickup):
    """A resting, gripped box: each palm's force along the face's horizontal tangent within RESTING_GRIP_DRAG.
    With the box square to the world (the pick-up: gripped on its +-y faces) that is a bound on the palm's world x
    force; with the box turned, a row along the turned tangent, and the world x force is free."""
    prob, opt = pickup
    info, node_rows, lbw, ubw = _transcribe(opt, prob)
    x, slide = info["W"]["w_left_hand"].start, info["rows"]["slide_left_hand_box"]
    for k in prob.phase_nodes("grasp"):
        assert (lbw[x, k], ubw[x, k]) == (-RESTING_GRIP_DRAG, RESTING_GRIP_DRAG)
        assert not np.isin(slide, node_rows[k]).any()
    turned = dataclasses.replace(prob, objects=(dataclasses.replace(prob.objects[0], yaw=0.7),))
    info, node_rows, lbw, ubw = _transcribe(opt, turned)
    for k in turned.phase_nodes("grasp"):
        assert np.isin(slide, node_rows[k]).all()
        assert lbw[x, k] < -RESTING_GRIP_DRAG and ubw[x, k] > RESTING_GRIP_DRAG  # only the palm force limit
    assert np.all(info["lb"][slide] == -RESTING_GRIP_DRAG) and np.all(info["ub"][slide] == RESTING_GRIP_DRAG)
    for k in turned.phase_nodes("lift"):  # carried: no drag row
        assert not np.isin(slide, node_rows[k]).any()


def test_keep_out_between_the_nodes_at_n_points(pickup):
    prob, opt = pickup
    groups = opt.stage_functions(_Structure.of(prob))[2]["rows"]
    assert "keep_out_mid" in groups and not any(g.startswith("keep_out_mid") and g != "keep_out_mid" for g in groups)
    quarters = dataclasses.replace(prob, keep_out_midpoints=3)
    info, node_rows, _, _ = _transcribe(opt, quarters)
    between = [g for g in info["rows"] if g.startswith("keep_out_mid")]
    assert sorted(between) == ["keep_out_mid", "keep_out_mid1of4", "keep_out_mid3of4"]
    assert all(len(info["rows"][g]) == len(groups["keep_out"]) for g in between)
    assert all(np.isin(info["rows"][g], node_rows[1]).all() for g in between)
    assert not any(np.isin(info["rows"][g], node_rows[0]).any() for g in between)  # node 0 has no interval
    with pytest.raises(ValueError, match="keep_out_midpoints"):
        dataclasses.replace(prob, keep_out_midpoints=-1)


def test_keep_out_midpoints_in_the_named_phases_only(pickup):
    """``midpoint_phases``: the points between the nodes are checked in the intervals into the nodes of those
    phases (the S2 walk to the handle: where the arms leave the box), not elsewhere; an unknown phase is named."""
    prob, opt = pickup
    lift = dataclasses.replace(prob, keep_out_midpoints=3, midpoint_phases=("lift",))
    info, node_rows, _, _ = _transcribe(opt, lift)
    between = np.concatenate([info["rows"][g] for g in info["rows"] if g.startswith("keep_out_mid")])
    checked = [k for k in range(lift.n_nodes) if np.isin(between, node_rows[k]).any()]
    assert checked == list(lift.phase_nodes("lift"))
    assert all(np.isin(info["rows"]["keep_out"], node_rows[k]).all() for k in range(lift.n_nodes))  # nodes: all
    with pytest.raises(ValueError, match=r"midpoint_phases: \['walk'\] are not phases .*'reach'"):
        dataclasses.replace(prob, midpoint_phases=("walk",))


def test_leg_torque_rows_in_the_named_phases_only(pickup):
    """``leg_torque_phases``: each stance leg's torque rows at the nodes of those phases (the S2 place: the lowering
    and the set-down, not the release), none elsewhere; an unknown phase is named."""
    prob, opt = pickup
    lift = dataclasses.replace(prob, leg_torque_ratio=0.9, leg_torque_phases=("lift",))
    info, node_rows, _, _ = _transcribe(opt, lift)
    legs = np.concatenate([info["rows"][g] for g in info["rows"] if g.startswith("leg_torque_")])
    assert len(legs) == 2 * 6  # both soles' six joints
    checked = [k for k in range(lift.n_nodes) if np.isin(legs, node_rows[k]).all()]
    assert checked == list(lift.phase_nodes("lift"))
    assert all(not np.isin(legs, node_rows[k]).any() for k in range(lift.n_nodes) if k not in checked)
    with pytest.raises(ValueError, match=r"leg_torque_phases: \['walk'\] are not phases .*'reach'"):
        dataclasses.replace(prob, leg_torque_phases=("walk",))


@pytest.mark.parametrize(("part", "spheres"), [("thighs", 2 * len(THIGH_SPHERES)), ("arms", len(ARM_SPHERES))])
def test_a_part_adds_its_spheres_keep_out_rows(pickup, part, spheres):
    prob, opt = pickup
    n = len(opt.stage_functions(_Structure.of(prob))[2]["rows"]["keep_out"])
    box = prob.obstacles[0]
    more = dataclasses.replace(
        prob, obstacles=(dataclasses.replace(box, parts=(*box.parts, part)), *prob.obstacles[1:])
    )
    rows = opt.stage_functions(_Structure.of(more))[2]["rows"]["keep_out"]
    assert len(rows) == n + spheres and spheres in (6, 10)  # three per thigh, five per arm


def test_wrist_thigh_pairs_add_self_collision_rows(pickup):
    """``wrist_thigh_collision``: each wrist's three spheres against its thigh's three, both sides."""
    prob, opt = pickup
    n = len(opt.stage_functions(_Structure.of(prob))[2]["rows"]["self_collision"])
    more = dataclasses.replace(prob, wrist_thigh_collision=True)
    rows = opt.stage_functions(_Structure.of(more))[2]["rows"]["self_collision"]
    assert len(rows) == n + len(WRIST_THIGH_PAIRS) == n + 18
    assert {b[0] for _, b in WRIST_THIGH_PAIRS} == {"left_hip_yaw_link", "right_hip_yaw_link"}
    assert all(a[0].split("_")[0] == b[0].split("_")[0] for a, b in WRIST_THIGH_PAIRS)  # same side


# The S2 place's squat at the set-down (s2_squat's plan, node 361; q as G1Symbolic lays it out): hip pitch at its
# -2.53 rad limit, the left thigh's top in the torso mesh.
SQUAT_Q = [1.2721, 0.2213, 0.3992, -0.1428, 0.9002, 1.5065, -2.5307, -0.0296, 0.0358, 1.7833, -0.1545, 0.1167, -2.4644,
           -0.0325, 0.0303, 1.748, -0.1855, 0.1131, 0.3624, -0.0748, -0.1449, -1.5247, 0.1415, 0.2947, 1.3466, 0.133,
           -0.8734, -0.969, -0.5293, -0.8427, -0.9267, 0.7498, 0.6787, -0.6436, 1.4052]  # fmt: skip


def test_thigh_torso_keep_out_sees_the_squat_that_presses_a_thigh_into_the_torso(pickup):
    """``thigh_torso_collision``: MuJoCo's meshes put the left thigh (hip yaw link) more than 3 mm into the torso in
    the S2 squat, and its keep-out row is violated there; at the standing reset both thighs' rows hold with room
    (their spheres 0.1 m below the torso box), and the problem gets one row per sphere."""
    import mujoco

    prob, opt = pickup
    n = len(opt.stage_functions(_Structure.of(prob))[2]["rows"]["self_collision"])
    more = dataclasses.replace(prob, thigh_torso_collision=True)
    assert len(opt.stage_functions(_Structure.of(more))[2]["rows"]["self_collision"]) == n + len(THIGH_TORSO_KEEP_OUT)
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    m, d = env.model, env.data

    def rows():  # the thigh spheres' rows at the MuJoCo state, world poses from MuJoCo
        pose = lambda name: (d.xmat[m.body(name).id].reshape(3, 3), d.xpos[m.body(name).id])  # noqa: E731
        out = self_collision_terms(pose, thigh_torso=True)[-len(THIGH_TORSO_KEEP_OUT) :]
        return {b: float(r) for (b, _, _), r in zip(THIGH_TORSO_KEEP_OUT, out, strict=True)}, out

    standing, _ = rows()
    assert min(standing.values()) > 0.5, standing
    d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(np.array(SQUAT_Q))[0]
    mujoco.mj_forward(m, d)
    torso = m.body(c.TORSO_BODY).id
    depth = min(
        (con.dist for con in d.contact[: d.ncon] if {m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]}
         == {torso, m.body("left_hip_yaw_link").id}),
        default=0.0,
    )  # fmt: skip
    assert depth < -0.003, depth
    _, out = rows()
    assert min(float(r) for r in out[: len(THIGH_TORSO_KEEP_OUT) // 2]) < 0.0, out  # the left thigh's


def test_release_rows_at_the_first_node_after_the_grip(pickup):
    """With ``release_slip``, the palms that let go of the box get the release rows (away from the face, slip along
    it within the bound) at the first node after the grip, and nowhere else; without it, no such rows."""
    prob, opt = pickup
    assert not any(g.startswith("release_") for g in opt.stage_functions(_Structure.of(prob))[2]["rows"])
    ph = {p.name: p for p in prob.schedule.phases}
    place = dataclasses.replace(
        prob, schedule=Schedule((ph["lift"], ph["grasp"], ph["reach"])), q_guess=None, release_slip=0.03
    )
    info, node_rows, _, _ = _transcribe(opt, place)
    first = place.phase_nodes("reach")[0]
    for hand in ("left_hand", "right_hand"):
        rows = info["rows"][f"release_{hand}_box"]
        assert len(rows) == 2 and np.all(info["lb"][rows] == 0.0) and np.all(np.isinf(info["ub"][rows]))
        at = [k for k in range(place.n_nodes) if np.isin(rows, node_rows[k]).any()]
        assert at == [first]
    with pytest.raises(ValueError, match="release_slip"):
        dataclasses.replace(place, release_slip=-0.01)
