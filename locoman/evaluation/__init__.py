"""Evaluation: agents run episode by episode over a scenario's parameter grid, in the registered envs.

``episode``: one episode through gymnasium's loop (:func:`~locoman.evaluation.episode.run_episode`);
``grid``: the cells (box mass x initial yaw x seed) of the paper's and the wide grids;
``agents``: what ``--agent`` names (the planner, SB3 policies, behaviour cloning, zero and random actions);
``runner``: the resumable, process-parallel grid run that ``locoman eval`` and ``locoman demos`` share;
``report``: success tables with 95 % intervals and the per-cell plot.
"""
