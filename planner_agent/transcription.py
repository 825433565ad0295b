"""A node-separable NLP for IPOPT, with derivatives built per node and mapped over the horizon.

Multiple-shooting trajectory optimization has a structure casadi does not see on its own: every node ``k`` has
its own decision vector ``w_k`` (state, contact wrenches, time step, slacks), the cost is a sum of node costs
``l(w_k, p_k)`` and every constraint row of node ``k`` is nonlinear in ``w_k`` only and *linear* in the previous
node ``w_{k-1}`` (``q_k - q_{k-1} - dt_k v_k``, ``h_k - h_{k-1} - dt_k (...)``). So

* the constraint Jacobian is block bidiagonal: ``dg_k/dw_k`` from one SX function mapped over the nodes, plus
  the (state-independent) ``dg_k/dw_{k-1}`` blocks;
* the Hessian of the Lagrangian is block diagonal: ``d2/dw_k2 (sigma l_k + lam_k^T g_k)`` from one SX function.

:class:`SeparableNLP` builds these derivative functions once for one node (about a second for the G1) and hands
them to IPOPT through casadi's ``grad_f`` / ``jac_g`` / ``hess_lag`` oracles, so building a solver no longer
grows with the horizon (expanding the whole NLP and differentiating it took ~2.3 s per node, 35 s for the
15-node pick-up). Each node may use a subset of the stage rows (``rows``): contact rows only in contact, no
dynamics rows at node 0. The linearity in ``w_{k-1}`` and the separability are checked when building.

:class:`ChainedNLP` joins several such problems (segments, each with its own node layout and stage functions) by
linear link rows between nodes of different segments: a scenario's subtasks solved as one problem (paper eq. (14)),
the last node of one tied to the first of the next. :class:`SeparableNLP` is its one-segment case.

With ``Engine(compiled=True)`` the five per-node functions are generated to C, compiled and loaded as casadi externals
(:mod:`locoman.planner_agent.codegen`, cached on disk), then mapped over the nodes exactly as the SX functions:
same expressions, native evaluation instead of casadi's SX virtual machine.
"""

from __future__ import annotations

import ctypes
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import casadi as cs
import numpy as np

from locoman.planner_agent import codegen
from locoman.planner_agent.plan import SolverStats


def layout_slices(layout: dict[str, int]) -> dict[str, slice]:
    """Slices of the named blocks of a node vector laid out in ``layout`` order (name -> size)."""
    out, i = {}, 0
    for name, n in layout.items():
        out[name] = slice(i, i + n)
        i += n
    return out


def node_timesteps(t: np.ndarray) -> np.ndarray:
    """Per-node time steps (N,) [s] of node times ``t``: ``dt_k = t_k - t_{k-1}``, node 0 given node 1's (it has
    no predecessor; its time step only enters ties and regularization)."""
    dts = np.diff(np.asarray(t, float), prepend=np.nan)
    dts[0] = dts[1]
    return dts


def node_times(dts: np.ndarray) -> np.ndarray:
    """Node times (N,) [s] from per-node time steps: the inverse of :func:`node_timesteps`."""
    return np.concatenate([[0.0], np.cumsum(np.asarray(dts, float).ravel()[1:])])


def ipopt_options(max_iter: int = 300, verbose: bool = False) -> dict:
    """IPOPT settings shared by the TO problems: MUMPS with the QAMD ordering (its factorizations took 1.5 s instead
    of 2.4 s with MUMPS's automatic choice over the G1 walk's 37 iterations; METIS 2.2 s, PORD 2.2 s, AMF 2.6 s;
    SPRAL 12.5 s), adaptive barrier, barrier-based bound multipliers, gradient-based scaling."""
    return {
        "ipopt.max_iter": max_iter,
        "ipopt.print_level": 5 if verbose else 0,
        "ipopt.tol": 1e-6,
        "ipopt.constr_viol_tol": 1e-7,
        "ipopt.mu_strategy": "adaptive",
        # Bound multipliers initialized from the barrier parameter (z = mu / slack) instead of 1: the step-up's first
        # 90 iterations had Hessian regularizations of 1e3-1e5 and one restoration phase (168 iterations; 78 now),
        # the walk 37 -> 20 iterations to the same optimum, the pick-up 67 -> 81 to a lower one.
        "ipopt.bound_mult_init_method": "mu-based",
        "ipopt.linear_solver": "mumps",
        "ipopt.mumps_pivot_order": 6,  # QAMD
        # Regularize the constraint block (delta_c ~ 1e-8 mu^0.25) in every factorization, not only after one failed:
        # the KKT matrix is structurally singular (e.g. a box resting at two successive nodes keeps pose rows with no
        # free variable), so without it most iterations began with a factorization MUMPS rejects as singular. The
        # pick-up: linear algebra 14.0 -> 9.0 s in IPOPT's timing statistics, the same 96 iterations and optimum.
        "ipopt.perturb_always_cd": "yes",
        "ipopt.nlp_scaling_method": "gradient-based",
    }


class NLPResult(NamedTuple):
    """``W`` (nw, N): the last iterate per node; ``g`` the active constraint values; IPOPT ``stats``; the
    multipliers of the bounds ``lam_x`` (nw, N) and of the active rows ``lam_g`` (None where the solver does not
    report them)."""

    W: np.ndarray
    g: np.ndarray
    f: float
    stats: dict
    violation: float
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None

    def solver_stats(self, t_start: float, t_solve: float, t_end: float) -> SolverStats:
        """The plan's record of this solve: set-up from ``t_start`` to ``t_solve``, IPOPT to ``t_end``
        (``time.perf_counter`` values)."""
        st = self.stats
        return SolverStats(
            st["return_status"],
            bool(st["success"]),
            int(st["iter_count"]),
            t_end - t_start,
            self.f,
            self.violation,
            self.W.size,
            len(self.g),
            t_solve - t_start,
            t_end - t_solve,
            float(sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))),
        )


class Iteration(NamedTuple):
    """One solver iteration, as a progress callback receives it: the ``problem``'s name, the ``iteration`` (0: the
    initial point), the ``objective`` and the ``violation`` (largest bound violation of a constraint row)."""

    problem: str
    iteration: int
    objective: float
    violation: float


class IterationCallback(cs.Callback):
    """casadi's ``iteration_callback`` for an NLP with ``nx`` variables and ``ng`` rows: after each iteration it
    calls ``report`` (an :class:`Iteration` -> None; None: nothing) with the row bounds of the current solve
    (:meth:`start`). Never stops the solver."""

    def __init__(self, name: str, nx: int, ng: int):
        cs.Callback.__init__(self)
        self.problem, self.nx, self.ng = name, nx, ng
        self.report, self.lbg, self.ubg, self.count = None, np.zeros(ng), np.zeros(ng), 0
        self._f, self._g = cs.nlpsol_out().index("f"), cs.nlpsol_out().index("g")
        self.construct(f"{name}_iterations", {})

    def start(self, report, lbg: np.ndarray, ubg: np.ndarray) -> None:
        self.report, self.lbg, self.ubg, self.count = report, np.asarray(lbg), np.asarray(ubg), 0

    def get_n_in(self):
        return cs.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return cs.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        sizes = {"f": 1, "x": self.nx, "lam_x": self.nx, "g": self.ng, "lam_g": self.ng}
        n = sizes.get(cs.nlpsol_out(i), 0)
        return cs.Sparsity.dense(n, 1) if n else cs.Sparsity(0, 0)

    def eval(self, arg):
        if self.report is not None:
            g = np.array(arg[self._g]).ravel()
            viol = float(np.max(np.maximum(self.lbg - g, 0) + np.maximum(g - self.ubg, 0))) if len(g) else 0.0
            self.report(Iteration(self.problem, self.count, float(arg[self._f]), viol))
        self.count += 1
        return [0]


#: The NLP solvers an :class:`Engine` may use.
SOLVERS = ("ipopt", "fatrop")


@dataclass(frozen=True)
class Engine:
    """How :class:`SeparableNLP` evaluates and solves the NLP.

    compiled: the per-node functions as compiled C (:mod:`codegen`, cached on disk) instead of casadi's SX
    virtual machine. cse: merge common subexpressions of the stage functions before differentiating them (adam's
    kinematics repeat a lot: the G1 walk's node Hessian has 0.90 M SX instructions instead of 1.46 M,
    ``benchmarks/hessian_size.py``). symmetric_hessian: build the Hessian with casadi's symmetric Jacobian mode
    (0.57 M instead of 0.90 M; the same matrix up to rounding, not the same bits). blas_threads: threads of the
    BLAS under MUMPS (casadi's OpenBLAS; its default, one per core, competes with the node evaluations mapped over
    ``threads``: seen as seconds of system time in IPOPT's timing statistics). ipopt: IPOPT options over
    :func:`ipopt_options` (name without ``ipopt.``).
    solver: ``"ipopt"`` (the reference) or ``"fatrop"`` (:mod:`fatrop`: measured not to converge on the G1
    problems; SX engine only). fixed_width: Fatrop only, a diagnostic: the interval (in the variables' units) that
    widens each fixed variable's bounds (``lb = ub``: IPOPT takes them out of the problem, Fatrop makes them
    equality constraints of their stages, on which it stalls; see :mod:`fatrop`).
    """

    compiled: bool = False
    cse: bool = True
    symmetric_hessian: bool = True
    blas_threads: int = 1
    ipopt: tuple[tuple[str, object], ...] = ()
    compile_options: codegen.CompileOptions = codegen.CompileOptions()
    solver: str = "ipopt"
    fixed_width: float = 0.0

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}; valid: {list(SOLVERS)}")
        if self.fixed_width < 0 or (self.fixed_width and self.solver != "fatrop"):
            raise ValueError(f"fixed_width={self.fixed_width} is a width >= 0 for solver='fatrop' only")

    def options(self, max_iter: int = 300, verbose: bool = False) -> dict:
        """The nlpsol options: :func:`ipopt_options` with this engine's overrides, or Fatrop's."""
        if self.solver == "fatrop":
            from locoman.planner_agent.fatrop import fatrop_options

            return fatrop_options(max_iter, verbose)
        return {**ipopt_options(max_iter, verbose), **{f"ipopt.{k}": v for k, v in self.ipopt}}

    def nlp(self, *args, **kwargs):
        """The solver class of this engine built with ``args``: :class:`SeparableNLP` or :class:`fatrop.FatropNLP`."""
        if self.solver == "fatrop":
            from locoman.planner_agent.fatrop import FatropNLP

            return FatropNLP(*args, **kwargs, engine=self)
        return SeparableNLP(*args, **kwargs, engine=self)


#: The engine as it was before the speed work (issue 13's "today"): SX VM, no merged subexpressions, the plain
#: Hessian, MUMPS's automatic ordering and one BLAS thread per core. Benchmarks measure against it.
BASELINE_ENGINE = Engine(
    cse=False,
    symmetric_hessian=False,
    blas_threads=os.cpu_count() or 1,
    ipopt=(("mumps_pivot_order", 7), ("bound_mult_init_method", "constant"), ("perturb_always_cd", "no")),
)


def set_blas_threads(n: int) -> None:
    """Set the thread count of the OpenBLAS that casadi's MUMPS uses (``libcasadi-tp-openblas``), if loaded. The
    wheel ships that library as copies, not links, so the one to set is the copy mapped into this process."""
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if "libcasadi-tp-openblas" in line}
    except OSError:  # not Linux: the soname IPOPT links to
        paths = {str(Path(cs.__file__).parent / "libcasadi-tp-openblas.so.0")}
    for path in paths:
        if Path(path).is_file():
            ctypes.CDLL(path).openblas_set_num_threads(int(n))


def node_expressions(stage_cost: cs.Function, stage_constraints: cs.Function, engine: Engine):
    """(w, w_prev, p, l, g): symbols and the node's cost and constraint expressions, checked for the structure the
    node-separable solvers rely on (g linear in w_prev: no cross-node second derivatives), with common
    subexpressions merged if ``engine.cse``."""
    nw, npar = stage_cost.size1_in(0), stage_cost.size1_in(1)
    w, wp, p = cs.SX.sym("w", nw), cs.SX.sym("wp", nw), cs.SX.sym("p", npar)
    l_expr, g_expr = stage_cost(w, p), stage_constraints(w, wp, p)
    if cs.jacobian(cs.jacobian(g_expr, wp), cs.vertcat(w, wp)).nnz() != 0:
        raise ValueError("stage constraints must be linear in w_prev (no products with node k's variables)")
    if engine.cse:
        l_expr, g_expr = cs.cse(l_expr), cs.cse(g_expr)
    return w, wp, p, l_expr, g_expr


class _Segment:
    """The mapped node functions of one stage (cost, constraints, rows per node) over its ``N`` nodes, and the
    NLP's oracle expressions for a slice of its decision vector: the building block of :class:`SeparableNLP`
    (one segment) and :class:`ChainedNLP` (several, linked)."""

    def __init__(self, stage_cost, stage_constraints, rows, engine: Engine, threads: int):
        self.nw, self.np = stage_cost.size1_in(0), stage_cost.size1_in(1)
        self.ng, self.N = stage_constraints.size1_out(0), len(rows)
        self.active = np.concatenate([k * self.ng + np.asarray(r, dtype=int) for k, r in enumerate(rows)])
        w, wp, p, l_expr, g_expr = node_expressions(stage_cost, stage_constraints, engine)
        sigma, lam = cs.SX.sym("sigma"), cs.SX.sym("lam", self.ng)
        opts = {"cse": True}  # shared kinematics subexpressions: faster g and Jacobian evaluations

        def hessian() -> cs.Function:
            grad_w = cs.gradient(sigma * l_expr + cs.dot(lam, g_expr), w)
            H = cs.jacobian(grad_w, w, {"symmetric": True}) if engine.symmetric_hessian else cs.jacobian(grad_w, w)
            return cs.Function("h", [w, wp, p, sigma, lam], [cs.triu(H)])  # cse: slower to build, no faster

        makers = {
            "l": lambda: cs.Function("l", [w, p], [l_expr, cs.gradient(l_expr, w)], opts),
            "g": lambda: cs.Function("g", [w, wp, p], [g_expr, cs.jacobian(g_expr, w), cs.jacobian(g_expr, wp)], opts),
            "h": hessian,
            # Values alone (IPOPT also asks for f and g without derivatives, e.g. in its line search).
            "l0": lambda: cs.Function("l0", [w, p], [l_expr], opts),
            "g0": lambda: cs.Function("g0", [w, wp, p], [g_expr], opts),
        }
        if engine.compiled:
            # Keyed by the stage functions and the engine's derivative settings: a warm cache loads the five
            # libraries without building the derivative expressions. casadi builds an ``nlp_grad`` from l0/g0
            # (for multipliers IPOPT does not need): finite differences make those two differentiable for that.
            how = f"cse={engine.cse} symmetric={engine.symmetric_hessian}"
            source = "\0".join((stage_cost.serialize(), stage_constraints.serialize(), how))
            ext = {n: {"enable_fd": True} if n in ("l0", "g0") else {} for n in makers}
            nodes = [
                codegen.compiled(codegen.Deferred(n, f"{n}\0{source}", make), engine.compile_options, ext[n])
                for n, make in makers.items()
            ]
        else:
            nodes = [make() for make in makers.values()]
        mode = ("thread", threads) if threads > 1 else ("serial",)
        self.F_l, self.F_g, self.F_h, self.F_l0, self.F_g0 = (F.map(self.N, *mode) for F in nodes)

    def expressions(self, x, P, sig, lam_g) -> dict:
        """Oracle expressions of this segment for its decision vector ``x`` (nw N) and parameters ``P`` (np N)
        (MX): cost ``f`` and gradient, active rows ``g`` and Jacobian ``J``, the Hessian ``H`` of ``sig f + lam_g^T
        g`` (upper triangle), and the values alone ``f0``, ``g0``."""
        nw, ng, N = self.nw, self.ng, self.N
        W, Pm = cs.reshape(x, nw, N), cs.reshape(P, self.np, N)
        W_prev = cs.horzcat(cs.MX.zeros(nw, 1), W[:, :-1])
        L, dL = self.F_l(W, Pm)
        G, Jw, Jp = self.F_g(W, W_prev, Pm)
        J_self = cs.diagcat(*cs.horzsplit(Jw, nw))  # (ng N, nw N)
        Jp_blocks = cs.horzsplit(Jp, nw)
        J_prev = cs.vertcat(
            cs.MX(ng, nw * N),
            cs.horzcat(cs.diagcat(*Jp_blocks[1:]), cs.MX(ng * (N - 1), nw)),
        )
        n_act = len(self.active)
        scatter = cs.DM(cs.Sparsity.triplet(ng * N, n_act, self.active.tolist(), list(range(n_act))), 1.0)
        lam_full = cs.reshape(cs.mtimes(scatter, lam_g), ng, N)
        Hb = self.F_h(W, W_prev, Pm, cs.repmat(sig, 1, N), lam_full)
        return {
            "f": cs.sum2(L),
            "grad_f": cs.vec(dL),
            "g": cs.vec(G)[self.active],
            "J": (J_self + J_prev)[self.active, :],
            "H": cs.diagcat(*cs.horzsplit(Hb, nw)),
            "f0": cs.sum2(self.F_l0(W, Pm)),
            "g0": cs.vec(self.F_g0(W, W_prev, Pm))[self.active],
        }


class Link(NamedTuple):
    """Rows ``x_b[k_b, i] - x_a[k_a, i'] = 0`` tying node ``k_a`` of segment ``a`` to node ``k_b`` of segment ``b``
    over the paired variable indices ``pairs`` ((i' of a, i of b), ...) of their node vectors."""

    a: int
    k_a: int
    b: int
    k_b: int
    pairs: tuple[tuple[int, int], ...]


class ChainedNLP:
    """IPOPT solver for segments of node-separable NLPs (each as :class:`SeparableNLP`'s, with its own stage
    functions, node layout and rows) joined by linear :class:`Link` rows: e.g. the subtasks of a scenario solved as
    one problem (paper eq. (14)), the last node of one tied to the first of the next. The Jacobian stays block
    bidiagonal within a segment, the links add constant rows, the Hessian stays block diagonal.

    segments: (stage_cost, stage_constraints, rows) each, as :class:`SeparableNLP` takes them; the links' rows come
    after the segments' active rows in ``g``."""

    def __init__(
        self,
        segments: Sequence[tuple[cs.Function, cs.Function, Sequence[np.ndarray]]],
        links: Sequence[Link] = (),
        options: dict | None = None,
        name: str = "chained_nlp",
        threads: int = 1,
        engine: Engine | None = None,
    ):
        self.engine = engine = engine or Engine()
        self.segments = [_Segment(F_l, F_g, rows, engine, threads) for F_l, F_g, rows in segments]
        sizes = [s.nw * s.N for s in self.segments]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        nx, n_act = int(self.offsets[-1]), [len(s.active) for s in self.segments]
        self.links = tuple(links)
        link_rows, link_cols, link_vals = [], [], []
        for ln in self.links:
            if not (0 <= ln.a < len(self.segments) and 0 <= ln.b < len(self.segments)):
                raise ValueError(f"link {ln}: segments are 0..{len(self.segments) - 1}")
            sa, sb = self.segments[ln.a], self.segments[ln.b]
            if not (0 <= ln.k_a < sa.N and 0 <= ln.k_b < sb.N):
                raise ValueError(f"link {ln}: nodes out of range (segments have {sa.N} and {sb.N})")
            if any(not (0 <= ia < sa.nw and 0 <= ib < sb.nw) for ia, ib in ln.pairs):
                raise ValueError(f"link {ln}: variable indices out of the node vectors ({sa.nw} and {sb.nw})")
            for ia, ib in ln.pairs:
                r = len(link_rows) // 2
                link_rows += [r, r]
                link_cols += [
                    int(self.offsets[ln.b] + ln.k_b * sb.nw + ib),
                    int(self.offsets[ln.a] + ln.k_a * sa.nw + ia),
                ]
                link_vals += [1.0, -1.0]
        self.n_link = len(link_rows) // 2
        A = cs.DM.triplet(link_rows, link_cols, link_vals, self.n_link, nx) if self.n_link else None
        x = cs.MX.sym("x", nx)
        P = cs.MX.sym("p", sum(s.np * s.N for s in self.segments))
        p_off = np.concatenate([[0], np.cumsum([s.np * s.N for s in self.segments])]).astype(int)
        sig = cs.MX.sym("lam_f")
        lam_g = cs.MX.sym("lam_g", sum(n_act) + self.n_link)
        g_off = np.concatenate([[0], np.cumsum(n_act)]).astype(int)
        parts = [
            s.expressions(
                x[int(self.offsets[i]) : int(self.offsets[i + 1])],
                P[int(p_off[i]) : int(p_off[i + 1])],
                sig,
                lam_g[int(g_off[i]) : int(g_off[i + 1])],
            )
            for i, s in enumerate(self.segments)
        ]
        cat = lambda key: [e[key] for e in parts]  # noqa: E731
        g, J, g0 = cs.vertcat(*cat("g")), cs.diagcat(*cat("J")), cs.vertcat(*cat("g0"))
        if A is not None:
            g, J, g0 = cs.vertcat(g, cs.mtimes(A, x)), cs.vertcat(J, cs.MX(A)), cs.vertcat(g0, cs.mtimes(A, x))
        f = sum(cat("f")[1:], cat("f")[0])
        f0 = sum(cat("f0")[1:], cat("f0")[0])
        oracles = {
            "grad_f": cs.Function("grad_f", [x, P], [f, cs.vertcat(*cat("grad_f"))], ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": cs.Function("jac_g", [x, P], [g, J], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": cs.Function(
                "hess_lag",
                [x, P, sig, lam_g],
                [cs.diagcat(*cat("H"))],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],
            ),
        }
        # calc_lam_p: the multipliers of the parameters P, unused (and through finite differences when compiled).
        self.iterations = IterationCallback(name, nx, g.size1())
        opts = {"print_time": False, "calc_lam_p": False, "iteration_callback": self.iterations, **(options or {})}
        opts.update(oracles)
        self.solver = cs.nlpsol(name, "ipopt", {"x": x, "f": f0, "g": g0, "p": P}, opts)

    def solve(
        self,
        W0: Sequence[np.ndarray],
        lbw: Sequence[np.ndarray],
        ubw: Sequence[np.ndarray],
        lbg: np.ndarray,
        ubg: np.ndarray,
        P: Sequence[np.ndarray],
        progress: Callable[[Iteration], None] | None = None,
        lam_x0: Sequence[np.ndarray] | None = None,
        lam_g0: np.ndarray | None = None,
    ) -> list[NLPResult]:
        """Solve from the initial guesses ``W0`` (per segment, (nw, N)) with bounds ``lbw``/``ubw`` (the same
        shapes), the segments' active-row bounds ``lbg``/``ubg`` (concatenated; the links' rows are added here) and
        parameters ``P`` (per segment, (np, N)); ``progress`` is called after each IPOPT iteration. ``lam_x0``
        (per segment, (nw, N)) and ``lam_g0`` (the segments' active rows, concatenated; the links start at 0):
        initial multipliers, which IPOPT uses with ``warm_start_init_point``. Returns one result per segment (its
        last iterate, its rows' values and violation, its multipliers; the solve's ``f`` and ``stats``)."""
        for i, s in enumerate(self.segments):
            for name, a in (("W0", W0[i]), ("lbw", lbw[i]), ("ubw", ubw[i])):
                if np.shape(a) != (s.nw, s.N):
                    raise ValueError(f"segment {i}: {name} has shape {np.shape(a)}, expected {(s.nw, s.N)}")
            if np.shape(P[i]) != (s.np, s.N):
                raise ValueError(f"segment {i}: P has shape {np.shape(P[i])}, expected {(s.np, s.N)}")
        vec = lambda arrays: np.concatenate([np.asarray(a, float).ravel(order="F") for a in arrays])  # noqa: E731
        lbg = np.concatenate([lbg, np.zeros(self.n_link)])
        ubg = np.concatenate([ubg, np.zeros(self.n_link)])
        set_blas_threads(self.engine.blas_threads)
        self.iterations.start(progress, lbg, ubg)
        duals = {}
        if lam_x0 is not None:
            duals["lam_x0"] = vec(lam_x0)
        if lam_g0 is not None:
            if len(lam_g0) != len(lbg) - self.n_link:
                raise ValueError(f"lam_g0 has {len(lam_g0)} rows; the segments have {len(lbg) - self.n_link}")
            duals["lam_g0"] = np.concatenate([lam_g0, np.zeros(self.n_link)])
        sol = self.solver(x0=vec(W0), lbx=vec(lbw), ubx=vec(ubw), lbg=lbg, ubg=ubg, p=vec(P), **duals)
        x, g = np.array(sol["x"]).ravel(), np.array(sol["g"]).ravel()
        lam_x, lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
        stats, out, g_at = self.solver.stats(), [], 0
        for i, s in enumerate(self.segments):
            rows = slice(g_at, g_at + len(s.active))
            gi, lo, hi = g[rows], lbg[rows], ubg[rows]
            viol = float(np.max(np.maximum(lo - gi, 0) + np.maximum(gi - hi, 0))) if len(gi) else 0.0
            W, lam_W = (a[self.offsets[i] : self.offsets[i + 1]].reshape((s.nw, s.N), order="F") for a in (x, lam_x))
            out.append(NLPResult(W, gi, float(sol["f"]), stats, viol, lam_W, lam_g[rows]))
            g_at += len(s.active)
        return out


class SeparableNLP(ChainedNLP):
    """IPOPT solver for ``min sum_k l(w_k, p_k)`` s.t. ``lbg <= g(w_k, w_{k-1}, p_k)[rows_k] <= ubg``, bounds.

    stage_cost: ``(w (nw,), p (np,)) -> scalar``; stage_constraints: ``(w, w_prev, p) -> (ng,)``, linear in
    ``w_prev`` (node 0 gets ``w_prev = 0``); rows: per node, the indices of the stage rows that apply there;
    options: nlpsol options (e.g. :meth:`Engine.options`); engine: how the node functions are built and
    evaluated (:class:`Engine`; its ``ipopt`` overrides are for callers that build ``options`` from it).
    """

    def __init__(
        self,
        stage_cost: cs.Function,
        stage_constraints: cs.Function,
        rows: Sequence[np.ndarray],
        options: dict | None = None,
        name: str = "separable_nlp",
        threads: int = 1,
        engine: Engine | None = None,
    ):
        super().__init__([(stage_cost, stage_constraints, rows)], (), options, name, threads, engine)
        seg = self.segments[0]
        self.nw, self.np, self.ng, self.N, self.active = seg.nw, seg.np, seg.ng, seg.N, seg.active

    def solve(
        self,
        W0: np.ndarray,
        lbw: np.ndarray,
        ubw: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
        P: np.ndarray,
        progress: Callable[[Iteration], None] | None = None,
    ) -> NLPResult:
        """Solve from the initial guess ``W0`` (nw, N) with bounds ``lbw``/``ubw`` (nw, N), active-row bounds
        ``lbg``/``ubg`` and parameters ``P`` (np, N); ``progress`` is called after each IPOPT iteration. IPOPT's
        last iterate is returned whatever its status."""
        shape = (self.nw, self.N)
        for name, a in (("W0", W0), ("lbw", lbw), ("ubw", ubw)):
            if np.shape(a) != shape:
                raise ValueError(f"{name} has shape {np.shape(a)}, expected {shape}")
        if np.shape(P) != (self.np, self.N):
            raise ValueError(f"P has shape {np.shape(P)}, expected {(self.np, self.N)}")
        return super().solve([W0], [lbw], [ubw], lbg, ubg, [P], progress)[0]


class SolverCache:
    """Built :class:`SeparableNLP` s keyed by problem structure (stage functions, active rows per node, IPOPT
    settings): solves that differ only in parameters, bounds and initial guess reuse one (building is most of a
    first solve's time). engine: how they are built and evaluated (:class:`Engine`)."""

    def __init__(self, engine: Engine | None = None):
        self.engine = engine or Engine()
        self._built: dict = {}

    def __len__(self) -> int:
        return len(self._built)

    def solve(
        self,
        structure: tuple,
        stages: tuple[cs.Function, cs.Function, dict],
        node_rows: Sequence[np.ndarray],
        W0: np.ndarray,
        lbw: np.ndarray,
        ubw: np.ndarray,
        P: np.ndarray,
        t_start: float,
        name: str,
        max_iter: int = 300,
        verbose: bool = False,
        threads: int = 2,
        progress: Callable[[Iteration], None] | None = None,
    ) -> tuple[NLPResult, SolverStats]:
        """Solve with the solver of ``structure`` (hashable: what the stage functions depend on) and these
        ``node_rows``, building it on first use. ``stages``: (stage cost, stage constraints, {"lb", "ub"} of
        the stage rows); ``W0`` is clipped into the bounds. Returns IPOPT's result (its last iterate) and the stats,
        with the set-up time counted from ``t_start`` (``time.perf_counter``); ``progress``: called per iteration
        (IPOPT; Fatrop does not report iterations)."""
        F_l, F_g, info = stages
        rows_key = tuple(np.asarray(r).tobytes() for r in node_rows)
        key = (structure, rows_key, max_iter, verbose, threads)
        if key not in self._built:
            opts = self.engine.options(max_iter, verbose)
            self._built[key] = self.engine.nlp(F_l, F_g, node_rows, opts, name, threads)
        lbg = np.concatenate([info["lb"][r] for r in node_rows])
        ubg = np.concatenate([info["ub"][r] for r in node_rows])
        t_solve = time.perf_counter()
        res = self._built[key].solve(np.clip(W0, lbw, ubw), lbw, ubw, lbg, ubg, P, progress)
        return res, res.solver_stats(t_start, t_solve, time.perf_counter())
