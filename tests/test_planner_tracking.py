"""The tracking QP: it holds a standing plan in physics, and it refuses envs it cannot drive."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("adam")
pytest.importorskip("qpsolvers")

from locoman.planner_agent.model import G1Symbolic  # noqa: E402
from locoman.planner_agent.plan import Plan  # noqa: E402
from locoman.planner_agent.primitives import standing_q0  # noqa: E402
from locoman.planner_agent.tracking import track, tracking_env  # noqa: E402


def _standing_plan(model: G1Symbolic, seconds: float = 2.0, n: int = 11) -> Plan:
    q = standing_q0(model)
    weight = np.array([0.0, 0.0, model.mass * 9.81 / 2])
    return Plan(
        t=np.linspace(0.0, seconds, n),
        q=np.tile(q, (n, 1)),
        v=np.zeros((n, 35)),
        h=np.zeros((n, 6)),
        forces={f: np.tile(weight, (n, 1)) for f in ("left_sole", "right_sole")},
        moments={f: np.zeros((n, 3)) for f in ("left_sole", "right_sole")},
    )


def test_tracker_holds_a_bent_knee_stance():
    """Torque control with nothing but the QP; with zero torques the bent-knee G1 falls within 2 s."""
    plan = _standing_plan(G1Symbolic())
    env = tracking_env("G1BasketRetrieval-v0")
    env.reset(seed=0, options={"randomize_poses": False})
    rollout = track(env, plan, settle_s=0.5)
    assert not rollout.fell and rollout.qp_failures == 0
    assert rollout.t[-1] >= 2.4
    assert rollout.base_error.max() < 0.01 and rollout.com_error.max() < 0.01
    # Zero torques from the same state: the robot falls, so the figures above are the controller's doing.
    env.reset(seed=0, options={"randomize_poses": False})
    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0])
    fell = False
    for _ in range(1000):
        fell = env.step(np.zeros(29, np.float32))[4]["fallen"]
        if fell:
            break
    assert fell


def test_track_needs_a_torque_env_at_the_physics_rate():
    plan = _standing_plan(G1Symbolic())
    env = gymnasium.make("G1BasketRetrieval-v0", control_mode="pd_ff").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="tracking_env"):
        track(env, plan)


def test_torso_reference_follows_the_plan_along_the_geodesic_and_the_torso_task_tracks_it():
    """The torso's planned attitude between two nodes is on the geodesic (half-way at mid-interval), equal to the
    forward kinematics at the nodes; tracked with ``w_torso``, the torso of a plan that bows the waist by 0.3 rad
    follows it within 0.025 rad in physics."""
    import dataclasses

    import mujoco

    from locoman.envs import constants as c
    from locoman.planner_agent.tracking import TrackingGains, _Reference

    model = G1Symbolic()
    plan = _standing_plan(model)
    waist = 6 + c.JOINT_NAMES.index("waist_pitch_joint")
    plan.q[:, waist] = np.linspace(0.0, 0.3, len(plan.t))
    ref = _Reference(plan)
    env = tracking_env("G1BasketRetrieval-v0")
    env.reset(seed=0, options={"randomize_poses": False})
    m, d = env.unwrapped.model, mujoco.MjData(env.unwrapped.model)
    torso = m.body(c.TORSO_BODY).id

    def tilt(R):
        return float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))

    for k in (0, 5, 10):
        d.qpos[: c.NQ_ROBOT] = G1Symbolic.to_mujoco(plan.q[k])[0]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(ref.torso_at(plan.t[k])[0], d.xmat[torso].reshape(3, 3), atol=1e-9)
    t_mid = 0.5 * (plan.t[4] + plan.t[5])
    mid = tilt(ref.torso_at(t_mid)[0])
    assert mid == pytest.approx(0.5 * (tilt(ref.rot["torso"][4]) + tilt(ref.rot["torso"][5])), abs=1e-4)
    assert np.linalg.norm(ref.torso_at(t_mid)[1]) == pytest.approx(0.03 / (plan.t[5] - plan.t[4]), rel=0.05)

    errors = []

    def monitor(t, e):
        R = e.unwrapped.data.xmat[torso].reshape(3, 3)
        errors.append(abs(tilt(R) - tilt(ref.torso_at(min(t, plan.t[-1]))[0])))

    gains = dataclasses.replace(TrackingGains(), w_torso=100.0)
    rollout = track(env, plan, gains=gains, settle_s=0.2, monitor=monitor)
    assert not rollout.fell and rollout.qp_failures == 0
    assert max(errors) < 0.025, max(errors)  # 0.049 rad without the torso task


def _track_steps(env, plan, gains, on_step=None) -> tuple[bool, object]:
    """Track ``plan`` (+0.5 s) with ``gains`` from its first configuration; ``on_step(tracker, tau)`` after each
    step. Returns (fell, tracker)."""
    from locoman.planner_agent.tracking import PlanTracker

    env.set_robot_configuration(G1Symbolic.to_mujoco(plan.q[0])[0])
    tracker = PlanTracker(env, plan, gains)
    for t in np.arange(0.0, plan.t[-1] + 0.5, env.config.ctrl_dt):
        tau = tracker.torques(min(t, plan.t[-1]))
        info = env.step((tau / env.torque_limit).astype(np.float32))[4]
        if on_step is not None:
            on_step(tracker, tau)
        if info["fallen"]:
            return True, tracker
    return False, tracker


def test_joint_rows_keep_the_motors_within_their_margin_and_the_waist_in_its_range():
    """``joint_torque_margin``: the QP's leg and waist torques stay within that fraction of the motors' limits
    (0.18 here; tracked without the rows, the stance of a plan that bows the waist beyond its 0.52 rad range asks
    0.21 of an ankle's); ``joint_limit_horizon``: the waist stops nearer its range than MuJoCo's soft limit holds
    it without the rows. Both without dropping the rows, and without a fall."""
    from locoman.envs import constants as c
    from locoman.planner_agent.tracking import TrackingGains

    plan = _standing_plan(G1Symbolic())
    waist = c.JOINT_NAMES.index("waist_pitch_joint")
    plan.q[:, 6 + waist] = np.linspace(0.0, 0.8, len(plan.t))
    env = tracking_env("G1BasketRetrieval-v0")
    hi = env.model.jnt_range[env.model.joint("waist_pitch_joint").id, 1]
    adr = env.model.jnt_qposadr[env.model.joint("waist_pitch_joint").id]
    out = {}
    for name, gains in (
        ("free", TrackingGains()),
        ("rows", TrackingGains(joint_torque_margin=0.18, joint_limit_horizon=0.05)),
    ):
        env.reset(seed=0, options={"randomize_poses": False})
        ratio, waist_max = np.zeros(15), [-np.inf]

        def on_step(tracker, tau, ratio=ratio, waist_max=waist_max):
            ratio[:] = np.maximum(ratio, np.abs(tau[:15]) / env.torque_limit[:15])  # legs and waist
            waist_max[0] = max(waist_max[0], env.data.qpos[adr])

        fell, tracker = _track_steps(env, plan, gains, on_step)
        assert not fell and tracker.failures == 0, name
        out[name] = (ratio.max(), waist_max[0] - hi, tracker.limit_rows_dropped)
    assert out["free"][0] > 0.2, out  # the rows below bind
    assert out["rows"][0] <= 0.18 + 1e-6 and out["rows"][2] == 0, out
    assert out["rows"][1] < out["free"][1] and out["rows"][1] < 0.0025, out


def test_a_phases_cop_margin_bounds_the_soles_cop_in_that_phase():
    """``TrackingGains.cop_margin`` per phase (the S2 place tracks 80 % of the sole, the carry 60 %): a standing plan
    whose waist bows 0.5 rad in its second phase moves the CoM, and so the CoP, forward of the soles' centre; with
    that phase's margin at 0.05 the measured CoP (MuJoCo's contact forces) stays near 0.05 of the half sole ahead of
    the centre, with 0.9 it goes where the bowed CoM is, further forward."""
    import mujoco

    from locoman.envs import constants as c
    from locoman.planner_agent.model import SOLE_CENTRE, SOLE_HALF_SIZE
    from locoman.planner_agent.tracking import TrackingGains

    plan = _standing_plan(G1Symbolic(), seconds=3.0, n=16)
    plan.q[:, 6 + c.JOINT_NAMES.index("waist_pitch_joint")] = np.clip(np.linspace(-0.5, 1.5, 16), 0, 1) * 0.5
    plan.phases = [("stand", 0, 6), ("bow", 6, 16)]
    env = tracking_env("G1BasketRetrieval-v0")
    m, d = env.model, env.data
    feet = [m.body(b).id for b in c.FOOT_BODIES]
    late = {}
    for margin in (0.05, 0.9):
        env.reset(seed=0, options={"randomize_poses": False})
        cop = []

        def on_step(tracker, tau, cop=cop):
            f6, fz, fx = np.zeros(6), 0.0, 0.0
            for i in range(d.ncon):
                con = d.contact[i]
                if {m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]} & set(feet):
                    mujoco.mj_contactForce(m, d, i, f6)
                    fz, fx = fz + f6[0], fx + f6[0] * con.pos[0]
            if d.time > 2.5:  # the bow held (the robot faces +x)
                cop.append(fx / fz - np.mean([d.xpos[b][0] for b in feet]) - SOLE_CENTRE[0])

        fell, tracker = _track_steps(
            env, plan, TrackingGains(phases=(("bow", TrackingGains(cop_margin=margin)),)), on_step
        )
        assert not fell and tracker.failures == 0, margin
        late[margin] = np.percentile(cop, [50, 95])
    bound = 0.05 * SOLE_HALF_SIZE[0]
    assert late[0.05][1] <= bound + 0.004, late  # MuJoCo's soft contact a few millimetres past the QP's bound
    assert late[0.9][0] >= late[0.05][1] + 0.002, late
