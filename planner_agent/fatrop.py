"""The node-separable NLP of :class:`transcription.SeparableNLP` laid out for Fatrop (casadi's ``fatrop`` plugin).

Fatrop solves optimal control problems with an interior point method whose linear algebra is a Riccati recursion
over the stages. It needs the stagewise form (``structure_detection="manual"``):

* variables ordered ``[x_0 u_0 x_1 u_1 ...]`` with stage-wise sizes ``nx_j``, ``nu_j``;
* rows ordered ``[gap_0 (nx_1 rows), path_0, gap_1, path_1, ...]``, gap rows ``x_{j+1} - F_j(x_j, u_j) = 0`` with a
  coefficient of exactly +1 on ``x_{j+1}``, path rows in ``(x_j, u_j)`` only.

Our node ``k``'s rows are linear in node ``k-1`` with coefficients -1 (``q_k - q_{k-1} - dt_k v_k``,
``h_k - h_{k-1} - dt_k (...)``, ``dt_k - dt_{k-1}``). In *reversed* node order (stage ``j = N-1-k``) node ``k-1``'s
coupled variables are the next stage's states: each node's states are the columns the next node's coupling rows
reference (q, h and dt where tied; so ``nx`` varies by stage), placed first; coupling rows are multiplied by their
coefficient's sign (bounds flipped). The per-node derivatives are built as for IPOPT and handed to the plugin as
the oracle functions its runtime calls (``nlp_grad_f``: the gradient; ``nlp_jac_g``: ``(g, J)``; ``nlp_hess_l``:
``(grad_x L, H)`` with the full symmetric ``H``) through the nlpsol ``cache`` option, as it takes no ``grad_f`` /
``jac_g`` / ``hess_lag`` options.

Measured (``benchmarks/solver_speed.py --fatrop``, the G1 walk, Fatrop 1.1.8, 100 iterations): it does not converge.
The walk fixes 357 of its 4368 variables by ``lb = ub`` (the start state, the final velocity, the swing feet's zero
wrenches). IPOPT takes such variables out of the problem; casadi's Fatrop interface makes them equality constraints
of their stages (with a fixed start, the test's pendulum trips Fatrop's check that a stage has no more equalities
than free variables). As given, the walk ends at objective 9480 (IPOPT: 711.69) with violation 0.09. With 2 mm / 2
mrad of room (``Engine(fixed_width=2e-3)``: inequalities instead) it reaches the feasible set (violation 2e-12,
objective 710.39, below IPOPT's for the room it was given). In a diagnostic run of 300 iterations its log shows the
dual infeasibility stalling near 1e-3 under Hessian regularizations of about 1e2 at every iteration; with 1e-6 of
room it diverged (objective 7e4 after 150 iterations). Each iteration costs about what IPOPT's does (0.21 s against
0.25 s in the same SX engine). So it fits neither in convergence nor in speed here; taking the fixed variables out
of Fatrop's stages is the lead not followed. Kept as ``Engine(solver="fatrop")`` so that the comparison can be
rerun, not as a working alternative to IPOPT.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as cs
import numpy as np

from locoman.planner_agent.transcription import Engine, NLPResult, node_expressions, set_blas_threads


def fatrop_options(max_iter: int = 300, verbose: bool = False) -> dict:
    """Fatrop settings matching :func:`transcription.ipopt_options`' tolerance."""
    return {"fatrop": {"max_iter": max_iter, "tolerance": 1e-6, "print_level": 5 if verbose else 0}}


class FatropNLP:
    """:class:`transcription.SeparableNLP`'s problem and interface, solved by Fatrop in the reversed, states-first,
    sign-normalized layout of the module docstring (SX engine only)."""

    def __init__(
        self,
        stage_cost: cs.Function,
        stage_constraints: cs.Function,
        rows: Sequence[np.ndarray],
        options: dict | None = None,
        name: str = "fatrop_nlp",
        threads: int = 1,
        engine: Engine | None = None,
    ):
        self.engine = engine = engine or Engine(solver="fatrop")
        if engine.compiled:
            raise ValueError("Engine(solver='fatrop') runs on the SX virtual machine only: use compiled=False")
        self.nw, self.np = stage_cost.size1_in(0), stage_cost.size1_in(1)
        self.ng, self.N = stage_constraints.size1_out(0), len(rows)
        N, nw, ng = self.N, self.nw, self.ng
        rows = [np.asarray(r, dtype=int) for r in rows]
        w, wp, p, l_expr, g_expr = node_expressions(stage_cost, stage_constraints, engine)

        # Coupling: one constant +-1 per coupling row, on one column of w_prev.
        Jp_expr = cs.jacobian(g_expr, wp)
        if cs.depends_on(Jp_expr, cs.vertcat(w, wp, p)):
            raise ValueError("the Fatrop layout needs constant coefficients on w_prev")
        Jp = np.array(cs.evalf(Jp_expr))
        coupling = {}  # stage row -> (w_prev column, coefficient)
        for r in np.flatnonzero(np.any(Jp != 0, axis=1)):
            nz = np.flatnonzero(Jp[r])
            if len(nz) > 1 or abs(Jp[r, nz[0]]) != 1.0:
                raise ValueError(f"stage row {r} couples to w_prev as {Jp[r, nz]} at {nz}: the layout needs one +-1")
            coupling[int(r)] = (int(nz[0]), float(Jp[r, nz[0]]))
        if any(r in coupling for r in rows[0]):
            raise ValueError("node 0 has rows coupled to a previous node")
        sign = np.ones(ng)
        for r, (_, coef) in coupling.items():
            sign[r] = coef  # coef * coef = +1 on the next state
        g_expr = cs.diag(cs.DM(sign)) @ g_expr

        # States of node k: the columns node k+1's coupling rows reference (the last node: all coupled columns).
        every = sorted({col for col, _ in coupling.values()})
        states = [sorted(coupling[r][0] for r in rows[k + 1] if r in coupling) for k in range(N - 1)] + [every]
        orders = [np.r_[s, [c for c in range(nw) if c not in set(s)]].astype(int) for s in states]
        self.nx = [len(states[N - 1 - j]) for j in range(N)]
        self.nu = [nw - n for n in self.nx]
        px, prow, self.n_path = [], [], []
        for j in range(N):
            k = N - 1 - j
            px.append(k * nw + orders[k])
            gap = sorted((r for r in rows[k] if r in coupling), key=lambda r: coupling[r][0])  # as node k-1's states
            path = [r for r in rows[k] if r not in coupling]
            prow.append(k * ng + np.asarray(gap + path, dtype=int))
            self.n_path.append(len(path))
        self.px, self.prow = np.concatenate(px), np.concatenate(prow)  # x'[i] = W_vec[px[i]], g'[i] = G_vec[prow[i]]
        self.inv_px = np.argsort(self.px)
        active = np.concatenate([k * ng + r for k, r in enumerate(rows)])  # SeparableNLP's row order
        position = {int(a): i for i, a in enumerate(self.prow)}
        self.active_to_new = np.array([position[int(a)] for a in active])
        self.active_sign = np.concatenate([sign[r] for r in rows])

        sigma, lam = cs.SX.sym("sigma"), cs.SX.sym("lam", ng)
        lag = sigma * l_expr + cs.dot(lam, g_expr)
        grad_w = cs.gradient(lag, w)
        H = cs.jacobian(grad_w, w, {"symmetric": True}) if engine.symmetric_hessian else cs.jacobian(grad_w, w)
        opts = {"cse": True}
        mode = ("thread", threads) if threads > 1 else ("serial",)
        F_l, F_g, F_h, F_l0, F_g0 = (
            F.map(N, *mode)
            for F in (
                cs.Function("l", [w, p], [cs.gradient(l_expr, w)], opts),
                cs.Function("g", [w, wp, p], [g_expr, cs.jacobian(g_expr, w), cs.jacobian(g_expr, wp)], opts),
                cs.Function("h", [w, wp, p, sigma, lam], [H, grad_w, cs.gradient(lag, wp)]),
                cs.Function("l0", [w, p], [l_expr], opts),
                cs.Function("g0", [w, wp, p], [g_expr], opts),
            )
        )

        x, P = cs.MX.sym("x", nw * N), cs.MX.sym("p", self.np * N)
        W, Pm = cs.reshape(x[self.inv_px.tolist()], nw, N), cs.reshape(P, self.np, N)
        W_prev = cs.horzcat(cs.MX.zeros(nw, 1), W[:, :-1])
        px_l, prow_l = self.px.tolist(), self.prow.tolist()
        G, Jw, Jpv = F_g(W, W_prev, Pm)
        g = cs.vec(G)[prow_l]
        J_prev = cs.vertcat(
            cs.MX(ng, nw * N), cs.horzcat(cs.diagcat(*cs.horzsplit(Jpv, nw)[1:]), cs.MX(ng * (N - 1), nw))
        )
        J = (cs.diagcat(*cs.horzsplit(Jw, nw)) + J_prev)[prow_l, px_l]
        n_rows = len(prow_l)
        sig, lam_g = cs.MX.sym("lam_f"), cs.MX.sym("lam_g", n_rows)
        scatter = cs.DM(cs.Sparsity.triplet(ng * N, n_rows, prow_l, list(range(n_rows))), 1.0)
        Hb, gw, gwp = F_h(W, W_prev, Pm, cs.repmat(sig, 1, N), cs.reshape(cs.mtimes(scatter, lam_g), ng, N))
        oracles = [
            cs.Function("nlp_grad_f", [x, P], [cs.vec(F_l(W, Pm))[px_l]], ["x", "p"], ["grad_f_x"]),
            cs.Function("nlp_jac_g", [x, P], [g, J], ["x", "p"], ["g", "jac_g_x"]),
            cs.Function(
                "nlp_hess_l",
                [x, P, sig, lam_g],
                [
                    cs.vec(gw + cs.horzcat(gwp[:, 1:], cs.MX.zeros(nw, 1)))[px_l],
                    cs.diagcat(*cs.horzsplit(Hb, nw))[px_l, px_l],
                ],
                ["x", "p", "lam_f", "lam_g"],
                ["grad_gamma_x", "hess_gamma_x_x"],
            ),
        ]
        layout = {"structure_detection": "manual", "N": N - 1, "nx": self.nx, "nu": self.nu, "ng": self.n_path}
        opts = {"print_time": False, "cache": {f.name(): f for f in oracles}, **layout, **(options or {})}
        f0, g0 = cs.sum2(F_l0(W, Pm)), cs.vec(F_g0(W, W_prev, Pm))[prow_l]
        self.solver = cs.nlpsol(name, "fatrop", {"x": x, "f": f0, "g": g0, "p": P}, opts)

    def solve(self, W0, lbw, ubw, lbg, ubg, P, progress=None) -> NLPResult:
        """As :meth:`transcription.SeparableNLP.solve`: the last iterate (nw, N) whatever the status, the active
        rows' values in SeparableNLP's order and their largest bound violation. ``progress`` is accepted for the
        common interface and not called (no iteration callback is wired to Fatrop)."""
        vec = lambda a: np.asarray(a, float).ravel(order="F")  # noqa: E731
        x0, lbx, ubx = (vec(a)[self.px] for a in (W0, lbw, ubw))
        if self.engine.fixed_width > 0:  # Engine.fixed_width: fixed variables get an interval
            fixed = ubx - lbx <= 0
            lbx, ubx = lbx - fixed * self.engine.fixed_width / 2, ubx + fixed * self.engine.fixed_width / 2
        s = self.active_sign
        lo, hi = np.empty(len(s)), np.empty(len(s))
        lo[self.active_to_new] = np.where(s > 0, lbg, -np.asarray(ubg))
        hi[self.active_to_new] = np.where(s > 0, ubg, -np.asarray(lbg))
        set_blas_threads(self.engine.blas_threads)
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lo, ubg=hi, p=vec(P))
        W = np.array(sol["x"]).ravel()[self.inv_px].reshape((self.nw, self.N), order="F")
        g = np.array(sol["g"]).ravel()[self.active_to_new] * s
        viol = float(np.max(np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0))) if len(g) else 0.0
        st = dict(self.solver.stats())
        own = st.get("fatrop", {})
        st["iter_count"] = int(own.get("iterations_count", st.get("iter_count", -1)))
        st["return_status"] = "Solve_Succeeded" if st["success"] else f"fatrop return flag {own.get('return_flag')}"
        return NLPResult(W, g, float(sol["f"]), st, viol)
