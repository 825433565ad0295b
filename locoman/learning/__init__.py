"""Learning from the envs: RL baselines (``rl``: stable-baselines3 PPO and SAC), demonstrations (``demos``:
Minari datasets recorded from any agent) and behaviour cloning from them (``bc``)."""
