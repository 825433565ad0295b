"""Demonstrations: an agent's episodes over a grid, recorded as a Minari dataset (``locoman demos``).

Every episode is first recorded by the grid runner (``evaluation.runner``, so the collection resumes and runs in
parallel) into ``work/<env id>/<agent>/<cell>.{json,npz}``; the Minari dataset is then built from the episodes
kept: those that succeeded (``keep="success"``, the default), those that latched the subtask ``keep`` (e.g.
``"box_picked"``: demonstrations of a task's first subtasks), or all (``keep="all"``, ``--keep-failures``).

Each Minari episode holds the observations, the actions in the env's control mode (the planner's: normalized
joint torques at 500 Hz; see ``evaluation.agents``), rewards, terminations, truncations and the infos' numeric part
(``runner.numeric_info``: subtask flags, latched progress, stage, success, failure code); its metadata the reset
``seed`` and ``options`` (box mass, initial yaw). The env spec (id, control mode, rate, time limit) is recorded,
so ``minari.load_dataset(id).recover_environment()`` rebuilds the env and :func:`replay` re-executes an episode.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from locoman.evaluation.agents import AgentSpec
from locoman.evaluation.grid import Cell
from locoman.evaluation.runner import Job, run_jobs

KEEP_ALL, KEEP_SUCCESS = "all", "success"


def default_work_dir() -> Path:
    """Where the recorded episodes are kept: ``~/.cache/locoman/demos``."""
    return Path.home() / ".cache" / "locoman" / "demos"


def _kept(record: dict, keep: str) -> bool:
    if record.get("error"):
        return False
    if keep == KEEP_ALL:
        return True
    if keep == KEEP_SUCCESS:
        return bool(record["success"])
    return keep in record["subtasks_reached"]


def _buffer(job: Job, index: int):
    from minari.data_collector.episode_buffer import EpisodeBuffer

    z = np.load(job.trajectory_path)
    terminations, truncations = z["terminations"].tolist(), z["truncations"].tolist()
    truncations[-1] = not terminations[-1]  # an episode cut by max_s ends truncated, as Minari's DataCollector does
    infos: dict = {}
    for key in z.files:
        if key.startswith("info/"):
            parts = key.split("/")[1:]
            node = infos
            for p in parts[:-1]:
                node = node.setdefault(p, {})
            node[parts[-1]] = z[key]
    return EpisodeBuffer(
        id=index,
        seed=job.cell.seed,
        options=job.cell.options,
        observations=z["observations"],
        actions=z["actions"],
        rewards=z["rewards"].tolist(),
        terminations=terminations,
        truncations=truncations,
        infos=infos,
    )


def record_demos(
    env_id: str,
    agent: str,
    cells: list[Cell],
    dataset_id: str,
    keep: str = KEEP_SUCCESS,
    work_dir: str | Path | None = None,
    workers: int = 1,
    max_s: float | None = None,
    progress: bool = True,
):
    """Record ``agent`` on ``cells`` of ``env_id`` and write the Minari dataset ``dataset_id`` (replacing one of
    that id: it is rebuilt from the recorded episodes, which stay in ``work_dir``). ``keep``: ``"success"``,
    ``"all"`` or a subtask name (see the module docstring). Returns the ``MinariDataset`` (None if no episode was
    kept: nothing is written then)."""
    import minari
    from tqdm import tqdm

    from locoman.envs.registration import scenario_of

    subtasks = scenario_of(env_id).subtask_names
    if keep not in (KEEP_ALL, KEEP_SUCCESS, *subtasks):
        raise ValueError(f"unknown keep {keep!r}; valid: {[KEEP_SUCCESS, KEEP_ALL, *subtasks]}")
    spec = AgentSpec.parse(agent)
    work = Path(work_dir or default_work_dir())
    jobs = [Job(env_id, str(spec), c, str(work), max_s=max_s, record=True) for c in cells]
    with tqdm(total=len(jobs), desc=f"demos {env_id}", unit="episode", disable=not progress) as bar:
        bar.update(sum(j.done() for j in jobs))
        run_jobs(jobs, workers=workers, on_done=lambda rec: bar.update())
    kept = [j for j in jobs if _kept(json.loads(j.record_path.read_text()), keep)]
    if not kept:
        return None
    env = spec.make_env(env_id)
    if dataset_id in minari.list_local_datasets():
        minari.delete_dataset(dataset_id)
    with warnings.catch_warnings():
        for field in ("author_email", "code_permalink"):  # no contact or public repository to give
            warnings.filterwarnings("ignore", message=f"`{field}` is set to None")
        dataset = _create(minari, dataset_id, kept, env, spec, keep, len(jobs))
    env.close()
    return dataset


def _create(minari, dataset_id: str, kept: list[Job], env, spec: AgentSpec, keep: str, n_jobs: int):
    from importlib.metadata import version

    return minari.create_dataset_from_buffers(
        dataset_id,
        [_buffer(j, i) for i, j in enumerate(kept)],
        env=env.spec,
        eval_env=env.spec,
        author=f"locoman {version('locoman')}",
        algorithm_name=f"locoman {spec}",
        description=(
            f"{spec} on {env.spec.id}: {len(kept)} of {n_jobs} episodes kept ({keep}); reset seed and options "
            f"(box_mass, robot_yaw) per episode; infos: subtask flags, latched progress, stage, success, failure "
            "code (1 + tasks.predicates.FAILURES index)."
        ),
        requirements=["locoman"],
    )


@dataclass(frozen=True)
class Replay:
    """An episode re-executed from its recorded reset and actions.

    success: recorded and replayed ``info["success"]``; stage: recorded and replayed subtasks reached;
    max_obs_error: the largest absolute difference of the replayed observations from the recorded ones.
    """

    episode: int
    success: tuple[bool, bool]
    stage: tuple[int, int]
    max_obs_error: float

    @property
    def reproduced(self) -> bool:
        return self.success[0] == self.success[1] and self.stage[0] == self.stage[1]


def replay(dataset, episode: int, env=None) -> Replay:
    """Re-execute episode ``episode`` of a Minari ``dataset`` in ``env`` (default: the recovered env) from its
    recorded seed and options."""
    ep = next(iter(dataset.iterate_episodes([episode])))
    meta = next(iter(dataset.storage.get_episode_metadata([episode])))
    env = env or dataset.recover_environment()
    obs, _ = env.reset(seed=meta["seed"], options=meta.get("options"))
    errors = [np.max(np.abs(obs - ep.observations[0]))]
    info: dict = {}
    for t, action in enumerate(ep.actions):
        obs, _, terminated, truncated, info = env.step(action)
        errors.append(np.max(np.abs(obs - ep.observations[t + 1])))
        if terminated or truncated:
            break
    return Replay(
        episode=episode,
        success=(bool(ep.infos["success"][-1]), bool(info.get("success", False))),
        stage=(int(ep.infos["stage"][-1]), int(info.get("stage", 0))),
        max_obs_error=float(max(errors)),
    )


def datasets_root() -> Path:
    """Minari's datasets folder (``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``)."""
    return Path(os.environ.get("MINARI_DATASETS_PATH", Path.home() / ".minari" / "datasets"))
