"""Keyframe-guided whole-body trajectory optimization for the G1 (paper Sec. IV).

Modules: ``model`` (symbolic G1: kinematics, CoM, centroidal momentum; adam + casadi), ``phases`` (contact
schedules, footstep planning), ``pickup`` (the pick-up primitive's NLP and IPOPT solve), ``plan`` (results and
their files), ``consistency`` (penetration in kinematic replay, inverse-dynamics torques), ``execution`` (plans
to PD + feed-forward actions, open-loop rollouts), ``replay`` (videos). Walking and stepping-up primitives are
not implemented yet (see the README).
"""
