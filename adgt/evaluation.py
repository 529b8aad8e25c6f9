"""Exact evaluation of stationary strategies, best responses and exploitability.

Fixed strategies (paper, eq. expectedOutcome). A pair of stationary strategies
:math:`(\\pi_{blue}, \\pi_{red})` turns the game into a Markov chain on the flat states
``s = game.flat_index(alpha, k, p)``: blue's action and red's next graph are drawn independently,
so :math:`T_{ss'} = \\sum_{p^+, k^+} \\pi_{blue}(p^+|s)\\,\\pi_{red}(k^+|s)` over the pairs that
lead to :math:`s' = (p^+, k^+, \\alpha - [k^+ \\ne k])`, and the expected discounted cost is the
solution of :math:`(I - \\gamma T) J = c` with :math:`c(s) = \\sum_{p^+} \\pi_{blue}(p^+|s)
C_k(p, p^+)` and :math:`J = 0` once every robot is at the goal.

Graph analysis first. Let B be the states that cannot reach the goal states and S1 the states
that cannot reach B: from S1 the goal is reached with probability 1, S1 is closed, and
:math:`(I - \\gamma T)` restricted to it is non-singular even for :math:`\\gamma = 1`. It is
solved on its own (well conditioned); the other states have goal probability < 1, so with
:math:`\\gamma = 1` (every stage off the goal costs at least :math:`C_{min} > 0`) their cost is
infinite and is reported as ``inf``; with :math:`\\gamma < 1` they are solved given S1. The
goal-reaching probability h solves :math:`h = T h` on the transient states, h = 1 on S1,
h = 0 on B.

Best responses. Against a fixed strategy of one player, the other faces a Markov decision
process (red maximises, blue minimises). It is block-triangular: from block :math:`(\alpha, k)`
(the P positions at ammo :math:`\alpha` on graph k) a play stays in the block (red stays) or
enters layer :math:`\alpha - 1` (red switches), so the MDP is solved as
:math:`(\alpha_{max} + 1) K` independent P-state MDPs from ammo 0 up, each seeing the values of
the layer below as known rewards (the decomposition of the solver). Each block is solved by
Howard's policy iteration (compiled loops, :mod:`adgt._evaluation_kernels`) with exact
evaluations: a direct solve for red (by strongly connected components: the systems are
triangular up to components of one or two states; sparse LU where one is large); for blue,
whose actions have one successor in the block at most (red stays or not), by solving along
the policy's functional graph (each path back from its end or its cycle). A finite algorithm
whose final values are those of the returned
deterministic strategy, exact up to the linear solves. An action
replaces the current one only if it improves its Q value by more than ``tol * max(1, |Q|)``;
the reported ``residual`` is the sup norm of :math:`T^* J - J`, the Bellman optimality
residual (the largest over the blocks; ``num_iter`` counts the evaluations of all blocks).
For red and :math:`\\gamma = 1`, the states from which *some* red strategy keeps blue from the
goal with positive probability (computed by graph fixpoints, Baier & Katoen Sec. 10.6, per
block: a switch into such a state of the layer below counts as one) have infinite value;
red's strategy there is the trapping one; elsewhere every red strategy is proper and policy
iteration applies. Blue's policy iteration starts from the security strategy, which is
proper, and stays proper (Bertsekas & Tsitsiklis, stochastic shortest paths); a warm start
(``initial=``) is made proper block by block first.

Exploitability of a solve is ``red_best_response(blue*) - blue_best_response(red*)`` at the
start state; the solver's certificate bounds it by the width of the value bracket.

Conventions (the whole analysis layer: this module, :mod:`adgt.simulate`,
:mod:`adgt.sensitivity`, :mod:`adgt.tables`, :mod:`adgt.explorer`, :mod:`adgt.plots`): a
function of *given strategies* takes the :class:`~adgt.state_space.JointStateGraph` first, then
``blue``, ``red`` (:func:`evaluate`, :func:`markov_chain`, :func:`reach_probabilities`, the
best responses, :func:`adgt.simulate.simulate`); a function of *a solve's equilibrium* takes the
:class:`~adgt.result.SolveResult` first (:func:`exploitability`, :func:`check_equilibrium`,
:func:`adgt.sensitivity.sensitivity`, :func:`adgt.tables.state_table`). Arrays of per-state
values are called ``values`` (``Evaluation.values``, ``BestResponse.values``), shape
``(ammo + 1, K, P)``; a state is given by labels as accepted by
:meth:`~adgt.state_space.JointStateGraph.state_index`; results export with ``to_dict()``.

References
----------
R. A. Howard, *Dynamic Programming and Markov Processes*, 1960.
D. P. Bertsekas and J. N. Tsitsiklis, "An analysis of stochastic shortest path problems",
Math. Oper. Res. 16(3), 1991.
C. Baier and J.-P. Katoen, *Principles of Model Checking*, MIT Press 2008, Sec. 10.6.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ._segments import first_in_segment as _first_in_segment
from ._segments import segment_any as _segment_any
from .errors import ConvergenceWarning, ModelWarning, OptionError, PolicyError, SolverError
from .policy import (
    BluePolicy,
    RedPolicy,
    equilibrium_policies,
    naive_policy,
    red_security_policy,
    security_policy,
    stay_policy,
)
from .state_space import JointStateGraph

__all__ = [
    "Evaluation",
    "BestResponse",
    "EquilibriumCheck",
    "evaluate",
    "red_best_response",
    "blue_best_response",
    "exploitability",
    "check_equilibrium",
    "named_policies",
    "reach_probabilities",
    "BLUE_POLICIES",
    "RED_POLICIES",
    "GOAL_PROBABILITY_TOL",
    "markov_chain",
]

#: Blue strategies known by name (CLI ``--blue``).
BLUE_POLICIES = ("equilibrium", "security", "naive")
#: Red strategies known by name (CLI ``--red``).
RED_POLICIES = ("equilibrium", "security", "stay", "best-response")
#: Theorem 3 check: warn when the equilibrium reaches the goal with a lower probability.
GOAL_PROBABILITY_TOL = 1e-9


# ---------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class Evaluation:
    """Exact expected cost of a pair of stationary strategies at every state.

    Attributes
    ----------
    game : JointStateGraph
    values : ndarray, shape (ammo + 1, K, P)
        Expected discounted cost :math:`J(s, \\sigma_{blue}, \\sigma_{red})`; ``inf`` where it
        is infinite (:math:`\\gamma = 1` and the goal is missed with positive probability).
        (``values`` is the one name of a value array, as in :class:`BestResponse`; ``cost``
        is kept as a read-only alias.)
    goal_probability : ndarray, shape (ammo + 1, K, P)
        Probability that every robot eventually reaches the goal.
    blue, red : str
        Names of the strategies evaluated.
    """

    game: JointStateGraph = field(repr=False)
    values: NDArray[np.float64] = field(repr=False)
    goal_probability: NDArray[np.float64] = field(repr=False)
    blue: str = "user"
    red: str = "user"

    @property
    def cost(self) -> NDArray[np.float64]:
        """Alias of :attr:`values` (the expected discounted cost at every state)."""
        return self.values

    def value(self, state: Any = None) -> float:
        """Expected cost at a state (labels ``(positions, graph, ammo)``; None = start)."""
        return float(self.values[self.game.state_index(state)])

    def probability(self, state: Any = None) -> float:
        """Probability of reaching the goal from a state (None = start)."""
        return float(self.goal_probability[self.game.state_index(state)])

    def to_dict(self, state: Any = None) -> dict:
        """JSON-safe summary at a state, with the keys of ``adgt evaluate --json``."""
        a, k, p = self.game.state_index(state)
        pos, graph, ammo = self.game.state_labels(a, k, p)
        v = self.value(("index", a, k, p))
        M = self.game.model.robots
        return {
            "model": self.game.model.name,
            "start": {"positions": list(pos), "graph": graph, "ammo": ammo},
            "blue": self.blue,
            "red": self.red,
            "expected_cost": _json_float(v),
            "expected_cost_per_robot": _json_float(v / M),
            "goal_probability": self.probability(("index", a, k, p)),
        }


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


@dataclass(frozen=True, eq=False)
class EquilibriumCheck:
    """Checks of a solve's equilibrium strategies at the start state.

    Attributes
    ----------
    exploitability : float
        ``red_best_response - blue_best_response`` (>= 0 up to round-off).
    red_best_response : float
        Worst case of blue's equilibrium strategy (an upper bound on V).
    blue_best_response : float
        Best case against red's equilibrium strategy (a lower bound on V).
    equilibrium_cost : float
        Exact cost of the equilibrium pair.
    goal_probability : float
        Probability of reaching the goal under the equilibrium pair (Theorem 3: 1).
    value_interval : tuple of float
        The solver's certified bracket.
    """

    exploitability: float
    red_best_response: float
    blue_best_response: float
    equilibrium_cost: float
    goal_probability: float
    value_interval: tuple[float, float]

    def to_dict(self) -> dict:
        """JSON-safe dict."""
        return {"exploitability": _json_float(self.exploitability),
                "red_best_response": _json_float(self.red_best_response),
                "blue_best_response": _json_float(self.blue_best_response),
                "equilibrium_cost": _json_float(self.equilibrium_cost),
                "goal_probability": self.goal_probability,
                "value_interval": list(self.value_interval)}


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# ---------------------------------------------------------------------- sparse helpers
def _check_game(game: JointStateGraph, *policies) -> None:
    for pol in policies:
        if pol.game is not game and (pol.game.model is not game.model
                                     or pol.game.num_states != game.num_states):
            raise PolicyError(f"{type(pol).__name__} '{pol.name}': defined on another game; "
                              "build it from the same JointStateGraph")


def _terminal_mask(game: JointStateGraph) -> NDArray[np.bool_]:
    mask = np.zeros(game.num_states, dtype=bool)
    mask[game.terminal::game.num_positions] = True
    return mask


def _blue_entries(game: JointStateGraph, blue: BluePolicy):
    s = np.repeat(np.arange(game.num_states), np.diff(blue.ptr))
    a, k, _ = game.split_index(s)
    return s, a, k, game.act_next[blue.act]


def _chain(game: JointStateGraph, blue: BluePolicy, red: RedPolicy):
    """Transition matrix (S, S) and expected stage cost (S,) of the induced Markov chain."""
    S, K = game.num_states, game.num_graphs
    s, a, k, nxt = _blue_entries(game, blue)
    X = red.prob.reshape(S, K)
    rows, cols, vals = [], [], []
    for kp in range(K):
        w = blue.prob * X[s, kp]
        keep = w > 0
        ap = a[keep] - (k[keep] != kp)
        rows.append(s[keep])
        cols.append(game.flat_index(ap, kp, nxt[keep]))
        vals.append(w[keep])
    T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(S, S))
    c = np.bincount(s, weights=blue.prob * blue.entry_cost, minlength=S)
    return T, c


def markov_chain(game: JointStateGraph, blue: BluePolicy, red: RedPolicy
                 ) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
    """The Markov chain induced by a pair of stationary strategies.

    Returns the transition matrix :math:`T`, shape (S, S), and the expected stage cost
    :math:`c`, shape (S,), over the flat states (the module docstring gives the formulas);
    the terminal states keep their self-loop, with cost 0.
    """
    _check_game(game, blue, red)
    return _chain(game, blue, red)


def _avoid_sets(Tc: sp.csr_matrix, cptr: NDArray[np.int64], target: NDArray[np.bool_]):
    """Graph fixpoints of an MDP whose chooser tries to avoid ``target``.

    Returns ``(never, sure, trap)``: ``never`` the states from which the chooser can avoid the
    target surely; ``sure`` the states from which every strategy reaches it with
    probability 1; ``trap`` a choice per state of ``~sure`` realising a positive probability
    of missing the target (-1 elsewhere). A Markov chain is the case of one choice per state.
    ``Tc``: the choices' transition matrix, or its CSR arrays ``(indptr, indices, data)``.
    Sparse products and segment reductions (a compiled work-list version saved no measurable
    time on the benchmarks and cost 7.5 s of cold compile, so it was not kept).
    """
    if isinstance(Tc, tuple):
        indptr, indices, data = Tc
    else:
        indptr, indices, data = Tc.indptr, Tc.indices, Tc.data
    if not np.all((data >= 0) & (data < np.inf)):  # pragma: no cover - not a probability
        if isinstance(Tc, tuple):
            Tc = sp.csr_matrix((data, indices, indptr), shape=(indptr.size - 1, target.size))
        return _avoid_sets_matvec(Tc, cptr, target)
    # finite non-negative entries: a row's product with a 0/1 vector is > 0 exactly when one
    # of its positive entries meets a 1 (a sum of non-negative terms, no cancellation), so
    # the signs of the products are counts of such entries (the same sets, without the
    # floating-point products)
    pos = data > 0
    col = indices[pos]
    seen = np.zeros(pos.size + 1, dtype=np.int64)
    np.cumsum(pos, out=seen[1:])
    lo, hi = seen[indptr[:-1]], seen[indptr[1:]]  # each row's positive entries: col[lo:hi]
    run = np.zeros(col.size + 1, dtype=np.int64)

    def meets(v: NDArray[np.bool_]) -> NDArray[np.bool_]:
        np.cumsum(v[col], out=run[1:])
        return run[hi] > run[lo]

    return _fixpoints(lambda X: ~meets(~X), meets, cptr, target)


def _avoid_sets_matvec(Tc: sp.csr_matrix, cptr: NDArray[np.int64], target: NDArray[np.bool_]):
    """:func:`_avoid_sets` by sparse products (any entries)."""
    return _fixpoints(lambda X: np.asarray(Tc @ (~X).astype(np.float64)) <= 0,
                      lambda Y: np.asarray(Tc @ Y.astype(np.float64)) > 0, cptr, target)


def _fixpoints(stays: Callable, enters: Callable, cptr: NDArray[np.int64],
               target: NDArray[np.bool_]):
    """The two fixpoints of :func:`_avoid_sets`, given per choice whether it surely stays in a
    set (``stays(X)``) and whether it enters one with positive probability (``enters(Y)``)."""
    X = ~target
    n_x = np.count_nonzero(X)
    while True:  # greatest fixpoint: keep states with a choice that stays in X
        good = stays(X)
        keep = X & _segment_any(good, cptr)
        n_keep = np.count_nonzero(keep)
        if n_keep == n_x:  # keep is a subset of X
            break
        X, n_x = keep, n_keep
    trap = np.full(X.size, -1, dtype=np.int64)
    trap[X] = _first_in_segment(good, cptr)[X]
    Y = X.copy()
    while True:  # least fixpoint: states with a choice entering Y with positive probability
        hit = enters(Y)
        new = ~Y & ~target & _segment_any(hit, cptr)
        if not new.any():
            break
        trap[new] = _first_in_segment(hit, cptr)[new]
        Y |= new
    return X, ~Y, trap


def _solve_on(T: sp.csr_matrix, c: NDArray[np.float64], free: NDArray[np.bool_],
              known: NDArray[np.float64], gamma: float) -> NDArray[np.float64]:
    """Solve ``J = c + gamma T J`` on the states ``free`` given ``known`` (finite) elsewhere.

    ``T`` is square; the other states' rows become identity rows with right-hand side
    ``known``, so no column slicing is needed. Returns the whole vector (``known`` off
    ``free``).
    """
    n = free.size
    T = T.tocsr()
    rows = np.repeat(np.arange(n), np.diff(T.indptr))
    diag = np.arange(n)
    A = sp.csr_matrix((np.concatenate([-gamma * T.data * free[rows], np.ones(n)]),
                       (np.concatenate([rows, diag]), np.concatenate([T.indices, diag]))),
                      shape=(n, n))
    return _linear_solve(A, np.where(free, c, known), free, known)


def _linear_solve(A: sp.csr_matrix, b: NDArray[np.float64], free: NDArray[np.bool_],
                  known: NDArray[np.float64]) -> NDArray[np.float64]:
    """``A^{-1} b`` on ``free``, ``known`` elsewhere (A's rows there: identity), by
    :func:`_csr_solve` (components, or sparse LU); SolverError when A is singular or the
    solution is not finite."""
    n = free.size
    if n > 1 and A.format == "csr" and A.dtype == np.float64 and b.dtype == np.float64:
        A.sum_duplicates()  # (as spsolve does)
        return _csr_solve(A.data, A.indices, A.indptr, b, free, known)
    with warnings.catch_warnings():
        warnings.simplefilter("error", spla.MatrixRankWarning)
        try:
            x = spla.spsolve(A, b) if n > 1 else b / A.toarray()[0]
        except (spla.MatrixRankWarning, RuntimeError) as exc:
            raise SolverError(f"evaluation: singular linear system ({exc})") from None
    return _checked(x, free, known)


def _checked(x, free: NDArray[np.bool_], known: NDArray[np.float64]) -> NDArray[np.float64]:
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    if not np.all(np.isfinite(x[free])):
        raise SolverError("evaluation: the linear solve returned non-finite values")
    return np.where(free, x, known)


def _superlu_gssv():
    """scipy's SuperLU driver as ``spsolve`` calls it, or None where ``spsolve`` would take
    another route (scikit-umfpack installed) or scipy's layout is not the expected one."""
    try:
        from scipy.sparse.linalg._dsolve import _superlu, linsolve
    except ImportError:  # pragma: no cover - another scipy layout
        return None
    if not getattr(linsolve, "noScikit", False) or not hasattr(_superlu, "gssv"):
        return None  # pragma: no cover - spsolve would use UMFPACK
    return _superlu.gssv


_GSSV: list = []  # [gssv or None], looked up on first use


_SCC_LIMIT = 64  # the largest strongly connected component solved densely (m^2 memory, m^3/3)


def _csr_solve(data: NDArray[np.float64], indices: NDArray, indptr: NDArray,
               b: NDArray[np.float64], free: NDArray[np.bool_],
               known: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_linear_solve` of the canonical CSR matrix ``(data, indices, indptr)`` (n > 1).

    By strongly connected components (compiled, :func:`adgt._evaluation_kernels.scc_solve`):
    a substitution in dependency order, dense partial-pivoting LU of the components of 2 to
    ``_SCC_LIMIT`` states (the systems of the best responses are triangular up to components
    of one or two states). Where a component is larger, the whole system goes to SuperLU as
    ``scipy.sparse.linalg.spsolve`` calls it (``spsolve`` itself where that call is not
    available). Both are backward-stable direct solves; they round differently (not the same
    bits). An exactly zero pivot or a non-finite value on ``free``: SolverError.
    """
    ind32 = indices.astype(np.intc, copy=False)
    ptr32 = indptr.astype(np.intc, copy=False)
    x, status = _kernels().scc_solve(ptr32, ind32, np.ascontiguousarray(data, dtype=np.float64),
                                     np.ascontiguousarray(b, dtype=np.float64), _SCC_LIMIT)
    if status == 0:
        return _checked(x, free, known)
    if status == 2:
        raise SolverError("evaluation: singular linear system (Matrix is exactly singular)")
    return _superlu_solve(data, ind32, ptr32, b, free, known)


def _superlu_solve(data: NDArray[np.float64], indices: NDArray, indptr: NDArray,
                   b: NDArray[np.float64], free: NDArray[np.bool_],
                   known: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_csr_solve` by SuperLU: the call of ``scipy.sparse.linalg.spsolve`` with its
    arguments, without building the sparse matrix object (the same bits); ``spsolve``
    itself where that call is not available."""
    n = free.size
    if not _GSSV:
        _GSSV.append(_superlu_gssv())
    gssv = _GSSV[0]
    if gssv is None:  # pragma: no cover - see _superlu_gssv
        A = sp.csr_matrix((data, indices, indptr), shape=(n, n))
        with warnings.catch_warnings():
            warnings.simplefilter("error", spla.MatrixRankWarning)
            try:
                x = spla.spsolve(A, b)
            except (spla.MatrixRankWarning, RuntimeError) as exc:
                raise SolverError(f"evaluation: singular linear system ({exc})") from None
        return _checked(x, free, known)
    try:
        x, info = gssv(n, data.size, data, indices.astype(np.intc, copy=False),
                       indptr.astype(np.intc, copy=False), b, 0,
                       options={"ColPerm": "COLAMD"})
    except RuntimeError as exc:
        raise SolverError(f"evaluation: singular linear system ({exc})") from None
    if info != 0:
        raise SolverError("evaluation: singular linear system (Matrix is exactly singular)")
    return _checked(x.ravel(), free, known)


# ---------------------------------------------------------------------- evaluation
def evaluate(game: JointStateGraph, blue: BluePolicy, red: RedPolicy) -> Evaluation:
    """Exact expected discounted cost and goal probability of a pair of strategies.

    Parameters
    ----------
    game : JointStateGraph
    blue : BluePolicy
    red : RedPolicy
        Stationary strategies on ``game``.

    Returns
    -------
    Evaluation
        Costs and goal probabilities at every state; ``inf`` costs where :math:`\\gamma = 1`
        and the goal is missed with positive probability (no singular solve is attempted).

    Examples
    --------
    >>> import adgt
    >>> from adgt.policy import security_policy, stay_policy
    >>> game = adgt.JointStateGraph.from_model(adgt.load_model("models/two-branches.yaml"))
    >>> round(evaluate(game, security_policy(game), stay_policy(game)).value(), 6)
    9.0
    """
    _check_game(game, blue, red)
    S = game.num_states
    gamma = game.model.discount
    T, c = _chain(game, blue, red)
    target = _terminal_mask(game)
    cptr = np.arange(S + 1)
    never, sure, _ = _avoid_sets(T, cptr, target)
    J = np.zeros(S)
    free = sure & ~target
    J = _solve_on(T, c, free, J, gamma)
    rest = ~sure
    if rest.any():
        J = np.where(rest, np.inf, J) if gamma >= 1.0 else _solve_on(T, c, rest, J, gamma)
    h = sure.astype(np.float64)
    transient = rest & ~never
    if transient.any():
        h = np.clip(_solve_on(T, np.zeros(S), transient, h, 1.0), 0.0, 1.0)
    shape = (game.num_ammo, game.num_graphs, game.num_positions)
    return Evaluation(game=game, values=J.reshape(shape), goal_probability=h.reshape(shape),
                      blue=blue.name, red=red.name)


def reach_probabilities(game: JointStateGraph, blue: BluePolicy, red: RedPolicy,
                        state: Any = None) -> NDArray[np.float64]:
    """Probability that the play from ``state`` (default: the start) ever visits each state.

    Exact, on the Markov chain of the two strategies. In a closed communicating class (e.g.
    the goal states) every state is visited once the class is entered, so its probability is
    that of entering. For a transient state ``s`` it is :math:`N(s) / G_{ss}`: the expected
    number of visits ``N`` (one sparse solve, :math:`N^T = e_0^T (I - Q)^{-1}` on the
    transient states) over the expected visits of a play started at ``s``, which only depends
    on the strongly connected component of ``s`` (one small solve per component).

    Returns
    -------
    ndarray, shape (ammo + 1, K, P)
        Values in [0, 1]; 1 at ``state``.
    """
    from scipy.sparse.csgraph import connected_components

    _check_game(game, blue, red)
    S = game.num_states
    s0 = int(game.flat_index(*game.state_index(state)))
    T, _ = _chain(game, blue, red)
    T = T.tocsr()
    ncomp, comp = connected_components(T, directed=True, connection="strong")
    Tc = T.tocoo()
    leaves = comp[Tc.row] != comp[Tc.col]
    closed = np.ones(ncomp, dtype=bool)
    closed[comp[Tc.row[leaves]]] = False
    trans = ~closed[comp]
    reach = np.zeros(S)
    N = np.zeros(S)
    idx = np.flatnonzero(trans)
    if trans[s0] and idx.size:
        A = (sp.identity(idx.size, format="csc") - T[idx][:, idx].tocsc()).T.tocsc()
        e0 = (idx == s0).astype(np.float64)
        N[idx] = np.atleast_1d(spla.spsolve(A, e0)) if idx.size > 1 else e0 / A.toarray()[0]
        # G_ss: expected visits to s of a play started at s, within the component of s
        order = np.argsort(comp[idx], kind="stable")
        members = np.split(idx[order], np.flatnonzero(np.diff(comp[idx][order])) + 1)
        G = np.ones(S)
        for mem in members:
            if mem.size <= 500:
                B = np.identity(mem.size) - T[mem][:, mem].toarray()
                G[mem] = np.diag(np.linalg.inv(B)) if mem.size > 1 else 1.0 / B[0, 0]
                continue
            lu = spla.splu((sp.identity(mem.size, format="csc") - T[mem][:, mem]).tocsc())
            eye = np.zeros(mem.size)
            for i in range(mem.size):  # large components: one sparse solve per state
                eye[i] = 1.0
                G[mem[i]] = lu.solve(eye)[i]
                eye[i] = 0.0
        reach[idx] = N[idx] / G[idx]
        # a closed class is entered with the flow into it from the transient states
        into = np.asarray(T[idx].T @ N[idx]).ravel()
        flow = np.bincount(comp, weights=np.where(trans, 0.0, into), minlength=ncomp)
        reach[~trans] = flow[comp[~trans]]
    else:
        reach[comp == comp[s0]] = 1.0
    reach[s0] = 1.0
    return np.clip(reach, 0.0, 1.0).reshape(game.num_ammo, game.num_graphs, game.num_positions)


# ---------------------------------------------------------------------- MDPs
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

    @classmethod
    def from_csr(cls, Tc: sp.csr_matrix, r: NDArray[np.float64], cptr: NDArray[np.int64],
                 label: NDArray[np.int64]) -> _MDP:
        """From a (canonical) sparse matrix of shape (choices, states)."""
        Tc = Tc.tocsr()
        Tc.sum_duplicates()  # canonical: sorted, no duplicates (a no-op when it is)
        return cls(Tc.indptr.astype(np.int64), Tc.indices.astype(np.int64),
                   Tc.data.astype(np.float64), Tc.shape[1], r,
                   cptr.astype(np.int64, copy=False), label)

    @property
    def Tc(self) -> sp.csr_matrix:
        """The choices' transition matrix, shape (choices, states)."""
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
    Compiled (:func:`adgt._evaluation_kernels.red_block`, the same bits); the numpy code
    where a position has two entries with the same next position.
    """
    P = game.num_positions
    moves = np.asarray(game.red_rows(k, a), dtype=np.int64)
    Jprev = J[a - 1] if a > 0 else J[0]
    seg = np.ascontiguousarray(seg, dtype=np.int64)
    indptr, indices, data, r, dup = _kernels().red_block(
        seg, np.ascontiguousarray(nxt_e, dtype=np.int64), np.ascontiguousarray(y_e),
        np.ascontiguousarray(c_e), moves, k, Jprev, gamma, P)
    if dup:
        p_e = np.repeat(np.arange(P), np.diff(seg))
        return _red_block_numpy(game, a, k, p_e, nxt_e, y_e, c_e, J, gamma)
    m = moves.size
    cptr = np.concatenate([np.arange(P) * m, [P * m, P * m + 1, P * m + 2]]).astype(np.int64)
    label = np.concatenate([np.tile(moves, P), [k, k]])
    return _MDP(indptr, indices, data, P + 2, r, cptr, label)


def _red_block_numpy(game: JointStateGraph, a: int, k: int, p_e: NDArray[np.int64],
                     nxt_e: NDArray[np.int64], y_e: NDArray[np.float64],
                     c_e: NDArray[np.float64], J: NDArray[np.float64], gamma: float) -> _MDP:
    """:func:`_red_block` with numpy and scipy (``p_e``: each entry's position)."""
    P = game.num_positions
    moves = game.red_rows(k, a)
    m = len(moves)
    c = np.bincount(p_e, weights=y_e * c_e, minlength=P)
    n = P * m
    r = np.empty(n + 2)
    rows, cols, vals = [], [], []
    pos = np.arange(P)
    for i, kp in enumerate(moves):
        ch = pos * m + i
        if kp == k:
            rows.append(p_e * m + i)
            cols.append(nxt_e)
            vals.append(y_e)
            r[ch] = c
            continue
        v = J[a - 1, kp, nxt_e]
        inf_e = ~np.isfinite(v) & (y_e > 0)
        cont = np.bincount(p_e, weights=np.where(inf_e, 0.0, y_e * v), minlength=P)
        bad = np.bincount(p_e, weights=inf_e, minlength=P) > 0
        rows.append(ch)
        cols.append(np.where(bad, P + 1, P))
        vals.append(np.ones(P))
        r[ch] = np.where(bad, np.inf, c + gamma * cont)
    rows.append(np.array([n, n + 1]))
    cols.append(np.array([P, P + 1]))
    vals.append(np.ones(2))
    r[n:] = 0.0
    Tc = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n + 2, P + 2))
    cptr = np.concatenate([pos * m, [n, n + 1, n + 2]]).astype(np.int64)
    label = np.concatenate([np.tile(np.asarray(moves, dtype=np.int64), P), [k, k]])
    return _MDP.from_csr(Tc, r, cptr, label)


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
        _, sure, _ = _avoid_sets(mdp.Tc[policy], cptr, exits)
        if sure.all():
            return policy
        policy = np.where(sure, policy, fallback)
    return fallback.copy()  # pragma: no cover - the argument above rules it out


def _kernels():
    from . import _evaluation_kernels  # numba: compiled (or loaded from its cache) on first use

    return _evaluation_kernels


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


# ---------------------------------------------------------------------- equilibrium
def exploitability(sol: Any) -> float:
    """Exploitability of a solve's equilibrium at the start state.

    ``red_best_response(game, blue*).value() - blue_best_response(game, red*).value()``:
    what the two players could gain, together, by deviating. It is >= 0 (up to round-off)
    and at most the width of the solver's certified bracket at the start state.

    Examples
    --------
    >>> import adgt
    >>> sol = adgt.solve(adgt.load_model("models/two-branches.yaml"))
    >>> exploitability(sol) < 1e-6
    True
    """
    blue, red = equilibrium_policies(sol)
    game = sol.game
    return red_best_response(game, blue).value() - blue_best_response(game, red).value()


def check_equilibrium(sol: Any) -> EquilibriumCheck:
    """Best responses, exploitability and Theorem 3 (goal reached) for a solve.

    Warns (:class:`~adgt.errors.ModelWarning`) when the equilibrium pair reaches the goal from
    the start state with probability below ``1 - 1e-9`` (Theorem 3 needs the discount
    condition).
    """
    blue, red = equilibrium_policies(sol)
    game = sol.game
    known = getattr(sol, "best_response_values", None)
    if known is not None:  # computed by the solver's bracket polish for these strategies
        a, k, p = game.start_state
        bbr, rbr = float(known[0][a, k, p]), float(known[1][a, k, p])
    else:
        rbr = red_best_response(game, blue).value()
        bbr = blue_best_response(game, red).value()
    ev = evaluate(game, blue, red)
    prob = ev.probability()
    if prob < 1.0 - GOAL_PROBABILITY_TOL:
        warnings.warn(f"equilibrium: the goal is reached with probability {prob:.12g} < 1 from "
                      "the start state (Theorem 3 needs the discount condition)", ModelWarning,
                      stacklevel=2)
    return EquilibriumCheck(exploitability=rbr - bbr, red_best_response=rbr,
                            blue_best_response=bbr, equilibrium_cost=ev.value(),
                            goal_probability=prob, value_interval=sol.interval())


def named_policies(game: JointStateGraph, blue: str, red: str, *, solution: Any = None
                   ) -> tuple[BluePolicy, RedPolicy]:
    """Strategies by name, as the CLI's ``--blue`` and ``--red`` options.

    Parameters
    ----------
    game : JointStateGraph
    blue : {"equilibrium", "security", "naive"}
    red : {"equilibrium", "security", "stay", "best-response"}
        ``best-response`` is red's exact best response to the chosen blue strategy.
    solution : SolveResult, optional
        Needed for ``equilibrium`` (its ``game`` must be ``game``).

    Raises
    ------
    OptionError
        For an unknown name, or ``equilibrium`` without a solution.
    """
    if blue not in BLUE_POLICIES:
        raise OptionError(f"blue: unknown strategy {blue!r}; choose one of "
                          f"{', '.join(BLUE_POLICIES)}")
    if red not in RED_POLICIES:
        raise OptionError(f"red: unknown strategy {red!r}; choose one of "
                          f"{', '.join(RED_POLICIES)}")
    eq = None
    if "equilibrium" in (blue, red):
        if solution is None:
            raise OptionError("solution: the equilibrium strategy needs a SolveResult")
        eq = equilibrium_policies(solution)
        game = solution.game
    bp = {"equilibrium": lambda: eq[0], "security": lambda: security_policy(game),
          "naive": lambda: naive_policy(game)}[blue]()
    if red == "best-response":
        return bp, red_best_response(game, bp).policy  # type: ignore[return-value]
    rp = {"equilibrium": lambda: eq[1], "security": lambda: red_security_policy(game),
          "stay": lambda: stay_policy(game)}[red]()
    return bp, rp
