"""Motion primitives as schedules of the one problem builder (:mod:`problem`): walk, step-up, pick-up.

Each function returns a :class:`problem.WholeBodyProblem`: its phase schedule, objects, obstacles and settings,
and the subtask-keyframe warm start of the paper (``q_guess``): whole-body IK poses from ``perception.retarget``
with the soles at their footsteps or on the swing profile (walking), or keyframes (pre-grasp, grasp, lifted)
blended over the phases (pick-up).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from locoman.envs import constants as c
from locoman.perception.retarget import FLOOR_REACH_RETARGET, RetargetConfig
from locoman.planner_agent.collision import Obstacle
from locoman.planner_agent.model import NQ, SOLE_CENTRE, SOLE_HALF_SIZE, G1Symbolic
from locoman.planner_agent.phases import (
    FOOT_OF,
    ContactSpec,
    Footstep,
    ObjectSupport,
    Pose2D,
    Schedule,
    double_support,
    plan_footsteps,
    single_support,
    walk,
    with_contacts,
)
from locoman.planner_agent.problem import (
    ARMS,
    HANDS,
    WALK_BASE_HEIGHT,
    ObjectSpec,
    TrolleySpec,
    WholeBodyProblem,
    WholeBodyWeights,
    face_normal,
)
from locoman.tasks.spec import TableObject, TrolleyObject

BENT_KNEES = {"hip_pitch": -0.4, "knee": 0.8, "ankle_pitch": -0.4}  # nominal walking posture [rad]

# The pick-up's weights: Table I's, a light arm posture (the arms must reach), none of the walking additions.
PICKUP_WEIGHTS = WholeBodyWeights(arm_posture=1e-2, waist_posture=0.0, angular_momentum=0.0, com_acceleration=0.0)


def bent_knee_joints(arms: np.ndarray | None = None) -> np.ndarray:
    """The nominal walking posture (29,) [rad]: the stand pose with :data:`BENT_KNEES` legs; waist and arms from
    ``arms`` (the last 17 joints of a configuration) when given."""
    j = np.asarray(c.STAND_JOINT_POS, float).copy()
    for side in (0, 6):
        j[side + 0], j[side + 3], j[side + 4] = BENT_KNEES["hip_pitch"], BENT_KNEES["knee"], BENT_KNEES["ankle_pitch"]
    if arms is not None:
        j[12:] = arms
    return j


def standing_q0(model: G1Symbolic, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, z_ground: float = 0.0):
    """A bent-knee standing configuration (35,) at rest, soles flat on the ground at height ``z_ground``."""
    q = np.zeros(NQ)
    q[6:] = bent_knee_joints()
    q[5] = yaw
    q[2] = WALK_BASE_HEIGHT
    sole = np.array(model.frame_position("left_sole")(q)).ravel()
    sole_r = np.array(model.frame_position("right_sole")(q)).ravel()
    mid = 0.5 * (sole + sole_r)
    q[:3] += np.array([x, y, z_ground]) - mid  # soles' midpoint at (x, y, z_ground)
    return q


def sole_footsteps(model: G1Symbolic, q: np.ndarray) -> tuple[Footstep, Footstep]:
    """The footsteps (left, right) the soles of ``q`` stand on."""
    out = []
    for side in ("left", "right"):
        f = FOOT_OF[side]
        p = np.array(model.frame_position(f)(q)).ravel()
        R = np.array(model.frame_rotation(f)(q))
        out.append(Footstep(side, tuple(p), float(np.arctan2(R[1, 0], R[0, 0]))))
    return out[0], out[1]


def sole_midpoint(model: G1Symbolic, q: np.ndarray) -> Pose2D:
    """The soles' midpoint (x, y [m]) and mean heading [rad] in configuration ``q``: where :func:`walk_to` starts."""
    left, right = sole_footsteps(model, q)
    xy = 0.5 * (np.array(left.pos[:2]) + right.pos[:2])
    return Pose2D(float(xy[0]), float(xy[1]), float(np.mean(np.unwrap([left.yaw, right.yaw]))))


def sole_ik_guess(schedule: Schedule, q0: np.ndarray, hands=None) -> np.ndarray:
    """(N, 35) per node a whole-body IK pose with the soles at their footsteps or on the swing profile (bent knees,
    arms as in ``q0``, base yaw the mean of the footsteps'), node 0 at ``q0``. ``hands``: ``k -> {hand: (palm
    surface point (3,), outward normal (3,))}``, palm targets of node k (e.g. on a handle that moves along)."""
    from locoman.perception.retarget import Retargeter, RetargetTargets

    ik = Retargeter(RetargetConfig(posture_cost=0.5, iterations=100))
    bent = bent_knee_joints(np.concatenate([c.STAND_JOINT_POS[12:15], q0[21:]]))
    joints = dict(zip(c.JOINT_NAMES, bent, strict=True))
    qpos = G1Symbolic.to_mujoco(q0)[0]
    targets = schedule.sole_targets()
    out = np.zeros((schedule.n_nodes, NQ))
    for k in range(schedule.n_nodes):
        feet, yaws = {}, []
        for f, foot in (("left_sole", "left_foot"), ("right_sole", "right_foot")):
            step, ref = targets[f][k]
            point = np.asarray(step.pos) if ref is None else ref[:3]
            yaws.append(step.yaw)
            # The retargeter's foot target is the sole point under the ankle; the sole frame sits ahead of it.
            feet[foot] = point - SOLE_CENTRE[0] * np.array([np.cos(step.yaw), np.sin(step.yaw), 0.0])
        palms = hands(k) if hands is not None else {}
        res = ik.solve(
            RetargetTargets(palms, feet, {}, {f: 0.0 for f in feet}, float(np.mean(np.unwrap(yaws))), joints),
            initial_qpos=qpos,
        )
        qpos = res.qpos
        out[k] = G1Symbolic.from_mujoco(qpos)
    out[0] = q0
    out[:, 5] = np.unwrap(out[:, 5])  # the base yaw continuous from q0's (the IK's is wrapped to (-pi, pi])
    return out


def locomotion_problem(model: G1Symbolic, schedule: Schedule, q0: np.ndarray, **kw) -> WholeBodyProblem:
    """A sole-contact schedule from ``q0`` with the IK warm start of :func:`sole_ik_guess`."""
    return WholeBodyProblem(schedule, q0, q_guess=sole_ik_guess(schedule, q0), **kw)


def walk_to(
    model: G1Symbolic,
    q0: np.ndarray,
    goal: Pose2D,
    max_step: float = 0.25,
    max_turn: float = 0.3,
    step_duration: float = 0.6,
    nodes_per_step: int = 6,
    double_support_duration: float = 0.1,
    nodes_per_double_support: int = 1,
    start: tuple[float, int] = (0.4, 2),
    stop: tuple[float, int] = (0.4, 3),
    hands: tuple[ContactSpec, ...] = (),
    supports: tuple[ObjectSupport, ...] = (),
    via: tuple[Pose2D, ...] = (),
    turn_to_walk: tuple[float, float] = (0.3, 0.5),
    **kw,
) -> WholeBodyProblem:
    """Walk from ``q0`` (at rest, soles flat) until the soles' midpoint is at ``goal`` (x, y [m], heading [rad]),
    through the waypoints ``via``, on footsteps from ``phases.plan_footsteps`` per leg (steps of at most
    ``max_step`` [m] and ``max_turn`` [rad]); a leg longer than ``turn_to_walk[0]`` [m] whose direction is more
    than ``turn_to_walk[1]`` [rad] off the current heading is walked forward, turning on the spot before and
    after (a sideways walk that also turns crossed the shins); a
    ``start`` and a ``stop`` double support (duration [s], nodes). ``hands`` (palm contacts) and ``supports``
    (e.g. the box carried) hold in every phase: walking while carrying or pushing. ``kw``: problem settings."""
    left, right = sole_footsteps(model, q0)
    width = float(np.hypot(*(np.array(left.pos[:2]) - right.pos[:2])))
    z = float(np.mean([left.pos[2], right.pos[2]]))
    here = start_pose = sole_midpoint(model, q0)
    legs = []
    for target in (*via, goal):  # long legs off the current heading: turn to face it, walk, turn to its heading
        heading = float(np.arctan2(target.y - here.y, target.x - here.x))
        off = (heading - here.yaw + np.pi) % (2 * np.pi) - np.pi
        if np.hypot(target.x - here.x, target.y - here.y) > turn_to_walk[0] and abs(off) > turn_to_walk[1]:
            legs += [Pose2D(here.x, here.y, here.yaw + off), Pose2D(target.x, target.y, here.yaw + off)]
        legs.append(target)
        here = target
    here = start_pose
    steps = []
    for target in legs:
        heading = np.arctan2(target.y - here.y, target.x - here.x)
        # Lead with the foot on the side the leg goes to (a sidestep to the left starts with the left foot).
        first = (
            "left"
            if np.sin(heading - here.yaw) >= 0 or np.hypot(target.x - here.x, target.y - here.y) < 1e-6
            else "right"
        )
        if steps and first == steps[-1].side:  # the last step brought this foot alongside: the other leads
            first = "right" if first == "left" else "left"
        steps += plan_footsteps(here, target, max_step=max_step, max_turn=max_turn, width=width, first=first, z=z)
        here = target
    sched = Schedule((double_support(*start, left, right, name="start"),))
    sched = sched + walk(
        left,
        right,
        steps,
        step_duration=step_duration,
        nodes_per_step=nodes_per_step,
        double_support_duration=double_support_duration,
        nodes_per_double_support=nodes_per_double_support,
    )
    last = {s.side: s for s in steps[-2:]}
    sched = sched + double_support(*stop, last["left"], last["right"], name="stop")
    if hands or supports:
        sched = with_contacts(sched, hands, supports)
    return locomotion_problem(model, sched, q0, **kw)


def walk_problem(
    model: G1Symbolic,
    distance: float = 1.5,
    turn: float = 0.6,
    max_step: float = 0.3,
    step_duration: float = 0.6,
    nodes_per_step: int = 6,
    double_support_duration: float = 0.1,
    nodes_per_double_support: int = 1,
    start_duration: float = 0.3,
    nodes_at_start: int = 3,
    q0: np.ndarray | None = None,
    **kw,
) -> WholeBodyProblem:
    """Walk ``distance`` [m] forward while turning ``turn`` [rad] to a target base pose, on footsteps from
    ``phases.plan_footsteps`` (heading from the start yaw towards the goal); steps of ``step_duration`` [s]
    separated by double support of ``double_support_duration`` [s], after ``start_duration`` [s] standing.
    ``q0``: the start configuration (at rest, soles flat; e.g. an env's reset state), else standing at the origin
    facing +x; distance and turn are taken from its soles' midpoint and heading."""
    q0 = standing_q0(model) if q0 is None else np.asarray(q0, float)
    start = sole_midpoint(model, q0)
    heading = np.array([np.cos(start.yaw), np.sin(start.yaw)])
    x, y = np.array([start.x, start.y]) + distance * heading
    return walk_to(
        model,
        q0,
        Pose2D(float(x), float(y), start.yaw + turn),
        max_step=max_step,
        step_duration=step_duration,
        nodes_per_step=nodes_per_step,
        double_support_duration=double_support_duration,
        nodes_per_double_support=nodes_per_double_support,
        start=(start_duration, nodes_at_start),
        name="walk",
        **kw,
    )


def step_up_problem(
    model: G1Symbolic,
    height: float = 0.22,
    box_x: float = 0.30,
    step_duration: float = 0.9,
    nodes_per_step: int = 6,
    clearance: float = 0.08,
    depth: float = 0.36,
    start: tuple[float, float] = (0.0, 0.0),
    shift_duration: float = 0.8,
    nodes_per_shift: int = 4,
    capture_margin: float | None = 0.5,
    onto: float | None = None,
    q0: np.ndarray | None = None,
    down: bool = True,
    **kw,
) -> WholeBodyProblem:
    """Step up onto a box of ``height`` [m] and ``depth`` [m] whose near face is ``box_x`` [m] ahead of the
    soles' midpoint at ``start`` (x, y) [m], facing +x (the S1 box: 0.22 m high, 0.36 m deep), stand on it with
    both feet, and step back down. Quasi-static by default (``capture_margin``, see :class:`WholeBodyProblem`):
    the weight moves between the feet in double-support phases of ``shift_duration`` [s]. ``onto`` [m]: the
    sole centres land this far past the near face (None: over the middle of the top). ``q0``: the start
    configuration (at rest, soles flat; e.g. where a place ended), its soles' midpoint then ``box_x`` behind the box
    along +x (``start`` is not used); None: bent knees at ``start``. ``down``: then step back down (False: the plan
    ends standing on the box, both soles on its top)."""
    q0 = standing_q0(model, *start) if q0 is None else np.asarray(q0, float)
    left, right = sole_footsteps(model, q0)
    ahead = box_x + (depth / 2 if onto is None else onto)
    up = {s.side: Footstep(s.side, (s.pos[0] + ahead, s.pos[1], height), s.yaw) for s in (left, right)}
    floor = {"left": left, "right": right}

    def step(name, stance, start, end):
        return single_support(name, step_duration, nodes_per_step, stance, start, end, clearance)

    def shift(name, a, b):
        return double_support(shift_duration, nodes_per_shift, a, b, name=name)

    sched = Schedule(
        (
            shift("start", left, right),
            step("up_right", left, right, up["right"]),
            shift("ds_up1", left, up["right"]),
            step("up_left", up["right"], left, up["left"]),
            shift("on_box", up["left"], up["right"]),
        )
    )
    if down:
        sched = sched + Schedule(
            (
                step("down_left", up["right"], up["left"], floor["left"]),
                shift("ds_down1", floor["left"], up["right"]),
                step("down_right", floor["left"], up["right"], floor["right"]),
                shift("stop", floor["left"], floor["right"]),
            )
        )
    return locomotion_problem(model, sched, q0, name="step_up", capture_margin=capture_margin, **kw)


def step_up_from_scenario(
    env, model: G1Symbolic, gap: float = 0.06, onto: float = 0.13, margin: float = 0.03, **kw
) -> WholeBodyProblem:
    """The step-up primitive on a scenario's box (S1) where the env placed it: the robot starts ``gap`` [m]
    (toes to box face) in front of its -x face, facing +x (the box must be axis-aligned), and steps with the
    sole centres ``onto`` [m] past that face (heels 4.5 cm onto the top: a shorter step than to the middle).
    The swing feet and the shins keep out of the box grown by ``margin`` [m]: eq. (11) holds at the nodes, and
    the margin keeps the straight segments between nodes (what a tracker follows) off the box's edges."""
    box = env.scenario.object(env.scenario.manipulated_box)
    pos = env.data.xpos[env.model.body(box.name).id]
    box_x = gap + SOLE_HALF_SIZE[0]  # soles' centre to the box face: the gap plus the sole centre to toe [m]
    start = (float(pos[0] - box.size[0] / 2 - box_x), float(pos[1]))
    grown = tuple(np.asarray(box.size, float) / 2 + margin)
    centre = (float(pos[0]), float(pos[1]), float(box.size[2] / 2))
    kw.setdefault("obstacles", (Obstacle(box.name, centre, grown, parts=("feet", "shins")),))
    return step_up_problem(model, height=box.size[2], box_x=box_x, depth=box.size[0], start=start, onto=onto, **kw)


def table_obstacles(env, margin: float = 0.03, legs: bool = True) -> tuple[Obstacle, ...]:
    """The scenario's tables as eq. (11) obstacles, grown by ``margin`` [m] on every side: each top for the arms,
    torso and palms; with ``legs``, the volume under it (top and legs, down to the floor) for the feet and shins."""
    out = []
    for obj in env.scenario.objects:
        if isinstance(obj, TableObject):
            half = np.asarray(obj.top_size) / 2 + margin
            top = (*obj.pos, obj.height - obj.top_size[2] / 2)
            out.append(Obstacle(obj.name, top, tuple(half), ("upper_body", "palms")))
            if legs:
                volume = (*np.asarray(obj.top_size[:2]) / 2 + margin, obj.height / 2 + margin)
                out.append(Obstacle(f"{obj.name}_volume", (*obj.pos, obj.height / 2), volume, ("feet", "shins")))
    return tuple(out)


def pickup_from_scenario(
    env,
    model: G1Symbolic | None = None,
    box_mass: float | None = None,
    q0: np.ndarray | None = None,
    standoff: float = 0.35,
    avoid_collisions: bool = True,
    approach: float = 0.08,
    table_margin: float = 0.03,
    lift: float = 0.2,
    nodes: tuple[int, int, int, int] = (8, 3, 8, 3),
    dt: float = 0.2,
    grasp_points: dict[str, tuple[float, float, float]] | None = None,
    grasp_height: float = 0.0,
    held_keep_out: str = "superellipsoid",
    leg_clearance: float | None = None,
    retarget=None,
    obj: str | None = None,
    **kw,
) -> WholeBodyProblem:
    """The pick-up primitive in a scenario env (S2: the box on the table; S1: the box on the floor), in double
    support on bent knees (straight knees are a kinematic singularity the tracking QP cannot steer): the robot
    stands ``standoff`` [m] behind the box's grasp line, facing it along +x, and its phases are ``reach`` (the
    box rests), ``grasp`` (palms on the box's side faces, ``"grip"`` contacts; the grip builds up while the box
    still rests), ``lift`` (carried) and ``hold`` (held ``lift`` [m] up), of ``nodes`` shooting nodes with nominal
    time steps ``dt`` [s]. The box mass is the env's current one (the reset's ``box_mass``) unless given [kg].
    ``q0``: the start configuration (at rest; e.g. where a walk ended), else bent knees at the standoff.
    ``grasp_points``: where each palm touches the box (``left_hand``, ``right_hand`` -> a point on a side face, in
    the box's body frame [m], e.g. a keyframe's contacts); None: on its +-y faces, ``grasp_height`` [m] above their
    centres (above the box's centre of mass, a box held by two point contacts hangs from the grasp line: gravity
    turns a tilt about that line back instead of the palms' torsional friction alone).

    Warm start: IK keyframes from ``perception.retarget``: pre-grasp (palms ``approach`` [m] outside the side
    faces), grasp and lifted, blended over the phases (start -> pre-grasp over 70 % of the reach, -> grasp).

    ``avoid_collisions`` (default) keeps the arm, torso and pelvis spheres out of the box (at its planned pose)
    and the table top, and the palms out of the box before the grasp and out of the table: eq. (11) as hard
    constraints at the nodes and half nodes; ``held_keep_out``: the box's keep-out shape (``collision.SHAPES``: the
    order-8 superellipsoid, or the exact ``"rounded_box"``). The table top is grown by ``table_margin`` [m] on every
    side: a tracked arm lags its plan by a centimetre or two; a wrist that touches the table drags on it.
    ``leg_clearance`` [m] (None: off): the feet, shins and thighs kept out of the box grown by this much, at its
    planned pose (a squat over a box on the floor brings the knees to it). ``retarget``: the warm start's IK settings
    (``perception.retarget.RetargetConfig``; None: its defaults, the pelvis held level). :data:`FLOOR_PICKUP` sets
    both for the S1 box on the floor. ``obj``: the scenario object to pick up, a box-shaped one (None: the
    scenario's manipulated box; e.g. S1's basket on its shelf)."""
    from locoman.perception.retarget import Retargeter, RetargetTargets

    model = model or G1Symbolic()
    box = env.scenario.object(obj or env.scenario.manipulated_box)
    b = env.model.body(box.name).id
    centre = env.data.xpos[b] + np.array([0.0, 0.0, box.size[2] / 2])
    box_yaw = float(np.arctan2(env.data.xmat[b][3], env.data.xmat[b][0]))  # the reset's yaw noise
    if grasp_points is None:
        grasp_points = {
            "left_hand": (0.0, box.size[1] / 2, box.size[2] / 2 + grasp_height),
            "right_hand": (0.0, -box.size[1] / 2, box.size[2] / 2 + grasp_height),
        }
    elif grasp_height:
        raise ValueError("grasp_height places the default grasp points; with grasp_points given, leave it 0")
    if set(grasp_points) != {"left_hand", "right_hand"}:
        raise ValueError(f"grasp_points names left_hand and right_hand, got {sorted(grasp_points)}")
    surface, normals, offsets = {}, {}, {}  # per hand: the contact point (from the centre), face normal, palm centre
    for hand, point in grasp_points.items():
        surface[hand] = np.asarray(point, float) - [0.0, 0.0, box.size[2] / 2]
        normals[hand] = face_normal(surface[hand], box.size)
        offsets[hand] = tuple(map(float, surface[hand] + c.HAND_SPHERE_RADIUS * normals[hand]))
    q0 = standing_q0(model, x=centre[0] - standoff, y=centre[1]) if q0 is None else np.asarray(q0, float)
    left, right = sole_footsteps(model, q0)
    soles = {"left_foot": np.asarray(left.pos), "right_foot": np.asarray(right.pos)}
    ik = Retargeter(retarget)

    def keyframe(out: float, up: float, initial=None):
        """IK with the palm *surface points* ``out`` [m] outside the side faces and ``up`` [m] above the grasp."""
        palms = {}
        # The contact's offset along the face, then out along its normal: equal to surface + out n, but summed in
        # the order the face-centre targets always were, to the last bit (the S2 chain's iterates follow its
        # warm start chaotically: a 9e-16 change in this guess made the default place end infeasible).
        for h, n in normals.items():
            depth = float(surface[h] @ n)
            palms[h] = (centre + (surface[h] - depth * n) + (depth + out) * n + [0.0, 0.0, up], n)
        targets = RetargetTargets(palms, soles, {k: v[:2] for k, v in soles.items()}, {k: 0.0 for k in soles}, 0.0, {})
        res = ik.solve(targets, initial_qpos=initial)
        return G1Symbolic.from_mujoco(res.qpos), res.qpos

    q_grasp, qpos = keyframe(0.0, 0.0)
    q_pre, _ = keyframe(approach, 0.0, qpos)
    q_lifted, _ = keyframe(0.0, lift, qpos)

    n_reach, n_grasp, n_lift, n_hold = nodes
    hands = tuple(ContactSpec(h, "grip", offsets[h], obj=box.name) for h in ("left_hand", "right_hand"))
    arms = tuple(q_grasp[ARMS])

    def phase(name, n, grasp, support):
        return double_support(n * dt, n, left, right, name, hands if grasp else (), (support,), arms if grasp else None)

    sched = Schedule(
        (
            phase("reach", n_reach, False, ObjectSupport(box.name, "resting")),
            phase("grasp", n_grasp, True, ObjectSupport(box.name, "resting")),
            phase("lift", n_lift, True, ObjectSupport(box.name, "carried")),
            phase("hold", n_hold, True, ObjectSupport(box.name, "carried", float(centre[2] + lift))),
        )
    )
    # The keyframe warm start.
    guess = []
    for i in range(n_reach):
        a = i / max(n_reach - 1, 1)
        q_a, q_b, s = (q0, q_pre, a / 0.7) if a <= 0.7 else (q_pre, q_grasp, (a - 0.7) / 0.3)
        guess.append((1 - s) * q_a + s * q_b)
    guess += [q_grasp] * n_grasp
    guess += [(1 - a) * q_grasp + a * q_lifted for a in np.arange(1, n_lift + 1) / n_lift]
    guess += [q_lifted] * n_hold

    half = tuple(np.asarray(box.size) / 2)
    obstacles = [Obstacle(box.name, tuple(centre), half, ("upper_body", "palms"), box.name, shape=held_keep_out)]
    obstacles += list(table_obstacles(env, table_margin, legs=False))
    if leg_clearance is not None:
        grown = tuple(float(x) for x in np.asarray(half) + leg_clearance)
        obstacles.append(Obstacle(f"{box.name}_legs", tuple(centre), grown, ("feet", "shins", "thighs"), box.name))
    settings = {
        "objects": (
            ObjectSpec(
                box.name,
                box_mass or float(env.model.body_mass[b]),
                tuple(centre),
                box.size[2] / 2,
                tuple(box.size),
                box_yaw,
            ),
        ),
        "obstacles": tuple(obstacles) if avoid_collisions else (),
        "mu": 0.7,
        "cop_margin": 0.6,  # CoP limits of eq. (3) at this fraction of the sole patch (the tracker's margin)
        "base_rate": 5.0,
        "arm_range": None,
        "base_height": float(q0[2] - left.pos[2]),
        "keep_out_midpoints": True,
        "weights": PICKUP_WEIGHTS,
        "name": "pickup",
    }
    settings.update(kw)
    return WholeBodyProblem(sched, q0, q_guess=np.array(guess), **settings)


# The pick-up of a box from the floor (the S1 box, 0.22 m high; ``pickup_from_scenario(env, **FLOOR_PICKUP)``): the
# palms 9 cm above the side faces' centres (20 cm over the floor, 2 cm under the top edge), the soles 0.38 m behind the
# grasp line (at 0.28 the toes start inside the legs' keep-out and IPOPT reports the problem infeasible; 0.33 and 0.38
# converged in diagnostic runs),
# the legs kept out of the box, and the warm start's IK bowing the torso 0.95 rad from the hips with the CoM over the
# soles (with the pelvis held level the IK squats straight down to 0.24 m, with the torso term at 2 instead of 10 to
# 0.21 m; from either guess IPOPT stopped at its 300-iteration limit, in diagnostic runs). The rows of
# the S2 place's squat: the waist within 45 N m, the legs and arms within 0.95 of their motors, the wrists out of the
# thighs and the thighs out of the torso, and the env's fall predicate never met (``upright``).
FLOOR_PICKUP = {
    "grasp_height": 0.09,
    "standoff": 0.38,
    "leg_clearance": 0.02,
    "retarget": FLOOR_REACH_RETARGET,
    "waist_torque_max": 45.0,
    "leg_torque_ratio": 0.95,
    "arm_torque_ratio": 0.95,
    "wrist_thigh_collision": True,
    "thigh_torso_collision": True,
    "upright": True,
    "grip_spin": True,
    "grip_patch": 0.0,
}


def with_object_mass(problem: WholeBodyProblem, name: str, mass: float) -> WholeBodyProblem:
    """``problem`` with object ``name``'s mass set to ``mass`` [kg] (the same NLP: masses are parameters)."""
    problem.object(name)  # unknown names raise
    objects = tuple(dataclasses.replace(o, mass=mass) if o.name == name else o for o in problem.objects)
    return dataclasses.replace(problem, objects=objects)


#: The push with what the G1's palm spheres can apply (:func:`push_from_scenario`'s settings): point contacts on top
#: of the bar, each pressing 5-15 N on it and nothing along it, the soles 0.36 m behind the palms (at the default 0.30
#: the right foot steps 2 cm into the rear right tyre in kinematic replay).
POINT_PUSH = {
    "handle_contact": "point",
    "palm_angle": np.pi / 2,
    "handle_side_force": 0.0,
    "handle_normal_force": (5.0, 15.0),
    "standoff": 0.36,
}

#: The push a tracker executes in physics with the env's prehensile grip (``G1Trolley-v0(handle_grip="prehensile")``;
#: ``benchmarks/execution.py --cases trolley_grip``): the paper's prehensile handle grasp, the palms' forces on the
#: handle penalized (``WholeBodyWeights.handle_force``: without it the plan's handle forces swing by +-50 N from node
#: to node, lean and pull, which the tracked wrists cannot follow), the agent's walking settings (the CoP within 30 %
#: of the sole, 0.5 s steps) and time steps within 20 % of nominal (with the default 50 % its single supports stretch
#: to 0.9 s). Tracked, the push planned without the handle-force term or with the CoP on the full sole falls; with
#: 0.6 s steps, or with the time steps within 50 %, it is executed too.
EXECUTABLE_PUSH = {
    "handle_contact": "prehensile",
    "weights": WholeBodyWeights(handle_force=1e-2),
    "cop_margin": 0.3,
    "step_duration": 0.5,
    "dt_scale": (0.8, 1.2),
}


def push_from_scenario(
    env,
    model: G1Symbolic | None = None,
    distance: float = 1.0,
    standoff: float = 0.30,
    max_step: float = 0.25,
    step_duration: float = 0.6,
    nodes_per_step: int = 6,
    grasp_nodes: int = 3,
    stop_nodes: int = 4,
    q_start: np.ndarray | None = None,
    reach_nodes: int = 5,
    grasp_y: tuple[float, float] | None = None,
    load: tuple[float, tuple[float, float], float] | None = None,
    handle_contact: str = "prehensile",
    palm_angle: float = 0.0,
    coast: bool = False,
    **kw,
) -> WholeBodyProblem:
    """Push the S2 trolley ``distance`` [m] along its heading, from where the env placed it: the robot stands
    ``standoff`` [m] (soles' midpoint to the palm points) behind the handle, facing the heading, its palms on the
    handle (a prehensile grasp, paper Sec. IV-B, at the handle's grasp points, the palm spheres against the bar
    from behind); a ``grasp`` phase of ``grasp_nodes`` (the trolley parked), then steps of at most ``max_step`` [m]
    on planned footsteps with the trolley rolling (eq. 7) and a ``stop`` of ``stop_nodes`` nodes with the trolley
    at least ``distance`` along and at rest at the end.

    ``q_start`` (at rest, e.g. where a walk to the handle ended): start there instead, soles where they are, with a
    ``reach`` phase of ``reach_nodes`` nodes that brings the palms to the handle.

    Warm start: per node, whole-body IK with the soles on their footsteps or swing profile and the palms on the
    handle moved along with the soles' midpoint.

    ``grasp_y``: where the left and right palms hold the bar, along it (chassis y [m], e.g. a keyframe's contacts);
    None: at +-0.35 of the handle's width.

    ``load``: (mass [kg], world position (x, y) [m], yaw inertia [kg m^2]) of a rigid load on the deck (the placed
    box): the trolley's dynamics carry it (:meth:`TrolleyModel.with_load`). None: the empty trolley.

    ``handle_contact``: ``"prehensile"`` (the paper's grasp: any wrench on the palm) or ``"point"`` (what the G1's
    fingerless palm spheres can do in physics: push on the bar, the force in the friction pyramid of the problem's
    ``grip_mu`` about the bar's normal at the palm, no moment but torsional friction). ``palm_angle`` [rad]: where
    round the bar the palm sphere's centre is, from straight behind it (0) up to on top of it (pi / 2): on the rear
    the palms can only push the trolley, from above they also brake it by friction while they press down.
    ``coast``: the ``stop`` lets go of the handle and the trolley rolls on (not at rest at the end; what palms
    that cannot brake it do)."""
    from locoman.perception.retarget import Retargeter, RetargetTargets
    from locoman.planner_agent.trolley import TrolleyModel

    model = model or G1Symbolic()
    spec = next(o for o in env.scenario.objects if isinstance(o, TrolleyObject))
    trolley = TrolleyModel.from_env(env, spec.name)
    b = env.model.body(spec.name).id
    R = env.data.xmat[b].reshape(3, 3)
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    x0 = (float(env.data.xpos[b][0]), float(env.data.xpos[b][1]), yaw)
    if load is not None:
        m_load, xy, i_load = load
        centre = R[:2, :2].T @ (np.asarray(xy, float) - x0[:2])
        trolley = trolley.with_load(m_load, (float(centre[0]), float(centre[1])), i_load)
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    R2 = np.array([[heading[0], -heading[1]], [heading[1], heading[0]]])
    if handle_contact not in ("prehensile", "point"):
        raise ValueError(f"handle_contact is 'prehensile' or 'point', got {handle_contact!r}")
    if not 0.0 <= palm_angle <= np.pi / 2:
        raise ValueError(f"palm_angle is in [0, pi/2] rad (behind the bar to on top of it), got {palm_angle!r}")
    # The palm centres on the bar's circle grown by the palm radius, chassis frame: behind (-x) and above (+z) it.
    back = (spec.handle_radius + c.HAND_SPHERE_RADIUS) * np.array([-np.cos(palm_angle), 0.0, np.sin(palm_angle)])
    bar = spec.handle_grasp_points()  # (2, 3) grasp points on the bar's axis, chassis frame
    if grasp_y is not None:
        if not all(abs(y) <= spec.handle_width / 2 for y in grasp_y) or grasp_y[0] <= grasp_y[1]:
            raise ValueError(
                f"grasp_y {grasp_y} must be left > right within the handle's +-{spec.handle_width / 2:.2f} m"
            )
        bar[:, 1] = grasp_y
    grasp = bar + back  # (2, 3) palm centres, chassis frame

    def palm_targets(x_xy: np.ndarray) -> dict:
        """Palm surface points on the bar and their outward normal, trolley origin at ``x_xy``."""
        n_c = back / np.linalg.norm(back)
        normal = np.array([*(R2 @ n_c[:2]), n_c[2]])
        out = {}
        for hand, g in zip(("left_hand", "right_hand"), bar, strict=True):
            axis = np.array([*(x_xy + R2 @ g[:2]), g[2]])
            out[hand] = (axis + spec.handle_radius * normal, normal)
        return out

    palms_mid = np.asarray(x0[:2]) + R2 @ grasp[:, :2].mean(axis=0)
    start = palms_mid - standoff * heading
    stand = standing_q0(model, *start, yaw=yaw)
    feet = {
        foot: np.array(model.frame_position(f)(stand)).ravel() - SOLE_CENTRE[0] * np.array([*heading, 0.0])
        for foot, f in (("left_foot", "left_sole"), ("right_foot", "right_sole"))
    }
    ik = Retargeter()
    if q_start is None:
        targets = RetargetTargets(palm_targets(np.asarray(x0[:2])), feet, {}, {f: 0.0 for f in feet}, yaw, {})
        q0 = G1Symbolic.from_mujoco(ik.solve(targets, initial_qpos=G1Symbolic.to_mujoco(stand)[0]).qpos)
    else:
        q0 = np.asarray(q_start, float)
    left, right = sole_footsteps(model, q0)
    width = float(np.hypot(*(np.array(left.pos[:2]) - right.pos[:2])))
    mid0 = 0.5 * (np.array(left.pos[:2]) + right.pos[:2])
    goal = mid0 + distance * heading
    steps = plan_footsteps(Pose2D(*mid0, yaw), Pose2D(*goal, yaw), max_step=max_step, width=width)
    hands = tuple(ContactSpec(h, handle_contact, tuple(g), obj=spec.name) for h, g in zip(HANDS, grasp, strict=True))
    rolling = (ObjectSupport(spec.name, "rolling"),)
    grasp_phase = double_support(grasp_nodes * 0.2, grasp_nodes, left, right, "grasp", hands)
    push = with_contacts(walk(left, right, steps, step_duration, nodes_per_step), hands, rolling)
    last = {s.side: s for s in steps[-2:]}
    stop = double_support(
        stop_nodes * 0.2,
        stop_nodes,
        last["left"],
        last["right"],
        "stop",
        () if coast else hands,
        (ObjectSupport(spec.name, "rolling", push=distance),),
    )
    sched = Schedule((grasp_phase,)) + push + stop
    if q_start is not None:
        sched = Schedule((double_support(reach_nodes * 0.2, reach_nodes, left, right, "reach"),)) + sched
    # Warm start: the handle moves with the soles' midpoint.
    targets_of = sched.sole_targets()

    def hands_at(k: int) -> dict:
        mid = 0.5 * sum(np.asarray(targets_of[f][k][0].pos[:2]) for f in ("left_sole", "right_sole"))
        return palm_targets(np.asarray(x0[:2]) + heading * float((mid - mid0) @ heading))

    settings = {"arm_range": None, "name": "push", **kw}
    return WholeBodyProblem(
        sched,
        q0,
        trolleys=(TrolleySpec(trolley, x0, at_rest_end=not coast),),
        q_guess=sole_ik_guess(sched, q0, hands_at),
        **settings,
    )
