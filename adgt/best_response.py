"""Exact best responses to a stationary strategy, by policy iteration.

Against a fixed strategy of one player, the other faces a Markov decision process (red
maximises, blue minimises). It is block-triangular: from block :math:`(\\alpha, k)` (the P
positions at ammo :math:`\\alpha` on graph k) a play stays in the block (red stays) or enters
layer :math:`\\alpha - 1` (red switches), so the MDP is solved as :math:`(\\alpha_{max} + 1) K`
independent P-state MDPs from ammo 0 up, each seeing the values of the layer below as known
rewards (the decomposition of the solver). Each block is solved by Howard's policy iteration
(compiled loops, :mod:`adgt._evaluation_kernels`) with exact evaluations: a direct solve for
red (by strongly connected components, :func:`adgt._markov._csr_solve`: the systems are
triangular up to components of one or two states; sparse LU where one is large); for blue,
whose actions have one successor in the block at most (red stays or not), by solving along
the policy's functional graph (each path back from its end or its cycle). A finite algorithm
whose final values are those of the returned deterministic strategy, exact up to the linear
solves.

An action replaces the current one only if it improves its Q value by more than
``tol * max(1, |Q|)``; the reported ``residual`` is the sup norm of :math:`T^* J - J`, the
Bellman optimality residual (the largest over the blocks; ``num_iter`` counts the evaluations
of all blocks). For red and :math:`\\gamma = 1`, the states from which *some* red strategy
keeps blue from the goal with positive probability (graph fixpoints per block,
:func:`adgt._markov._avoid_sets`: a switch into such a state of the layer below counts as
one) have infinite value; red's strategy there is the trapping one; elsewhere every red
strategy is proper and policy iteration applies. Blue's policy iteration starts from the
security strategy, which is proper, and stays proper (Bertsekas & Tsitsiklis, stochastic
shortest paths); a warm start (``initial=``) is made proper block by block first.

The solver's bracket polish (:mod:`adgt.polish`) and the equilibrium check
(:func:`adgt.evaluation.check_equilibrium`) call :func:`red_best_response` and
:func:`blue_best_response`; values are arrays of shape ``(ammo + 1, K, P)``.

References
----------
R. A. Howard, *Dynamic Programming and Markov Processes*, 1960.
D. P. Bertsekas and J. N. Tsitsiklis, "An analysis of stochastic shortest path problems",
Math. Oper. Res. 16(3), 1991.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._markov import (
    _avoid_sets,
    _check_game,
    _csr_solve,
    _first_in_segment,
    _kernels,
    _linear_solve,
)
from .errors import ConvergenceWarning, OptionError, PolicyError, SolverError
from .policy import BluePolicy, RedPolicy, security_policy
from .state_space import JointStateGraph

if TYPE_CHECKING:  # scipy is imported where it is used: it takes about 0.25 s to import
    import scipy.sparse as sp

__all__ = ["BestResponse", "red_best_response", "blue_best_response"]


# ---------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class BestResponse:
    """An exact best response to a fixed strategy of the other player.

    Attributes
    ----------
    game : JointStateGraph
    player : {"red", "blue"}
        The responding player (red maximises, blue minimises).
    values : ndarray, shape (ammo + 1, K, P)
        The optimal expected cost against the fixed strategy (``inf`` where red can keep blue
        from the goal and :math:`\\gamma = 1`).
    policy : RedPolicy or BluePolicy
        A deterministic best-response strategy.
    num_iter : int
        Policy-iteration steps (policy evaluations), summed over the blocks.
    residual : float
        :math:`\\|T^*J - J\\|_\\infty` over the states with finite value (round-off size).
    converged : bool
        False when ``max_iter`` stopped policy iteration in some block (a ConvergenceWarning
        is issued).
    """

    game: JointStateGraph = field(repr=False)
    player: str
    values: NDArray[np.float64] = field(repr=False)
    policy: RedPolicy | BluePolicy = field(repr=False)
    num_iter: int
    residual: float
    converged: bool = True

    def value(self, state: Any = None) -> float:
        """Best-response value at a state (labels; None = start state)."""
        return float(self.values[self.game.state_index(state)])

    def to_dict(self, state: Any = None) -> dict:
        """JSON-safe summary at a state (default: the start state)."""
        return {"player": self.player, "value": _json_float(self.value(state)),
                "strategy": self.policy.strategy(state), "num_iter": int(self.num_iter),
                "residual": float(self.residual), "converged": bool(self.converged)}


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# ---------------------------------------------------------------------- block MDPs
@dataclass
class _MDP:
    """The MDP of one block (alpha, k): choices in CSR form over the block's states.

    ``indptr``, ``indices``, ``data``: the canonical CSR rows (sorted, no duplicates) of the
    choices' transition probabilities to the ``num_states`` states; ``r`` the choices'
    rewards; ``cptr`` the choices of each state; ``label`` a choice's next graph (red) or
    global action (blue); ``single``: every choice has at most one successor (blue's blocks).
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    data: NDArray[np.float64]
    num_states: int
    r: NDArray[np.float64]
    cptr: NDArray[np.int64]
    label: NDArray[np.int64]
    single: bool = False

    @property
    def Tc(self) -> sp.csr_matrix:
        """The choices' transition matrix, shape (choices, states)."""
        import scipy.sparse as sp

        return sp.csr_matrix((self.data, self.indices, self.indptr),
                             shape=(self.indptr.size - 1, self.num_states))


#: Blue's warm start treats a state as leaving its block only if red switches there with at
#: least this probability (a smaller exit gives a nearly singular evaluation).
_EXIT_MIN = 1e-6


def _blocks(game: JointStateGraph):
    """The blocks ``(alpha, k)`` in solving order: block (alpha, k) moves only inside itself
    (red stays) or into layer ``alpha - 1`` (red switches, spending one ammo)."""
    return itertools.product(range(game.num_ammo), range(game.num_graphs))


def _red_block(game: JointStateGraph, a: int, k: int, seg: NDArray[np.int64],
               nxt_e: NDArray[np.int64], y_e: NDArray[np.float64], c_e: NDArray[np.float64],
               J: NDArray[np.float64], gamma: float) -> _MDP:
    """Red's MDP on block (a, k) against blue's entries ``(nxt_e, y_e, c_e)`` there (next
    position, probability, cost; position p's are ``seg[p]:seg[p + 1]``).

    States: the P positions, then two exits, ``P`` (the known finite value of layer a - 1,
    folded into the choice's reward) and ``P + 1`` (a switch with positive probability of an
    infinite value of layer a - 1, :math:`\\gamma = 1`: red keeps blue from the goal).
    Choices of position p: ``p * m + i`` for red's i-th move ``game.red_rows(k, a)[i]``.
    Compiled (:func:`adgt._evaluation_kernels.red_block`); two entries of a position with the
    same next position are one transition, their probabilities summed.
    """
    P = game.num_positions
    moves = np.asarray(game.red_rows(k, a), dtype=np.int64)
    Jprev = J[a - 1] if a > 0 else J[0]
    seg = np.ascontiguousarray(seg, dtype=np.int64)
    indptr, indices, data, r = _kernels().red_block(
        seg, np.ascontiguousarray(nxt_e, dtype=np.int64), np.ascontiguousarray(y_e),
        np.ascontiguousarray(c_e), moves, k, Jprev, gamma, P)
    m = moves.size
    cptr = np.concatenate([np.arange(P) * m, [P * m, P * m + 1, P * m + 2]]).astype(np.int64)
    label = np.concatenate([np.tile(moves, P), [k, k]])
    return _MDP(indptr, indices, data, P + 2, r, cptr, label)


def _blue_block(game: JointStateGraph, x: NDArray[np.float64], a: int, k: int,
                J: NDArray[np.float64], gamma: float) -> _MDP:
    """Blue's MDP on block (a, k) against red's probabilities ``x`` there, shape (P, K).

    The choices of position p are its joint actions (``game.act_ptr``, global action
    indices): red's stay (probability ``x[p, k]``) keeps the block, a switch ends it with the
    known value of layer a - 1, folded into the reward (once per block: it does not depend
    on blue's policy).
    """
    x = np.ascontiguousarray(x)
    r, ptr, ind, dat = _kernels().blue_block(game.act_ptr, game.act_next, game.act_cost, x,
                                             J[a - 1] if a > 0 else J[0], k, gamma, a > 0)
    return _MDP(ptr, ind, dat, game.num_positions, r, game.act_ptr, np.arange(ptr.size - 1),
                single=True)


def _proper_start(mdp: _MDP, policy: NDArray[np.int64], fallback: NDArray[np.int64],
                  exits: NDArray[np.bool_]) -> NDArray[np.int64]:
    """A proper blue start on a block (:math:`\\gamma = 1`): ``policy`` where it surely
    leaves the block (reaches ``exits``: the goal or a red switch), ``fallback`` elsewhere.

    A state that leaves surely under ``policy`` only passes through such states, and the
    fallback (the security strategy) reaches the goal against every red strategy, so the
    combination leaves surely from every state: its evaluation is non-singular.
    """
    cptr = np.arange(policy.size + 1)
    for _ in range(2):
        lo, n = mdp.indptr[policy], np.diff(mdp.indptr)[policy]  # the policy's rows of Tc
        ptr = np.zeros(policy.size + 1, dtype=np.int64)
        np.cumsum(n, out=ptr[1:])
        at = np.repeat(lo - ptr[:-1], n) + np.arange(ptr[-1])
        _, sure, _ = _avoid_sets((ptr, mdp.indices[at], mdp.data[at]), cptr, exits)
        if sure.all():
            return policy
        policy = np.where(sure, policy, fallback)
    return fallback.copy()  # pragma: no cover - the argument above rules it out


def _policy_iteration(mdp: _MDP, free: NDArray[np.bool_], J: NDArray[np.float64],
                      policy: NDArray[np.int64], gamma: float, maximise: bool, tol: float,
                      max_iter: int) -> tuple[int, bool, float]:
    """Howard's policy iteration on the states ``free`` (J holds the others); in place.

    ``policy`` holds a choice for every state of the block (the others' rows of the
    evaluation are identity rows, so it may be anything there). Each step evaluates the
    policy (:func:`_csr_solve`; for an MDP whose choices have one successor at most, ``mdp.single``,
    by solving along the policy's functional graph), then, state by state, takes the first
    choice of best Q value if it improves on the current one by more than
    ``tol * max(|Q|, 1e-300)`` (compiled: :mod:`adgt._evaluation_kernels`). Returns the
    steps, whether it converged, and the Bellman optimality residual
    :math:`\\|T^*J - J\\|_\\infty` over ``free`` of the last values.
    """
    if not free.any():
        return 0, True, 0.0
    kern = _kernels()
    ptr, ind, dat, cptr = mdp.indptr, mdp.indices, mdp.data, mdp.cptr
    free = np.ascontiguousarray(free, dtype=np.bool_)
    if mdp.single:
        it, status, res = kern.functional_iteration(ptr, ind, dat, mdp.r, cptr, J, gamma, free,
                                                    policy, maximise, tol, max_iter)
        _raise_status(status)
        return it, status == 0, float(res)
    n = free.size
    canonical = _is_canonical(ptr, ind)  # then so is every system (no sum of duplicates)
    it, ok, res = 0, False, 0.0
    while it < max_iter:
        it += 1
        Aptr, Aind, Adat = kern.system(ptr, ind, dat, policy, free, gamma)
        b = np.where(free, mdp.r[policy], J)
        if n > 1 and canonical:  # (what _linear_solve would do with the csr_matrix of these)
            J[:] = _csr_solve(Adat, Aind, Aptr, b, free, J)
        else:
            import scipy.sparse as sp

            J[:] = _linear_solve(sp.csr_matrix((Adat, Aind, Aptr), shape=(n, n)), b, free, J)
        changed, res = kern.improve(ptr, ind, dat, mdp.r, cptr, J, gamma, free, policy,
                                    maximise, tol)
        if changed == 0:
            ok = True
            break
    return it, ok, float(res)


def _is_canonical(indptr: NDArray, indices: NDArray) -> bool:
    """Whether every CSR row has strictly increasing column indices (scipy's canonical
    format: sorted, no duplicates)."""
    up = np.diff(indices) > 0
    ends = indptr[1:-1] - 1  # the steps from one row's last entry to the next row's first
    up[ends[(ends >= 0) & (ends < up.size)]] = True
    return bool(up.all())


def _raise_status(status: int) -> None:
    """SolverError for the failures of the compiled functional iterations (status 2, 3)."""
    if status == 2:
        raise SolverError("evaluation: singular linear system (a policy that never "
                          "leaves its block)")
    if status == 3:
        raise SolverError("evaluation: the linear solve returned non-finite values")


def _check_options(tol: float, max_iter: int) -> None:
    if not (isinstance(tol, float | int) and 0 <= tol < 1):
        raise OptionError(f"tol: must be a number in [0, 1), got {tol!r}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise OptionError(f"max_iter: must be an integer >= 1, got {max_iter!r}")



def _start_choices(game: JointStateGraph, initial: Any, player: str) -> NDArray[np.int64]:
    """The most probable action (blue) or next graph (red) of a warm start at every state,
    shape (ammo + 1, K, P); the first one on ties."""
    _check_game(game, initial)
    shape = (game.num_ammo, game.num_graphs, game.num_positions)
    if player == "red":
        if not isinstance(initial, RedPolicy):
            raise PolicyError("initial: red's warm start must be a RedPolicy")
        return np.argmax(initial.prob, axis=3)
    if not isinstance(initial, BluePolicy):
        raise PolicyError("initial: blue's warm start must be a BluePolicy")
    s_of = np.repeat(np.arange(game.num_states), np.diff(initial.ptr))
    best = np.maximum.reduceat(initial.prob, initial.ptr[:-1])
    first = _first_in_segment(initial.prob == best[s_of], initial.ptr)
    return initial.act[first].reshape(shape)


def red_best_response(game: JointStateGraph, blue: BluePolicy, *, tol: float = 1e-12,
                      max_iter: int = 1000, initial: RedPolicy | None = None) -> BestResponse:
    """Red's exact best response (cost maximiser) to a stationary blue strategy.

    Solved block by block (see :func:`blue_best_response`); in each block red's choice is to
    stay (the block's own states) or to switch (the known values of layer ``alpha - 1``).

    Parameters
    ----------
    game : JointStateGraph
    blue : BluePolicy
    tol : float
        Relative improvement below which policy iteration keeps the current action.
    max_iter : int
        Maximum policy-iteration steps per block.
    initial : RedPolicy, optional
        Warm start of policy iteration (its most probable move at every state, e.g. an
        earlier best response); default: never switch. Every start is valid (where red
        cannot keep blue from the goal, all of red's strategies are proper).

    Returns
    -------
    BestResponse
        ``values`` is the worst-case cost of ``blue`` at every state.

    Examples
    --------
    >>> import adgt
    >>> from adgt.policy import security_policy
    >>> game = adgt.JointStateGraph.from_model(adgt.load_model("models/two-branches.yaml"))
    >>> round(red_best_response(game, security_policy(game)).value(), 6)
    9.0
    """
    _check_game(game, blue)
    _check_options(tol, max_iter)
    start = None if initial is None else _start_choices(game, initial, "red")
    gamma = game.model.discount
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    J = np.zeros((A1, K, P))
    choice = np.empty((A1, K, P), dtype=np.int64)
    nxt_all, cost_all = game.act_next[blue.act], blue.entry_cost
    target = np.zeros(P + 2, dtype=bool)
    target[[game.terminal, P]] = True
    block = np.arange(P + 2) < P
    num_iter, ok, res = 0, True, 0.0
    for a, k in _blocks(game):
        s0 = game.flat_index(a, k, 0)
        lo, hi = blue.ptr[s0], blue.ptr[s0 + P]
        mdp = _red_block(game, a, k, blue.ptr[s0:s0 + P + 1] - lo, nxt_all[lo:hi],
                         blue.prob[lo:hi], cost_all[lo:hi], J, gamma)
        _, sure, trap = _avoid_sets((mdp.indptr, mdp.indices, mdp.data), mdp.cptr, target)
        moves = np.asarray(game.red_rows(k, a))
        where = np.full(K, -1)
        where[moves] = np.arange(moves.size)
        i = where[k] if start is None else np.where(where[start[a, k]] >= 0,
                                                    where[start[a, k]], where[k])
        policy = np.concatenate([np.arange(P) * moves.size + i, mdp.cptr[P:P + 2]])
        Jb = np.zeros(P + 2)
        n, ok_b, res_b = _policy_iteration(mdp, sure & ~target & block, Jb, policy, gamma,
                                           True, tol, max_iter)
        rest = ~sure & block
        if rest.any():
            if gamma >= 1.0:
                Jb[rest] = np.inf
                policy[rest] = trap[rest]
            else:
                # the states of ``sure`` never reach ``rest``: their residual stands
                n2, ok2, res2 = _policy_iteration(mdp, rest, Jb, policy, gamma, True, tol,
                                                  max_iter)
                n, ok_b, res_b = n + n2, ok_b and ok2, max(res_b, res2)
        num_iter, ok = num_iter + n, ok and ok_b
        res = max(res, res_b)
        J[a, k] = Jb[:P]
        choice[a, k] = mdp.label[policy[:P]]
    return _best_response(game, "red", J, choice, num_iter, res, ok)


def blue_best_response(game: JointStateGraph, red: RedPolicy, *, tol: float = 1e-12,
                       max_iter: int = 1000, initial: BluePolicy | None = None
                       ) -> BestResponse:
    """Blue's exact best response (cost minimiser) to a stationary red strategy.

    The MDP is solved block by block: block (alpha, k) (the P positions at ammo alpha on
    graph k) moves only inside itself (red stays) or into layer ``alpha - 1`` (red switches),
    so the blocks are independent P-state MDPs solved from ammo 0 up, each seeing the values
    of the layer below as known rewards. Policy iteration starts from the security strategy
    (proper: it reaches the goal against every red strategy), so every evaluation is
    non-singular, also for :math:`\\gamma = 1`.

    Parameters
    ----------
    game : JointStateGraph
    red : RedPolicy
    tol, max_iter
        As :func:`red_best_response` (``max_iter`` per block).
    initial : BluePolicy, optional
        Warm start (its most probable action at every state, e.g. the best response to an
        earlier red strategy) instead of the security strategy. For :math:`\\gamma = 1` a
        state from which the start does not surely leave its block (reach the goal, or a
        state where red switches with probability at least 1e-6) takes the security action,
        which keeps every evaluation non-singular.

    Returns
    -------
    BestResponse
        As :func:`red_best_response`; ``num_iter`` is summed over the blocks, ``residual``
        is the largest over them.
    """
    _check_game(game, red)
    _check_options(tol, max_iter)
    start = None if initial is None else _start_choices(game, initial, "blue")
    gamma = game.model.discount
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    sec = None
    if start is None or gamma >= 1.0:
        sec = security_policy(game).act.reshape(A1, K, P)  # deterministic: one entry a state
    J = np.zeros((A1, K, P))
    choice = np.empty((A1, K, P), dtype=np.int64)
    target = np.zeros(P, dtype=bool)
    target[game.terminal] = True
    num_iter, ok, res = 0, True, 0.0
    free = ~target
    kern = _kernels()
    for a, k in _blocks(game):
        x = red.prob[a, k]
        Jb = np.zeros(P)
        policy = sec[a, k].copy() if start is None else start[a, k].copy()
        status = 4
        if start is None or gamma < 1.0:  # block and iteration in one compiled call
            x = np.ascontiguousarray(x)
            n, status, res_b = kern.blue_iteration(game.act_ptr, game.act_next, game.act_cost,
                                                   x, J[a - 1] if a > 0 else J[0], k, gamma,
                                                   a > 0, free, policy, Jb, tol, max_iter)
            _raise_status(status)
            ok_b, res_b = status == 0, float(res_b)
        if status == 4:  # a proper start to be made first, or a foreign start choice
            mdp = _blue_block(game, x, a, k, J, gamma)
            if start is not None and gamma >= 1.0:
                exits = target | (x[:, k] <= 1.0 - _EXIT_MIN)
                policy = _proper_start(mdp, policy, sec[a, k], exits)
            n, ok_b, res_b = _policy_iteration(mdp, free, Jb, policy, gamma, False, tol,
                                               max_iter)
        num_iter, ok, res = num_iter + n, ok and ok_b, max(res, res_b)
        J[a, k] = Jb
        choice[a, k] = policy
    return _best_response(game, "blue", J, choice, num_iter, res, ok)


def _best_response(game: JointStateGraph, player: str, J: NDArray[np.float64],
                   choice: NDArray[np.int64], num_iter: int, res: float,
                   ok: bool) -> BestResponse:
    """The result: ``choice`` is red's next graph or blue's global action at every state."""
    if not ok:
        warnings.warn(f"{player} best response: policy iteration stopped at max_iter "
                      f"({num_iter} steps), residual {res:.3g}", ConvergenceWarning,
                      stacklevel=3)
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    J[:, :, game.terminal] = 0.0
    if player == "red":
        choice[:, :, game.terminal] = np.arange(K)[None, :]
        prob = np.zeros((A1, K, P, K))
        np.put_along_axis(prob, choice[..., None], 1.0, axis=3)
        pol: RedPolicy | BluePolicy = RedPolicy(game, prob, name="best-response")
    else:
        S = game.num_states
        pol = BluePolicy(game, np.arange(S + 1), choice.ravel(), np.ones(S),
                         name="best-response")
    return BestResponse(game=game, player=player, values=J, policy=pol, num_iter=num_iter,
                        residual=res, converged=ok)
