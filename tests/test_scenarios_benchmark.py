"""``benchmarks/scenarios.py``'s JSON: runs side by side each add their cells (a locked merge on every write), a
cell redone replaces its row, and nothing else in the file is lost."""

from __future__ import annotations

import json
import multiprocessing as mp
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import scenarios  # noqa: E402


def _cell(mass: float, yaw: float):
    return lambda r: r["box_mass"] == mass and r["robot_yaw"] == yaw


def _write_cells(path: str, mass: float, n: int) -> None:
    for i in range(n):
        scenarios._record(Path(path), {"run": mass}, {"box_mass": mass, "robot_yaw": float(i)}, _cell(mass, float(i)))


def test_concurrent_runs_keep_each_others_cells(tmp_path):
    path = tmp_path / "scenarios.json"
    runs = [mp.get_context("spawn").Process(target=_write_cells, args=(str(path), m, 20)) for m in (2.5, 5.0, 7.5)]
    for p in runs:
        p.start()
    for p in runs:
        p.join(60)
        assert p.exitcode == 0
    rows = json.loads(path.read_text())["rows"]
    assert sorted((r["box_mass"], r["robot_yaw"]) for r in rows) == [
        (m, float(i)) for m in (2.5, 5.0, 7.5) for i in range(20)
    ]


def test_a_redone_cell_replaces_its_row_only(tmp_path):
    path = tmp_path / "scenarios.json"
    _write_cells(str(path), 5.0, 3)
    scenarios._record(path, {}, {"box_mass": 5.0, "robot_yaw": 1.0, "redone": True}, _cell(5.0, 1.0))
    rows = json.loads(path.read_text())["rows"]
    assert len(rows) == 3 and [r for r in rows if r.get("redone")] == [
        {"box_mass": 5.0, "robot_yaw": 1.0, "redone": True}
    ]


def _stopped_holistic_row() -> dict:
    """A ``--holistic`` cell whose chain stopped at the place: no holistic solve ran (nothing to start it from)."""
    return {
        "box_mass": 5.0,
        "robot_yaw": 0.6,
        "seed": 0,
        **scenarios._variant("none", "all", "hard", holistic=True),
        "wall_s": 319.0,
        "subtasks": [
            {"name": "carry", "status": "Solve_Succeeded", "iterations": 79, "wall_s": 137.0, "torque_use_max": 0.9},
            {
                "name": "place",
                "status": "Maximum_Iterations_Exceeded",
                "iterations": 300,
                "wall_s": 114.0,
                "torque_use_max": 0.97,
            },
        ],
        "converged": ["carry"],
        "all_converged": False,
    }


def test_a_holistic_cell_whose_chain_stopped_is_reported():
    line = scenarios.summary_line(_stopped_holistic_row())
    assert "stopped at place" in line and "| holistic " not in line
    assert "holistic True" in line  # the variant


def test_a_holistic_cell_counts_as_done_on_a_rerun():
    row = {**_stopped_holistic_row(), "holistic_solve": {"status": "Solve_Succeeded"}}
    assert scenarios._same(row, scenarios._variant("none", "all", "hard", holistic=True))
    assert not scenarios._same(row, scenarios._variant("none", "all", "hard"))


def test_a_holistic_cell_whose_chain_stopped_renders_no_holistic_row():
    """The README's table from a shipped chain row marked ``--holistic`` with no holistic solve (its chain stopped):
    one row, the chain's, and no holistic text (the variant flag alone once crashed the table)."""
    shipped = json.loads((Path(scenarios.__file__).parent / "results" / "scenarios.json").read_text())["rows"]
    chain = next(r for r in shipped if "holistic_solve" not in r and r.get("converged"))
    rows = scenarios.markdown_rows([{**chain, "holistic": True}])
    assert len(rows) == 1 and "**holistic**" not in rows[0] and "(holistic)" not in rows[0]


def test_execution_cells_merge_into_the_file_and_resume(tmp_path, monkeypatch):
    """``benchmarks/execution.py``'s per-cell cases: each cell's row replaces that cell's in the file (the other
    cases kept), tagged with the code's fingerprint; a rerun redoes rows of other code and skips this code's."""
    pytest.importorskip("casadi")
    import execution

    from locoman.planner_agent.agent import episode_fingerprint

    calls = []

    def episode(mass, yaw, cache):
        calls.append((mass, yaw))
        return {"box_mass": mass, "robot_yaw": yaw, "success": mass < 5}

    monkeypatch.setitem(execution.CELL_CASES, "cells", episode)
    path = tmp_path / "execution.json"
    old = {"box_mass": 5.0, "robot_yaw": 0.6, "code": "older"}
    path.write_text(json.dumps({"header": {}, "walk": [{"kept": True}], "cells": [old]}))
    execution.run_cells("cells", [(5.0, 0.6), (2.5, 0.0)], {"run": 1}, path, tmp_path)
    out = json.loads(path.read_text())
    assert calls == [(5.0, 0.6), (2.5, 0.0)] and out["walk"] == [{"kept": True}]
    cells = [(r["box_mass"], r["robot_yaw"], r["success"]) for r in out["cells"]]
    assert cells == [(2.5, 0.0, True), (5.0, 0.6, False)]
    assert {r["code"] for r in out["cells"]} == {episode_fingerprint()} and out["case_headers"]["cells"] == {"run": 1}
    execution.run_cells("cells", [(5.0, 0.6), (7.5, 1.2)], {"run": 2}, path, tmp_path)
    assert calls[2:] == [(7.5, 1.2)] and len(json.loads(path.read_text())["cells"]) == 3


def test_execution_cell_table_renders_each_rows_outcome(tmp_path, capsys):
    """``benchmarks/execution.py --table s2_replan``: one Markdown row per cell from the file alone, naming the
    subtask the chain stopped at, the restarted subtasks, the push's re-planning and how the episode ended; a file
    without such rows is an error naming the case to run."""
    pytest.importorskip("casadi")
    import execution

    base = {
        "plan_s": 73.5,
        "subtasks_reached": ["box_picked"],
        "lowering_torso_tilt_error_max_rad": 0.06,
        "lowering_waist_pitch_error_max_rad": -0.13,
        "act_ms": 2.5,
        "real_time_factor": 0.3,
    }
    stopped = base | {
        "box_mass": 2.5,
        "robot_yaw": -1.2,
        "plan_subtasks": [["place", "Solve_Succeeded", 342, 1], ["to_handle", "Infeasible_Problem_Detected", 136, 1]],
        "success": False,
        "failure": "",
        "end_s": 120.0,
    }
    pushed = base | {
        "box_mass": 5.0,
        "robot_yaw": 0.6,
        "plan_subtasks": [[s, "Solve_Succeeded", 20, 0] for s in ("a", "b", "c", "d", "e", "f")],
        "replans": [
            {
                "t_s": 82.8,
                "trolley_offset_m": 0.43,
                "trolley_offset_rad": 0.36,
                "replanned": True,
                "subtasks": [["to_handle", "Solve_Succeeded", 25, 0]],
            }
        ],
        "success": False,
        "failure": "fallen",
        "end_s": 89.0,
    }
    path = tmp_path / "execution.json"
    path.write_text(json.dumps({"s2_replan": [stopped, pushed]}))
    execution.main(["--table", "s2_replan", "--out", str(path)])
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| ")]
    assert len(lines) == 3  # the header and two cells
    assert lines[1].startswith(
        "| 2.5 kg, -1.2 rad | to_handle `Infeasible_Problem_Detected` (136 it): the chain stops there; restarted: "
        "place (342 it in all), to_handle (136 it in all), 73.5 s | - | truncated (the time limit) at 120.0 s |"
    )
    assert (
        "| all six converge, 73.5 s | at 82.8 s, 0.43 m / 0.36 rad off: to_handle `Solve_Succeeded` (25 it) |"
        in (lines[2])
    )
    assert "| `fallen` at 89.0 s | `box_picked` | False | +0.06 / -0.13 | 2.50 / 0.30 |" in lines[2]
    path.write_text(json.dumps({"walk": []}))
    with pytest.raises(SystemExit):
        execution.main(["--table", "s2_replan", "--out", str(path)])
    assert "run --cases s2_replan --cells" in capsys.readouterr().err


def test_execution_trolley_monitor_measures_the_drift_and_a_touch():
    """``benchmarks/execution.py``'s trolley figures in MuJoCo: pushed 0.2 s along its heading, the trolley's offset
    when the plan's place ends (0.1 s) is smaller than at the end, and the first touch by a robot body other than the
    palms is the step the trolley was moved into the robot."""
    pytest.importorskip("casadi")
    import execution
    import mujoco
    import numpy as np

    from locoman.planner_agent.plan import Plan
    from locoman.planner_agent.tracking import tracking_env

    env = tracking_env("G1Trolley-v0").unwrapped
    env.reset(seed=0)
    m, d = env.model, env.data
    zeros = np.zeros((2, 35))
    plan = Plan(np.array([0.0, 0.1]), zeros, zeros, np.zeros((2, 6)), phases=[("place/release", 0, 2)])
    monitor = execution._TrolleyMonitor(env, plan)
    body = m.body("trolley").id
    for _ in range(round(0.2 / m.opt.timestep)):
        d.xfrc_applied[body, 0] = 20.0
        mujoco.mj_step(m, d)
        monitor(env)
    d.xfrc_applied[body] = 0.0
    out = monitor.summary()
    assert 0.0 < out["trolley_off_place_end"][0] < out["trolley_off_end"][0]  # [m]
    assert out["trolley_off_end"][1] < 0.05 and out["robot_touched_trolley_s"] is None  # along its heading, untouched
    adr = m.jnt_qposadr[m.body_jntadr[body]]
    d.qpos[adr : adr + 2] = d.xpos[m.body("pelvis").id][:2]  # the trolley's frame under the robot
    mujoco.mj_step(m, d)
    monitor(env)
    assert monitor.summary()["robot_touched_trolley_s"] == pytest.approx(d.time)
