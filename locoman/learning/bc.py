"""Behaviour cloning from a Minari dataset of demonstrations (``locoman train --algo bc --dataset ID``).

A plain torch MLP regresses the recorded actions on the normalized observations (mean-squared error, Adam),
with whole episodes held out for validation. Observations are normalized by the demonstrations' mean and standard
deviation, floored at ``STD_FLOOR`` (entries that never move in the demonstrations, e.g. a resting object's
velocity, would otherwise turn millimetres into thousands) and clipped to +-``CLIP``.

The ``imitation`` library's BC was the first choice; its last release (1.0.1) pins gymnasium 0.29 and
stable-baselines3 2.2, older than the gymnasium 1.x the envs are registered with, so it does not install beside
them.

The run folder (``out``) holds ``policy.pt`` (weights, observation statistics, action bounds), ``run.json``
(env id and kwargs from the dataset's env spec, so :class:`BCAgent` acts in the demonstrations' control mode and
rate; dataset, epochs, losses) and ``curve.png`` (training and validation loss per epoch).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from locoman.io import atomic_write

STD_FLOOR = 0.01  # [m, rad, m/s, rad/s] observation scales below it (constant in the demos) are not blown up
CLIP = 10.0  # normalized observations are clipped to +-CLIP, as VecNormalize does


@dataclass(frozen=True)
class BCConfig:
    """dataset: a Minari dataset id; out: the run folder; epochs; batch_size; learning_rate; hidden: the MLP's
    layer widths; validation: the fraction of episodes held out (at least one when there are two or more);
    seed: torch's and the split's seed."""

    dataset: str
    out: str
    epochs: int = 50
    batch_size: int = 1024
    learning_rate: float = 1e-3
    hidden: tuple[int, ...] = (256, 256)
    validation: float = 0.2
    seed: int = 0


def _mlp(n_in: int, n_out: int, hidden: tuple[int, ...]):
    import torch

    layers, width = [], n_in
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
        width = h
    layers.append(torch.nn.Linear(width, n_out))
    return torch.nn.Sequential(*layers)


def _transitions(dataset, episodes) -> tuple[np.ndarray, np.ndarray]:
    obs, act = [], []
    for ep in dataset.iterate_episodes(episodes):
        obs.append(ep.observations[:-1])
        act.append(ep.actions)
    return np.concatenate(obs).astype(np.float32), np.concatenate(act).astype(np.float32)


def train_bc(cfg: BCConfig, progress: bool = True) -> Path:
    """Fit the policy to ``cfg.dataset``'s transitions; returns the run folder."""
    import minari
    import torch
    from tqdm import trange

    torch.manual_seed(cfg.seed)
    dataset = minari.load_dataset(cfg.dataset)
    n = dataset.total_episodes
    order = np.random.default_rng(cfg.seed).permutation(n)
    n_val = min(max(round(cfg.validation * n), 1 if n > 1 else 0), n - 1)
    train_eps, val_eps = sorted(order[n_val:].tolist()), sorted(order[:n_val].tolist())
    x, y = _transitions(dataset, train_eps)
    mean, std = x.mean(0), np.maximum(x.std(0), STD_FLOOR)
    space = dataset.action_space
    low, high = np.asarray(space.low, np.float32), np.asarray(space.high, np.float32)
    net = _mlp(x.shape[1], y.shape[1], cfg.hidden)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate)
    xt, yt = torch.from_numpy(np.clip((x - mean) / std, -CLIP, CLIP)), torch.from_numpy(y)
    if val_eps:
        xv, yv = _transitions(dataset, val_eps)
        xv, yv = torch.from_numpy(np.clip((xv - mean) / std, -CLIP, CLIP)), torch.from_numpy(yv)
    losses = []
    t0 = time.monotonic()
    for _ in trange(cfg.epochs, desc="bc", unit="epoch", disable=not progress):
        perm = torch.randperm(len(xt))
        total = 0.0
        for i in range(0, len(xt), cfg.batch_size):
            b = perm[i : i + cfg.batch_size]
            loss = torch.nn.functional.mse_loss(net(xt[b]), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(b)
        with torch.no_grad():
            val = float(torch.nn.functional.mse_loss(net(xv), yv)) if val_eps else float("nan")
        losses.append((total / len(xt), val))
    out = Path(cfg.out)
    state = {"net": net.state_dict(), "hidden": cfg.hidden, "mean": mean, "std": std, "low": low, "high": high}
    atomic_write(out / "policy.pt", lambda p: torch.save(state, p))
    env_spec = dataset.spec.env_spec
    run = {
        "algo": "bc",
        **asdict(cfg),
        "env_id": env_spec.id,
        "env_kwargs": dict(env_spec.kwargs),
        "max_episode_steps": env_spec.max_episode_steps,
        "episodes": {"train": train_eps, "validation": val_eps},
        "transitions": int(len(xt)),
        "loss": {"train": [a for a, _ in losses], "validation": [b for _, b in losses]},
        "wall_s": time.monotonic() - t0,
    }
    atomic_write(out / "run.json", lambda p: Path(p).write_text(json.dumps(run, indent=1)))
    _plot_losses(out, losses)
    return out


def _plot_losses(out: Path, losses: list[tuple[float, float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3))
    ax.semilogy([a for a, _ in losses], label="train")
    ax.semilogy([b for _, b in losses], label="validation (held-out episodes)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("action MSE")
    ax.legend(fontsize=8)
    atomic_write(out / "curve.png", lambda p: fig.savefig(p, dpi=110, bbox_inches="tight", format="png"))
    plt.close(fig)


class BCAgent:
    """The cloned policy (``policy.pt`` of a :func:`train_bc` run) as an agent."""

    def __init__(self, path: str | Path):
        import torch

        from locoman.evaluation.agents import read_run

        self.folder, self.run = read_run(path)
        state = torch.load(self.folder / "policy.pt", weights_only=False)
        self._net = _mlp(len(state["mean"]), len(state["low"]), tuple(state["hidden"]))
        self._net.load_state_dict(state["net"])
        self._net.eval()
        self._mean, self._std, self._low, self._high = state["mean"], state["std"], state["low"], state["high"]

    def reset(self, env) -> None:
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        import torch

        x = np.clip((np.asarray(observation, np.float32) - self._mean) / self._std, -CLIP, CLIP)
        x = torch.from_numpy(x.astype(np.float32)[None])
        with torch.no_grad():
            action = self._net(x)[0].numpy()
        return np.clip(action, self._low, self._high).astype(np.float32), state
