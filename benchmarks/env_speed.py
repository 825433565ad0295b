"""Env step rate against a raw ``mj_step`` loop of the same model and decimation, and render frame rate.

For each env id, from the same reset state with the robot standing under zero action:

* raw: ``mujoco.mj_step(model, data, n_substeps)`` in a Python loop (the floor for any env);
* env: ``env.step(zero_action)`` through ``gymnasium.make`` (wrappers included);
* render: ``env.render()`` at 640 x 480 for the tracking and scene cameras (RGB) and the scene depth.

Each figure is the median of ``--repeats`` runs of ``--steps`` steps (a fall restarts the episode). Prints a table
and writes JSON (``--out``, default ``benchmarks/results/env_speed.json``).

    python benchmarks/env_speed.py [--steps 500] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import locoman  # noqa: E402
from locoman.envs.registration import ENV_IDS  # noqa: E402
from locoman.io import atomic_write  # noqa: E402


def _raw_rate(env, steps: int) -> float:
    u = env.unwrapped
    env.reset(seed=0, options={"robot_yaw": 0.0, "box_mass": 5.0})
    m, d, n = u.model, u.data, u.config.n_substeps
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d, n)
    return steps / (time.perf_counter() - t0)


def _env_rate(env, steps: int) -> float:
    env.reset(seed=0, options={"robot_yaw": 0.0, "box_mass": 5.0})
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset(seed=0)
    return steps / (time.perf_counter() - t0)


def _render_rate(env, camera: str, mode: str, frames: int) -> float:
    u = env.unwrapped
    u.render_camera(camera, mode)  # warm up the GL context
    t0 = time.perf_counter()
    for _ in range(frames):
        u.render_camera(camera, mode)
    return frames / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=500, help="control steps per run")
    ap.add_argument("--repeats", type=int, default=5, help="runs per figure (the median is reported)")
    ap.add_argument("--frames", type=int, default=30, help="frames per render run")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "env_speed.json")
    args = ap.parse_args(argv)

    header = {
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "python": sys.version.split()[0],
        "mujoco": mujoco.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "locoman": locoman.__version__,
        "steps": args.steps,
        "repeats": args.repeats,
    }
    print("# env_speed  " + "  ".join(f"{k}={v}" for k, v in header.items()))
    rows = []
    for env_id in ENV_IDS:
        env = gymnasium.make(env_id, render_mode="rgb_array", width=640, height=480)
        raw, stepped = [], []
        for _ in range(args.repeats):  # interleave so that machine load affects both alike
            raw.append(_raw_rate(env, args.steps))
            stepped.append(_env_rate(env, args.steps))
        row = {
            "env_id": env_id,
            "raw_steps_per_s": statistics.median(raw),
            "env_steps_per_s": statistics.median(stepped),
            "render_track_rgb_fps": statistics.median(
                _render_rate(env, "track", "rgb_array", args.frames) for _ in range(3)
            ),
            "render_scene_rgb_fps": statistics.median(
                _render_rate(env, "scene", "rgb_array", args.frames) for _ in range(3)
            ),
            "render_scene_depth_fps": statistics.median(
                _render_rate(env, "scene", "depth_array", args.frames) for _ in range(3)
            ),
        }
        row["ratio_env_over_raw"] = row["env_steps_per_s"] / row["raw_steps_per_s"]
        row["realtime_factor"] = row["env_steps_per_s"] * env.unwrapped.config.ctrl_dt
        rows.append(row)
        env.close()

    cols = [
        "env_id",
        "raw_steps_per_s",
        "env_steps_per_s",
        "ratio_env_over_raw",
        "realtime_factor",
        "render_track_rgb_fps",
        "render_scene_rgb_fps",
        "render_scene_depth_fps",
    ]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(f"{r[k]:.2f}" if isinstance(r[k], float) else str(r[k]) for k in cols) + " |")
    result = {"header": header, "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out, lambda tmp: Path(tmp).write_text(json.dumps(result, indent=2)))
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
