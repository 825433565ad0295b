"""ChainedNLP: segments with their own node layouts, tied by link rows, solve the problem the one segment does."""

import casadi as cs
import numpy as np
import pytest

from locoman.planner_agent.transcription import ChainedNLP, Link, SeparableNLP, ipopt_options

N = 10  # nodes of the whole horizon
S1, S2 = 3, 6  # where the chained version splits it (nodes shared by the segments either side)


def pendulum(layout: tuple[int, int, int], nw: int, extra: int | None = None):
    """A damped pendulum (angle, rate, torque at the indices ``layout`` of an ``nw`` node vector; ``extra``: the
    index of a variable penalized to zero) swung from rest towards upright; per node ``p`` = (time step [s], target
    angle [rad], cost weight); rows 0-1 the dynamics, 2-3 pin the start at rest."""
    w, wp, p = cs.SX.sym("w", nw), cs.SX.sym("wp", nw), cs.SX.sym("p", 3)
    th, om, u = (w[i] for i in layout)
    th_p, om_p = wp[layout[0]], wp[layout[1]]
    cost = p[2] * (0.1 * u**2 + (th - p[1]) ** 2 + 0.01 * cs.cos(th) * om**2) + (w[extra] ** 2 if extra else 0)
    dyn = cs.vertcat(th - th_p - p[0] * om, om - om_p - p[0] * (u - 9.81 * cs.sin(th) - 0.1 * om * cs.fabs(om)))
    return cs.Function("cost", [w, p], [cost]), cs.Function("cons", [w, wp, p], [cs.vertcat(dyn, th, om)])


def bounds(nw: int, n: int, torque: int):
    lbw, ubw = np.full((nw, n), -10.0), np.full((nw, n), 10.0)
    lbw[torque], ubw[torque] = -6.0, 6.0
    return lbw, ubw


def params(n: int, weight0: float = 1.0):
    P = np.tile([[0.3], [np.pi], [1.0]], (1, n))
    P[2, 0] = weight0
    return P


def test_linked_segments_solve_the_one_segment_problem():
    """The horizon split into three segments at nodes S1 and S2 (each shared: the later segment's node 0 is tied to
    the earlier one's last), the middle one with another node layout and an extra variable: the same optimum."""
    F_l, F_g = pendulum((0, 1, 2), 3)
    rows = [np.array([2, 3])] + [np.array([0, 1])] * (N - 1)
    ref = SeparableNLP(F_l, F_g, rows, ipopt_options(100)).solve(
        np.zeros((3, N)), *bounds(3, N, 2), np.zeros(2 * N), np.zeros(2 * N), params(N)
    )
    assert ref.stats["success"]

    G_l, G_g = pendulum((0, 3, 1), 4, extra=2)  # (angle, torque, extra, rate)
    n = (S1 + 1, S2 - S1 + 1, N - S2)
    free = np.array([], int)  # a later segment's node 0 is the earlier one's last node: no rows of its own
    segments = [
        (F_l, F_g, [np.array([2, 3])] + [np.array([0, 1])] * (n[0] - 1)),
        (G_l, G_g, [free] + [np.array([0, 1])] * (n[1] - 1)),
        (F_l, F_g, [free] + [np.array([0, 1])] * (n[2] - 1)),
    ]
    links = [Link(0, S1, 1, 0, ((0, 0), (1, 3), (2, 1))), Link(1, n[1] - 1, 2, 0, ((0, 0), (3, 1), (1, 2)))]
    nlp = ChainedNLP(segments, links, ipopt_options(100))
    (lb_a, ub_a), (lb_b, ub_b), (lb_c, ub_c) = bounds(3, n[0], 2), bounds(4, n[1], 1), bounds(3, n[2], 2)
    n_rows = sum(len(r) for _, _, rows in segments for r in rows)
    a, b, c = nlp.solve(
        [np.zeros((3, n[0])), np.zeros((4, n[1])), np.zeros((3, n[2]))],
        [lb_a, lb_b, lb_c],
        [ub_a, ub_b, ub_c],
        np.zeros(n_rows),
        np.zeros(n_rows),
        [params(n[0]), params(n[1], weight0=0.0), params(n[2], weight0=0.0)],  # shared nodes' costs counted once
    )
    assert a.stats["success"]
    np.testing.assert_allclose(a.W, ref.W[:, : S1 + 1], atol=1e-6)
    np.testing.assert_allclose(b.W[[0, 3, 1]], ref.W[:, S1 : S2 + 1], atol=1e-6)
    np.testing.assert_allclose(b.W[2], 0.0, atol=1e-6)
    np.testing.assert_allclose(c.W, ref.W[:, S2:], atol=1e-6)
    assert a.f == pytest.approx(ref.f, rel=1e-7)
    assert max(a.violation, b.violation, c.violation) < 1e-7


def _chained():
    """The pendulum split into three segments (one layout), its bounds, row bounds and parameters."""
    F_l, F_g = pendulum((0, 1, 2), 3)
    n = (S1 + 1, S2 - S1 + 1, N - S2)
    free = np.array([], int)
    segments = [
        (F_l, F_g, [np.array([2, 3]) if i == 0 else free] + [np.array([0, 1])] * (m - 1)) for i, m in enumerate(n)
    ]
    links = [Link(0, S1, 1, 0, ((0, 0), (1, 1), (2, 2))), Link(1, n[1] - 1, 2, 0, ((0, 0), (1, 1), (2, 2)))]
    n_rows = sum(len(r) for _, _, rows in segments for r in rows)
    data = (
        [bounds(3, m, 2)[0] for m in n],
        [bounds(3, m, 2)[1] for m in n],
        np.zeros(n_rows),
        np.zeros(n_rows),
        [params(m, weight0=1.0 if i == 0 else 0.0) for i, m in enumerate(n)],
    )
    return segments, links, n, data


def test_multipliers_warm_start_the_solve():
    """Started from a solution and its multipliers (the links' at 0) with IPOPT's ``warm_start_init_point``, the
    chained NLP stays at its optimum in fewer iterations than started from the solution alone (the barrier moves it
    off)."""
    segments, links, n, (lbw, ubw, lbg, ubg, P) = _chained()
    first = ChainedNLP(segments, links, ipopt_options(100)).solve([np.zeros((3, m)) for m in n], lbw, ubw, lbg, ubg, P)
    assert first[0].stats["success"] and all(r.lam_x.shape == r.W.shape for r in first)
    assert sum(len(r.lam_g) for r in first) == len(lbg)
    W = [r.W for r in first]
    hot = ipopt_options(100) | {
        "ipopt.warm_start_init_point": "yes",
        "ipopt.mu_init": 1e-6,
        **{f"ipopt.warm_start_{k}": 1e-9 for k in ("bound_push", "bound_frac", "mult_bound_push")},
    }
    cold = ChainedNLP(segments, links, ipopt_options(100)).solve(W, lbw, ubw, lbg, ubg, P)
    warm = ChainedNLP(segments, links, hot).solve(
        W, lbw, ubw, lbg, ubg, P, lam_x0=[r.lam_x for r in first], lam_g0=np.concatenate([r.lam_g for r in first])
    )
    assert warm[0].stats["success"] and warm[0].f == pytest.approx(first[0].f, rel=1e-8)
    assert warm[0].stats["iter_count"] < cold[0].stats["iter_count"]
    with pytest.raises(ValueError, match="lam_g0 has 3 rows"):
        ChainedNLP(segments, links, ipopt_options(5)).solve(W, lbw, ubw, lbg, ubg, P, lam_g0=np.zeros(3))


def test_link_indices_are_checked():
    F_l, F_g = pendulum((0, 1, 2), 3)
    rows = [np.array([2, 3])] + [np.array([0, 1])] * 2
    for bad in (Link(0, 3, 1, 0, ((0, 0),)), Link(0, 2, 1, 0, ((0, 3),)), Link(0, 2, 2, 0, ((0, 0),))):
        with pytest.raises(ValueError, match="link"):
            ChainedNLP([(F_l, F_g, rows), (F_l, F_g, rows)], [bad])
