"""Bracket polish: exact best responses and strategy iteration on a certified bracket.

For *any* stationary blue strategy y, red's best-response value :math:`J^{max}_y` bounds
:math:`V^*` from above, and for any red strategy x blue's best response :math:`J^{min}_x`
bounds it from below; both are MDP solutions (:mod:`adgt.best_response`). :func:`polish_bracket`
starts from the strategies value iteration returned and takes Hoffman-Karp steps on both
sides (red's stage-game strategies at L, blue's at U, then the other player's exact best
response). Every candidate is floating point, so it enters the bracket only after
:mod:`adgt.certify` has proved it (lowered/raised by the round-off it needs).

References
----------
A. J. Hoffman and R. M. Karp, "On nonterminating stochastic games", Management Sci. 12(5), 1966.
"""

from __future__ import annotations

import warnings
import weakref
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ._brackets import relative_gap, strategy_arrays, strategy_policies, value_floor
from .best_response import blue_best_response, red_best_response
from .certify import Verification, inflate_lower, inflate_upper, verify_bracket
from .errors import ConvergenceWarning, SolverError
from .matrix_games import BlockSolver
from .matrix_games.exact import undominated_factored
from .result import SolveResult
from .stage_games import kept_csr, value_rows
from .state_space import JointStateGraph

__all__ = ["polish_bracket", "POLISH_MODES", "POLISH_ROUNDS", "POLISH_PROGRESS", "POLISH_TARGET",
           "STRATEGY_ITERATION_ROUNDS", "BEST_RESPONSE_TOL"]

#: What ``solve(polish=...)`` may ask of the polish besides True/False/None. ``"tol"`` (what
#: True and the default mean): only the work the tolerance asks, i.e. the returned strategies'
#: own best responses (their exploitability, one pair of MDP solves) and, where value iteration
#: stalled, strategy iteration until the bracket meets ``tol``. ``"full"``: the rounds below
#: after a converged value iteration and strategy iteration to round-off after a stalled one,
#: which take the bracket to about 1e-12 relative (``adgt solve --tight``).
POLISH_MODES = ("tol", "full")

#: The rounds of :func:`polish_bracket` after value iteration closed (round 0 skipped): at
#: most ``POLISH_ROUNDS``; the next runs only while the last shrank the summed relative widths
#: to at most ``POLISH_PROGRESS`` of what they were (by a tenth) and some state's relative
#: width is still above ``POLISH_TARGET``. Progress by a tenth, not a halving, because a slow
#: round can come before fast ones (on the 14x14 grid the first shrinks the widths to 0.81 of
#: what they were, the next two to 0.43 and 0.33).
POLISH_ROUNDS = 10
POLISH_PROGRESS = 0.9
POLISH_TARGET = 1e-11

#: Strategy-iteration rounds of :func:`polish_bracket` when value iteration did not close.
STRATEGY_ITERATION_ROUNDS = 30

#: Checks of one merge of a candidate with the bracket (:func:`_try_candidate`): each one that
#: fails hands the failing states to the candidate (usually one or two suffice).
MERGE_TRIES = 8


def _stage_strategies(res: SolveResult, V: NDArray[np.float64], L: NDArray[np.float64],
                      U: NDArray[np.float64], warm: dict) -> dict:
    """Both players' stage-game strategies at the values V (exact backend), each stage game
    restricted to the columns that the certified bracket ``L <= V* <= U`` does not prove
    strictly dominated (the rule of :func:`~adgt.stage_games.undominated_columns`).

    The strategies are candidates (the polish proves whatever it keeps), so the restriction
    needs no proof; it is the stage game at V whenever V lies in the bracket (a dropped
    column is then worse for blue than the reference column in every row), and it makes the
    games smaller. ``warm`` maps each block ``(alpha, k)`` to its columns, CSR pointer and
    final bases of the previous call (updated in place): the next round starts from them.
    """
    game = res.game
    bs = BlockSolver("exact")
    gamma = game.model.discount

    def blocks():
        for a in range(game.num_ammo):
            for k in range(game.num_graphs):
                last = warm.get((a, k))
                if last is None:  # every column, no basis yet
                    cols, cptr, basis = np.arange(game.num_actions), game.act_ptr, None
                else:  # the bracket only narrowed: re-pruning the kept columns gives the
                    cols, cptr, basis = last  # same mask (as shapley._prune_kept)
                keep = undominated_factored(cptr, game.act_next[cols], game.act_cost[cols, k],
                                            value_rows(game, L, k, a),
                                            value_rows(game, U, k, a), gamma)
                pos, ptr = kept_csr(keep, cptr)
                idx = cols[pos]
                start = None if basis is None else basis.moved(cols, cptr, idx, ptr)
                sol = bs.solve_factored(value_rows(game, V, k, a), game.act_next[idx],
                                        game.act_cost[idx, k], gamma, ptr, start)
                warm[(a, k)] = idx, ptr, sol.warm
                yield game.red_rows(k, a), sol.x, (idx, sol.y)

    return strategy_arrays(game, blocks())


#: Policy iteration of the polish switches action on any improvement above this (relative):
#: a few units of round-off, so that near-ties (e.g. waiting at 1e-9 per step) are resolved.
BEST_RESPONSE_TOL = 1e-15


def _best_responses(res: SolveResult, strategies: dict | None, warm: tuple | None):
    """``((J^min_x, J^max_y), (blue's, red's best-response policy))`` of the given strategies
    (exact MDP solutions), or None. ``strategies``: None for ``res``'s own (already checked
    when ``res`` was built). ``warm``: the previous round's best-response policies, policy
    iteration's starting point (blue's is made proper per block where needed)."""
    pol = (strategy_policies(res.game, **strategies) if strategies is not None
           else {"blue": res.blue, "red": res.red})
    blue, red = pol["blue"], pol["red"]
    b0, r0 = warm if warm is not None else (None, None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        try:
            rbr = red_best_response(res.game, blue, tol=BEST_RESPONSE_TOL, initial=r0)
            bbr = blue_best_response(res.game, red, tol=BEST_RESPONSE_TOL, initial=b0)
        except SolverError:
            return None
    return (bbr.values, rbr.values), (bbr.policy, rbr.policy)


def _responses(res: SolveResult, policies: tuple) -> tuple | None:
    """The best-response policies ``(blue's, red's)`` of a round as a candidate strategy pair
    and their own best responses' values, or None.

    Where value iteration stalled and the stage strategies at the midpoint do not close the
    bracket, the exact best responses often do: a stage game whose payoffs tie to the last
    bits (waiting one more step at 1e-9 next to values of 1e9) can mix in a move that red
    exploits, while blue's best response, evaluated exactly over the whole horizon, does not.
    The merge keeps each state's better bound, so a red best response that mixes too little
    costs nothing.
    """
    blue, red = policies
    strategies = {"red_prob": red.prob, "blue_ptr": blue.ptr, "blue_act": blue.act,
                  "blue_prob": blue.prob}
    out = _best_responses(res, strategies, policies)
    return None if out is None else (strategies, out[0])


def _accepted(res: SolveResult, out: tuple) -> tuple:
    """``(L, U, strategies, whole, proof)`` of a candidate :func:`_try_candidate` accepted,
    the proof copying what was just checked before anything else runs."""
    L, U, cur, whole, ver = out
    return L, U, cur, whole, _Proof.of(res.game, ver, L, U, cur)


def _merge_blue(old: dict, new: dict, take: NDArray[np.bool_]) -> dict:
    """Blue CSR strategy taking ``new`` at the flat states ``take`` and ``old`` elsewhere."""
    n_old, n_new = np.diff(old["blue_ptr"]), np.diff(new["blue_ptr"])
    counts = np.where(take, n_new, n_old)
    ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    sel_old = np.repeat(~take, n_old)
    sel_new = np.repeat(take, n_new)
    state_old = np.repeat(np.arange(take.size), n_old)[sel_old]
    state_new = np.repeat(np.arange(take.size), n_new)[sel_new]
    state = np.concatenate([state_old, state_new])
    order = np.argsort(state, kind="stable")
    act = np.concatenate([old["blue_act"][sel_old], new["blue_act"][sel_new]])[order]
    prob = np.concatenate([old["blue_prob"][sel_old], new["blue_prob"][sel_new]])[order]
    return {"blue_ptr": ptr, "blue_act": act, "blue_prob": prob}


def _current(res: SolveResult) -> dict:
    return {"red_prob": res.red_prob, "blue_ptr": res.blue_ptr, "blue_act": res.blue_act,
            "blue_prob": res.blue_prob}


@dataclass(frozen=True, eq=False)
class _Proof:
    """A :func:`~adgt.certify.verify_bracket` outcome and copies of exactly what it checked.

    ``arrays``: copies of ``(L, U, red_prob, blue_ptr, blue_act, blue_prob)`` taken right
    after the check, so that a later in-place change of the originals cannot go unnoticed
    (about 12 doubles per state, one record at a time).
    """

    game: JointStateGraph
    arrays: tuple
    verification: Verification

    @classmethod
    def of(cls, game: JointStateGraph, ver: Verification, L, U, strategies: dict) -> _Proof:
        return cls(game, tuple(np.array(a, copy=True) for a in (L, U, *_ordered(strategies))),
                   ver)


def _ordered(strategies: dict) -> tuple:
    return tuple(strategies[k] for k in ("red_prob", "blue_ptr", "blue_act", "blue_prob"))


def _same_bits(a, b) -> bool:
    """Whether two arrays are equal bit for bit (dtype, shape and every byte)."""
    a, b = np.asarray(a), np.asarray(b)
    return (a.dtype == b.dtype and a.shape == b.shape
            and np.array_equal(np.ascontiguousarray(a).reshape(-1).view(np.uint8),
                               np.ascontiguousarray(b).reshape(-1).view(np.uint8)))


#: The polish's verification of each result it returned (one entry per result, dropped with it).
_PROOFS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def take_proof(res: SolveResult) -> Verification | None:
    """The verification :func:`polish_bracket` computed for exactly ``res``'s bracket, or None.

    The check of a bracket is a deterministic function of the game and the six arrays
    (``v_lower``, ``v_upper`` and the strategies' ``red_prob``, ``blue_ptr``, ``blue_act``,
    ``blue_prob``): the same inputs give the same outcome. So a check need not be repeated
    when its record is for this very result object, on the same game object, and each array
    is bit for bit the copy taken when it was checked. Anything else (another result, an
    array replaced or changed in place, a result that went through pickling) returns None:
    check again. The record is removed (used once).
    """
    rec = _PROOFS.pop(res, None)
    if rec is None or rec.game is not res.game:
        return None
    now = (res.v_lower, res.v_upper, *_ordered(_current(res)))
    if not all(_same_bits(a, b) for a, b in zip(rec.arrays, now, strict=True)):
        return None
    return rec.verification


def _try_candidate(res: SolveResult, L, U, cur: dict, cand: dict, values) -> tuple | None:
    """Combine a candidate (strategies and their best-response values) with the bracket.

    The candidate's values are lowered/raised until proved for its own strategies
    (:func:`~adgt.certify.inflate_lower`, :func:`~adgt.certify.inflate_upper`); then, state by
    state, the better of the old and the new bound is kept together with the strategy that
    proves it, and the combination is verified as a whole. Returns ``(L, U, strategies,
    whole, ver)`` or None when nothing was proved (``whole``: the candidate won everywhere;
    ``ver``: the :class:`~adgt.certify.Verification` of exactly the returned arrays).
    """
    game = res.game
    lo, up = values
    lo = np.where(np.isfinite(lo), lo, 0.0)
    lo[:, :, game.terminal] = 0.0
    up = up.copy()
    up[:, :, game.terminal] = 0.0
    Lc, lok = inflate_lower(game, lo, cand["red_prob"])
    finite = np.all(np.isfinite(up))
    Uc, uok = (inflate_upper(game, up, cand["blue_ptr"], cand["blue_act"], cand["blue_prob"])
               if finite else (up, np.zeros(up.shape, dtype=bool)))
    useL, useU = lok.all(), uok.all()
    if not (useL or useU):
        return None
    takeL = (Lc > L) if useL else np.zeros(L.shape, dtype=bool)
    takeU = (Uc < U) if useU else np.zeros(U.shape, dtype=bool)
    if not (takeL.any() or takeU.any()):
        return None
    for _ in range(MERGE_TRIES):
        newL = np.where(takeL, Lc, L)
        newU = np.where(takeU, Uc, U)
        red = np.where(takeL[..., None], cand["red_prob"], cur["red_prob"])
        blue = _merge_blue(cur, cand, takeU.ravel())
        strat = {"red_prob": red, **blue}
        ver = verify_bracket(game, newL, newU, red, blue["blue_ptr"], blue["blue_act"],
                             blue["blue_prob"])
        if ver.ok or ver.structure:
            break
        # a state that keeps the old bound fails where that bound was not proved by the old
        # strategy alone (value iteration's last strategies need not prove its bracket) or
        # by round-off: it takes the candidate's, which its own strategy proves everywhere
        moreL = useL & ~ver.lower_ok & ~takeL
        moreU = useU & ~ver.upper_ok & ~takeU
        if not (moreL.any() or moreU.any()):
            break
        takeL, takeU = takeL | moreL, takeU | moreU
    if not ver.ok or np.any(newL > newU):
        return None
    whole = bool(takeL.all() and takeU.all())
    return newL, newU, strat, whole, ver


def polish_bracket(res: SolveResult, *, rounds: int = 3, progress: float = 0.5,
                   target: float = 1e-15, from_strategies: bool = True) -> SolveResult:
    """Tighten a certified bracket with exact best responses and strategy iteration.

    For *any* stationary blue strategy y, red's best-response value :math:`J^{max}_y` bounds
    :math:`V^*` from above, and for any red strategy x blue's best response :math:`J^{min}_x`
    bounds it from below; both are MDP solutions (policy iteration with sparse linear
    solves, :mod:`adgt.best_response`). Round 0 uses the returned strategies, so the bracket
    becomes their exploitability. Each further round is a symmetric strategy-iteration step:
    both players' stage-game strategies at the midpoint of the last best-response values,
    then each player's exact best response to the other's. (Hoffman-Karp on each side alone,
    stage games at L for red and at U for blue, crawls when waiting is nearly free; the
    midpoint converges in a few rounds there.) Every candidate is floating point, so it
    enters the bracket only after :mod:`adgt.certify` has proved it (lowered/raised by the
    round-off it needs); a candidate that cannot be proved is rejected and the previous
    bracket kept. The rounds stop after the first one that does not shrink the relative
    bracket widths, summed over the states, to at most ``progress`` times what they were,
    once every state's relative width is at most ``target``, or after round ``rounds``;
    ``stage_stats["polish_rounds"]`` counts the rounds whose candidate was accepted. While
    the bracket is wider than the result's ``tol``, each round also tries its exact best
    responses themselves as a strategy pair (:func:`_responses`).

    ``from_strategies=False`` skips round 0 and starts at the stage strategies of the
    bracket's midpoint. That is the right start when value iteration has converged: its L
    and U are then fixed points of the Bellman operators of its own last strategies up to
    the tolerance, i.e. already about their best-response values, so round 0 would cost a
    pair of best responses and a check and move nothing (paper-size game: the summed widths
    6.22e-5 before and after it).
    """
    floor = value_floor(res.model)
    L, U = res.v_lower, res.v_upper
    mid_lo, mid_up = L, U
    cur = _current(res)
    raw, warm, proof = None, None, None
    own = None  # round 0's best-response values: those of ``res``'s own strategies
    accepted = 0  # rounds whose candidate entered the bracket
    stage_warm: dict = {}  # the stage games' bases, round to round
    for r in range(0 if from_strategies else 1, rounds + 1):
        gaps = relative_gap(L, U, floor)
        gap, total = float(gaps.max()), float(gaps.sum())
        if r > 0 and gap <= target:
            break
        # round 0: the returned strategies; then both players' stage strategies at the
        # midpoint of the last best responses
        cand = (cur if r == 0 else
                _stage_strategies(res, 0.5 * (mid_lo + mid_up), L, U, stage_warm))
        out_br = _best_responses(res, None if r == 0 else cand, warm)
        if out_br is None:
            break
        values, warm = out_br
        if r == 0:
            own = values
        mid_lo = np.where(np.isfinite(values[0]), values[0], L)
        mid_up = np.where(np.isfinite(values[1]), values[1], U)
        moved = False
        out = _try_candidate(res, L, U, cur, cand, values)
        if out is not None:
            proof = None  # (one record of what was checked at a time)
            L, U, cur, whole, proof = _accepted(res, out)
            moved = True
            raw = values if (r == 0 or whole) else None
        alt = (_responses(res, warm) if r > 0 and
               float(relative_gap(L, U, floor).max()) > res.tol else None)
        if alt is not None:  # not closed: the best responses themselves as a strategy pair
            out = _try_candidate(res, L, U, cur, *alt)
            if out is not None:
                proof = None
                L, U, cur, whole, proof = _accepted(res, out)
                moved = True
                raw = alt[1] if whole else None
            lo2, up2 = alt[1]
            mid_lo = np.maximum(mid_lo, np.where(np.isfinite(lo2), lo2, mid_lo))
            mid_up = np.minimum(mid_up, np.where(np.isfinite(up2), up2, mid_up))
        if not moved:
            if r > 0:
                break
            continue
        accepted += 1
        if r > 0 and float(relative_gap(L, U, floor).sum()) > progress * total:
            break  # no longer closing fast enough (summed over the states)
    if not accepted:  # the bracket is unchanged; round 0's values are still its strategies'
        return res if own is None else replace(res, best_response_values=own)
    gap = float(relative_gap(L, U, floor).max())
    out = replace(res, v_lower=L, v_upper=U, **strategy_policies(res.game, **cur), gap=gap,
                  polished=True,
                  best_response_values=raw,
                  stage_stats={**res.stage_stats, "polish_rounds": accepted})
    _PROOFS[out] = proof  # the last accepted candidate's check of these arrays (take_proof)
    return out
