"""The pick-up primitive: IPOPT converges, eq. (1) holds, contacts respect their limits, the box is lifted."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("adam")
pytest.importorskip("mink")

from locoman.envs import constants as c  # noqa: E402
from locoman.planner_agent.consistency import (  # noqa: E402
    contact_report,
    dynamics_residual,
    inverse_dynamics,
    kinematic_replay,
    sample_times,
    support_report,
)
from locoman.planner_agent.model import G1Symbolic, rpy_matrix  # noqa: E402
from locoman.planner_agent.phases import ObjectSupport  # noqa: E402
from locoman.planner_agent.primitives import pickup_from_scenario, with_object_mass  # noqa: E402
from locoman.planner_agent.problem import ARM_TORQUE_JOINTS, LEG_TORQUE_JOINTS, TrajectoryOptimizer  # noqa: E402
from locoman.planner_agent.tracking import TrackingGains, track, tracking_env  # noqa: E402
from locoman.planner_agent.trolley_scenario import PATCH_GRIP, POINT_GRIP  # noqa: E402

from helpers import assert_penetration_within  # noqa: E402


@pytest.fixture(scope="module")
def solved():
    env = gymnasium.make("G1Trolley-v0").unwrapped
    env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    model = G1Symbolic()
    problem = pickup_from_scenario(env, model)
    optimizer = TrajectoryOptimizer(model)
    plan = optimizer.solve(problem)
    return env, problem, model, plan, optimizer


LIFT = 0.2  # pickup_from_scenario's default lift [m]


def test_pickup_converges_and_is_dynamically_consistent(solved):
    env, problem, model, plan, optimizer = solved
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    assert dynamics_residual(plan, model) <= 1e-6
    report = contact_report(plan, model, problem.mu)
    assert report.sole_drift <= 0.003 and report.friction_use <= 1 + 1e-6 and report.cop_use <= 1 + 1e-6
    box_z = plan.objects["box"][:, 2]
    assert box_z[-1] - box_z[0] >= LIFT - 1e-6  # lifted >= 0.2 m and held
    lo, hi = (np.array([model.mj_model.jnt_range[j + 1][k] for j in range(29)]) for k in (0, 1))
    assert np.all(plan.q[:, 6:] >= lo - 1e-6) and np.all(plan.q[:, 6:] <= hi + 1e-6)


def test_pickup_plan_torques_and_penetration(solved, tmp_path):
    env, problem, model, plan, optimizer = solved
    torques = inverse_dynamics(plan)
    assert torques.within_limits  # the motors can produce the plan's joint torques
    # eq. (11) on the arms, torso, pelvis and palms (box, table), measured per timestep
    assert_penetration_within(kinematic_replay(env, plan), plan)
    back = type(plan).load(plan.save(tmp_path / "pickup.npz"))
    np.testing.assert_array_equal(back.q, plan.q)
    assert back.solver.status == "Solve_Succeeded"


def test_warm_start_from_a_solution_converges_quickly(solved):
    env, problem, model, plan, optimizer = solved
    again = optimizer.solve(problem, warm_start=plan)
    assert again.solver.status == "Solve_Succeeded"
    assert again.solver.iterations < plan.solver.iterations / 2
    np.testing.assert_allclose(again.objects["box"][-1, 2], plan.objects["box"][-1, 2], atol=1e-3)


def test_the_box_rests_on_the_table_within_eq3s_patch_and_its_moments_balance(solved):
    """The box's support as eq. (3)'s patch (``support_mu``, issue 10), the pick-up with it: it converges, the box's
    support wrench on the table stays within the friction pyramid and the face (``support_report``), the support
    really shares the palms' load (friction and CoP used), and at every resting node with the palms on it the
    moments about the box's centre of the palm forces, the palm moments and the support's wrench balance in roll
    and pitch (an independent sum over the plan's forces, palm points from the kinematics). Without it (the
    default) the plan has no support patch to report."""
    env, default, model, default_plan, optimizer = solved
    assert support_report(default_plan) == {}
    with pytest.raises(ValueError, match="support_mu must be None or > 0"):
        dataclasses.replace(default, support_mu=0.0)
    problem = dataclasses.replace(default, support_mu=0.5)
    plan = TrajectoryOptimizer(model).solve(problem)  # its own solver: the fixture's counts one NLP (a test below)
    assert plan.solver.success and dynamics_residual(plan, model) <= 1e-6
    box = problem.objects[0]
    wrench = np.asarray(plan.parameters["support_force"][box.name])
    resting = np.asarray(plan.parameters["object_resting"][box.name])
    friction, cop = support_report(plan)[box.name]
    assert friction <= 1 + 1e-6 and cop <= 1 + 1e-6
    assert friction > 0.1 and cop > 0.05  # the rows carry load: the palms push and twist the resting box
    held = [k for k in range(1, plan.n_nodes) if resting[k] and np.abs(plan.forces["left_hand"][k]).max() > 1e-3]
    assert len(held) >= 3
    for k in held:
        centre = plan.objects[box.name][k, :3] + [0.0, 0.0, box.origin_below]
        moment = wrench[k, 3:] + np.cross([0.0, 0.0, -box.size[2] / 2], wrench[k, :3])
        for h in ("left_hand", "right_hand"):
            r = np.array(model.frame_position(h)(plan.q[k])).ravel()
            moment -= np.cross(r - centre, plan.forces[h][k]) + plan.moments[h][k]
        assert np.abs(moment[:2]).max() < 1e-4 * box.mass * 9.81, (k, moment)


def test_a_support_that_rolls_away_holds_the_resting_box_within_its_drag(solved):
    """``ObjectSupport.drag`` (the trolley's deck under the S2 place's box): the pick-up with the table's hold on the
    resting box bounded at 2 N per horizontal axis converges, and at every resting node the support's horizontal
    force is within it, where the default (unbounded) plan's table takes more while the palms grip the box; a drag on
    a carried box, or a negative one, is refused."""
    env, default, model, default_plan, optimizer = solved
    drag = 2.0

    def horizontal(plan):
        wrench = np.asarray(plan.parameters["support_force"][default.objects[0].name])
        resting = np.asarray(plan.parameters["object_resting"][default.objects[0].name])
        return np.abs(wrench[resting, :2]).max()

    phases = tuple(
        dataclasses.replace(ph, objects=tuple(dataclasses.replace(s, drag=drag) for s in ph.objects))
        if all(s.mode == "resting" for s in ph.objects)
        else ph
        for ph in default.schedule.phases
    )
    plan = optimizer.solve(dataclasses.replace(default, schedule=dataclasses.replace(default.schedule, phases=phases)))
    assert plan.solver.success and dynamics_residual(plan, model) <= 1e-6
    assert horizontal(plan) <= drag + 1e-6, horizontal(plan)
    assert horizontal(default_plan) > drag + 1.0, horizontal(default_plan)
    with pytest.raises(ValueError, match="drag is a resting support's bound"):
        ObjectSupport("box", "carried", drag=1.0)
    with pytest.raises(ValueError, match="drag is a resting support's bound"):
        ObjectSupport("box", drag=-1.0)


def _lift_impulse_balance(plan, problem):
    """Box momentum over the grasp (at rest when grasped and at the end): the hands' vertical impulse on the box
    equals the gravity impulse, sum dt (-f_hands_z) = m g sum dt (eq. 1 for the box + Newton's third law)."""
    g0 = problem.phase_nodes("grasp")[-1]  # the last node with the box on its support, at rest
    dt = np.diff(plan.t)[g0:]  # steps into nodes g0+1 .. N-1
    f = plan.forces["left_hand"][g0 + 1 :, 2] + plan.forces["right_hand"][g0 + 1 :, 2]
    return float(np.sum(-f * dt)), float(np.sum(dt)) * 9.81


def test_other_box_masses_reuse_the_solver_and_the_hands_carry_the_box(solved):
    env, problem, model, plan, optimizer = solved
    impulse, per_kg = _lift_impulse_balance(plan, problem)
    assert impulse == pytest.approx(problem.object("box").mass * per_kg, rel=1e-4)
    light_problem = with_object_mass(problem, "box", 2.5)
    light = optimizer.solve(light_problem)
    assert light.solver.status == "Solve_Succeeded" and len(optimizer._solvers) == 1  # same NLP, new parameters
    impulse, per_kg = _lift_impulse_balance(light, light_problem)
    assert impulse == pytest.approx(2.5 * per_kg, rel=1e-4)


def test_grip_is_within_the_friction_pyramid_and_the_wrist_torque_limit(solved):
    env, problem, model, plan, optimizer = solved
    carried = np.concatenate([problem.phase_nodes("lift"), problem.phase_nodes("hold")])
    for hand, side in (("left_hand", "left"), ("right_hand", "right")):
        f = plan.forces[hand][carried]
        offset = problem.schedule.phases[-1].contact(hand).pos
        normal = np.asarray(offset) / np.linalg.norm(offset)
        fn = f @ normal
        tangential = np.linalg.norm(f - fn[:, None] * normal, axis=1)
        assert np.all(fn > 0) and np.all(tangential <= problem.grip_mu * fn * np.sqrt(2) + 1e-6)
        torques = model.static_joint_torques(hand, (f"{side}_wrist_pitch_joint", f"{side}_wrist_yaw_joint"))
        for k in carried:
            tau = np.array(torques(plan.q[k], plan.forces[hand][k], plan.moments[hand][k])).ravel()
            assert np.all(np.abs(tau) <= problem.wrist_torque_max + 1e-6), (hand, k, tau)


def _solve_grip(solved, settings: dict):
    """The pick-up planned with the grip ``settings`` from the reset (a replay test leaves the box lifted in the
    module's env): converged, with its inverse dynamics within the G1's joint torque limits."""
    env, _, model, _, optimizer = solved
    env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    problem = pickup_from_scenario(env, model, **settings)
    plan = optimizer.solve(problem)
    assert plan.solver.status == "Solve_Succeeded", plan.solver
    assert inverse_dynamics(plan).within_limits
    return problem, plan


def test_patch_grip_applies_eq3_at_the_palms_and_keeps_the_torques_within_the_motors(solved):
    """With ``trolley_scenario.PATCH_GRIP``: converged; eq. (3) for each palm's patch, about the contact point on
    the face (the palm sphere's surface), the palm moment within ``grip_patch * f_n`` about the face's tangents and
    ``grip_mu * grip_patch * f_n`` about its normal; the static wrist torques within their bound; every joint torque
    of the plan's inverse dynamics within the G1's limits (the waist's roll and pitch by the static waist bound).
    The shipped grip, by contrast, holds the box with palm moments beyond what a patch applies."""
    env, problem, model, plan, optimizer = solved
    grip_problem, grip = _solve_grip(solved, PATCH_GRIP)
    carried = np.concatenate([problem.phase_nodes("lift"), problem.phase_nodes("hold")])
    X = grip_problem.grip_patch
    worst = {}
    for name, p in (("patch", grip), ("shipped", plan)):
        use = 0.0
        for hand, side in (("left_hand", "left"), ("right_hand", "right")):
            f = p.forces[hand][carried]
            offset = np.asarray(grip_problem.schedule.phases[-1].contact(hand).pos)  # box frame
            yaw = p.objects["box"][carried, 5]  # the face normal turns with the box's yaw
            n_box = offset / np.linalg.norm(offset)
            normal = np.stack(
                [
                    np.cos(yaw) * n_box[0] - np.sin(yaw) * n_box[1],
                    np.sin(yaw) * n_box[0] + np.cos(yaw) * n_box[1],
                    0 * yaw,
                ],
                1,
            )
            fn = np.sum(f * normal, axis=1)
            moment_c = p.moments[hand][carried] + c.HAND_SPHERE_RADIUS * np.cross(normal, f)  # about the contact
            t1 = np.cross([0.0, 0.0, 1.0], normal)
            t2 = np.cross(normal, t1)
            limits = np.stack([X * fn, X * fn, grip_problem.grip_mu * X * fn], axis=1)
            along = np.stack([np.sum(moment_c * e, axis=1) for e in (t1, t2, normal)], axis=1)
            use = max(use, float(np.max(np.abs(along) / limits)))
            if name == "patch":
                torques = model.static_joint_torques(hand, (f"{side}_wrist_pitch_joint", f"{side}_wrist_yaw_joint"))
                for k in carried:
                    tau = np.array(torques(p.q[k], p.forces[hand][k], p.moments[hand][k])).ravel()
                    assert np.all(np.abs(tau) <= grip_problem.wrist_torque_max + 1e-6), (hand, k, tau)
        worst[name] = use
    # the rows' use within IPOPT's constraint tolerance; the shipped plan's palm moments use 7.1 times the patch's
    assert worst["patch"] <= 1 + 1e-4 and worst["shipped"] > 2.0, worst


def test_pickup_is_tracked_in_physics_without_a_fall(solved):
    """Closed loop (whole-body QP, 500 Hz torques): no fall, the CoM within 3 cm of the plan, both palms on the
    box's side faces through the grasp phase, and the box carried: at the end (hold + 1 s) it is still in the
    hands, at least 16.5 cm above the table (the plan lifts it 20 cm; ``benchmarks/to_primitives.py`` measures 17.5
    cm with the held box in the QP, ``TrackingGains.box_in_qp``, and 15.4 cm with the plan's palm wrenches as fixed
    forces), and level within 5 deg (the plan's palms turn about the grasp line as the arms lift; a tracker that
    follows their spin tips the box: ``TrackingGains.grip_spin_gain``)."""
    env, problem, model, plan, optimizer = solved
    tenv = tracking_env("G1Trolley-v0")
    tenv.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    m = tenv.model
    palms = {m.geom(g).id for g in c.HAND_GEOMS}
    box = m.body("box").id
    grasp = problem.phase_nodes("grasp")
    t_grasp = plan.t[grasp[0] + 1], plan.t[grasp[-1]]
    touching, tilt = [], []

    def monitor(t, env):
        if t >= t_grasp[0]:
            tilt.append(np.degrees(np.arccos(np.clip(env.data.xmat[box][8], -1.0, 1.0))))
        if t_grasp[0] <= t <= t_grasp[1]:
            pairs = {(con.geom1, con.geom2) for con in env.data.contact[: env.data.ncon]}
            on_box = {g for pair in pairs for g in pair if g in palms and box in {m.geom_bodyid[h] for h in pair}}
            touching.append(len(on_box) == 2)

    r = track(tenv, plan, monitor=monitor)
    assert not r.fell, r.fall_time
    assert r.com_error.max() < 0.03
    assert np.mean(touching) > 0.8  # both palms on the box
    z = r.object_positions["box"][:, 2]
    assert z[-1] - z[0] >= 0.165, (z.max() - z[0], z[-1] - z[0])
    assert max(tilt) < 5.0, max(tilt)


def test_a_gripped_box_at_rest_is_a_handhold_whose_support_wrench_the_physics_measures(solved):
    """``TrackingGains.box_support_in_qp``: while the palms grip the box resting on the table where the plan keeps
    it still (the grasp phase), the QP holds it fixed with the table's wrench on it a variable in the bottom face's
    cone. The table's normal force the QP counts on is the one MuJoCo's contacts apply, within 5 N at the median
    step (the box weighs 49 N; the palms' grip takes a share), and the pick-up still lifts the box."""
    import mujoco

    from locoman.planner_agent.tracking import PlanTracker

    env, problem, model, plan, optimizer = solved
    tenv = tracking_env("G1Trolley-v0")
    tenv.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    m, d = tenv.model, tenv.data
    box = m.body("box").id
    objects = {n: np.concatenate([x[0, :3], [1.0, 0.0, 0.0, 0.0]]) for n, x in plan.objects.items()}
    tenv.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0], objects)
    tracker = PlanTracker(tenv, plan, TrackingGains(box_support_in_qp=True))
    modelled, measured, f6 = [], [], np.zeros(6)
    z0 = float(d.xpos[box][2])
    for t in np.arange(0.0, plan.t[-1] + 1.0, tenv.config.ctrl_dt):
        tau = tracker.torques(min(t, plan.t[-1]))
        info = tenv.step((tau / tenv.torque_limit).astype(np.float32))[4]
        assert not info["fallen"], t
        if tracker.box_support is None:
            continue
        fz = 0.0  # the world's (table's) contact force on the box, vertical
        for i, con in enumerate(d.contact[: d.ncon]):
            pair = (m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2])
            if box in pair and m.body_rootid[pair[0] if pair[1] == box else pair[1]] != m.body_rootid[1]:
                mujoco.mj_contactForce(m, d, i, f6)
                fz += (con.frame.reshape(3, 3).T @ f6[:3])[2] * (1.0 if pair[1] == box else -1.0)
        modelled.append(tracker.box_support[2])
        measured.append(fz)
    assert len(modelled) > 100, len(modelled)  # the grasp phase, at 500 Hz
    assert np.median(np.abs(np.subtract(modelled, measured))) < 5.0, (np.median(modelled), np.median(measured))
    assert d.xpos[box][2] - z0 >= 0.165  # lifted, as with the plan's palm wrenches before the lift


def _palm_turn_deg(plan, problem, model, hand, about_normal: bool = True) -> float:
    """Largest rotation [deg] of ``hand`` relative to the box since the grasp: about the gripped face's normal, or
    (``about_normal`` False) its whole angle."""
    n_box = np.asarray(problem.schedule.phases[-1].contact(hand).pos)
    n_box = n_box / np.linalg.norm(n_box)
    R_hand = model.frame_rotation(hand)
    R0, worst = None, 0.0
    for k in range(problem.phase_nodes("grasp")[0], len(plan.t)):
        R = rpy_matrix(plan.objects["box"][k, 3:6] * [0, 0, 1]).T @ np.array(R_hand(plan.q[k]))
        R0 = R if R0 is None else R0
        dR = R @ R0.T
        axial = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
        if about_normal:
            angle = np.arcsin(min(1.0, abs(axial @ n_box)))
        else:
            angle = np.arccos(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0))
        worst = max(worst, float(np.degrees(angle)))
    return worst


@pytest.fixture(scope="module")
def point_solved(solved):
    """The pick-up planned with ``trolley_scenario.POINT_GRIP``: (problem, plan)."""
    return _solve_grip(solved, POINT_GRIP)


def test_point_grip_keeps_the_palms_on_the_box_as_spheres_do_and_lifts_it_in_physics(solved, point_solved):
    """``trolley_scenario.POINT_GRIP`` (``grip_patch=0``, ``grip_spin``): converged; the palm wrench is a force
    at the sphere's contact point plus a torsion within the sphere's torsional friction, and the palms do not
    spin on the box (eq. (5b) about the normal; the shipped plan turns them by tens of degrees), and every joint
    torque of its inverse dynamics is within the G1's limits. Tracked with the held box in the QP, the wrists stay
    within 4 of their 5 N m (the shipped plan saturates them) and the box is lifted within 1 cm of the plan's 20 cm
    (``benchmarks/to_primitives.py``: 19.8 cm a second after the hold, 17.5 cm for the shipped plan)."""
    env, problem, model, plan, optimizer = solved
    point_problem, point = point_solved
    carried = np.concatenate([problem.phase_nodes("lift"), problem.phase_nodes("hold")])
    for hand in ("left_hand", "right_hand"):
        assert _palm_turn_deg(point, point_problem, model, hand) < 0.5
        assert _palm_turn_deg(plan, problem, model, hand) > 10.0
        n_box = np.asarray(point_problem.schedule.phases[-1].contact(hand).pos)
        for k in carried:
            n = rpy_matrix(point.objects["box"][k, 3:6] * [0, 0, 1]) @ n_box / np.linalg.norm(n_box)
            f = point.forces[hand][k]
            moment_c = point.moments[hand][k] + c.HAND_SPHERE_RADIUS * np.cross(n, f)  # about the contact point
            torsion = moment_c @ n
            assert np.linalg.norm(moment_c - torsion * n) < 1e-6
            assert abs(torsion) <= c.HAND_FRICTION[1] * (f @ n) + 1e-6

    tenv = tracking_env("G1Trolley-v0")
    tenv.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    wrists = [tenv.model.actuator(f"{s}_wrist_{j}_joint").id for s in ("left", "right") for j in ("pitch", "yaw")]
    wrist_torque = []
    r = track(tenv, point, monitor=lambda t, env: wrist_torque.append(np.abs(env.data.actuator_force[wrists])))
    assert not r.fell, r.fall_time
    z = r.object_positions["box"][:, 2]
    assert z[-1] - z[0] >= LIFT - 0.01, z[-1] - z[0]
    assert np.max(wrist_torque) <= 4.0, np.max(wrist_torque, axis=0)


ARM_RATIO = 0.6  # the arm torque bound of the test below, of the motors' limits


@pytest.fixture(scope="module")
def attitude_solved(solved):
    """The pick-up planned with ``POINT_GRIP``, the palms' whole attitude fixed on the box (``grip_roll``) and the
    holding arms' static torques within :data:`ARM_RATIO` of their limits: (problem, plan)."""
    return _solve_grip(solved, POINT_GRIP | {"grip_roll": True, "arm_torque_ratio": ARM_RATIO})


def test_palms_neither_roll_nor_spin_on_the_box_and_the_arms_keep_torque_in_reserve(
    solved, point_solved, attitude_solved
):
    """With ``grip_roll`` (eq. (5b) about every axis) each palm's attitude on the box stays what it was at the grasp
    within 0.5 deg; with ``POINT_GRIP`` alone (the spin about the normal fixed) the palms turn about the face's
    tangents by more than 5 deg, which a palm sphere can only do by rolling along the face. With
    ``arm_torque_ratio``, every holding arm's shoulder, elbow and wrist roll torque by inverse dynamics (the
    consistency report's, not the planner's static rows) stays within ARM_RATIO of its limit plus 2 % for the
    motion, where POINT_GRIP's plan uses more than 0.7."""
    model = solved[2]
    point_problem, point = point_solved
    problem, plan = attitude_solved
    joints = [j for h in ("left_hand", "right_hand") for j in ARM_TORQUE_JOINTS[h]]
    arms = [c.JOINT_NAMES.index(j) for j in joints]
    limits = np.array([model.mj_model.jnt_actfrcrange[model.mj_model.joint(j).id, 1] for j in joints])
    held = np.concatenate([problem.phase_nodes(ph) for ph in ("grasp", "lift", "hold")])[1:]
    for hand in ("left_hand", "right_hand"):
        assert _palm_turn_deg(plan, problem, model, hand, about_normal=False) < 0.5
        assert _palm_turn_deg(point, point_problem, model, hand, about_normal=False) > 5.0
    use = np.abs(inverse_dynamics(plan).joint_torques[held][:, arms]) / limits
    use_point = np.abs(inverse_dynamics(point).joint_torques[held][:, arms]) / limits
    assert use.max() <= ARM_RATIO + 0.02, use.max(axis=0)
    assert use_point.max() > 0.7, use_point.max(axis=0)


def test_leg_torque_ratio_keeps_the_stance_legs_torques_by_inverse_dynamics_within_it(solved):
    """``WholeBodyProblem.leg_torque_ratio`` bounds each stance leg's static joint torques (its links and its sole's
    ground wrench) as a fraction of the motors. The pick-up as planned bends over with its hip and ankle pitch at more
    than 0.25 of their limits by inverse dynamics (the consistency report's, measured 0.27); with the ratio at 0.2
    every leg joint's inverse-dynamics torque stays within 0.2 plus 1 % for the motion (measured 0.200)."""
    env, problem, model, plan, optimizer = solved
    joints = [j for f in LEG_TORQUE_JOINTS for j in LEG_TORQUE_JOINTS[f]]
    legs = [c.JOINT_NAMES.index(j) for j in joints]
    limits = np.array([model.mj_model.jnt_actfrcrange[model.mj_model.joint(j).id, 1] for j in joints])
    bounded = optimizer.solve(dataclasses.replace(problem, leg_torque_ratio=0.2))
    assert bounded.solver.status == "Solve_Succeeded", bounded.solver
    use = np.nanmax(np.abs(inverse_dynamics(plan).joint_torques[:, legs]) / limits, axis=0)  # the last node: NaN
    use_bounded = np.nanmax(np.abs(inverse_dynamics(bounded).joint_torques[:, legs]) / limits, axis=0)
    assert use.max() > 0.25, dict(zip(joints, use, strict=True))
    assert use_bounded.max() <= 0.2 + 0.01, dict(zip(joints, use_bounded, strict=True))


def _own_com_ahead(plan, model, nodes) -> np.ndarray:
    """The robot's own CoM (the box not counted) ahead of the soles' midpoint along the pelvis heading [m], at
    ``nodes``, by MuJoCo's forward kinematics."""
    import mujoco

    from locoman.planner_agent.model import SOLE_CENTRE

    m = model.mj_model
    d = mujoco.MjData(m)
    out = []
    for k in nodes:
        d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(plan.q[k])[0]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        soles = [
            d.xpos[m.body(f"{s}_ankle_roll_link").id]
            + d.xmat[m.body(f"{s}_ankle_roll_link").id].reshape(3, 3) @ SOLE_CENTRE
            for s in ("left", "right")
        ]
        yaw = plan.q[k][5]
        out.append(np.array([np.cos(yaw), np.sin(yaw)]) @ (d.subtree_com[1][:2] - np.mean(soles, axis=0)[:2]))
    return np.array(out)


def test_own_com_margin_keeps_the_robots_own_com_over_its_soles_while_it_holds_the_box(solved):
    """``WholeBodyProblem.own_com_margin``: the CoP rows hold the CoM of robot and box over the soles, so a robot
    holding the 5 kg box in front has its own CoM behind them (the pick-up's hold: measured 4.7 cm behind the soles'
    midpoint); with the margin at 0.2 of the sole's 8.5 cm half length over the hold phase it stays within 1.7 cm
    there, by forward kinematics at every node of that phase."""
    from locoman.planner_agent.model import SOLE_HALF_SIZE

    env, problem, model, plan, optimizer = solved
    hold = problem.phase_nodes("hold")
    bounded = optimizer.solve(dataclasses.replace(problem, own_com_margin=0.2, own_com_phases=("hold",)))
    assert bounded.solver.status == "Solve_Succeeded", bounded.solver
    free, held = _own_com_ahead(plan, model, hold), _own_com_ahead(bounded, model, hold)
    assert free.min() < -0.2 * SOLE_HALF_SIZE[0] - 0.005, free
    assert np.abs(held).max() <= 0.2 * SOLE_HALF_SIZE[0] + 1e-4, held
    with pytest.raises(ValueError, match="own_com_phases"):
        dataclasses.replace(problem, own_com_margin=0.2, own_com_phases=("no_such_phase",))


def _pelvis_and_tilt(env, plan) -> tuple[float, float]:
    """The lowest pelvis height [m] and the largest torso tilt [rad] (the envs' fall predicate's two quantities)
    along ``plan`` replayed at 100 Hz."""
    m, d = env.model, env.data
    pelvis, torso = m.body(c.PELVIS_BODY).id, m.body(c.TORSO_BODY).id
    low, tilt = np.inf, 0.0
    for t in sample_times(plan.t, 100.0):
        q = np.array([np.interp(t, plan.t, plan.q[:, j]) for j in range(plan.q.shape[1])])
        env.set_robot_configuration(G1Symbolic.to_mujoco(q)[0])
        low = min(low, float(d.xpos[pelvis][2]))
        tilt = max(tilt, float(np.arccos(np.clip(d.xmat[torso][8], -1.0, 1.0))))
    return low, tilt


def test_upright_keeps_pelvis_and_torso_out_of_the_fall_predicate_between_the_nodes(solved, monkeypatch):
    """``WholeBodyProblem.upright`` bounds the pelvis height and the torso's tilt at the nodes, with margins for the
    interpolation. The pick-up stays far from the envs' thresholds (0.30 m, 1 rad), so the margins are widened here
    until they bind: pelvis >= 0.75 m and tilt <= 0.25 rad, where the pick-up as planned tilts the torso by more
    than 0.3 rad. Replayed at 100 Hz the upright plan keeps both within 1 cm / 0.02 rad of them."""
    import locoman.planner_agent.problem as problem_module

    env, problem, model, plan, optimizer = solved
    low, tilt = _pelvis_and_tilt(env, plan)
    assert tilt > 0.3, tilt
    monkeypatch.setattr(problem_module, "UPRIGHT_HEIGHT_MARGIN", 0.75 - c.MIN_PELVIS_HEIGHT_ABOVE_SUPPORT)
    env.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
    upright = optimizer.solve(dataclasses.replace(problem, upright=True, upright_tilt_margin=c.MAX_TORSO_TILT - 0.25))
    assert upright.solver.status == "Solve_Succeeded", upright.solver
    low, tilt = _pelvis_and_tilt(env, upright)
    assert low >= 0.75 - 0.01 and tilt <= 0.25 + 0.02, (low, tilt)


def test_tracker_rights_a_box_twisted_in_the_palms_when_their_spin_is_tied_to_it(point_solved):
    """The point-grip pick-up tracked with the held box in the QP: a 3 N m torque about the grasp line for 0.3 s
    in the hold, beyond what the palms' torsional friction holds, twists the box by more than 15 deg in the palms.
    With the palms' spin about the grasp line tied to the box's (``TrackingGains.w_grip_spin``, as MuJoCo's
    torsional friction ties them) the tracker turns it back within 11 deg of level 2.5 s later (measured 8.8 deg);
    with the spin free, the QP's torsion is a force the physics does not apply, and the box stays tilted by more than
    12 deg (14.5). Either way it is still held up."""
    _, point = point_solved
    t_push = (point.t[-1] - 0.5, point.t[-1] - 0.2)  # in the hold
    final = {}
    for w_grip_spin in (None, 1000.0):
        tenv = tracking_env("G1Trolley-v0")
        tenv.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
        m, d = tenv.model, tenv.data
        box, palms = m.body("box").id, [m.geom(g).id for g in c.HAND_GEOMS]
        tilt = []

        def monitor(t, env, d=d, box=box, palms=palms, tilt=tilt):
            n = d.geom_xpos[palms[1]] - d.geom_xpos[palms[0]]
            d.xfrc_applied[box, 3:] = 3.0 * n / np.linalg.norm(n) if t_push[0] <= t < t_push[1] else 0.0
            tilt.append(np.degrees(np.arccos(np.clip(d.xmat[box][8], -1.0, 1.0))))

        gains = TrackingGains(grip_torsion=c.HAND_FRICTION[1], w_grip_spin=w_grip_spin)
        r = track(tenv, point, gains=gains, monitor=monitor, settle_s=2.5)
        assert not r.fell, (w_grip_spin, r.fall_time)
        assert max(tilt) > 15.0, (w_grip_spin, max(tilt))
        z = r.object_positions["box"][:, 2]
        assert z[-1] - z[0] >= LIFT - 0.04, (w_grip_spin, z[-1] - z[0])
        final[w_grip_spin] = tilt[-1]
    assert final[1000.0] < 11.0 < 12.0 < final[None], final


def test_palms_hold_a_loaded_box_when_friction_and_torsion_share_the_cone(point_solved):
    """The point-grip pick-up tracked with the palms' spin tied to the box, in the hold: a 2 N m torque about the
    grasp line and 20 N down on the box for 0.5 s load both the palms' torsion and their friction. MuJoCo's
    elliptic cone shares one budget between them; with the QP's friction pyramid and torsion limit apart the palms
    slide along the box's faces by more than 2 cm (measured 3.3 and 2.8) and the box sinks below the lift; with the
    coupled rows (``TrackingGains.grip_cone_coupled``) the QP squeezes harder and each palm slides under 1.2 cm (0.9,
    0.7), the box within 1.5 cm of the lift (measured 0.6)."""
    _, point = point_solved
    t_push = (point.t[-1] - 0.7, point.t[-1] - 0.2)  # in the hold
    slide, lift = {}, {}
    for coupled in (False, True):
        tenv = tracking_env("G1Trolley-v0")
        tenv.reset(seed=0, options={"randomize_poses": False, "box_mass": 5.0})
        m, d = tenv.model, tenv.data
        box, palms = m.body("box").id, [m.geom(g).id for g in c.HAND_GEOMS]
        on_box = []  # the palm spheres' centres in the box's frame, from just before the load [m]

        def monitor(t, env, d=d, box=box, palms=palms, on_box=on_box):
            n = d.geom_xpos[palms[1]] - d.geom_xpos[palms[0]]
            loaded = t_push[0] <= t < t_push[1]
            d.xfrc_applied[box, 3:] = 2.0 * n / np.linalg.norm(n) if loaded else 0.0
            d.xfrc_applied[box, 2] = -20.0 if loaded else 0.0
            if t >= t_push[0] - 0.01:
                R = d.xmat[box].reshape(3, 3)
                on_box.append([R.T @ (d.geom_xpos[g] - d.xpos[box]) for g in palms])

        gains = TrackingGains(grip_torsion=c.HAND_FRICTION[1], w_grip_spin=1000.0, grip_cone_coupled=coupled)
        r = track(tenv, point, gains=gains, monitor=monitor, settle_s=1.0)
        assert not r.fell, (coupled, r.fall_time)
        on_box = np.array(on_box)
        slide[coupled] = np.max(np.linalg.norm(on_box - on_box[0], axis=2), axis=0)  # per palm [m]
        z = r.object_positions["box"][:, 2]
        lift[coupled] = z[-1] - z[0]
    assert np.all(slide[False] > 0.02) and np.all(slide[True] < 0.012), slide
    assert lift[True] >= LIFT - 0.015 > lift[False], lift
