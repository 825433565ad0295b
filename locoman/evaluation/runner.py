"""The grid run shared by ``locoman eval`` and ``locoman demos``: one job per (agent, cell), resumable, parallel.

Layout of ``out`` (every file written atomically)::

    out/<env id>/<agent slug>/<cell key>.json   one episode's record (:func:`run_job`)
    out/<env id>/<agent slug>/<cell key>.npz    its trajectory, when recorded (demonstrations)

A rerun skips the episodes whose record exists, has no error, the same ``max_s`` and (learned agents) the same
model; an episode that raised is recorded with its traceback (``error``) and retried by the next run; the others go
on. Jobs run in a process pool (``workers`` > 1; each process keeps its env, agent and planner between jobs) or
inline (``workers`` = 1).
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium
import numpy as np

from locoman.evaluation.agents import FINGERPRINTED, AgentSpec
from locoman.evaluation.episode import run_episode
from locoman.evaluation.grid import Cell
from locoman.io import atomic_write
from locoman.tasks.predicates import FAILURES


@dataclass(frozen=True)
class Job:
    """One episode: ``agent`` (an ``--agent`` spec) in ``env_id`` from ``cell``'s reset.

    max_s: cut the episode after this simulated time [s] (None: the env's time limit); record: keep the
    trajectory (observations, actions, rewards, ends, numeric infos) next to the record; cache_dir: the planner's
    plan cache (None: its default; "" none).
    """

    env_id: str
    agent: str
    cell: Cell
    out: str
    max_s: float | None = None
    record: bool = False
    cache_dir: str | None = None

    @property
    def stem(self) -> Path:
        return Path(self.out) / self.env_id / AgentSpec.parse(self.agent).slug / self.cell.key

    @property
    def record_path(self) -> Path:
        return self.stem.parent / f"{self.stem.name}.json"

    @property
    def trajectory_path(self) -> Path:
        return self.stem.parent / f"{self.stem.name}.npz"

    def done(self) -> bool:
        """Finished without an error, under the same ``max_s`` (and, if recording, with its trajectory)."""
        p = self.record_path
        if not p.exists():
            return False
        rec = json.loads(p.read_text())
        if rec.get("error") or rec.get("max_s") != self.max_s:
            return False
        spec = AgentSpec.parse(self.agent)
        if spec.kind in FINGERPRINTED and rec.get("model") != spec.fingerprint():
            return False  # another model, or (the planner) other code
        return not self.record or self.trajectory_path.exists()


class Recorder(gymnasium.Wrapper):
    """Keeps an episode's transitions in Minari's layout: observations (T+1), actions, rewards, terminations,
    truncations (T) and infos (T+1) reduced to numbers: the subtask flags, the latched progress, the stage, success
    and the failure's code (0: none; ``1 + tasks.predicates.FAILURES.index(failure)``)."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.obs, self.actions, self.rewards, self.terminations, self.truncations = [obs], [], [], [], []
        self.infos = [numeric_info(info)]
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.obs.append(obs)
        self.actions.append(np.asarray(action, dtype=np.float32))
        self.rewards.append(reward)
        self.terminations.append(terminated)
        self.truncations.append(truncated)
        self.infos.append(numeric_info(info))
        return obs, reward, terminated, truncated, info

    def arrays(self) -> dict[str, np.ndarray]:
        """The trajectory as flat arrays (``info/<group>/<name>`` keys), for ``np.savez``."""
        out = {
            "observations": np.asarray(self.obs, dtype=np.float32),
            "actions": np.asarray(self.actions, dtype=np.float32),
            "rewards": np.asarray(self.rewards, dtype=np.float64),
            "terminations": np.asarray(self.terminations, dtype=bool),
            "truncations": np.asarray(self.truncations, dtype=bool),
        }
        for key in self.infos[0]:
            if isinstance(self.infos[0][key], dict):
                for name in self.infos[0][key]:
                    out[f"info/{key}/{name}"] = np.asarray([i[key][name] for i in self.infos])
            else:
                out[f"info/{key}"] = np.asarray([i[key] for i in self.infos])
        return out


def numeric_info(info: dict) -> dict:
    """The fixed-layout, numeric part of a locoman env's info (what a dataset keeps)."""
    failure = info.get("failure", "")
    return {
        "flags": {k: float(v) for k, v in info["flags"].items()},
        "progress": {k: float(v) for k, v in info["progress"].items()},
        "stage": int(info["stage"]),
        "success": bool(info["success"]),
        "failure": 1 + FAILURES.index(failure) if failure else 0,
    }


_WORKER: dict = {}  # per process: the envs and agents of the jobs run so far (reused across cells)


def _env_and_agent(job: Job):
    spec = AgentSpec.parse(job.agent)
    key = (job.env_id, str(spec), job.record)  # a recording job gets its own, wrapped env
    if key not in _WORKER:
        env = spec.make_env(job.env_id)
        if job.record:
            env = Recorder(env)
        _WORKER[key] = env
    env = _WORKER[key]
    cache = None if job.cache_dir is None else (job.cache_dir or False)
    agent = spec.build(env, seed=job.cell.seed, cache_dir=cache, optimizer=_WORKER.get("optimizer"))
    return env, agent


def run_job(job: Job) -> dict:
    """Run one episode and write its record (and trajectory); an exception is recorded, not raised."""
    t0 = time.perf_counter()
    record: dict = {"env_id": job.env_id, "agent": job.agent, "cell": asdict(job.cell), "max_s": job.max_s}
    record["error"] = None
    try:
        env, agent = _env_and_agent(job)
        record["model"] = AgentSpec.parse(job.agent).fingerprint()
        obs, info = env.reset(seed=job.cell.seed, options=job.cell.options)
        p0 = time.perf_counter()
        agent.reset(env)
        plan_s = time.perf_counter() - p0
        if getattr(agent, "optimizer", None) is not None:
            _WORKER["optimizer"] = agent.optimizer  # the planner's NLPs stay built for the next cells
        ep = run_episode(env, agent, obs, max_s=job.max_s, reset_info=info)
        record |= {
            "success": ep.success,
            "subtask_s": ep.subtask_s,
            "subtasks_reached": ep.subtasks_reached,
            "stage": len(ep.subtasks_reached),
            "return": ep.episode_return,
            "failure": ep.failure,
            "fallen": ep.failure == "fallen",
            "truncated": ep.truncated,
            "steps": ep.steps,
            "sim_s": ep.sim_s,
            "act_ms": 1000 * ep.act_s,
            "plan_s": plan_s,
            "plan_status": getattr(agent, "plan_status", None),
            "plan_cached": getattr(agent, "plan_cached", None),
        }
        if job.record:
            arrays = env.arrays()
            atomic_write(job.trajectory_path, lambda p: np.savez_compressed(p, **arrays))
    except Exception:  # noqa: BLE001 - one episode's crash is data for the grid, not the end of it
        record |= {"success": False, "error": traceback.format_exc()}
    record["wall_s"] = time.perf_counter() - t0
    atomic_write(job.record_path, lambda p: Path(p).write_text(json.dumps(record, indent=1)))
    return record


def run_jobs(jobs: Iterable[Job], workers: int = 1, on_done: Callable[[dict], None] | None = None) -> list[dict]:
    """Run the jobs not done yet (``workers`` processes; 1: inline), calling ``on_done(record)`` after each;
    returns the new records."""
    todo = [j for j in jobs if not j.done()]
    records: list[dict] = []

    def finish(rec: dict) -> None:
        records.append(rec)
        if on_done is not None:
            on_done(rec)

    if workers <= 1:
        for job in todo:
            finish(run_job(job))
        return records
    import multiprocessing

    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(run_job, j): j for j in todo}
        for fut in as_completed(futures):
            try:
                finish(fut.result())
            except BrokenProcessPool as e:  # a worker died (segfault, out of memory): the pool's unfinished jobs
                job = futures[fut]  # are recorded with the error and retried by the next run
                rec = {
                    "env_id": job.env_id,
                    "agent": job.agent,
                    "cell": asdict(job.cell),
                    "success": False,
                    "error": f"the worker pool broke before this episode finished: {e!r}",
                }
                atomic_write(job.record_path, lambda p, r=rec: Path(p).write_text(json.dumps(r, indent=1)))
                finish(rec)
    return records


def load_records(out: str | Path, env_id: str, agent: str | None = None) -> list[dict]:
    """Every episode record under ``out`` for ``env_id`` (and one agent's, if given), sorted by cell."""
    base = Path(out) / env_id
    folders = [base / AgentSpec.parse(agent).slug] if agent else sorted(p for p in base.glob("*") if p.is_dir())
    records = [json.loads(p.read_text()) for f in folders for p in sorted(f.glob("*.json"))]
    return sorted(records, key=lambda r: (r["agent"], r["cell"]["box_mass"], r["cell"]["robot_yaw"], r["cell"]["seed"]))


def evaluate(
    env_id: str,
    agents: list[str],
    cells: list[Cell],
    out: str | Path,
    workers: int = 1,
    max_s: float | None = None,
    cache_dir: str | None = None,
    progress: bool = True,
) -> dict[str, dict]:
    """``locoman eval``: every agent on every cell of ``env_id`` (resumable; see the module docstring), then the
    summary of every record under ``out/<env id>`` (these agents' and those of earlier runs into the same folder):
    ``summary.{json,md}`` and ``cells.png`` there. Returns the summary (``report.summarize``)."""
    from tqdm import tqdm

    from locoman.envs.registration import scenario_of
    from locoman.evaluation.report import markdown_table, plot_cells, summarize

    scenario = scenario_of(env_id)
    specs = [AgentSpec.parse(a) for a in agents]  # bad specs fail here, before any episode runs
    for spec in specs:
        if spec.kind == "planner":
            spec.planner_task(env_id)
    jobs = [Job(env_id, str(s), cell, str(out), max_s=max_s, cache_dir=cache_dir) for s in specs for cell in cells]
    with tqdm(total=len(jobs), desc=f"eval {env_id}", unit="episode", disable=not progress) as bar:
        bar.update(sum(j.done() for j in jobs))

        def on_done(rec: dict) -> None:
            bar.update()
            bar.set_postfix_str(f"{rec['agent']} {Cell(**rec['cell']).key}: {_outcome(rec)}")

        run_jobs(jobs, workers=workers, on_done=on_done)
    subtasks = scenario.subtask_names
    records = load_records(out, env_id)
    summary = summarize(records, subtasks)
    base = Path(out) / env_id
    atomic_write(base / "summary.json", lambda p: Path(p).write_text(json.dumps(summary, indent=1)))
    atomic_write(base / "summary.md", lambda p: Path(p).write_text(markdown_table(summary, subtasks) + "\n"))
    plot_cells(records, subtasks, base / "cells.png", title=f"{env_id} ({scenario.name})")
    return summary


def _outcome(rec: dict) -> str:
    if rec.get("error"):
        return "error"
    return "success" if rec["success"] else (rec["failure"] or "truncated")
