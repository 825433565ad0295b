"""The compiled engine of SeparableNLP: same IPOPT run as the SX virtual machine, libraries cached on disk."""

import os
import shutil

import casadi as cs
import numpy as np
import pytest

from locoman.planner_agent import codegen
from locoman.planner_agent.transcription import Engine, SeparableNLP, ipopt_options

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")

N = 6  # nodes
USER_CACHE = os.environ.get(codegen.CACHE_ENV)  # before the fixture below replaces it


@pytest.fixture(autouse=True)
def cache_in_tmp(tmp_path, monkeypatch):
    """Each test gets an empty cache directory through LOCOMAN_CACHE_DIR."""
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def pendulum_stages():
    """A small nonlinear separable problem: a damped pendulum (angle, rate, torque) driven from rest to upright
    with a per-node time step ``p[0]`` [s] and a target angle ``p[1]`` [rad]; node 0 also pins the start."""
    w, wp, p = cs.SX.sym("w", 3), cs.SX.sym("wp", 3), cs.SX.sym("p", 2)
    th, om, u = w[0], w[1], w[2]
    cost = 0.1 * u**2 + (th - p[1]) ** 2 + 0.01 * cs.cos(th) * om**2
    dyn = cs.vertcat(th - wp[0] - p[0] * om, om - wp[1] - p[0] * (u - 9.81 * cs.sin(th) - 0.1 * om * cs.fabs(om)))
    g = cs.vertcat(dyn, th, om)
    F_l = cs.Function("cost", [w, p], [cost])
    F_g = cs.Function("cons", [w, wp, p], [g])
    rows = [np.array([2, 3])] + [np.array([0, 1])] * (N - 1)
    return F_l, F_g, rows


def solve(compiled: bool):
    F_l, F_g, rows = pendulum_stages()
    nlp = SeparableNLP(F_l, F_g, rows, ipopt_options(100), engine=Engine(compiled=compiled))
    P = np.tile([[0.3], [np.pi]], (1, N))
    W0 = np.zeros((3, N))
    lbw, ubw = np.full((3, N), -10.0), np.full((3, N), 10.0)
    lbw[2], ubw[2] = -6.0, 6.0
    zeros = np.zeros(sum(len(r) for r in rows))
    return nlp.solve(W0, lbw, ubw, zeros, zeros, P)


def test_compiled_engine_matches_the_vm():
    ref, res = solve(False), solve(True)
    assert ref.stats["success"] and res.stats["success"]
    assert res.stats["iter_count"] == ref.stats["iter_count"] >= 4
    np.testing.assert_allclose(res.W, ref.W, rtol=0, atol=1e-9)
    assert abs(res.f - ref.f) <= 1e-9 * max(1.0, abs(ref.f))


def test_second_build_loads_from_disk_cache(cache_in_tmp):
    before = dict(codegen.counters)
    solve(True)
    assert codegen.counters["compiled"] - before["compiled"] == 5  # the five node functions
    assert len(codegen.list_cache()) == 5
    assert all(e.path.parent == cache_in_tmp for e in codegen.list_cache())
    solve(True)
    assert codegen.counters["compiled"] - before["compiled"] == 5  # no compiler call the second time
    assert codegen.counters["loaded"] - before["loaded"] == 5
    assert codegen.clear_cache() == 5 and codegen.list_cache() == []


def test_corrupt_entry_is_rebuilt_not_loaded():
    ref = solve(True)
    entry = codegen.list_cache()[0]
    bad = entry.path.with_name("garbage")
    bad.write_bytes(b"not a shared library")
    bad.replace(entry.path)  # a new file: the library this process has mapped stays intact
    before = codegen.counters["compiled"]
    res = solve(True)
    assert codegen.counters["compiled"] == before + 1
    assert entry.path.with_suffix(".sha256").read_text() == codegen._sha256(entry.path)
    np.testing.assert_array_equal(res.W, ref.W)


def test_split_bodies_keeps_results_to_the_bit():
    x = cs.SX.sym("x", 4)
    expr = x
    for k in range(30):
        expr = cs.sin(expr) * cs.vertcat(expr[1:], expr[0]) + k
    f = cs.Function("chain", [x], [expr, cs.jacobian(expr, x)])
    small = codegen.compiled(f, codegen.CompileOptions(chunk=50))
    assert "casadi_f0_1(arg, res, w);" in codegen.split_bodies(_generated(f), 50)
    a = np.array([0.1, -0.4, 0.7, 1.3])
    for r1, r2 in zip(f(a), small(a), strict=True):
        np.testing.assert_array_equal(np.array(r1), np.array(r2))


def _generated(f: cs.Function) -> str:
    cg = cs.CodeGenerator("x.c", {"with_header": False, "avoid_stack": True})
    cg.add(f)
    return cg.dump()


def test_cli_cache_lists_and_clears(cache_in_tmp, capsys):
    from locoman import cli

    solve(True)
    assert cli.main(["cache", "--list", "--clear"]) == 0
    out = capsys.readouterr().out
    assert str(cache_in_tmp) in out and "5 compiled libraries" in out and "deleted 5" in out
    assert codegen.list_cache() == []


@pytest.mark.slow
def test_walk_compiled_matches_vm(monkeypatch):
    """The walk with compiled node functions (the user's cache: a cold build takes minutes): same IPOPT run."""
    from locoman.planner_agent.model import G1Symbolic
    from locoman.planner_agent.primitives import walk_problem
    from locoman.planner_agent.problem import TrajectoryOptimizer

    if USER_CACHE is None:
        monkeypatch.delenv(codegen.CACHE_ENV)
    else:
        monkeypatch.setenv(codegen.CACHE_ENV, USER_CACHE)
    model = G1Symbolic()
    plans = []
    for compiled in (False, True):
        plans.append(TrajectoryOptimizer(model, Engine(compiled=compiled)).solve(walk_problem(model)))
    ref, res = (p.solver for p in plans)
    assert res.iterations == ref.iterations
    assert abs(res.objective - ref.objective) <= 1e-6 * abs(ref.objective)


def test_parallel_units_give_the_same_function():
    """A function's chunks spread over three translation units compiled in parallel: the same values as the SX
    function, and as the one-unit build, to the bit."""
    x = cs.SX.sym("x", 4)
    expr = cs.vertcat(cs.sin(x[0]) * x[1] ** 2, cs.fmin(x[2], x[3]) * cs.exp(x[0]), cs.sqrt(cs.sumsqr(x)))
    F = cs.Function("f_units", [x], [expr, cs.jacobian(expr, x)])
    split = codegen.compiled(F, codegen.CompileOptions(chunk=3, units=3))
    whole = codegen.compiled(F, codegen.CompileOptions(chunk=3, units=1))
    point = [0.3, -1.2, 0.7, 2.0]
    for a, b, ref in zip(split(point), whole(point), F(point), strict=True):
        assert np.array_equal(np.array(a), np.array(b))
        np.testing.assert_allclose(np.array(a), np.array(ref), rtol=1e-14, atol=1e-14)
    assert len(codegen.split_units(codegen.split_bodies(_generated(F), 3), 3)) == 3


def test_fatrop_layout_solves_the_same_problem():
    """Engine(solver="fatrop"): the reversed, states-first layout solves the pendulum to IPOPT's solution."""
    F_l, F_g, rows = pendulum_stages()
    P = np.tile([[0.3], [np.pi]], (1, N))
    lbw, ubw = np.full((3, N), -10.0), np.full((3, N), 10.0)
    lbw[2], ubw[2] = -6.0, 6.0
    zeros = np.zeros(sum(len(r) for r in rows))
    res = {}
    for solver in ("ipopt", "fatrop"):
        engine = Engine(solver=solver)
        res[solver] = engine.nlp(F_l, F_g, rows, engine.options(100)).solve(np.zeros((3, N)), lbw, ubw, zeros, zeros, P)
    assert res["fatrop"].stats["success"] and res["fatrop"].violation < 1e-8
    np.testing.assert_allclose(res["fatrop"].W, res["ipopt"].W, atol=1e-6)
    assert abs(res["fatrop"].f - res["ipopt"].f) < 1e-6 * abs(res["ipopt"].f)
    with pytest.raises(ValueError, match="valid"):
        Engine(solver="snopt")
    with pytest.raises(ValueError, match="SX virtual machine only"):
        Engine(solver="fatrop", compiled=True).nlp(F_l, F_g, rows)
    for bad in ({"fixed_width": 1e-3}, {"fixed_width": -1e-3, "solver": "fatrop"}):  # Fatrop's diagnostic only
        with pytest.raises(ValueError, match="fixed_width"):
            Engine(**bad)


def test_progress_reports_every_iteration():
    """The per-iteration callback: the initial point and each IPOPT iteration, ending at the returned iterate."""
    F_l, F_g, rows = pendulum_stages()
    nlp = SeparableNLP(F_l, F_g, rows, ipopt_options(100), name="pendulum")
    P = np.tile([[0.3], [np.pi]], (1, N))
    lbw, ubw = np.full((3, N), -10.0), np.full((3, N), 10.0)
    zeros = np.zeros(sum(len(r) for r in rows))
    seen = []
    res = nlp.solve(np.zeros((3, N)), lbw, ubw, zeros, zeros, P, progress=seen.append)
    assert [it.iteration for it in seen] == list(range(res.stats["iter_count"] + 1))
    assert {it.problem for it in seen} == {"pendulum"}
    assert seen[0].objective == pytest.approx(N * np.pi**2)  # the initial point: at rest, hanging down
    assert seen[-1].violation < 1e-6 and seen[-1].objective < seen[0].objective - 5.0
    assert seen[-1].objective == pytest.approx(res.f, rel=1e-12)
    nlp.solve(np.zeros((3, N)), lbw, ubw, zeros, zeros, P)  # no callback: nothing reported
    assert len(seen) == res.stats["iter_count"] + 1
