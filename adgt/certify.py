"""Rigorous certificates of a value bracket: outward rounding and the final verification.

What is proved. For a stationary red strategy x and blue strategy y (one mixed strategy per
state), let :math:`T_x` and :math:`T_y` be the Shapley operator with red's, resp. blue's, choice
fixed:

.. math:: (T_x L)(s) = \\min_j \\sum_r x_r\\,\\mathcal Q_{rj}(L), \\qquad
          (T_y U)(s) = \\max_r \\sum_j y_j\\,\\mathcal Q_{rj}(U),

with :math:`\\mathcal Q_{rj}(V) = C_k(p, p^+_j) + \\gamma V(p^+_j, r, \\alpha - [r \\ne k])`. If
:math:`T_x L \\ge L` and :math:`T_y U \\le U` at every state and :math:`L = U = 0` at the goal,
then :math:`L \\le J^{min}_x \\le V^* \\le J^{max}_y \\le U` (non-negative costs; for
:math:`\\gamma = 1` every stage off the goal costs at least :math:`C_{min} > 0`, so a finite U
also proves that y reaches the goal against every red strategy). ``docs/theory.md`` gives the
argument.

How it is checked in floating point. Every quantity is an IEEE-754 double computed with
round-to-nearest; the exact game uses the exact rational values of the model's doubles (weights
and :math:`\\gamma`). The checks are written in *residual form*

.. math:: \\mathcal Q_{rj}(V) - V(s) = C_j - (1 - \\gamma) V(n) + (V(n) - V(s)),
          \\quad n = (p^+_j, r, \\alpha_r),

so that no large value is added to a small one and then compared with another large value: the
computed sum :math:`\\hat S` of :math:`\\sum_r x_r R_{rj}` (or :math:`\\sum_j y_j R_{rj}`) differs
from the exact one by at most :math:`2 n u \\sum |{\\rm terms}|` (n the number of roundings on
the longest path, :math:`u = 2^{-53}`; Higham, *Accuracy and Stability of Numerical Algorithms*,
Sec. 3.1), plus a few subnormal units where a product may underflow. A state passes when the
computed sum clears that bound. The sign of :math:`\\sum_r x_r R_{rj}` is that of the exactly
normalised strategy :math:`x / \\sum x`, so the strategies need not sum to one exactly.

Outward rounding of a value (:func:`round_down`, :func:`round_up`): a non-negative result of at
most n roundings of non-negative operands is within a factor :math:`(1 \\pm u)^n` of the exact
value; it is scaled by :math:`1 \\mp (2n + 2)u` and moved one more unit outwards with
``np.nextafter``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._segments import segment_sum
from .best_response import _MDP, _policy_iteration
from .errors import SolverError
from .state_space import JointStateGraph

__all__ = [
    "UNIT_ROUNDOFF",
    "Verification",
    "round_down",
    "round_up",
    "cost_roundings",
    "verify_lower",
    "verify_upper",
    "verify_bracket",
    "inflate_lower",
    "inflate_upper",
    "steps_to_goal",
]

#: Unit roundoff u of IEEE-754 double precision (round to nearest).
UNIT_ROUNDOFF = 2.0**-53
_TINY = 2.0**-1074  # smallest subnormal
_NO_ROWS = np.zeros((1, 1, 2))  # the upper kernel's row output when it is not kept


def round_down(v: NDArray[np.float64] | float, n: int) -> NDArray[np.float64]:
    """A double below the exact value of a non-negative result computed with ``n`` roundings.

    Relative error :math:`(1 \\pm u)^n` plus, for products that underflow, at most ``n + 1``
    subnormal units.
    """
    v = np.asarray(v, dtype=np.float64)
    out = np.nextafter(v * (1.0 - (2 * n + 2) * UNIT_ROUNDOFF) - (n + 1) * _TINY, -np.inf)
    return np.maximum(out, 0.0)


def round_up(v: NDArray[np.float64] | float, n: int) -> NDArray[np.float64]:
    """A double above the exact value of a non-negative result computed with ``n`` roundings.

    A computed 0 becomes ``n + 1`` subnormal units (an underflowed product may hide below it).
    """
    v = np.asarray(v, dtype=np.float64)
    return np.nextafter(v * (1.0 + (2 * n + 2) * UNIT_ROUNDOFF) + (n + 1) * _TINY, np.inf)


def cost_roundings(game: JointStateGraph) -> int:
    """Roundings in a stage payoff ``fl(C + fl(gamma V))``: M - 1 in the cost sum, then 2."""
    return max(game.model.robots - 1, 0) + 2


@dataclass(frozen=True)
class Verification:
    """Outcome of :func:`verify_bracket`.

    Attributes
    ----------
    lower_ok, upper_ok : ndarray of bool, shape (ammo + 1, K, P)
        Where :math:`T_x L \\ge L`, resp. :math:`T_y U \\le U`, was proved.
    lower_deficit, upper_excess : ndarray, shape (ammo + 1, K, P)
        How far the failing states missed (0 where proved), in value units.
    structure : list of str
        Problems with the strategies themselves (not distributions, foreign actions), if any.
    """

    lower_ok: NDArray[np.bool_]
    upper_ok: NDArray[np.bool_]
    lower_deficit: NDArray[np.float64]
    upper_excess: NDArray[np.float64]
    structure: list[str]

    @property
    def ok(self) -> bool:
        """Whether the whole bracket is proved."""
        return not self.structure and bool(self.lower_ok.all() and self.upper_ok.all())


def _one_minus_gamma(gamma: float) -> tuple[float, int]:
    """``fl(1 - gamma)`` and its roundings (exact for gamma in [0.5, 1], Sterbenz)."""
    return 1.0 - gamma, 0 if 0.5 <= gamma <= 1.0 else 1


def _kernels():
    """The residual loops: compiled (numba is imported on the first check, not with adgt), or
    run as Python for a small game (:func:`adgt._jit.kernels`, the same bits)."""
    from ._jit import kernels

    return kernels("adgt._certify_kernels")


def verify_lower(game: JointStateGraph, L: NDArray[np.float64], red_prob: NDArray[np.float64],
                 *, layers: range | None = None, with_need: bool = False) -> tuple:
    """Prove :math:`T_x L \\ge L` state by state, over every blue action.

    Returns ``(ok, deficit)`` of shape (ammo + 1, K, P); the goal position is always ok
    (its value must be 0, checked by :func:`verify_bracket`). With ``with_need`` also the
    relative lowering :math:`\\max_j {\\rm deficit}_j / C_j` that would absorb the deficits
    (``inf`` where a failing action costs nothing).
    """
    K = game.num_graphs
    gamma = game.model.discount
    omg, r_omg = _one_minus_gamma(gamma)
    ok = np.ones(L.shape, dtype=bool)
    deficit = np.zeros(L.shape)
    need = np.zeros(L.shape)
    ptr, nxt = game.act_ptr, game.act_next
    cost = np.ascontiguousarray(game.act_cost.T)  # (K, A): graph k's costs contiguous
    layers = range(game.num_ammo) if layers is None else layers
    miss = np.zeros(game.num_positions)
    per = np.zeros(game.num_positions)
    for a in layers:
        for k in range(K):
            rows = game.red_rows(k, a)
            m = len(rows)
            n = cost_roundings(game) + r_omg + 4 + m
            X = np.ascontiguousarray(red_prob[a, k][:, list(rows)])  # (P, m)
            Vrows = L[game.red_row_index(k, a)]
            _kernels().lower(ptr, nxt, cost[k], L[a, k], Vrows, X, omg, n, UNIT_ROUNDOFF, _TINY,
                             miss, per)
            ok[a, k] = miss <= 0
            deficit[a, k] = miss
            need[a, k] = per
    ok[:, :, game.terminal] = True
    deficit[:, :, game.terminal] = 0.0
    need[:, :, game.terminal] = 0.0
    return (ok, deficit, need) if with_need else (ok, deficit)


def _lower_shortfalls(game: JointStateGraph, L: NDArray[np.float64],
                      red_prob: NDArray[np.float64], layers: range) -> dict:
    """Per block ``(alpha, k)`` of ``layers``: each blue action's ``(margin - S, margin)`` in
    :func:`verify_lower`'s check of L (positive first entry: that action's deficit)."""
    omg, r_omg = _one_minus_gamma(game.model.discount)
    cost = np.ascontiguousarray(game.act_cost.T)
    out = {}
    for a in layers:
        for k in range(game.num_graphs):
            rows = game.red_rows(k, a)
            n = cost_roundings(game) + r_omg + 4 + len(rows)
            X = np.ascontiguousarray(red_prob[a, k][:, list(rows)])
            res = np.zeros((game.num_actions, 2))
            _kernels().lower_slack(game.act_ptr, game.act_next, cost[k], L[a, k],
                                   L[game.red_row_index(k, a)], X, omg, n, UNIT_ROUNDOFF,
                                   _TINY, res)
            out[(a, k)] = res
    return out


def verify_upper(game: JointStateGraph, U: NDArray[np.float64], blue_ptr: NDArray[np.int64],
                 blue_act: NDArray[np.int64], blue_prob: NDArray[np.float64], *,
                 layers: range | None = None, with_need: bool = False,
                 rows: dict | None = None) -> tuple:
    """Prove :math:`T_y U \\le U` state by state, against every red move.

    Blue's strategy is in CSR form over flat states ``(alpha * K + k) * P + p`` (as in
    :class:`~adgt.result.SolveResult`). Returns ``(ok, excess)`` of shape (ammo + 1, K, P),
    with ``with_need`` also the relative raise :math:`{\\rm excess}_r / \\sum_j y_j C_j`.
    ``rows``, a dict, receives per block ``(alpha, k)`` the array (P, m, 2) of each red move's
    ``(S + margin, margin)`` (positive first entry: that move's excess).
    """
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    gamma = game.model.discount
    omg, r_omg = _one_minus_gamma(gamma)
    ok = np.ones(U.shape, dtype=bool)
    excess = np.zeros(U.shape)
    need = np.zeros(U.shape)
    layers = range(A1) if layers is None else layers
    cost_all = np.ascontiguousarray(game.act_cost.T)  # (K, A)
    pos_of = np.arange(P)
    for a in layers:
        for k in range(K):
            s0 = game.flat_index(a, k, 0)  # the block's states are s0 .. s0 + P - 1
            seg = np.ascontiguousarray(blue_ptr[s0:s0 + P + 1])
            miss = np.zeros(P)
            per = np.zeros(P)
            Vrows = U[game.red_row_index(k, a)]
            keep = rows is not None
            out = np.zeros((P, Vrows.shape[0], 2)) if keep else _NO_ROWS
            _kernels().upper(seg, blue_act, blue_prob, pos_of, game.act_next, cost_all[k],
                             U[a, k], Vrows, omg,
                             cost_roundings(game) + r_omg + 4, UNIT_ROUNDOFF, _TINY, miss, per,
                             keep, out)
            if keep:
                rows[(a, k)] = out
            ok[a, k] = miss <= 0
            excess[a, k] = miss
            need[a, k] = per
    ok[:, :, game.terminal] = True
    excess[:, :, game.terminal] = 0.0
    need[:, :, game.terminal] = 0.0
    return (ok, excess, need) if with_need else (ok, excess)


def _structure(game: JointStateGraph, L, U, red_prob, blue_ptr, blue_act, blue_prob
               ) -> list[str]:
    """Checks that the strategies are strategies and the goal has value 0."""
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    problems = []
    if np.any(L[:, :, game.terminal] != 0) or np.any(U[:, :, game.terminal] != 0):
        problems.append("the goal state's bracket is not [0, 0]")
    if not (np.all(np.isfinite(L)) and np.all(L >= 0)):
        problems.append("the lower bound is not finite and non-negative")
    if not np.all(np.isfinite(U)):  # (the residual check must never compare a NaN)
        problems.append("the upper bound is not finite")
    if not np.all(red_prob >= 0):
        problems.append("red's strategy has negative entries")
    allowed = np.zeros((A1, K, K), dtype=bool)
    for a in range(A1):
        for k in range(K):
            allowed[a, k, list(game.red_rows(k, a))] = True
    if np.any(red_prob[~np.broadcast_to(allowed[:, :, None, :], red_prob.shape)] != 0):
        problems.append("red's strategy uses a move that is not allowed")
    if np.any(red_prob.sum(axis=-1) <= 0):
        problems.append("red's strategy is empty at some state")
    if blue_ptr.size != A1 * K * P + 1 or np.any(np.diff(blue_ptr) < 1):
        problems.append("blue's strategy is empty at some state")
        return problems
    if not np.all(blue_prob >= 0) or np.any(segment_sum(blue_prob, blue_ptr) <= 0):
        problems.append("blue's strategy is not a distribution at some state")
    pos = game.split_index(np.repeat(np.arange(A1 * K * P), np.diff(blue_ptr)))[2]
    if np.any((blue_act < game.act_ptr[pos]) | (blue_act >= game.act_ptr[pos + 1])):
        problems.append("blue's strategy uses an action of another position")
    return problems


def verify_bracket(game: JointStateGraph, L: NDArray[np.float64], U: NDArray[np.float64],
                   red_prob: NDArray[np.float64], blue_ptr: NDArray[np.int64],
                   blue_act: NDArray[np.int64], blue_prob: NDArray[np.float64]) -> Verification:
    """Prove :math:`L \\le V^* \\le U` from the strategies that certify it (see module notes).

    The cost is one pass over every (state, blue action, red move), like one sweep of value
    iteration without the matrix games.
    """
    structure = _structure(game, L, U, red_prob, blue_ptr, blue_act, blue_prob)
    lok, ldef = verify_lower(game, L, red_prob)
    uok, uexc = verify_upper(game, U, blue_ptr, blue_act, blue_prob)
    return Verification(lok, uok, ldef, uexc, structure)


def inflate_lower(game: JointStateGraph, L: NDArray[np.float64], red_prob: NDArray[np.float64],
                  *, layers: range | None = None, tries: int = 6
                  ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """A verified sub-solution :math:`(1 - \\varepsilon) L - \\delta (\\alpha + 1) - c \\le L`.

    Lowering L by :math:`\\varepsilon L` turns every residual
    :math:`R_{rj} = \\mathcal Q_{rj}(L) - L(s)` into :math:`(1 - \\varepsilon) R_{rj} +
    \\varepsilon C_j`; lowering it by :math:`\\delta(\\alpha + 1)` off the goal adds
    :math:`\\delta\\,\\Pr_x[\\text{red switches}]` to every residual of the state (a switch
    spends one unit of ammo), and lowering it by a constant c adds :math:`(1 - \\gamma) c`.
    Together they absorb the round-off deficits of a candidate computed in floating point
    (e.g. an exact best-response value), also where blue's deficient action is nearly free
    (waiting at :math:`10^{-9}` while red may switch). Where these move some value by more
    than :data:`PROPAGATE_ABOVE` (relative), the least lowering that absorbs each action's
    own shortfall (:func:`_propagated_lower`) is tried too and kept where it is proved.
    Returns the lowered values and where they are proved; a caller must not use a bracket
    that is not proved everywhere.
    """
    layers = range(game.num_ammo) if layers is None else layers
    ok, deficit, need = verify_lower(game, L, red_prob, layers=layers, with_need=True)
    K = game.num_graphs
    stay = red_prob[:, np.arange(K), :, np.arange(K)].transpose(1, 0, 2)  # (A1, K, P)
    switch = np.maximum(red_prob.sum(axis=-1) - stay, 0.0)
    level = (np.arange(game.num_ammo, dtype=np.float64) + 1.0)[:, None, None]
    cur, short = L, None
    for t in range(tries):
        if ok.all():
            break
        scale = 4.0**t
        # per failing state: through the ammo term when red switches often enough to make it
        # the smaller widening, else through the relative term
        with np.errstate(divide="ignore", invalid="ignore"):
            by_ammo = np.where(switch > 0, deficit / switch, np.inf)
        use_ammo = (deficit > 0) & (by_ammo * level < need * L)
        delta = 2.0 * scale * float(by_ammo[use_ammo].max(initial=0.0))
        rest = np.where(use_ammo, 0.0, need)
        eps, c = _amounts(game, np.where(use_ammo, 0.0, deficit), rest, scale)
        low = np.nextafter(L * (1.0 - min(eps, 0.5)), -np.inf)
        cand = np.maximum(np.nextafter(np.nextafter(low - delta * level, -np.inf) - c, -np.inf),
                          0.0)
        cand[:, :, game.terminal] = 0.0
        ok, d2, n2 = verify_lower(game, cand, red_prob, layers=layers, with_need=True)
        cur = cand
        deficit, need = np.maximum(deficit, d2), np.maximum(need, n2)
        if _too_wide(L, cand):
            short = _lower_shortfalls(game, L, red_prob, layers) if short is None else short
            better = _better_lower(game, L, red_prob, short, scale, layers, cand, ok)
            if better is not None:
                return better
    return cur, ok


def _lowered(L: NDArray[np.float64], D: NDArray[np.float64]) -> NDArray[np.float64]:
    """``L - D'`` exactly, with D' the least multiple of each value's unit in the last place
    that is at least D (0 where that reaches below 0): a double L is an integer multiple of
    its spacing, so the difference needs no rounding and each state moves by D plus less
    than one unit (:func:`_propagated_lower` allows one unit per successor)."""
    ulp = np.spacing(L)
    with np.errstate(over="ignore", invalid="ignore"):
        step = np.ceil(D / ulp) * ulp
        out = np.where(D > 0, np.where(step < L, L - step, 0.0), L)
    return np.where(np.isfinite(out), out, 0.0)


def _better_lower(game: JointStateGraph, L, red_prob, short: dict, scale: float,
                  layers: range, cand, cand_ok) -> tuple | None:
    """The lowering by propagation (:func:`_propagated_lower`) where it is proved, combined
    with the proved candidate ``cand`` (the larger of two sub-solutions of the same x is
    one), or None."""
    D = _propagated_lower(game, L, red_prob, short, scale, layers)
    if D is None:
        return None
    prop = _lowered(L, D)
    prop[:, :, game.terminal] = 0.0
    return _proved_best(prop, cand, cand_ok, np.maximum,
                        lambda V: verify_lower(game, V, red_prob, layers=layers)[0])


def _proved_best(prop, cand, cand_ok, pick, check) -> tuple | None:
    """``(bound, ok)``: ``pick(prop, cand)`` where both and it are proved by ``check``, else
    ``prop`` where it is proved, else None (``pick``: the better of two proved bounds of one
    strategy, which is proved too)."""
    ok = check(prop)
    if not ok.all():
        return None
    if cand_ok.all():
        both = pick(prop, cand)
        both_ok = check(both)
        if both_ok.all():
            return both, both_ok
    return prop, ok


def inflate_upper(game: JointStateGraph, U: NDArray[np.float64], blue_ptr, blue_act, blue_prob,
                  *, layers: range | None = None, tries: int = 6
                  ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """A verified super-solution :math:`(1 + \\varepsilon) U + \\delta H + c \\ge U`.

    Raising U by :math:`\\varepsilon U + c` turns every residual into
    :math:`(1 + \\varepsilon) R_r - \\varepsilon \\sum_j y_j C_j - (1 - \\gamma) c`; raising
    it by :math:`\\delta H`, with H the worst-case expected number of steps to the goal under
    blue's y (:func:`steps_to_goal`), lowers every residual by about :math:`\\delta`. The
    latter separates states whose values tie in floating point but not exactly (a step of
    :math:`3\\cdot 10^{-9}` next to values of :math:`2\\cdot 10^9`). Where these move some
    value by more than :data:`PROPAGATE_ABOVE` (relative), the least raise that absorbs each
    red move's own excess (:func:`_propagated_upper`) is tried too and kept where it is
    proved. Returns the raised values and where they are proved.
    """
    layers = range(game.num_ammo) if layers is None else layers
    ok, excess, need = verify_upper(game, U, blue_ptr, blue_act, blue_prob, layers=layers,
                                    with_need=True)
    cur, H, rows = U, None, None
    for t in range(tries):
        if ok.all():
            break
        scale = 4.0**t
        eps, c = _amounts(game, excess, need, scale)
        cand = np.nextafter(np.nextafter(U * (1.0 + eps), np.inf) + c, np.inf)
        if not np.isfinite(eps) or t >= 1:  # the relative raise alone did not do it
            H = steps_to_goal(game, blue_ptr, blue_act, blue_prob) if H is None else H
            if np.all(np.isfinite(H)):
                delta = 2.0 * scale * float(excess.max())
                cand = np.nextafter(cand + delta * H, np.inf)
        cand[:, :, game.terminal] = 0.0
        ok, e2, n2 = verify_upper(game, cand, blue_ptr, blue_act, blue_prob, layers=layers,
                                  with_need=True)
        cur = cand
        excess, need = np.maximum(excess, e2), np.maximum(need, n2)
        if _too_wide(U, cand):
            if rows is None:
                rows = {}
                verify_upper(game, U, blue_ptr, blue_act, blue_prob, layers=layers, rows=rows)
            better = _better_upper(game, U, (blue_ptr, blue_act, blue_prob), rows, scale,
                                   layers, cand, ok)
            if better is not None:
                return better
    return cur, ok


def _raised(U: NDArray[np.float64], D: NDArray[np.float64]) -> NDArray[np.float64]:
    """``U + D'`` with D' the least multiple of each value's unit in the last place that is
    at least D, exact where the sum stays in U's binade, else rounded up: each state moves by
    D plus less than two of its units (:func:`_propagated_upper` allows two per successor)."""
    ulp = np.spacing(U)
    with np.errstate(over="ignore", invalid="ignore"):
        step = np.ceil(D / ulp) * ulp
        up = U + step
        exact = (up - U) == step
    return np.where(D > 0, np.where(exact, up, np.nextafter(up, np.inf)), U)


def _better_upper(game: JointStateGraph, U, blue: tuple, rows: dict, scale: float,
                  layers: range, cand, cand_ok) -> tuple | None:
    """The raise by propagation (:func:`_propagated_upper`) where it is proved, combined with
    the proved candidate ``cand`` (the smaller of two super-solutions of the same y is one),
    or None."""
    D = _propagated_upper(game, U, *blue, rows, scale, layers)
    if D is None:
        return None
    prop = _raised(U, D)
    prop[:, :, game.terminal] = 0.0
    return _proved_best(prop, cand, cand_ok, np.minimum,
                        lambda V: verify_upper(game, V, *blue, layers=layers)[0])


def steps_to_goal(game: JointStateGraph, blue_ptr, blue_act, blue_prob, *,
                  max_sweeps: int = 10_000) -> NDArray[np.float64]:
    """Worst-case (over red) expected number of steps to the goal under blue's strategy.

    Value iteration :math:`H \\leftarrow 1 + \\max_r \\sum_j y_j H(n_{rj})` from 0 (monotone,
    it converges to the fixed point when y reaches the goal against every red strategy);
    ``inf`` where it has not settled within ``max_sweeps`` sweeps (an improper or very slow
    strategy). Used only as a direction in which to raise a candidate upper bound; the check
    that follows decides.
    """
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    H = np.zeros((A1, K, P))
    norm = segment_sum(blue_prob, blue_ptr).reshape(A1, K, P)
    for _ in range(max_sweeps):
        new = np.empty_like(H)
        for a in range(A1):
            for k in range(K):
                s0 = game.flat_index(a, k, 0)
                lo, hi = int(blue_ptr[s0]), int(blue_ptr[s0 + P])
                seg = blue_ptr[s0:s0 + P + 1] - lo
                act, q = blue_act[lo:hi], blue_prob[lo:hi]
                best = np.full(P, -np.inf)
                for r in game.red_rows(k, a):
                    Hn = H[a if r == k else a - 1, r, game.act_next[act]]
                    best = np.maximum(best, segment_sum(q * Hn, seg))
                new[a, k] = 1.0 + best / norm[a, k]
        new[:, :, game.terminal] = 0.0
        if np.allclose(new, H, rtol=1e-12, atol=0.0):
            return new
        H = new
    return np.full((A1, K, P), np.inf)


#: A relative, ammo or constant widening (:func:`inflate_lower`, :func:`inflate_upper`) that
#: moves some value by more than this (relative) is compared with the widening by propagation
#: (:func:`_propagated_lower`, :func:`_propagated_upper`). On ordinary games those widenings
#: stay below 1e-13, so they are kept as they are; above, a cheap action (a step of 1e-9
#: next to values of 1e9) makes them lose far more than round-off.
PROPAGATE_ABOVE = 1e-12


def _too_wide(V: NDArray[np.float64], cand: NDArray[np.float64]) -> bool:
    """Whether a widened ``cand`` moved some value of V by more than :data:`PROPAGATE_ABOVE`
    (relative, beyond a few units in the last place)."""
    a = np.abs(V)
    with np.errstate(invalid="ignore"):
        move = np.abs(cand - V)
        return bool(np.any(~(move <= PROPAGATE_ABOVE * a + 8 * np.spacing(a))))


def _least_fixed_point(owner: NDArray[np.int64], b: NDArray[np.float64], rows, cols, vals,
                       num: int) -> NDArray[np.float64] | None:
    """The least d >= 0 with ``d(s) >= b_c + sum M_c d`` for every choice c of s: the value
    of a small MDP that maximises (choices ``owner``, rewards ``b``, non-negative
    transition entries ``(rows, cols, vals)``, substochastic up to a discount) with a "stop"
    choice (d = 0) at every state, by the best responses' policy iteration from "stop"
    (:func:`adgt.best_response._policy_iteration`); None where it does not converge or a
    solve is singular or not finite (a cycle kept surely at :math:`\\gamma = 1` with a
    positive reward). The rewards are first raised by a millionth of their size, so that the
    solves' round-off does not undo the inequalities; the check that follows decides.
    """
    import scipy.sparse as sp

    nc = owner.size
    order = np.argsort(owner, kind="stable")  # choice order: by state, "stop" first
    place = np.empty(nc, dtype=np.int64)
    place[order] = np.arange(nc) + owner[order] + 1
    cptr = np.zeros(num + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=num) + 1, out=cptr[1:])
    r = np.zeros(nc + num)
    r[place] = b + 1e-6 * np.abs(b)
    T = sp.csr_matrix((vals, (place[rows], cols)), shape=(nc + num, num))
    T.sum_duplicates()
    mdp = _MDP(T.indptr.astype(np.int64), T.indices.astype(np.int64), T.data, num, r, cptr,
               np.arange(nc + num), single=bool(np.all(np.diff(T.indptr) <= 1)))
    d = np.zeros(num)
    policy = cptr[:-1].copy()
    try:
        _, ok, _ = _policy_iteration(mdp, np.ones(num, dtype=bool), d, policy, 1.0,
                                     maximise=True, tol=1e-12, max_iter=100)
    except SolverError:
        return None
    if not ok or not np.all(np.isfinite(d)):
        return None
    return np.maximum(d, 0.0)


def _propagated_lower(game: JointStateGraph, L: NDArray[np.float64],
                      red_prob: NDArray[np.float64], short: dict, scale: float,
                      layers: range) -> NDArray[np.float64] | None:
    """The least lowering D >= 0 that absorbs each action's own shortfall.

    Lowering L by D changes the residual sum of blue's action j at s by
    :math:`D(s) - \\gamma \\sum_r \\hat x_r D(n_{rj})`, so D must satisfy
    :math:`D(s) \\ge t_j(s) + \\gamma \\sum_r \\hat x_r D(n_{rj})` for every j, with
    :math:`t_j = ({\\rm margin}_j - S_j + {\\rm scale} \\cdot {\\rm margin}_j) / \\sum_r x_r`
    (negative where the action passes with room to spare), plus one unit in the last place
    of the successors' values (the lowered values are L minus a multiple of that unit,
    :func:`_lowered`; a wait's own unit cancels): the value of the MDP in which
    blue maximises the shortfalls against red's x, block by block from ammo 0
    (:func:`_least_fixed_point`). Unlike a relative lowering, it moves a state only as far as its
    own shortfall and its successors' need, however small the failing action's cost. None
    where it has no finite solution; the check that follows decides.
    """
    gamma = game.model.discount
    P = game.num_positions
    ptr, nxt = game.act_ptr, game.act_next
    pos = np.repeat(np.arange(P), np.diff(ptr))
    loop = nxt == pos
    D = np.zeros(red_prob.shape[:3])
    for a in layers:
        for k in range(game.num_graphs):
            rows = list(game.red_rows(k, a))
            X = red_prob[a, k][:, rows]
            tot = X.sum(axis=1)
            if not np.all(tot > 0):
                return None
            xh = (X / tot[:, None])[pos]
            base = (short[(a, k)][:, 0] + scale * short[(a, k)][:, 1]) / tot[pos]
            stay = np.zeros(base.size)
            for i, r in enumerate(rows):
                ulp = np.spacing(L[a - 1 if r != k else a, r, nxt])
                if r == k:
                    stay = gamma * xh[:, i]
                    base += np.where(loop, 0.0, xh[:, i] * ulp)
                else:  # (layer a - 1 is moved only if it is in ``layers``)
                    base += gamma * xh[:, i] * D[a - 1, r, nxt] + xh[:, i] * ulp
            act = np.flatnonzero(pos != game.terminal)
            inner = stay[act] > 0
            d = _least_fixed_point(pos[act], base[act], np.flatnonzero(inner),
                                   nxt[act][inner], stay[act][inner], P)
            if d is None:
                return None
            D[a, k] = d
    return D


def _propagated_upper(game: JointStateGraph, U: NDArray[np.float64], blue_ptr, blue_act,
                      blue_prob, rows: dict, scale: float,
                      layers: range) -> NDArray[np.float64] | None:
    """The least raise D >= 0 that absorbs each red move's own excess.

    Raising U by D changes the residual sum of red's move r at s by
    :math:`\\gamma \\sum_j \\hat y_j D(n_{rj}) - D(s)`, so D must satisfy
    :math:`D(s) \\ge t_r(s) + \\gamma \\sum_j \\hat y_j D(n_{rj})` for every r, with
    :math:`t_r = (S_r + {\\rm margin}_r (1 + {\\rm scale})) / \\sum_j y_j` plus two units
    in the last place of the successors' values (:func:`_raised`; a wait's own units
    cancel): the value of
    red's optimal-stopping problem against blue's y with the excesses as rewards, block by
    block from ammo 0 (:func:`_least_fixed_point`). It generalises the relative raise
    (rewards proportional to the stage costs) and the raise along the steps to the goal
    (rewards of 1), and it moves a state only as far as its own excess and its successors'
    need. None where it has no finite solution.
    """
    gamma = game.model.discount
    P = game.num_positions
    D = np.zeros((game.num_ammo, game.num_graphs, P))
    for a in layers:
        for k in range(game.num_graphs):
            s0 = game.flat_index(a, k, 0)
            lo, hi = int(blue_ptr[s0]), int(blue_ptr[s0 + P])
            seg = blue_ptr[s0:s0 + P + 1] - lo
            act, q = blue_act[lo:hi], blue_prob[lo:hi]
            pe = np.repeat(np.arange(P), np.diff(seg))
            qn = game.act_next[act]
            tot = segment_sum(q, seg)
            if not np.all(tot > 0):
                return None
            yh = q / tot[pe]
            R = rows[(a, k)]
            t = (R[:, :, 0] + scale * R[:, :, 1]) / tot[:, None]
            moves = list(game.red_rows(k, a))
            own = qn == pe
            fixed = np.full(P, -np.inf)
            for i, r in enumerate(moves):
                ulp = 2.0 * yh * np.spacing(U[a - 1 if r != k else a, r, qn])
                if r != k:
                    below = D[a - 1, r, qn]  # (moved only if layer a - 1 is in ``layers``)
                    fixed = np.maximum(fixed, t[:, i] + segment_sum(gamma * yh * below + ulp,
                                                                    seg))
                else:
                    t[:, i] += segment_sum(np.where(own, 0.0, ulp), seg)
            ik = moves.index(k)
            live = np.flatnonzero(np.arange(P) != game.terminal)
            # choices: red stops (switches; the best row) or stays, with blue's entries inside
            stops = live if len(moves) > 1 else live[:0]
            owner = np.concatenate([stops, live])
            b = np.concatenate([fixed[stops], t[live, ik]])
            keep = pe != game.terminal
            slot = np.searchsorted(live, pe[keep]) + stops.size
            d = _least_fixed_point(owner, b, slot, qn[keep], gamma * yh[keep], P)
            if d is None:
                return None
            D[a, k] = d
    return D


def _amounts(game: JointStateGraph, miss: NDArray, need: NDArray, scale: float
             ) -> tuple[float, float]:
    """The relative and absolute widening (eps, c) for the deficits ``miss``."""
    gamma = game.model.discount
    finite = np.isfinite(need)
    eps = 2.0 * scale * float(need[finite].max(initial=0.0))
    free = ~finite & (miss > 0)
    c = 0.0
    if free.any() and gamma < 1.0:
        c = 2.0 * scale * float(miss[free].max()) / (1.0 - gamma)
    return eps, c
