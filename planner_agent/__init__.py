"""Keyframe-guided whole-body trajectory optimization for the G1 (paper Sec. IV).

Modules: ``model`` (symbolic G1: kinematics, CoM, centroidal momentum; adam + casadi), ``phases`` (contact
schedules, footstep planning), ``costs`` (Table I weights), ``contacts`` (the eq. 3 patch cone), ``collision``
(obstacles, the scaled penetration of eq. 11, self-collision proxies), ``transcription`` (the node-separable NLP for
IPOPT), ``problem`` (the one problem builder over a phase schedule: robot contacts, objects, obstacles),
``primitives`` (walk, step-up, pick-up and the trolley push as schedules of it), ``trolley`` (the S2 trolley as
a planar rigid body, eq. 7), ``trolley_scenario`` (S2 from the reset state, subtask by subtask), ``codegen``
(node functions compiled to C, cached on disk), ``plan`` (results and
their files), ``consistency`` (eq. 1 residual, contact report, penetration in kinematic replay,
inverse-dynamics torques), ``execution`` (plans to PD + feed-forward actions, open-loop rollouts),
``tracking`` (the whole-body tracking QP), ``agent`` (the planner as an agent in the registered envs: plans from
the reset state, acts open loop or tracked), ``replay`` (videos).
"""
