"""``locoman eval``: grids, agent specs, the resumable parallel runner, success tables with intervals."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest

from locoman.cli import main
from locoman.envs.base_env import EnvConfig
from locoman.envs.registration import scenario_of
from locoman.evaluation.agents import AgentSpec
from locoman.evaluation.grid import Cell, grid_cells
from locoman.evaluation.report import summarize, wilson_interval
from locoman.evaluation.runner import Job, evaluate, load_records, run_jobs
from locoman.tasks.scenarios import BASKET_RETRIEVAL, TROLLEY_PUSHING


def test_wilson_interval_matches_known_values():
    # 0 of 15: the upper end is z^2 / (n + z^2); 5 of 10: (0.2366, 0.7634) in the tables of Newcombe (1998)
    assert wilson_interval(0, 15) == pytest.approx((0.0, 0.2039), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(15, 15)[1] == 1.0 and wilson_interval(15, 15)[0] == pytest.approx(0.7961, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_grids_span_every_mass_yaw_and_seed():
    cells = grid_cells(TROLLEY_PUSHING, "paper", seeds=3)
    assert len(cells) == 15 * 3 == len({c.key for c in cells})
    assert {c.box_mass for c in cells} == {2.5, 5.0, 7.5} and {c.seed for c in cells} == {0, 1, 2}
    assert len(grid_cells(BASKET_RETRIEVAL, "wide", seeds=2)) == 3 * 4 * 2
    assert len(grid_cells(TROLLEY_PUSHING, "wide", seeds=1)) == 4 * 5
    with pytest.raises(ValueError, match="valid: \\['paper', 'wide'\\]"):
        grid_cells(TROLLEY_PUSHING, "huge")
    with pytest.raises(ValueError, match="seeds"):
        grid_cells(TROLLEY_PUSHING, seeds=0)
    assert scenario_of("G1Trolley-v0") is TROLLEY_PUSHING
    with pytest.raises(ValueError, match="valid"):
        scenario_of("G1Kitchen-v0")


def test_agent_specs_parse_and_reject_bad_input():
    assert AgentSpec.parse("planner:trolley:carry").planner_task("G1Trolley-v0") == ("trolley", "carry")
    assert AgentSpec.parse("planner").planner_task("G1Trolley-v0") == ("trolley", None)
    # the planner acts in S2 with the palms gripping the handle (AgentConfig.executable's push); the others do not
    assert AgentSpec.parse("planner").make_env("G1Trolley-v0").unwrapped.handle_grip == "prehensile"
    assert AgentSpec.parse("zero").make_env("G1Trolley-v0").unwrapped.handle_grip == "none"
    with pytest.raises(ValueError, match="no task for G1BasketRetrieval-v0"):
        AgentSpec.parse("planner").planner_task("G1BasketRetrieval-v0")
    with pytest.raises(ValueError, match="valid: planner"):
        AgentSpec.parse("dqn:x")
    with pytest.raises(ValueError, match="ppo:PATH"):
        AgentSpec.parse("ppo")
    with pytest.raises(ValueError, match="takes no argument"):
        AgentSpec.parse("zero:1")


def test_env_config_from_plain_data_round_trips_and_rejects_unknown_keys():
    cfg = EnvConfig(ctrl_dt=0.002, robot_yaw_noise=0.1)
    assert EnvConfig.from_mapping(asdict(cfg)) == cfg
    with pytest.raises(ValueError, match="unknown config key\\(s\\) \\['ctrl_hz'\\]"):
        EnvConfig.from_mapping({"ctrl_hz": 50})
    with pytest.raises(ValueError, match="config\\['reward'\\]"):
        EnvConfig.from_mapping({"reward": {"alive_bonus": 1.0}})


def test_eval_runs_resumes_and_records_crashes(tmp_path):
    """Two agents x two cells in two processes: a record per episode, the standing zero agent does not fall in
    2 s while random joint targets topple the G1 (measured: in 0.7-1.2 s); a rerun runs nothing; an agent whose
    run folder is missing is recorded with its error and the grid goes on."""
    cells = [Cell(2.5, 0.0, 0), Cell(5.0, 0.6, 1)]
    summary = evaluate("G1Trolley-v0", ["zero", "random"], cells, tmp_path, workers=2, max_s=2.0, progress=False)
    recs = load_records(tmp_path, "G1Trolley-v0")
    assert len(recs) == 4 and all(r["error"] is None for r in recs)
    zero = [r for r in recs if r["agent"] == "zero"]
    assert all(not r["fallen"] and r["truncated"] and r["sim_s"] == pytest.approx(2.0) for r in zero)
    assert all(r["fallen"] and r["sim_s"] < 2.0 for r in recs if r["agent"] == "random")
    assert summary["zero"]["episodes"] == 2 and summary["zero"]["success"]["ci95"][1] == pytest.approx(0.658, abs=1e-3)
    assert summary["random"]["ends"] == {"fallen": 2}
    md = (tmp_path / "G1Trolley-v0" / "summary.md").read_text()
    assert "| zero | 2 |" in md and "box_on_trolley" in md
    assert (tmp_path / "G1Trolley-v0" / "cells.png").stat().st_size > 1000

    jobs = [Job("G1Trolley-v0", a, c, str(tmp_path), max_s=2.0) for a in ("zero", "random") for c in cells]
    assert run_jobs(jobs) == []  # all done: nothing reruns

    bad = run_jobs([Job("G1Trolley-v0", f"ppo:{tmp_path / 'missing'}", cells[0], str(tmp_path), max_s=0.1)])
    assert len(bad) == 1 and "FileNotFoundError" in bad[0]["error"]
    assert summarize(bad, TROLLEY_PUSHING.subtask_names)[bad[0]["agent"]]["errors"]


def test_cli_eval_prints_the_table_and_rejects_a_planner_without_a_task(tmp_path, capsys):
    args = ["eval", "--env", "G1BasketRetrieval-v0", "--seeds", "1", "--limit", "1", "--max-s", "0.2"]
    assert main([*args, "--agent", "zero", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| zero | 1 |" in out and "basket_lifted" in out
    rec = json.loads(next((tmp_path / "G1BasketRetrieval-v0" / "zero").glob("*.json")).read_text())
    assert rec["cell"] == {"box_mass": 2.5, "robot_yaw": 0.0, "seed": 0} and rec["steps"] == 10
    assert main([*args, "--agent", "planner", "--out", str(tmp_path)]) == 2
    assert "no task for G1BasketRetrieval-v0" in capsys.readouterr().err


def test_planner_records_are_reused_only_from_the_same_code(tmp_path):
    """A planner episode depends on the planner's, the envs' and the tasks' code: its record carries their
    fingerprint, and a record made by other code (or before fingerprints) is run again."""
    job = Job("G1Trolley-v0", "planner", Cell(5.0, 0.6, 0), str(tmp_path), max_s=1.0)
    fingerprint = AgentSpec.parse("planner").fingerprint()
    assert fingerprint is not None and len(fingerprint) == 16 and AgentSpec.parse("zero").fingerprint() is None
    job.record_path.parent.mkdir(parents=True)
    for model, done in ((fingerprint, True), ("0" * 16, False), (None, False)):
        job.record_path.write_text(json.dumps({"error": None, "max_s": 1.0, "model": model}))
        assert job.done() is done, model
