"""Evaluation tables and plots: success per subtask and overall with 95 % intervals, and success per cell.

Rates are over episodes (cells x seeds); the interval is Wilson's score interval at 95 %, which stays inside
[0, 1] and is not degenerate at 0 or n successes (0 of 15 gives [0, 0.20], not [0, 0]). Episodes that raised
(``error``) count as failures and are listed.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson's score interval for a binomial proportion (``n`` = 0: the uninformative (0, 1))."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(records: list[dict], subtasks: tuple[str, ...]) -> dict[str, dict]:
    """Per agent: episodes, success and each subtask's rate with its interval, falls, failures by name, the mean
    return, the median time each subtask latched [s], and the episodes that raised."""

    def rate(k: int, n: int) -> dict:
        return {"k": k, "rate": k / n, "ci95": list(wilson_interval(k, n))}

    out: dict[str, dict] = {}
    for agent in dict.fromkeys(r["agent"] for r in records):
        rs = [r for r in records if r["agent"] == agent]
        n = len(rs)

        ok = [r for r in rs if not r.get("error")]
        ends = Counter(r["failure"] or ("success" if r["success"] else "truncated") for r in ok)
        out[agent] = {
            "episodes": n,
            "success": rate(sum(bool(r["success"]) for r in rs), n),
            "subtasks": {s: rate(sum(s in r.get("subtasks_reached", []) for r in rs), n) for s in subtasks},
            "subtask_median_s": {
                s: _median([r["subtask_s"][s] for r in ok if r["subtask_s"].get(s) is not None]) for s in subtasks
            },
            "ends": dict(ends),
            "mean_return": float(np.mean([r["return"] for r in ok])) if ok else None,
            "mean_sim_s": float(np.mean([r["sim_s"] for r in ok])) if ok else None,
            "errors": [f"{r['cell']}: {r['error'].strip().splitlines()[-1]}" for r in rs if r.get("error")],
        }
    return out


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def markdown_table(summary: dict[str, dict], subtasks: tuple[str, ...]) -> str:
    """One row per agent: each subtask's and the task's success rate [95 % interval], episodes, how they ended,
    the mean simulated episode length and return."""

    def cell(r: dict) -> str:
        return f"{100 * r['rate']:.0f} % [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"

    head = ["agent", "episodes", *subtasks, "success", "ends", "mean episode [s]", "mean return"]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for agent, s in summary.items():
        ends = ", ".join(f"{k} {v}" for k, v in sorted(s["ends"].items()))
        if s["errors"]:
            ends += f", error {len(s['errors'])}"
        ret = "" if s["mean_return"] is None else f"{s['mean_return']:.0f}"
        length = "" if s["mean_sim_s"] is None else f"{s['mean_sim_s']:.1f}"
        subtask_cells = [cell(s["subtasks"][t]) for t in subtasks]
        row = [agent, str(s["episodes"]), *subtask_cells, cell(s["success"]), ends, length, ret]
        rows.append("| " + " | ".join(row) + " |")
    return "\n".join(rows)


def plot_cells(records: list[dict], subtasks: tuple[str, ...], path: str | Path, title: str = "") -> Path:
    """A PNG with one panel per agent: box mass x initial yaw, coloured by the mean number of subtasks reached
    (over the cell's seeds), annotated with successes / episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from locoman.io import atomic_write

    agents = list(dict.fromkeys(r["agent"] for r in records))
    masses = sorted({r["cell"]["box_mass"] for r in records})
    yaws = sorted({r["cell"]["robot_yaw"] for r in records})
    ncols = min(3, len(agents))
    nrows = math.ceil(len(agents) / ncols)
    size = (1.5 + 0.9 * len(yaws) * ncols, 0.4 + (1.0 + 0.5 * len(masses)) * nrows)
    fig, grid = plt.subplots(nrows, ncols, figsize=size, layout="constrained", squeeze=False)
    axes = grid.ravel()
    for ax in axes[len(agents) :]:
        ax.set_axis_off()
    for k, (ax, agent) in enumerate(zip(axes, agents, strict=False)):
        stage = np.full((len(masses), len(yaws)), np.nan)
        for i, m in enumerate(masses):
            for j, y in enumerate(yaws):
                rs = [
                    r
                    for r in records
                    if r["agent"] == agent and r["cell"]["box_mass"] == m and r["cell"]["robot_yaw"] == y
                ]
                if not rs:
                    continue
                stage[i, j] = np.mean([len(r.get("subtasks_reached", [])) for r in rs])
                wins = sum(bool(r["success"]) for r in rs)
                colour = "white" if stage[i, j] < 0.6 * len(subtasks) else "black"
                ax.text(j, i, f"{wins}/{len(rs)}", ha="center", va="center", fontsize=8, color=colour)
        im = ax.imshow(stage, vmin=0, vmax=len(subtasks), cmap="viridis", aspect="auto", origin="lower")
        ax.set_xticks(range(len(yaws)), [f"{y:g}" for y in yaws])
        ax.set_yticks(range(len(masses)), [f"{m:g}" for m in masses])
        ax.set_xlabel("initial yaw [rad]")
        if k % ncols == 0:
            ax.set_ylabel("box mass [kg]")
        ax.set_title(agent, fontsize=9)
    fig.colorbar(im, ax=list(axes[: len(agents)]), label=f"subtasks reached (of {len(subtasks)})")
    if title:
        fig.suptitle(title, fontsize=10)
    atomic_write(path, lambda p: fig.savefig(p, dpi=110, bbox_inches="tight", format="png"))
    plt.close(fig)
    return Path(path)
