"""RL baselines with stable-baselines3 on the registered envs: PPO and SAC, same spaces as every other agent.

``train(TrainConfig(...))`` (``locoman train --algo ppo|sac``) writes a run folder::

    run.json             algorithm, env id, env kwargs (control mode), hyperparameters, budget, hardware
    model.zip            the final policy (SB3 ``save``)
    vecnormalize.pkl     the ``VecNormalize`` statistics (SB3 ``save``); vecnormalize.json the same as plain data
    checkpoints/         ``<algo>_<steps>_steps.zip`` + ``..._vecnormalize_<steps>_steps.pkl`` (``CheckpointCallback``)
    monitor/             one ``Monitor`` CSV per env: episode return, length, time, last stage and success
    tb/                  TensorBoard logs
    curve.png            the learning curve (:func:`plot_learning_curve`)

Training stops at ``timesteps`` or after ``budget_minutes`` of wall time, whichever comes first, so two
algorithms can be given the same budget on the same machine. A rerun with the same ``out`` resumes from the
newest checkpoint (timesteps count on from there, the wall-time budget from the finished runs' ``wall_s``: an
interrupted run's time is not counted; the replay buffer of SAC starts empty).

Hyperparameters follow rl-baselines3-zoo's MuJoCo-locomotion settings (PPO as for its ``Humanoid``/``Ant``
entries with ``normalize: true``; SAC its defaults for those envs), with fewer steps per rollout on a 2-core
machine; they are recorded in ``run.json``. Actions are the env's ``position`` mode (joint targets around the
stand pose at 50 Hz), the common G1 RL setting.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from locoman.io import atomic_write

ALGOS: tuple[str, ...] = ("ppo", "sac")
MONITOR_KEYS = ("stage", "success")  # the final info entries the Monitor CSV keeps per episode

HYPERPARAMETERS: dict[str, dict] = {
    "ppo": {
        "n_steps": 1024,
        "batch_size": 64,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "n_epochs": 10,
        "learning_rate": 3e-4,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "policy_kwargs": {"log_std_init": -2.0, "ortho_init": False, "net_arch": [256, 256]},
    },
    "sac": {
        "learning_rate": 3e-4,
        "buffer_size": 1_000_000,
        "batch_size": 256,
        "learning_starts": 10_000,
        "tau": 0.005,
        "gamma": 0.99,
        "train_freq": 1,
        "gradient_steps": 1,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
}


@dataclass(frozen=True)
class TrainConfig:
    """A training run.

    algo: ``ppo`` or ``sac``; env_id: a locoman env id; out: the run folder; timesteps: env steps at most;
    budget_minutes: wall-clock budget [min] (None: none); n_envs: parallel envs (``SubprocVecEnv`` when > 1);
    control_mode: the env's action mode; seed: SB3's and the envs' seed; checkpoint_every: env steps between
    checkpoints; hyperparameters: overrides of :data:`HYPERPARAMETERS` for the algorithm.
    """

    algo: str
    env_id: str
    out: str
    timesteps: int = 1_000_000
    budget_minutes: float | None = None
    n_envs: int = 1
    control_mode: str = "position"
    seed: int = 0
    checkpoint_every: int = 20_000
    hyperparameters: dict = field(default_factory=dict)

    def __post_init__(self):
        from locoman.envs.base_env import CONTROL_MODES
        from locoman.envs.registration import ENV_IDS

        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; valid: {list(ALGOS)} (behaviour cloning: learning.bc)")
        if self.env_id not in ENV_IDS:
            raise ValueError(f"unknown env {self.env_id!r}; valid: {list(ENV_IDS)}")
        if self.control_mode not in CONTROL_MODES:
            raise ValueError(f"unknown control_mode {self.control_mode!r}; valid: {list(CONTROL_MODES)}")
        if self.timesteps < 1 or self.n_envs < 1:
            raise ValueError("timesteps and n_envs must be >= 1")


def _make_vec_env(cfg: TrainConfig, monitor_dir: Path):
    import gymnasium
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    monitor_dir.mkdir(parents=True, exist_ok=True)
    return make_vec_env(
        lambda: gymnasium.make(cfg.env_id, control_mode=cfg.control_mode),
        n_envs=cfg.n_envs,
        seed=cfg.seed,
        monitor_dir=str(monitor_dir),
        monitor_kwargs={"info_keywords": MONITOR_KEYS},
        vec_env_cls=SubprocVecEnv if cfg.n_envs > 1 else DummyVecEnv,
    )


def _budget_callback(budget_s: float | None, spent_s: float):
    from stable_baselines3.common.callbacks import BaseCallback

    class WallClockBudget(BaseCallback):
        """Stops training once the run's wall time (this session's plus the resumed ones') exceeds the budget."""

        def _on_training_start(self) -> None:
            self.t0 = time.monotonic()

        def _on_step(self) -> bool:
            return budget_s is None or spent_s + time.monotonic() - self.t0 < budget_s

    return WallClockBudget()


def _latest_checkpoint(folder: Path) -> tuple[Path, Path, int] | None:
    zips = sorted(folder.glob("*_steps.zip"), key=lambda p: int(p.stem.split("_")[-2]))
    for z in reversed(zips):
        steps = int(z.stem.split("_")[-2])
        stats = folder / f"{z.stem.rsplit('_', 2)[0]}_vecnormalize_{steps}_steps.pkl"
        if stats.exists():
            return z, stats, steps
    return None


def train(cfg: TrainConfig, progress: bool = True) -> Path:
    """Train (or resume) the run of ``cfg``; returns its folder (see the module docstring)."""
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    run_file = out / "run.json"
    previous = json.loads(run_file.read_text()) if run_file.exists() else {}
    if previous and (previous["algo"], previous["env_id"]) != (cfg.algo, cfg.env_id):
        raise ValueError(f"{out} holds a {previous['algo']} run on {previous['env_id']}: give another --out")
    spent = float(previous.get("wall_s", 0.0))
    hp = HYPERPARAMETERS[cfg.algo] | cfg.hyperparameters
    venv = _make_vec_env(cfg, out / "monitor")
    algo = getattr(sb3, cfg.algo.upper())
    resume = _latest_checkpoint(out / "checkpoints")
    if resume is not None:
        venv = VecNormalize.load(str(resume[1]), venv)
        model = algo.load(resume[0], env=venv, device="cpu", tensorboard_log=str(out / "tb"))
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=hp["gamma"])
        model = algo("MlpPolicy", venv, seed=cfg.seed, device="cpu", tensorboard_log=str(out / "tb"), verbose=0, **hp)
    torch.set_num_threads(1)
    info = {
        **asdict(cfg),
        "hyperparameters": hp,
        "env_kwargs": {"control_mode": cfg.control_mode},
        "machine": f"{platform.node() or 'host'} {platform.machine()} {_cpus()} cpus",
        "versions": _versions(),
        "resumed_from_steps": None if resume is None else resume[2],
    }
    atomic_write(run_file, lambda p: Path(p).write_text(json.dumps(info | {"wall_s": spent}, indent=1)))
    checkpoints = CheckpointCallback(
        max(cfg.checkpoint_every // cfg.n_envs, 1),
        str(out / "checkpoints"),
        name_prefix=cfg.algo,
        save_vecnormalize=True,
    )
    t0 = time.monotonic()
    remaining = max(cfg.timesteps - model.num_timesteps, 0)
    budget = _budget_callback(None if cfg.budget_minutes is None else 60 * cfg.budget_minutes, spent)
    model.learn(
        remaining,
        callback=CallbackList([checkpoints, budget]),
        progress_bar=progress,
        reset_num_timesteps=resume is None,
        tb_log_name=cfg.algo,
    )
    wall = spent + time.monotonic() - t0
    atomic_write(out / "model.zip", lambda p: model.save(p))
    model.save(out / "checkpoints" / f"{cfg.algo}_{model.num_timesteps}_steps.zip")
    venv.save(str(out / "checkpoints" / f"{cfg.algo}_vecnormalize_{model.num_timesteps}_steps.pkl"))
    atomic_write(out / "vecnormalize.pkl", lambda p: venv.save(p))
    rms = venv.obs_rms
    stats = {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "epsilon": venv.epsilon, "clip_obs": venv.clip_obs}
    atomic_write(out / "vecnormalize.json", lambda p: Path(p).write_text(json.dumps(stats)))
    info |= {"wall_s": wall, "timesteps_done": int(model.num_timesteps)}
    atomic_write(run_file, lambda p: Path(p).write_text(json.dumps(info, indent=1)))
    venv.close()
    plot_learning_curve(out)
    return out


def monitor_episodes(out: str | Path) -> dict[str, np.ndarray]:
    """Every finished training episode of a run, in wall-time order: ``t`` [s], ``steps`` (cumulative env
    steps), ``r`` (return), ``l`` (length), ``stage`` (subtasks reached), ``success``."""
    import csv

    rows = []
    for f in sorted((Path(out) / "monitor").glob("*.monitor.csv")):
        with open(f) as fh:
            next(fh)  # the JSON header line
            for row in csv.DictReader(fh):
                rows.append(
                    {k: float(row[k]) for k in ("t", "r", "l", "stage")} | {"success": float(row["success"] == "True")}
                )
    rows.sort(key=lambda r: r["t"])
    cols = {k: np.asarray([r[k] for r in rows]) for k in ("t", "r", "l", "stage", "success")}
    cols["steps"] = np.cumsum(cols["l"]) if rows else np.zeros(0)
    return cols


def plot_learning_curve(out: str | Path, window: int = 50) -> Path:
    """``curve.png``: episode return, length and subtasks reached against env steps (moving mean over
    ``window`` episodes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from locoman.envs.registration import scenario_of

    ep = monitor_episodes(out)
    run = json.loads((Path(out) / "run.json").read_text())
    n_subtasks = len(scenario_of(run["env_id"]).subtask_names)
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2), layout="constrained")
    panels = (("r", "episode return"), ("l", "episode length [env steps]"), ("stage", "subtasks reached"))
    if len(ep["r"]):
        k = np.ones(min(window, len(ep["r"]))) / min(window, len(ep["r"]))
        for ax, (key, label) in zip(axes, panels, strict=True):
            ax.plot(ep["steps"], ep[key], ".", ms=2, alpha=0.3)
            ax.plot(ep["steps"][len(k) - 1 :], np.convolve(ep[key], k, mode="valid"), lw=2)
            ax.set_xlabel("env steps")
            ax.set_ylabel(label)
            ax.ticklabel_format(axis="x", style="sci", scilimits=(3, 3))
    axes[2].set_ylim(-0.1, n_subtasks + 0.1)
    minutes = run.get("wall_s", 0) / 60
    fig.suptitle(f"{run['algo'].upper()} on {run['env_id']} ({minutes:.0f} min, {run['machine']})", fontsize=9)
    path = Path(out) / "curve.png"
    atomic_write(path, lambda p: fig.savefig(p, dpi=110, bbox_inches="tight", format="png"))
    plt.close(fig)
    return path


def _cpus() -> int:
    import os

    return os.cpu_count() or 1


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    return {p: version(p) for p in ("stable_baselines3", "torch", "gymnasium", "mujoco", "locoman")}
