"""The rigorous checks of adgt.certify, against exact rational arithmetic and hand cases."""

from __future__ import annotations

import warnings
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import adgt
from adgt import certify
from conftest import examples

MODELS = Path(__file__).resolve().parents[1] / "models"


def _verify(sol, L=None, U=None):
    return certify.verify_bracket(sol.game, sol.v_lower if L is None else L,
                                  sol.v_upper if U is None else U, sol.red_prob, sol.blue_ptr,
                                  sol.blue_act, sol.blue_prob)


@settings(max_examples=examples(200), deadline=None, derandomize=True)
@given(st.lists(st.floats(1e-300, 1e300), min_size=1, max_size=6),
       st.lists(st.floats(0, 1), min_size=6, max_size=6))
def test_outward_rounding_brackets_the_exact_sum_of_products(values, weights):
    # fl(sum_i w_i v_i): 2n roundings at most (n products, n - 1 additions)
    w = np.array(weights[:len(values)])
    v = np.array(values)
    computed = float(np.sum(w * v))
    exact = sum((Fraction(a) * Fraction(b) for a, b in zip(w.tolist(), v.tolist(),
                                                            strict=True)), Fraction(0))
    n = 2 * len(values)
    assert Fraction(float(certify.round_down(computed, n))) <= exact
    assert exact <= Fraction(float(certify.round_up(computed, n)))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two-branches", "mixing-with-waiting", "coordination"])
def test_returned_brackets_are_proved(name):
    sol = adgt.solve(adgt.load_model(MODELS / f"{name}.yaml"))
    assert sol.stage_stats["verified"]
    assert _verify(sol).ok


def test_a_lower_bound_above_the_value_is_refused():
    sol = adgt.solve(adgt.load_model(MODELS / "two-branches.yaml"))
    a, k, p = sol.game.start_state
    L = sol.v_lower.copy()
    L[a, k, p] = sol.v_upper[a, k, p] + 1e-9  # above V*: no red strategy can prove it
    ver = _verify(sol, L=L)
    assert not ver.ok and not ver.lower_ok[a, k, p]
    U = sol.v_upper.copy()
    U[a, k, p] = sol.v_lower[a, k, p] - 1e-9
    ver = _verify(sol, U=U)
    assert not ver.ok and not ver.upper_ok[a, k, p]


def test_non_finite_bounds_are_refused():
    sol = adgt.solve(adgt.load_model(MODELS / "two-branches.yaml"))
    U = sol.v_upper.copy()
    U[sol.game.start_state] = np.nan
    assert "the upper bound is not finite" in _verify(sol, U=U).structure


def test_inflation_repairs_a_rounded_candidate():
    # the exact best-response values of the returned strategies are a candidate that misses by
    # round-off; the lowered/raised values pass and stay on their side of the candidate
    model = adgt.load_model(MODELS / "two-branches.yaml")
    sol = adgt.solve(model, polish=False)
    blue, red = adgt.equilibrium_policies(sol)
    lo = adgt.blue_best_response(sol.game, red).values
    up = adgt.red_best_response(sol.game, blue).values
    L, lok = certify.inflate_lower(sol.game, lo, sol.red_prob)
    U, uok = certify.inflate_upper(sol.game, up, sol.blue_ptr, sol.blue_act, sol.blue_prob)
    assert lok.all() and uok.all()
    assert np.all(lo >= L) and np.all(up <= U)
    assert _verify(sol, L=L, U=U).ok


def test_steps_to_goal_of_the_security_strategy():
    model = adgt.load_model(MODELS / "two-branches.yaml")
    game = adgt.JointStateGraph.from_model(model)
    sec = adgt.security_policy(game)
    H = certify.steps_to_goal(game, sec.ptr, sec.act, sec.prob)
    assert H[game.start_state] == 2.0  # 1 -> 2 or 3 -> 4
    assert np.all(H[:, :, game.terminal] == 0)


# ---------------------------------------------------------------- the compiled residual loops
def _lower_reference(ptr, nxt, cost, Vs, Vrows, X, omg, n, u, tiny):
    """The residual check of every blue action, in plain Python floats (IEEE doubles, round to
    nearest), with ``math.nextafter`` for every margin: the loop the compiled kernel screens."""
    import math
    P, m = ptr.size - 1, Vrows.shape[0]
    coef, absolute = (2 * n + 4) * u, (n + 4) * 16 * tiny
    miss, need_out = np.zeros(P), np.zeros(P)
    for p in range(P):
        vs, worst, need = float(Vs[p]), 0.0, 0.0
        for c in range(int(ptr[p]), int(ptr[p + 1])):
            C, j = float(cost[c]), int(nxt[c])
            S = E = 0.0
            nz = False
            for i in range(m):
                xr, vn = float(X[p, i]), float(Vrows[i, j])
                t2 = omg * vn
                t3 = vn - vs
                R = (C - t2) + t3
                B = C + t2 + abs(t3)
                S += xr * R
                E += xr * B
                nz = nz or (xr > 0 and B > 0)
            margin = math.nextafter(E * coef, math.inf) + absolute if nz else 0.0
            if not margin <= S:
                d = margin - S if margin > S else math.inf
                worst = max(worst, d)
                need = max(need, d / C if C > 0 else math.inf)
        miss[p], need_out[p] = worst, need
    return miss, need_out


def _upper_reference(seg, act, q, pos_of, nxt, cost, Vs, Vrows, omg, n0, u, tiny):
    import math
    P, m = seg.size - 1, Vrows.shape[0]
    miss, need_out = np.zeros(P), np.zeros(P)
    for p in range(P):
        lo, hi = int(seg[p]), int(seg[p + 1])
        if hi == lo:
            continue
        vs = float(Vs[pos_of[p]])
        n = n0 + (hi - lo)
        coef = (2 * n + 4) * u
        paid = 0.0
        for e in range(lo, hi):
            paid += float(q[e]) * float(cost[act[e]])
        worst = -math.inf
        for i in range(m):
            S = E = 0.0
            nz = False
            for e in range(lo, hi):
                C, vn, y = float(cost[act[e]]), float(Vrows[i, nxt[act[e]]]), float(q[e])
                t2 = omg * vn
                t3 = vn - vs
                R = (C - t2) + t3
                B = C + t2 + abs(t3)
                S += y * R
                E += y * B
                nz = nz or (y > 0 and B > 0)
            margin = math.nextafter(E * coef, math.inf) + (n + 4) * 16 * tiny if nz else 0.0
            t = S + margin
            worst = max(worst, t) if t == t else math.inf
        if worst > 0:
            miss[p] = worst
            need_out[p] = worst / paid if paid > 0 else math.inf
    return miss, need_out


def _residual_case(rng, m, P, scale, omg):
    """Random check inputs where many actions sit on their margin: each position's value is the
    stage payoff of one of its actions, computed in floating point (like a best response)."""
    deg = rng.choice([1, 3, 15, 16, 17, 40], size=P)
    ptr = np.concatenate([[0], np.cumsum(deg)]).astype(np.int64)
    A = int(ptr[-1])
    nxt = rng.integers(0, P, A).astype(np.int64)
    kind = rng.integers(0, 4)
    if kind == 0:    # subnormal and zero costs and values: the margins' subnormal terms
        cost = rng.integers(0, 4, A) * 2.0**-1074
        Vrows = rng.integers(0, 50, (m, P)) * 2.0**-1074
    elif kind == 1:  # waiting nearly free next to large values
        cost = np.where(rng.random(A) < 0.3, 1e-9, rng.choice([2.0, 4.0, 8.0], A))
        Vrows = rng.uniform(0, scale, (m, P))
    else:
        cost = rng.uniform(0, 8, A) * (rng.random(A) < 0.9)
        Vrows = rng.uniform(0, scale, (m, P))
    X = rng.dirichlet(np.ones(m), P) * (rng.random((P, m)) < 0.8)
    X[X.sum(axis=1) == 0, 0] = 1.0
    Vs = np.empty(P)
    for p in range(P):  # tie each position to one action's payoff (or push it just off)
        c = int(rng.integers(ptr[p], ptr[p + 1]))
        vn = float(X[p] @ Vrows[:, nxt[c]])
        Vs[p] = (cost[c] + (1.0 - omg) * vn) * (1.0 + rng.choice([-2.0**-50, 0.0, 2.0**-50,
                                                                   -1e-3]))
    if kind == 3:    # the non-finite and negative corner cases
        Vrows.flat[rng.integers(0, Vrows.size, 3)] = [np.inf, np.nan, -1.0]
        Vs[rng.integers(0, P)] = -np.inf
    return ptr, nxt, cost, Vs, np.ascontiguousarray(Vrows), np.ascontiguousarray(X)


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_lower_kernel_is_the_plain_residual_check_bit_for_bit(m):
    # the compiled loop screens the margins (no nextafter where a sum clears them by far);
    # deficits and relative needs must be those of checking every action exactly
    kernels = certify._kernels()
    rng = np.random.default_rng(m)
    kinds = np.zeros(2, dtype=int)
    for case in range(40):
        omg = [0.0, 1e-9, 0.5, 0.05][case % 4]
        ptr, nxt, cost, Vs, Vrows, X = _residual_case(rng, m, 9, 10.0 ** rng.integers(0, 10),
                                                      omg)
        n = 7 + m
        want = _lower_reference(ptr, nxt, cost, Vs, Vrows, X, omg, n, certify.UNIT_ROUNDOFF,
                                certify._TINY)
        miss, need = np.full(9, -1.0), np.full(9, -1.0)
        kernels.lower(ptr, nxt, cost, Vs, Vrows, X, omg, n, certify.UNIT_ROUNDOFF,
                      certify._TINY, miss, need)
        assert np.array_equal(miss.view(np.int64), want[0].view(np.int64)), case
        assert np.array_equal(need.view(np.int64), want[1].view(np.int64)), case
        # every action's (margin - S, margin): the positions' worst positive shortfalls
        short = np.zeros((ptr[-1], 2))
        kernels.lower_slack(ptr, nxt, cost, Vs, Vrows, X, omg, n, certify.UNIT_ROUNDOFF,
                            certify._TINY, short)
        worst = np.maximum.reduceat(np.maximum(short[:, 0], 0.0), ptr[:-1])
        assert np.array_equal(worst, want[0]), case
        kinds += [(want[0] > 0).sum(), (want[0] == 0).sum()]
    assert kinds.min() > 20  # failing and passing positions both


@pytest.mark.parametrize("m", [1, 3])
def test_upper_kernel_is_the_plain_residual_check_bit_for_bit(m):
    kernels = certify._kernels()
    rng = np.random.default_rng(10 + m)
    failing = 0
    for case in range(40):
        omg = [0.0, 1e-9, 0.5, 0.05][case % 4]
        ptr, nxt, cost, Vs, Vrows, X = _residual_case(rng, m, 9, 10.0 ** rng.integers(0, 10),
                                                      omg)
        # blue's support: 1-3 of each position's actions, with probabilities
        sup = [rng.choice(np.arange(ptr[p], ptr[p + 1]), size=min(int(rng.integers(1, 4)),
                                                                   int(ptr[p + 1] - ptr[p])),
                          replace=False) for p in range(9)]
        seg = np.concatenate([[0], np.cumsum([s.size for s in sup])]).astype(np.int64)
        act = np.concatenate(sup).astype(np.int64)
        q = np.concatenate([rng.dirichlet(np.ones(s.size)) for s in sup])
        # the values sit on blue's payoff against the worst red move (or just off it)
        Vs = np.array([max(float(q[seg[p]:seg[p + 1]] @ (cost[act[seg[p]:seg[p + 1]]]
                                                          + (1 - omg) * Vrows[i, nxt[act[
                                                              seg[p]:seg[p + 1]]]]))
                           for i in range(m)) for p in range(9)])
        Vs *= 1.0 + rng.choice([-1, 0, 0, 1], 9) * 2.0**-50
        args = (seg, act, q, np.arange(9), nxt, cost, Vs, Vrows, omg, 6,
                certify.UNIT_ROUNDOFF, certify._TINY)
        want = _upper_reference(*args)
        miss, need = np.zeros(9), np.zeros(9)
        kernels.upper(*args, miss, need, False, np.zeros((1, 1, 2)))
        assert np.array_equal(miss.view(np.int64), want[0].view(np.int64)), case
        assert np.array_equal(need.view(np.int64), want[1].view(np.int64)), case
        rows = np.zeros((9, m, 2))  # each move's (S + margin, margin): the worst is the miss
        kernels.upper(*args, np.zeros(9), np.zeros(9), True, rows)
        worst = np.where(rows[:, :, 0].max(axis=1) > 0, rows[:, :, 0].max(axis=1), 0.0)
        assert np.array_equal(np.where(seg[1:] > seg[:-1], worst, 0.0), miss), case
        failing += int((want[0] > 0).sum())
    assert failing > 0


def test_the_margin_screen_never_passes_a_sum_below_the_margin():
    # the kernels skip nextafter where S clears M' = fl(fl(e (1 + 2u)) + absolute + tiny);
    # M' must be at least the exact margin fl(nextafter(e) + absolute) for every e >= 0 (normal,
    # subnormal, zero, the overflow end), and negative or NaN e must not pass the screen
    import math
    k = certify._kernels()
    u, tiny = certify.UNIT_ROUNDOFF, certify._TINY
    big = np.finfo(np.float64).max
    rng = np.random.default_rng(0)
    es = [0.0, -0.0, tiny, 3 * tiny, 2.0**-1022 - tiny, 2.0**-1022, 2.0**-1021, 1.0, 1.5,
          2.0 - 2.0**-52, big / 2, math.nextafter(big, 0), big, math.inf,
          *(rng.integers(1, 2**52, 50) * tiny).tolist(), *(10.0 ** rng.uniform(-300, 300, 200))]
    for n in (5, 8, 13, 40):
        absolute = (n + 4) * 16 * tiny
        up1, absolute1 = k._screen_constants(absolute, u, tiny)
        for e in es:
            margin = math.nextafter(e, math.inf) + absolute
            assert k._bound(e, up1, absolute1) >= margin, (n, e)
            for S in (margin, math.nextafter(margin, -math.inf), math.nextafter(margin, math.inf),
                      e, e + absolute):
                if k._clears(S, e, True, 1.0, up1, absolute1):  # (coef 1: E * coef = e)
                    assert margin <= S, (n, e, S)
        for e in (-tiny, -1.0, -big, -math.inf, math.nan):
            assert not k._clears(math.inf, e, True, 1.0, up1, absolute1)
        assert k._clears(0.0, 1.0, False, 1.0, up1, absolute1)  # no positive term: margin 0
        assert not k._clears(-tiny, 1.0, False, 1.0, up1, absolute1)


EXTREME = (1e-9, 1, 1e9, 3e-9, 2e9)


@pytest.mark.parametrize(("n", "seed"), [(4, 3), (5, 1), (5, 2)])
def test_widening_next_to_cheap_actions_stays_at_round_off(n, seed):
    # exact best responses next to values of 1e9 miss their checks by a few units in the last
    # place on actions that cost 3e-9; widening by deficit / cost (relative) took L to 0 or
    # multiplied U by 3e4, the widening by propagation stays at round-off
    from adgt.best_response import blue_best_response, red_best_response
    from adgt.generators import random_model
    from adgt.policy import equilibrium_policies

    with warnings.catch_warnings():  # (value iteration alone does not close these)
        warnings.simplefilter("ignore")
        sol = adgt.solve(random_model(n, seed=seed, weights=EXTREME, num_graphs=3, ammo=2),
                         polish=False)
    game = sol.game
    blue, red = equilibrium_policies(sol)
    lo = blue_best_response(game, red, tol=1e-15).values
    up = red_best_response(game, blue, tol=1e-15).values
    lo[:, :, game.terminal] = up[:, :, game.terminal] = 0.0
    L, lok = certify.inflate_lower(game, lo, sol.red_prob)
    U, uok = certify.inflate_upper(game, up, sol.blue_ptr, sol.blue_act, sol.blue_prob)
    assert lok.all() and uok.all()
    assert certify.verify_bracket(game, L, U, sol.red_prob, sol.blue_ptr, sol.blue_act,
                                  sol.blue_prob).ok
    assert np.all(lo - L >= 0) and np.all(U - up >= 0)
    assert np.max((lo - L) / np.maximum(lo, 1e-300)) <= 1e-13
    assert np.max((U - up) / np.maximum(up, 1e-300)) <= 1e-13


def test_least_fixed_point_of_the_propagation():
    # d(s) >= b_c + sum M_c d: a chain 0 -> 1 -> 2 with a wait at 1 (gamma 0.5), a stop at 0
    owner = np.array([0, 0, 1, 1, 2])
    b = np.array([1.0, 0.5, -1.0, 0.25, 2.0])
    rows, cols, vals = np.array([1, 3]), np.array([1, 1]), np.array([0.5, 0.5])
    d = certify._least_fixed_point(owner, b, rows, cols, vals, 3)
    # d1 = 0.25 / (1 - 0.5) = 0.5 (raised by a millionth), d0 = max(1, 0.5 + 0.25), d2 = 2
    assert d == pytest.approx([1.0, 0.5, 2.0], rel=2e-6) and np.all(d >= [1.0, 0.5, 2.0])
    # a cycle kept surely (gamma = 1) with a positive reward has no finite solution
    assert certify._least_fixed_point(np.array([0, 1]), np.array([1e-9, 0.0]),
                                      np.array([0, 1]), np.array([1, 0]),
                                      np.array([1.0, 1.0]), 2) is None
