"""``benchmarks/paper_experiments.py --quick``: the two-run smoke of the paper's experiments, and its resume."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("adam")
pytest.importorskip("mink")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import paper_experiments  # noqa: E402


def test_quick_run_plans_both_variants_writes_its_figure_and_resumes(tmp_path):
    out = tmp_path / "pe.json"
    paper_experiments.main(["--quick", "--out", str(out)])
    data = json.loads(out.read_text())
    rows = {r["variant"]: r for r in data["rows"]}
    assert sorted(rows) == ["AllKeyframe", "NoKeyframe"]
    for r in rows.values():
        (approach,) = r["subtasks"]
        assert approach["name"] == "approach" and approach["status"] == "Solve_Succeeded", approach
        assert r["dynamics_residual"] <= 1e-6 and r["sole_drift_m"] <= 3e-3
        assert r["penetration_max_self_m"] <= 0.01 and r["penetration_max_robot_environment_m"] <= 0.01
        assert len(r["node_t_s"]) == len(r["penetration_per_node_m"]["robot_object"]) == r["chained_nodes"]
    # The keyframe guides the approach (eq. 10 on its final stance, free footsteps): the two plans differ.
    assert rows["AllKeyframe"]["keyframe_terms"] == "all" and rows["NoKeyframe"]["keyframe_terms"] == "none"
    assert rows["AllKeyframe"]["penetration_per_node_m"] != rows["NoKeyframe"]["penetration_per_node_m"]
    (summary,) = data["summary"]["keyframe_ablation"]["variants"][:1]
    assert summary["variant"] == "AllKeyframe" and summary["all_converged"] == 1
    png = tmp_path / "pe_keyframe_ablation.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A rerun finds both runs done: nothing is planned again, nothing is lost.
    t0 = time.perf_counter()
    paper_experiments.main(["--quick", "--out", str(out)])
    assert time.perf_counter() - t0 < 30.0
    assert json.loads(out.read_text())["rows"] == data["rows"]
