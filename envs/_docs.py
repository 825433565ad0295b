"""Docstring sections shared by the two task envs (spaces, control modes, arguments)."""

COMMON_SECTIONS = """
    ## Action Space
    ``control_mode`` (constructor argument) selects the action; physics runs ``ctrl_dt / sim_dt`` = 10 steps of
    2 ms per 20 ms control step, with the action held constant (zero-order hold).

    | mode | shape | meaning |
    |---|---|---|
    | ``"position"`` (default) | (29,) in [-1, 1] | targets ``q_des = q_stand + 0.5 rad * a``, PD-tracked |
    | ``"torque"`` | (29,) in [-1, 1] | joint torques ``tau = a * tau_max`` |
    | ``"pd_ff"`` | (87,) physical | ``[q_des rad, qd_des rad/s, tau_ff N m]`` (29 each) |

    Position targets are clipped to the joint range. PD+feedforward applies
    ``tau = kp (q_des - q) + kd (qd_des - qd) + tau_ff`` with the gains of ``envs.constants``; position mode
    is the same PD with ``qd_des = 0, tau_ff = 0``. Both are MuJoCo actuators (``force = kp ctrl - kp q - kd qd``
    with ``ctrl = q_des + (kd qd_des + tau_ff) / kp``), integrated implicitly at every physics step.
    Joints are in ``envs.constants.JOINT_NAMES`` (actuator) order. In every mode the joint torque is clipped to
    the G1 motor limits. Actions outside the space are clipped; a wrong shape or a NaN raises ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (101,), float32)``; the layout is ``env.unwrapped.observation_layout`` (name, slice,
    description), printed by ``locoman envs``:

    | slice | block |
    |---|---|
    | 0:3 | pelvis position, world [m] |
    | 3:7 | pelvis quaternion (w, x, y, z) |
    | 7:36 | joint positions [rad] |
    | 36:43 | first movable object: position [m], quaternion |
    | 43:50 | second movable object: position [m], quaternion |
    | 50:53 | pelvis linear velocity, world [m/s] |
    | 53:56 | pelvis angular velocity, pelvis frame [rad/s] |
    | 56:85 | joint velocities [rad/s] |
    | 85:91 | first object: linear velocity (world) [m/s], angular velocity (body) [rad/s] |
    | 91:97 | second object: the same |
    | 97:101 | latched subtask flags (0/1), in subtask order |

    ## Starting State
    The G1 in Menagerie's stand pose at ``scenario.robot_start`` (+- 2 cm uniform xy noise) with the initial
    yaw from ``options['robot_yaw']``; movable objects at their scenario poses with +- 2 cm xy and +- 0.05 rad
    yaw noise (``EnvConfig``; ``options={'randomize_poses': False}`` disables both). Reset options:

    * ``box_mass``: a number [kg], a ``(low, high)`` range drawn uniformly, or absent: one of the paper's grid
      values drawn at random;
    * ``robot_yaw``: the same for the initial robot yaw [rad];
    * ``randomize_poses``: bool, default True.

    Unknown options raise ``ValueError`` naming the valid ones. ``get_state()`` / ``set_state()`` snapshot and
    restore the physics and the task bookkeeping.

    ## Episode End
    *terminated*: a failure, named in ``info["failure"]`` (``""`` while none; ``tasks.predicates.FAILURES``):
    ``"fallen"`` (pelvis below 0.30 m, torso tilted more than 1 rad, or a non-finite state; also
    ``info["fallen"]``), ``"box_dropped"`` (the box, once picked up, on the floor with no palm on it away from a
    placement target, or tipped over by more than 0.5 rad), ``"trolley_tipped"`` (S2: tilted more than 0.5 rad),
    ``"trolley_stuck"`` (S2: grasped but not advanced 1 cm in ``EnvConfig.stuck_s`` = 5 s before the push is
    done); or the task succeeded (``EnvConfig.terminate_on_success``, default True).
    *truncated*: the time limit via ``max_episode_steps``: S1 3000 steps (60 s), S2 6000 (120 s).

    ## Rendering
    ``render_mode`` in ``rgb_array``, ``depth_array`` (metric z-depth, float32) and ``rgbd_tuple``;
    ``camera="track"`` (third person, follows the robot) or ``"scene"`` (fixed RGB-D camera on the objects, the
    paper's R_s / D_s). ``env.unwrapped.camera_info("scene")`` gives its intrinsics and world pose (OpenCV
    convention), ``env.unwrapped.segmentation("scene")`` per-object masks.

    ## Arguments
    ``control_mode``, ``render_mode``, ``camera``, ``width``, ``height`` (render size, px), ``config``
    (``EnvConfig``, or its fields as a plain mapping, as a JSON env spec keeps them: timing, action scale, reset
    noise, reward weights, termination on success), ``mjcf`` (your own G1 MJCF; or set ``LOCOMAN_G1_MJCF``).
"""
