"""Make both envs, reset on a grid point of the paper's experiments, step, and read the task flags.

python examples/quickstart.py
"""

import gymnasium
import numpy as np

import locoman  # noqa: F401  (registers the envs; gymnasium.make("locoman:G1Trolley-v0") also works)

for env_id in ("G1BasketRetrieval-v0", "G1Trolley-v0"):
    env = gymnasium.make(env_id)
    obs, info = env.reset(seed=0, options={"box_mass": 5.0, "robot_yaw": 0.6})
    layout = {name: sl for name, sl, _ in env.unwrapped.observation_layout}
    ret = 0.0
    for _ in range(100):  # 2 s of standing: zero action = the stand pose
        obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        ret += reward
        if terminated or truncated:
            break
    print(f"{env_id}: pelvis at {obs[layout['base_pos']].round(3)}, return {ret:.2f}")
    print(f"  flags {info['flags']}  success {info['success']}  terms {sorted(info['reward_terms'])}")
    env.close()
