"""Demonstrations (Minari), behaviour cloning and the RL baselines' training runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("minari")
pytest.importorskip("torch")

from locoman.evaluation.grid import Cell  # noqa: E402
from locoman.evaluation.runner import evaluate  # noqa: E402
from locoman.learning.demos import record_demos, replay  # noqa: E402

CELLS = [Cell(2.5, 0.0, 0), Cell(7.5, -0.6, 1), Cell(5.0, 1.2, 2)]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Random actions on three cells of G1Trolley-v0 (0.6 s each, falls included), as a Minari dataset."""
    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        work = root / "episodes"
        ds = record_demos("G1Trolley-v0", "random", CELLS, "test/trolley/random-v0", "all", work, max_s=0.6)
        yield ds, work


def test_demos_dataset_loads_recovers_its_env_and_replays(dataset):
    import minari

    ds, _ = dataset
    assert ds.total_episodes == 3 and ds.total_steps == 3 * 30
    loaded = minari.load_dataset("test/trolley/random-v0")
    env = loaded.recover_environment()
    assert env.spec.id == "G1Trolley-v0" and env.unwrapped.control_mode == "position"
    metas = list(loaded.storage.get_episode_metadata(range(3)))
    assert [m["seed"] for m in metas] == [0, 1, 2]
    assert [float(m["options"]["robot_yaw"]) for m in metas] == [0.0, -0.6, 1.2]
    ep = next(iter(loaded.iterate_episodes([1])))
    assert ep.observations.shape == (31, 101) and ep.actions.shape == (30, 29)
    assert set(ep.infos) == {"flags", "progress", "stage", "success", "failure"} and ep.truncations[-1]
    for i in range(3):  # the env is deterministic: the recorded actions from the recorded reset give the same run
        r = replay(loaded, i, env)
        assert r.reproduced and r.max_obs_error == 0.0


def test_demos_keep_only_successes_by_default(dataset, tmp_path):
    _, work = dataset  # the episodes are recorded already: this reuses them (no random episode succeeds)
    assert record_demos("G1Trolley-v0", "random", CELLS, "test/trolley/none-v0", work_dir=work, max_s=0.6) is None
    with pytest.raises(ValueError, match="valid: \\['success', 'all', 'box_picked'"):
        record_demos("G1Trolley-v0", "random", CELLS, "x", keep="box_lifted", work_dir=work)


def test_behaviour_cloning_fits_the_demonstrations_and_acts(dataset, tmp_path):
    from locoman.learning.bc import BCConfig, train_bc

    out = train_bc(BCConfig("test/trolley/random-v0", str(tmp_path / "bc"), epochs=200, batch_size=64), False)
    run = json.loads((out / "run.json").read_text())
    assert run["env_id"] == "G1Trolley-v0" and len(run["episodes"]["validation"]) == 1
    train = run["loss"]["train"]
    # uniform random actions in [-1, 1] have variance 1/3: the MLP fits its 60 training transitions far below
    assert train[0] > 0.2 and train[-1] < 0.05
    summary = evaluate("G1Trolley-v0", [f"bc:{out}"], CELLS[:1], tmp_path / "eval", max_s=0.2, progress=False)
    assert summary[f"bc:{out}"]["episodes"] == 1 and not summary[f"bc:{out}"]["errors"]


def test_ppo_trains_checkpoints_resumes_and_evaluates(tmp_path):
    """A tiny PPO run: checkpoints, VecNormalize statistics, monitor CSV and the learning curve; a rerun with more
    timesteps resumes from the newest checkpoint; ``ppo:PATH`` then acts in ``locoman eval``."""
    from locoman.learning.rl import TrainConfig, monitor_episodes, train

    cfg = TrainConfig(
        "ppo",
        "G1Trolley-v0",
        str(tmp_path / "ppo"),
        timesteps=128,
        checkpoint_every=64,
        hyperparameters={"n_steps": 64},
    )
    out = train(cfg, progress=False)
    run = json.loads((out / "run.json").read_text())
    assert run["timesteps_done"] == 128 and run["resumed_from_steps"] is None
    for f in ("model.zip", "vecnormalize.pkl", "vecnormalize.json", "curve.png", "checkpoints/ppo_64_steps.zip"):
        assert (out / f).exists(), f
    assert len(monitor_episodes(out)["r"]) >= 1  # random initial policies fall within 128 steps (2.6 s)
    summary = evaluate("G1Trolley-v0", [f"ppo:{out}"], CELLS[:1], tmp_path / "eval", max_s=0.2, progress=False)
    assert not summary[f"ppo:{out}"]["errors"]
    record = next((tmp_path / "eval" / "G1Trolley-v0").glob("*/*.json"))
    first_model = json.loads(record.read_text())["model"]
    import dataclasses

    out = train(dataclasses.replace(cfg, timesteps=256), progress=False)
    run = json.loads((out / "run.json").read_text())
    assert run["resumed_from_steps"] == 128 and run["timesteps_done"] == 256
    # the run folder holds another model now: its evaluation is rerun, not read from the first one's record
    evaluate("G1Trolley-v0", [f"ppo:{out}"], CELLS[:1], tmp_path / "eval", max_s=0.2, progress=False)
    assert json.loads(record.read_text())["model"] not in (None, first_model)
    with pytest.raises(ValueError, match="valid: \\['ppo', 'sac'\\]"):
        TrainConfig("dqn", "G1Trolley-v0", str(tmp_path))


def test_cli_demos_and_bc(tmp_path, capsys, monkeypatch):
    from locoman.cli import main

    root, work = tmp_path / "datasets", tmp_path / "work"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))  # restored after the test (--root sets it too)
    args = ["demos", "--env", "G1Trolley-v0", "--agent", "random", "--seeds", "1", "--limit", "2", "--max-s", "0.2"]
    args += ["--out", "cli/trolley/random-v0", "--root", str(root), "--work", str(work)]
    assert main(args) == 1  # random actions never succeed: nothing kept by default
    assert "no episode kept" in capsys.readouterr().err
    assert main([*args, "--keep-failures", "--check-replay"]) == 0
    assert "replay: 2/2 episodes reproduce" in capsys.readouterr().out
    bc = ["train", "--algo", "bc", "--dataset", "cli/trolley/random-v0", "--out", str(tmp_path / "bc")]
    assert main([*bc, "--epochs", "2"]) == 0
    assert (tmp_path / "bc" / "policy.pt").exists()
    assert main(["train", "--algo", "bc", "--out", str(tmp_path / "bc2")]) == 2
    assert "--dataset" in capsys.readouterr().err


@pytest.mark.slow
def test_sac_trains_and_evaluates(tmp_path):
    from locoman.learning.rl import TrainConfig, train

    cfg = TrainConfig(
        "sac", "G1Trolley-v0", str(tmp_path / "sac"), timesteps=200, hyperparameters={"learning_starts": 50}
    )
    out = train(cfg, progress=False)
    assert json.loads((out / "run.json").read_text())["timesteps_done"] == 200
    summary = evaluate("G1Trolley-v0", [f"sac:{out}"], CELLS[:1], tmp_path / "eval", max_s=0.2, progress=False)
    assert not summary[f"sac:{out}"]["errors"]
    assert np.isfinite(summary[f"sac:{out}"]["mean_return"])
