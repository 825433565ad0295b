"""Keyframes from images of a person doing each subtask (paper Sec. III-A).

Modules: ``prompts`` (LDM prompts), ``backends`` (model interfaces and implementations), ``geometry`` (lifting,
intrinsics, transforms, ICP), ``registration`` (the paper's sampler and the consensus score), ``surfaces``
(closest points on simulated objects), ``contacts`` (contact transfer), ``retarget`` (IK onto the G1),
``keyframes`` (the output format), ``pipeline`` (all of it per subtask), ``synthetic`` / ``synthetic_inputs``
(ground-truth data rendered from the scenes), ``evaluation`` (benchmark scoring).
"""
