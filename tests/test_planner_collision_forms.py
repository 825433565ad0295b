"""The paper's three collision forms (Sec. IV-E): hard eq. (11), penalty eq. (12), homotopy eq. (13)."""

from __future__ import annotations

import dataclasses

import gymnasium
import mujoco
import numpy as np
import pytest

pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs.g1_model import load_g1_spec  # noqa: E402
from locoman.planner_agent.collision import (  # noqa: E402
    FORMS,
    HOMOTOPY_WEIGHT,
    PENALTY_WEIGHT,
    Obstacle,
    ellipsoid_penetration,
    homotopy_row,
    penetration_penalty,
    rounded_box_error,
    rounded_box_penetration,
    scaled_penetration,
    superellipsoid_error,
)
from locoman.planner_agent.consistency import kinematic_replay  # noqa: E402
from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.primitives import pickup_from_scenario, step_up_from_scenario  # noqa: E402
from locoman.planner_agent.problem import TrajectoryOptimizer, _Structure  # noqa: E402

from helpers import assert_penetration_within  # noqa: E402

HALF, R = np.array([0.2, 0.1, 0.05]), 0.02


def test_smooth_body_contains_the_box_and_the_homotopy_ends_on_it():
    """eq. (13)'s alternative body passes through the inflated box's corners and holds its face centres inside;
    alpha = 0 gives the box's own row, alpha = 1 the ellipsoid's; eq. (12) is zero outside and p^2 inside."""
    corner, face = HALF + R, np.array([HALF[0] + R, 0.0, 0.0])
    assert abs(float(ellipsoid_penetration(corner, np.zeros(3), HALF, R))) < 1e-12
    assert float(ellipsoid_penetration(face, np.zeros(3), HALF, R)) == pytest.approx(1 / 3 - 1)
    p_box = float(scaled_penetration(face, np.zeros(3), HALF, R, order=8))
    assert abs(p_box) < 1e-12  # on the inflated box's face
    p_s = float(ellipsoid_penetration(face, np.zeros(3), HALF, R))
    assert float(homotopy_row(p_s, p_box, 0.0)) == pytest.approx(p_box)
    assert float(homotopy_row(p_s, p_box, 1.0)) == pytest.approx(p_s)
    assert float(penetration_penalty(0.3, 10.0)) == 0.0
    assert float(penetration_penalty(-0.3, 10.0)) == pytest.approx(0.9)


def test_superellipsoid_error_at_the_held_box():
    """The eq. (11) rows' order-8 superellipsoid against the true keep-out of a 4.5 cm robot sphere (an elbow's) from
    the held S2 box: on its boundary the sphere reaches 10 mm into the box at a corner (the S2 holistic plan's elbow
    went into the box there with its row at zero, in a diagnostic replay); order 16 would leave 0.5 mm; a face is
    exact at any order."""
    half = (0.15, 0.18, 0.12)
    deep8, wide8 = superellipsoid_error(half, 0.045, 8)
    deep16, wide16 = superellipsoid_error(half, 0.045, 16)
    assert 0.009 <= deep8 <= 0.011 and wide8 <= 0.001
    assert deep16 <= 0.001 and 0.009 <= wide16 <= 0.012
    on_face = np.array([half[0] + 0.045, 0.0, 0.0])
    assert abs(float(scaled_penetration(on_face, np.zeros(3), half, 0.045, order=8))) <= 1e-12


def test_rounded_box_is_exact_at_the_boundary_and_points_out_of_the_box_inside():
    """``Obstacle(shape="rounded_box")``: on its boundary the 4.5 cm sphere touches the held S2 box to within a
    millimetre everywhere (corners included: the order-8 superellipsoid's 10 mm, above), and inside the box its
    gradient points out through the nearest face, where the exact distance outside alone would have none."""
    half = np.array([0.15, 0.18, 0.12])
    deep, wide = rounded_box_error(half, 0.045)
    assert deep <= 0.0005 and wide <= 0.002, (deep, wide)
    import casadi as cs

    x = cs.SX.sym("x", 3)
    p = rounded_box_penetration(x, np.zeros(3), half, 0.045)
    grad = cs.Function("g", [x], [cs.gradient(p, x)])
    for inside, face in (((0.10, 0.05, 0.0), 0), ((0.0, 0.15, 0.02), 1), ((0.02, 0.0, -0.10), 2)):
        g = np.asarray(grad(inside)).ravel()
        assert np.argmax(np.abs(g)) == face and np.sign(g[face]) == np.sign(inside[face]), (inside, g)
        assert float(cs.Function("p", [x], [p])(inside)) < -0.5  # >= 2 cm deep: well inside the keep-out
    with pytest.raises(ValueError, match="unknown shape 'sphere'.*superellipsoid.*rounded_box"):
        Obstacle("box", (0, 0, 0), (0.1, 0.1, 0.1), shape="sphere")


def test_obstacle_rejects_unknown_forms_and_misplaced_weights():
    with pytest.raises(ValueError, match="unknown form 'soft'.*hard.*penalty.*homotopy"):
        Obstacle("box", (0, 0, 0), (0.1, 0.1, 0.1), form="soft")
    with pytest.raises(ValueError, match="penalty and homotopy forms only"):
        Obstacle("box", (0, 0, 0), (0.1, 0.1, 0.1), weight=10.0)
    assert Obstacle("b", (0, 0, 0), (0.1,) * 3, form="penalty").cost_weight == PENALTY_WEIGHT
    assert Obstacle("b", (0, 0, 0), (0.1,) * 3, form="homotopy").cost_weight == HOMOTOPY_WEIGHT
    assert set(FORMS) == {"hard", "penalty", "homotopy"}


@pytest.fixture(scope="module")
def model():
    return G1Symbolic()


@pytest.fixture(scope="module")
def step_up(model):
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    return env, step_up_from_scenario(env, model)


def _with_form(prob, form: str):
    return dataclasses.replace(prob, obstacles=tuple(dataclasses.replace(o, form=form) for o in prob.obstacles))


def test_penalty_is_the_hard_rows_squared_in_the_cost(model, step_up):
    """A foot put inside the S1 box: the hard form's rows are negative there, and the penalty form has no rows but
    adds exactly ``w_pen sum min(row, 0)^2`` of them to the node's cost: the shins' always, the sole's spheres only
    while that foot swings."""
    _, prob = step_up
    opt = TrajectoryOptimizer(model)
    box = prob.obstacles[0]
    q = np.array(prob.q0, float)
    sole = np.array(model.frame_position("left_sole")(q)).ravel()
    q[:3] += np.asarray(box.centre) - sole  # the left sole at the box's centre
    costs, groups = {}, {}
    for form in ("hard", "penalty"):
        L, G, info = opt.stage_functions(_Structure.of(_with_form(prob, form)))
        W, P = info["W"], info["P"]
        w = np.zeros(max(s.stop for s in W.values()))
        w[W["q"]], w[W["dt"]] = q, 0.05
        p = np.zeros(max(s.stop for s in P.values()))
        costs[form] = []
        for swing in (0.0, 1.0):
            p[P["swing_left_sole"]] = swing
            costs[form].append(float(L(w, p)))
        g = np.array(G(w, w, p)).ravel()
        groups[form] = {k: g[v] for k, v in info["rows"].items()}
    feet, shins = groups["hard"]["obstacle_left_sole"], groups["hard"]["obstacle_shins"]
    assert feet.min() < -0.5 and shins.min() < 0.0  # deep inside
    assert "obstacle_left_sole" not in groups["penalty"] and "obstacle_shins" not in groups["penalty"]
    extra = [costs["penalty"][i] - costs["hard"][i] for i in (0, 1)]
    sq = lambda rows: PENALTY_WEIGHT * float(np.sum(np.minimum(rows, 0.0) ** 2))  # noqa: E731
    assert extra[0] == pytest.approx(sq(shins), rel=1e-9)
    assert extra[1] == pytest.approx(sq(shins) + sq(feet), rel=1e-9)


def test_step_up_with_the_homotopy_form_converges_onto_the_box(model, step_up):
    """The step-up with its box (feet and shins) in eq. (13)'s form: converged, alpha driven to ~0, and no deeper
    penetration along the replayed plan than the hard form's test allows (5 mm at nodes, 1 cm per sample)."""
    env, prob = step_up
    plan = TrajectoryOptimizer(model).solve(_with_form(prob, "homotopy"))
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    alpha = np.asarray(plan.parameters["homotopy_alpha"]["box"])
    assert alpha.shape == (prob.n_nodes,) and alpha.max() < 1e-3
    env.reset(seed=0, options={"randomize_poses": False})
    assert_penetration_within(kinematic_replay(env, plan), plan)


@pytest.mark.slow
def test_step_up_with_the_penalty_form_converges_onto_the_box(model, step_up):
    """The same with eq. (12) (~100 s here: the penalty's curvature jumps at p = 0, ~200 iterations)."""
    env, prob = step_up
    plan = TrajectoryOptimizer(model).solve(_with_form(prob, "penalty"))
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    env.reset(seed=0, options={"randomize_poses": False})
    assert_penetration_within(kinematic_replay(env, plan), plan)


def test_a_turned_obstacle_keeps_out_in_its_own_axes():
    """A fixed box turned a quarter turn: a point 0.25 m along world y from its centre lies along its long axis
    (inside it), where the axis-aligned box (0.1 m half width across y) would leave it outside."""
    half, r = (0.3, 0.1, 0.1), 0.02
    point = np.array([1.0, 2.25, 0.5])
    turned = Obstacle("b", (1.0, 2.0, 0.5), half, yaw=np.pi / 2)
    local, centre = turned.local(point)
    np.testing.assert_allclose(local, [0.25, 0.0, 0.0], atol=1e-12)
    assert float(scaled_penetration(local, centre, half, r, order=8)) < 0  # inside
    aligned = Obstacle("b", (1.0, 2.0, 0.5), half)
    assert float(scaled_penetration(*aligned.local(point), half, r, order=8)) > 0  # outside


def test_an_attached_obstacle_keeps_the_shins_out_of_its_object_where_it_is_planned(model):
    """An obstacle attached to the S1 box keeps the shins out of the box at its planned pose at each node, not at
    the pose it was built with (the shin and swing-foot rows had tested against the latter: in a floor pick-up the
    knees went 8 cm into the lifted box with their rows satisfied). The robot stands at the pick-up's standoff: with
    the box variable where the box is, the rows hold; with it moved onto the left knee (and turned), they do not."""
    env = gymnasium.make("G1BasketRetrieval-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False})
    prob = pickup_from_scenario(env, model, avoid_collisions=False)
    box = prob.objects[0]
    legs = Obstacle("box_legs", box.centre, tuple(np.asarray(box.size) / 2), ("shins",), box.name)
    L, G, info = TrajectoryOptimizer(model).stage_functions(_Structure.of(dataclasses.replace(prob, obstacles=(legs,))))
    W, P = info["W"], info["P"]
    w = np.zeros(max(s.stop for s in W.values()))
    w[W["q"]], w[W["dt"]] = prob.q0, 0.2
    p = np.zeros(max(s.stop for s in P.values()))

    def shin_rows(box_centre, yaw):
        w[W["p_box"]], w[W["r_box"]] = box_centre, (yaw, 0.0)
        return np.array(G(w, w, p)).ravel()[info["rows"]["obstacle_shins"]]

    assert shin_rows(box.centre, box.yaw).min() > 0.0  # the box 0.35 m ahead: clear
    m = load_g1_spec().compile()
    d = mujoco.MjData(m)
    d.qpos[:] = G1Symbolic.to_mujoco(prob.q0)[0]
    mujoco.mj_kinematics(m, d)
    knee = d.body("left_knee_link").xpos.copy()
    assert shin_rows(knee, 0.3).min() < 0.0  # the box moved onto the knee: inside
