"""A trajectory-optimization result, and its file format: ``.npz`` arrays plus a JSON header.

Arrays (N nodes): ``t`` (N,) [s]; ``q``, ``v`` (N, 35) in ``planner_agent.model`` coordinates; ``h`` (N, 6)
centroidal momentum; ``forces``/``moments`` per contact frame (N, 3) world frame [N], [N m] (zero when the
contact is inactive); ``objects`` per object (N, 6): position [m] and roll/pitch/yaw [rad]. The header holds the
scenario, parameters, phase boundaries, solver statistics and package versions.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from locoman.io import atomic_write

HEADER_KEY = "__header__"


@dataclass
class SolverStats:
    """IPOPT's outcome. ``status`` is IPOPT's return status (e.g. ``Solve_Succeeded``); a failed solve keeps its
    last iterate in the plan, with ``success`` False."""

    status: str = "not_solved"
    success: bool = False
    iterations: int = 0
    wall_s: float = 0.0
    objective: float = float("nan")
    constraint_violation: float = float("nan")
    n_variables: int = 0
    n_constraints: int = 0
    build_s: float = 0.0  # building the NLP and its derivatives [s]
    solve_s: float = 0.0  # IPOPT itself [s]
    eval_s: float = 0.0  # of solve_s, evaluating the NLP's functions and derivatives (casadi's timers; 0: untimed) [s]
    restarts: int = 0  # solves started again from the last iterate (``TrajectoryOptimizer.solve``'s ``restarts``)

    def after(self, before: SolverStats) -> SolverStats:
        """This solve's outcome as a restart of ``before``: its status, objective and violation; the counts and
        times of both added up."""
        return replace(
            self,
            iterations=before.iterations + self.iterations,
            wall_s=before.wall_s + self.wall_s,
            build_s=before.build_s + self.build_s,
            solve_s=before.solve_s + self.solve_s,
            eval_s=before.eval_s + self.eval_s,
            restarts=before.restarts + self.restarts + 1,
        )


@dataclass(frozen=True)
class Iterate:
    """The solver's own record of a plan, for warm starts; in memory only (:meth:`Plan.save` does not write it).
    ``layout``: the node vector's blocks (name, first, last + 1); ``rows``: per active constraint row, (node, row
    group, index in the group); ``W`` (nw, N) the decision vectors (with what the plan's arrays do not hold, e.g.
    the contact slacks); ``lam_x`` (nw, N) and ``lam_g`` (per active row) IPOPT's multipliers."""

    layout: tuple[tuple[str, int, int], ...]
    rows: tuple[tuple[int, str, int], ...]
    W: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


@dataclass
class Plan:
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    h: np.ndarray
    forces: dict[str, np.ndarray] = field(default_factory=dict)
    moments: dict[str, np.ndarray] = field(default_factory=dict)
    objects: dict[str, np.ndarray] = field(default_factory=dict)
    phases: list[tuple[str, int, int]] = field(default_factory=list)  # (name, first node, last node + 1)
    scenario: str = ""
    parameters: dict = field(default_factory=dict)
    solver: SolverStats = field(default_factory=SolverStats)
    iterate: Iterate | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        n = len(self.t)
        for name, arr, width in (("q", self.q, 35), ("v", self.v, 35), ("h", self.h, 6)):
            if np.shape(arr) != (n, width):
                raise ValueError(f"plan.{name} has shape {np.shape(arr)}; expected ({n}, {width}) for {n} nodes")
        for group in (self.forces, self.moments):
            for k, arr in group.items():
                if np.shape(arr) != (n, 3):
                    raise ValueError(f"plan wrench {k!r} has shape {np.shape(arr)}; expected ({n}, 3)")

    @property
    def n_nodes(self) -> int:
        return len(self.t)

    def save(self, path: str | os.PathLike) -> Path:
        """Write ``path`` (.npz) atomically."""
        import locoman

        path = Path(path)
        arrays = {"t": self.t, "q": self.q, "v": self.v, "h": self.h}
        arrays.update({f"force/{k}": v for k, v in self.forces.items()})
        arrays.update({f"moment/{k}": v for k, v in self.moments.items()})
        arrays.update({f"object/{k}": v for k, v in self.objects.items()})
        header = {
            "scenario": self.scenario,
            "parameters": self.parameters,
            "phases": self.phases,
            "solver": self.solver.__dict__,
            "versions": _versions(locoman.__version__),
        }
        arrays[HEADER_KEY] = np.array(json.dumps(header))
        return atomic_write(path, lambda tmp: np.savez_compressed(tmp, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> Plan:
        with np.load(Path(path), allow_pickle=False) as z:
            if HEADER_KEY not in z:
                raise ValueError(f"{path} is not a locoman plan (no JSON header)")
            header = json.loads(str(z[HEADER_KEY]))
            group = lambda prefix: {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(prefix)}  # noqa: E731
            return cls(
                t=z["t"],
                q=z["q"],
                v=z["v"],
                h=z["h"],
                forces=group("force/"),
                moments=group("moment/"),
                objects=group("object/"),
                phases=[tuple(p) for p in header["phases"]],
                scenario=header["scenario"],
                parameters=header["parameters"],
                solver=SolverStats(**header["solver"]),
            )


def _versions(locoman_version: str) -> dict:
    import mujoco

    out = {"locoman": locoman_version, "mujoco": mujoco.__version__, "numpy": np.__version__}
    try:
        import casadi

        out["casadi"] = casadi.__version__
    except ImportError:
        pass
    return out
