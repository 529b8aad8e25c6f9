"""Exact evaluation of stationary strategies, the equilibrium check and named strategies.

Fixed strategies (the expected cost of a pair of strategies, paper Sec. 2, eq. (4)). A pair of
stationary strategies turns the game into a Markov chain (:func:`markov_chain`, defined in
:mod:`adgt._markov` with its formulas); the expected discounted cost solves
:math:`(I - \\gamma T) J = c`. Graph analysis first. Let B be the states that cannot reach the
goal states and S1 the states that cannot reach B: from S1 the goal is reached with
probability 1, S1 is closed, and :math:`(I - \\gamma T)` restricted to it is non-singular even
for :math:`\\gamma = 1`. It is solved on its own (well conditioned); the other states have goal
probability < 1, so with :math:`\\gamma = 1` (every stage off the goal costs at least
:math:`C_{min} > 0`) their cost is infinite and is reported as ``inf``; with
:math:`\\gamma < 1` they are solved given S1. The goal-reaching probability h solves
:math:`h = T h` on the transient states, h = 1 on S1, h = 0 on B.

Exploitability of a solve is ``red_best_response(blue*) - blue_best_response(red*)`` at the
start state (best responses: :mod:`adgt.best_response`); the solver's certificate bounds it
by the width of the value bracket. This module sits above the solver: it checks a solve.

Conventions (the whole analysis layer: this module, :mod:`adgt.best_response`,
:mod:`adgt.simulation`, :mod:`adgt.sensitivities`, :mod:`adgt.tables`, :mod:`adgt.explorer`,
:mod:`adgt.plots`): a function of *given strategies* takes the
:class:`~adgt.state_space.JointStateGraph` first, then ``blue``, ``red`` (:func:`evaluate`,
:func:`markov_chain`, :func:`reach_probabilities`, the best responses,
:func:`adgt.simulation.simulate`); a function of *a solve's equilibrium* takes the
:class:`~adgt.result.SolveResult` first (:func:`exploitability`, :func:`check_equilibrium`,
:func:`adgt.sensitivities.sensitivity`, :func:`adgt.tables.state_table`). Arrays of per-state
values are called ``values`` (``Evaluation.values``, ``BestResponse.values``), shape
``(ammo + 1, K, P)``; a state is given by labels as accepted by
:meth:`~adgt.state_space.JointStateGraph.state_index`; results export with ``to_dict()``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._markov import (
    _avoid_sets,
    _chain,
    _chain_csr,
    _check_game,
    _solve_on,
    _terminal_mask,
    markov_chain,
)
from .best_response import _json_float, blue_best_response, red_best_response
from .errors import ModelWarning, OptionError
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
    "EquilibriumCheck",
    "evaluate",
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
        (``values`` is the one name of a value array, as in
        :class:`~adgt.best_response.BestResponse`.)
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
    with _kernels_as_the_solve(game):
        S = game.num_states
        gamma = game.model.discount
        T, c = _chain_csr(game, blue, red)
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
    import scipy.sparse as sp  # here: scipy takes about 0.25 s to import
    import scipy.sparse.linalg as spla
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
    with _kernels_as_the_solve(game):
        return red_best_response(game, blue).value() - blue_best_response(game, red).value()


def _kernels_as_the_solve(game: JointStateGraph):
    """The kernels of a small game as Python, as in its solve (:func:`adgt._jit.interpreted`):
    checking a small game after its solve loads no numba (about 0.8 s)."""
    from ._jit import interpreted
    from .shapley import kernel_work

    return interpreted(kernel_work(game))


def check_equilibrium(sol: Any) -> EquilibriumCheck:
    """Best responses, exploitability and Theorem 3 (goal reached) for a solve.

    Warns (:class:`~adgt.errors.ModelWarning`) when the equilibrium pair reaches the goal from
    the start state with probability below ``1 - 1e-9`` (Theorem 3 needs the discount
    condition).
    """
    blue, red = equilibrium_policies(sol)
    game = sol.game
    known = getattr(sol, "best_response_values", None)
    with _kernels_as_the_solve(game):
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
