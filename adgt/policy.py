"""Stationary mixed strategies of both players over the states of a joint state graph.

A state is :math:`s = (\\alpha, k, p)` (ammo, current graph, joint position), stored flat as
``s = game.flat_index(alpha, k, p)`` (the state addressing of
:class:`~adgt.state_space.JointStateGraph`).

* :class:`BluePolicy` stores blue's probabilities over each state's joint actions in CSR form
  (``ptr`` over flat states, global action indices ``act`` of ``game.act_next`` and their
  probabilities ``prob``): a 4-robot state can have more than a thousand joint actions, and
  most strategies put mass on a few of them. Each entry also carries its stage cost ``cost``.
  For the equilibrium it is ``game.act_cost[act, k]``; for a per-robot strategy on a reduced
  game (indistinguishable robots) it is the cost of the robots' *own* moves, which can exceed
  the cheapest assignment ``act_cost`` that reaches the same multiset of nodes, so strategies
  that do not re-assign robots are evaluated exactly.
* :class:`RedPolicy` stores red's probability of each next graph, shape ``(ammo + 1, K, P, K)``.

Builders
--------
The two classes hold validated arrays and nothing else: their constructors check the data
(raising :class:`~adgt.errors.PolicyError`) but never change it. The free functions below build
them, clipping round-off negatives and renormalising each state's probabilities first:

* :func:`blue_policy` and :func:`red_policy` from arrays; :func:`blue_from_entries` from
  unordered ``(flat state, action, probability)`` entries;
* :func:`equilibrium_policies` reads both players' strategies off a solve;
* :func:`security_policy` and :func:`naive_policy` are the paper's blue baselines;
  :func:`stay_policy` ("never switch") and :func:`red_security_policy` are red's;
* user strategies come from a callable (:func:`blue_from_callable`,
  :func:`red_from_callable`), a table of states (:func:`blue_from_table`,
  :func:`red_from_table`) or, for blue, a per-robot rule applied to every robot
  (:func:`blue_from_robot_table`, :func:`blue_from_robot_kernel`).

Tie-breaking of the deterministic baselines
-------------------------------------------
The blue baselines are single-robot rules applied to each robot independently, as the paper
does. A robot at node i on graph k moves to a minimiser j of its score (``W^k_ij + d(j)``;
scores within ``1e-12`` relative of the minimum tie). With ``ties="progress"`` (default) the
tie goes to the successor closest to the goal (smallest ``d(j)``), then to the lowest node
index; with ``ties="uniform"`` the robot mixes uniformly over its tied successors. Robots at the
goal stay there. Red's security strategy breaks ties in favour of staying on the current graph
(which keeps ammo), then the lowest graph index.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._segments import segment_sum
from .bounds import red_security_scores, shortest_distances, worst_case_distances
from .errors import ModelError, OptionError, PolicyError, StateError
from .state_space import JointStateGraph, State

__all__ = [
    "BluePolicy",
    "RedPolicy",
    "blue_policy",
    "red_policy",
    "blue_from_entries",
    "blue_from_robot_kernel",
    "blue_from_robot_table",
    "blue_from_callable",
    "blue_from_table",
    "red_from_callable",
    "red_from_table",
    "equilibrium_policies",
    "security_policy",
    "naive_policy",
    "stay_policy",
    "red_security_policy",
    "state_index",
    "state_labels",
    "TIES",
]

#: Tie-breaking rules of the blue baselines.
TIES = ("progress", "uniform")
_SUM_TOL = 1e-6  # a strategy's probabilities must sum to 1 within this
_TIE_REL = 1e-12


# ---------------------------------------------------------------------- states
def state_index(game: JointStateGraph, state: State | None = None) -> tuple[int, int, int]:
    """``(alpha, k, p)`` of a state given by labels: :meth:`JointStateGraph.state_index`."""
    return game.state_index(state)


def state_labels(game: JointStateGraph, a: int, k: int, p: int) -> tuple[tuple, Any, int]:
    """Labels ``(positions, graph, ammo)`` of indices: :meth:`JointStateGraph.state_labels`."""
    return game.state_labels(a, k, p)


def _find_actions(game: JointStateGraph, p: Any, q: NDArray[np.int64]) -> NDArray[np.int64]:
    """The global actions from positions ``p`` to ``q`` (:meth:`JointStateGraph.action_indices`:
    no array over all the actions), as a policy error if one is not an action."""
    acts = game.action_indices(p, q)
    if np.any(acts < 0):
        raise PolicyError("blue policy: a move is not an action of the joint state graph")
    return acts


def _position_of(game: JointStateGraph, nodes: NDArray[np.int64]) -> NDArray[np.int64]:
    """Joint position indices of rows of node indices, as a policy error if unreachable."""
    try:
        return game.position_indices(nodes)
    except StateError as exc:
        raise PolicyError(f"blue policy: {exc}") from None


def _node(model, label: Any, what: str) -> int:
    """A node index of a label in policy data, as a :class:`PolicyError` if unknown."""
    try:
        return model.node_index(label)
    except ModelError as exc:
        raise PolicyError(f"{what}: {exc}") from None


def _frozen(*arrays: NDArray) -> None:
    for x in arrays:
        x.setflags(write=False)


# ---------------------------------------------------------------------- blue
@dataclass(frozen=True, eq=False)
class BluePolicy:
    """A stationary mixed strategy of blue, sparse (CSR) over the flat states of ``game``.

    The constructor validates the arrays and keeps them as given (no copy, no
    renormalisation); build policies from user data with :func:`blue_policy` or the other
    builders of this module, which clip and renormalise first.

    Attributes
    ----------
    game : JointStateGraph
        The game the strategy is defined on.
    ptr : ndarray of int, shape (S + 1,)
        Entries of flat state ``s = game.flat_index(alpha, k, p)`` are ``ptr[s]:ptr[s + 1]``.
    act : ndarray of int, shape (nnz,)
        Global action index (into ``game.act_next``) of each entry; it must be an action of
        the entry's joint position.
    prob : ndarray of float, shape (nnz,)
        Probability of each entry (>= -1e-6); each state's entries sum to 1 within 1e-6.
    cost : ndarray of float, shape (nnz,), or None
        Stage cost of each entry; None means ``game.act_cost[act, k]`` (see
        :attr:`entry_cost`).
    name : str
        A label used in reports.

    Raises
    ------
    PolicyError
        If the arrays have the wrong shape, an action does not belong to its state, a
        probability is negative or a state's probabilities do not sum to 1.
    """

    game: JointStateGraph = field(repr=False)
    ptr: NDArray[np.int64] = field(repr=False)
    act: NDArray[np.int64] = field(repr=False)
    prob: NDArray[np.float64] = field(repr=False)
    cost: NDArray[np.float64] | None = field(default=None, repr=False)
    name: str = "user"

    def __post_init__(self) -> None:
        game = self.game
        S = game.num_states
        ptr, act, prob = self.ptr, self.act, self.prob
        if not all(isinstance(x, np.ndarray) for x in (ptr, act, prob)):
            raise PolicyError("blue policy: ptr, act and prob must be numpy arrays (build from "
                              "lists with adgt.policy.blue_policy)")
        if ptr.shape != (S + 1,) or ptr[0] != 0 or np.any(np.diff(ptr) < 1):
            raise PolicyError(f"blue policy.ptr: expected a CSR pointer of shape ({S + 1},) "
                              "with at least one entry per state")
        nnz = int(ptr[-1])
        if act.shape != (nnz,) or prob.shape != (nnz,):
            raise PolicyError(f"blue policy.act/prob: expected shape ({nnz},), got "
                              f"{act.shape} and {prob.shape}")
        s_of = np.repeat(np.arange(S), np.diff(ptr))
        _, _, p_of = game.split_index(s_of)
        bad = (act < game.act_ptr[p_of]) | (act >= game.act_ptr[p_of + 1])
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise PolicyError(f"blue policy.act[{i}]: action {act[i]} is not an action of "
                              f"state {game.describe(*game.split_index(int(s_of[i])))}")
        if not np.all(np.isfinite(prob)) or np.any(prob < -_SUM_TOL):
            raise PolicyError("blue policy.prob: probabilities must be finite and >= 0")
        sums = segment_sum(np.maximum(prob, 0.0), ptr)
        off = np.abs(sums - 1.0) > _SUM_TOL
        if np.any(off):
            s = int(np.flatnonzero(off)[0])
            raise PolicyError(f"blue policy.prob: probabilities at state "
                              f"{game.describe(*game.split_index(s))} sum to {sums[s]:.12g}, "
                              "not 1")
        if self.cost is not None and (not isinstance(self.cost, np.ndarray)
                                      or self.cost.shape != (nnz,)
                                      or not np.all(self.cost >= 0)):
            raise PolicyError(f"blue policy.cost: expected {nnz} costs >= 0")

    # ------------------------------------------------------------------ access
    @property
    def num_states(self) -> int:
        """Number of flat states S."""
        return self.ptr.size - 1

    @property
    def entry_cost(self) -> NDArray[np.float64]:
        """Stage cost of each entry, shape (nnz,): ``cost``, or ``game.act_cost[act, k]``."""
        if self.cost is not None:
            return self.cost
        _, k_of, _ = self.game.split_index(np.repeat(np.arange(self.num_states),
                                                     np.diff(self.ptr)))
        return self.game.act_cost[self.act, k_of]

    def at(self, a: int, k: int, p: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Global action indices and probabilities at state indices ``(a, k, p)``."""
        s = self.game.flat_index(a, k, p)
        lo, hi = self.ptr[s], self.ptr[s + 1]
        return self.act[lo:hi], self.prob[lo:hi]

    def stage_cost(self) -> NDArray[np.float64]:
        """Expected stage cost at every flat state, shape (S,)."""
        return segment_sum(self.prob * self.entry_cost, self.ptr)

    def is_deterministic(self) -> bool:
        """Whether every state puts all its mass on one action."""
        return bool(np.all(np.diff(self.ptr) == 1))

    def strategy(self, state: State | None = None) -> list[dict]:
        """The strategy at a state, with labels: ``[{"moves": [[from, to], ...],
        "probability": q}, ...]`` by decreasing probability (see
        :meth:`JointStateGraph.label_blue`; entries below ``STRATEGY_CUTOFF`` left out)."""
        a, k, p = self.game.state_index(state)
        acts, probs = self.at(a, k, p)
        return self.game.label_blue(p, k, acts, probs)


def blue_policy(game: JointStateGraph, ptr: Any, act: Any, prob: Any, cost: Any = None, *,
                name: str = "user") -> BluePolicy:
    """A :class:`BluePolicy` from CSR arrays (or lists), clipped and renormalised per state.

    Probabilities in ``[-1e-6, 0)`` become 0 and each state's probabilities are divided by
    their sum (which must be within 1e-6 of 1); the arrays are copied and made read-only.

    Raises
    ------
    PolicyError
        As :class:`BluePolicy`.
    """
    ptr = np.array(ptr, dtype=np.int64)
    act = np.array(act, dtype=np.int64)
    prob = np.array(prob, dtype=np.float64)
    cost = None if cost is None else np.array(cost, dtype=np.float64)
    BluePolicy(game, ptr, act, prob, cost, name=name)  # validate the data as given
    prob = np.maximum(prob, 0.0)
    sums = segment_sum(prob, ptr)
    prob = prob / sums[np.repeat(np.arange(ptr.size - 1), np.diff(ptr))]
    if cost is None:
        _, k_of, _ = game.split_index(np.repeat(np.arange(ptr.size - 1), np.diff(ptr)))
        cost = game.act_cost[act, k_of]
    _frozen(ptr, act, prob, cost)
    return BluePolicy(game, ptr, act, prob, cost, name=name)


def blue_from_entries(game: JointStateGraph, state: NDArray[np.int64], act: NDArray[np.int64],
                      prob: NDArray[np.float64], cost: NDArray[np.float64] | None = None, *,
                      name: str = "user") -> BluePolicy:
    """Blue's strategy from unordered entries ``(flat state, global action, probability[,
    cost])``.

    Terminal states without entries get their only action (stay at the goal).

    Raises
    ------
    PolicyError
        If a state has no entry, or as :func:`blue_policy`.
    """
    state = np.asarray(state, dtype=np.int64)
    act = np.asarray(act, dtype=np.int64)
    prob = np.asarray(prob, dtype=np.float64)
    if cost is None:
        cost = game.act_cost[act, game.split_index(state)[1]]
    cost = np.asarray(cost, dtype=np.float64)
    S = game.num_states
    have = np.zeros(S, dtype=bool)
    have[state] = True
    term = game.flat_index(np.repeat(np.arange(game.num_ammo), game.num_graphs),
                           np.tile(np.arange(game.num_graphs), game.num_ammo), game.terminal)
    missing = term[~have[term]]
    if missing.size:
        j = int(game.act_ptr[game.terminal])
        state = np.concatenate([state, missing])
        act = np.concatenate([act, np.full(missing.size, j)])
        prob = np.concatenate([prob, np.ones(missing.size)])
        cost = np.concatenate([cost, np.zeros(missing.size)])
    order = np.argsort(state, kind="stable")
    counts = np.bincount(state, minlength=S)
    if np.any(counts == 0):
        s = int(np.flatnonzero(counts == 0)[0])
        raise PolicyError(f"blue policy: no action given at state "
                          f"{game.state_labels(*game.split_index(s))}")
    ptr = np.concatenate([[0], np.cumsum(counts)])
    return blue_policy(game, ptr, act[order], prob[order], cost[order], name=name)


def _check_kernel(game: JointStateGraph, kernel: Any) -> NDArray[np.float64]:
    """The single-robot kernel as shape (K, N, N), validated."""
    model = game.model
    K, N = model.num_graphs, model.num_nodes
    kern = np.asarray(kernel, dtype=np.float64)
    if kern.shape == (N, N):
        kern = np.broadcast_to(kern, (K, N, N))
    if kern.shape != (K, N, N):
        raise PolicyError(f"kernel: expected shape ({K}, {N}, {N}) or ({N}, {N}), "
                          f"got {kern.shape}")
    allowed = np.isfinite(model.W[0])
    allowed[model.goal] = False
    allowed[model.goal, model.goal] = True
    if np.any(kern < -_SUM_TOL) or np.any((kern > _SUM_TOL) & ~allowed[None]):
        raise PolicyError("kernel: probabilities must be >= 0 and only on edges "
                          "(a robot at the goal stays there)")
    rows = kern.sum(axis=2)
    if np.any(np.abs(rows - 1.0) > _SUM_TOL):
        k, i = map(int, np.argwhere(np.abs(rows - 1.0) > _SUM_TOL)[0])
        raise PolicyError(f"kernel[{k}, {i}]: moves of node {model.nodes[i]!r} sum to "
                          f"{rows[k, i]:.12g}, not 1")
    return kern


def blue_from_robot_kernel(game: JointStateGraph, kernel: NDArray[np.float64], *,
                           name: str = "per-robot") -> BluePolicy:
    """Apply a single-robot strategy to every robot independently.

    Parameters
    ----------
    game : JointStateGraph
    kernel : ndarray, shape (K, N, N) or (N, N)
        ``kernel[k, i, j]``: probability that a robot at node index i on graph k moves to
        node j (rows sum to 1, mass only on out-neighbours; a robot at the goal stays).
        The same move rule is used at every ammo level.

    Notes
    -----
    The joint action is the product of the robots' moves; its stage cost is the sum of the
    robots' own edge weights (averaged over the assignments that reach the same joint
    position in a reduced game).
    """
    model = game.model
    K, P, M = model.num_graphs, game.num_positions, model.robots
    kern = _check_kernel(game, kernel)
    W = model.W
    pos = game.positions
    st, ac, pr, co = [], [], [], []
    for k in range(K):
        on = kern[k] > _SUM_TOL
        succ_ptr = np.concatenate([[0], np.cumsum(on.sum(axis=1))])
        succ = np.nonzero(on)[1]  # successors of each node, by node then index
        n_m = np.diff(succ_ptr)[pos]  # (P, M): choices of each robot
        total = n_m.prod(axis=1)
        p_rep = np.repeat(np.arange(P), total)  # the robots' move combinations, per position
        rem = np.arange(p_rep.size) - np.repeat(np.cumsum(total) - total, total)
        combos = np.empty((p_rep.size, M), dtype=np.int64)
        for m in reversed(range(M)):  # mixed radix, the last robot fastest
            nm = n_m[p_rep, m]
            combos[:, m] = succ[succ_ptr[pos[p_rep, m]] + rem % nm]
            rem //= nm
        nodes = pos[p_rep]
        q = np.prod(kern[k, nodes, combos], axis=1)
        c = W[k, nodes, combos].sum(axis=1)
        acts = _find_actions(game, p_rep, _position_of(game, combos))
        uniq, inv = np.unique(acts, return_inverse=True)  # global actions: one position each
        qs = np.bincount(inv, weights=q, minlength=uniq.size)
        cs = np.bincount(inv, weights=q * c, minlength=uniq.size) / qs
        of = np.searchsorted(game.act_ptr, uniq, side="right") - 1  # each action's position
        for a in range(game.num_ammo):
            st.append(game.flat_index(a, k, of))
            ac.append(uniq)
            pr.append(qs)
            co.append(cs)
    return blue_from_entries(game, np.concatenate(st), np.concatenate(ac),
                             np.concatenate(pr), np.concatenate(co), name=name)


def blue_from_robot_table(game: JointStateGraph, table: Mapping, *,
                          name: str = "per-robot") -> BluePolicy:
    """A per-robot strategy from labels, applied to every robot.

    ``table`` maps a node label to the next node label (or to ``{next: probability}``),
    or maps each graph name to such a mapping (moves that depend on the current graph).
    Nodes not listed (and the goal) stay put, so every non-goal node needs an entry
    unless waiting is allowed there.

    Examples
    --------
    >>> from adgt import load_model, JointStateGraph
    >>> game = JointStateGraph.from_model(load_model("models/two-branches.yaml"))
    >>> pol = blue_from_robot_table(game, {1: 2, 2: 4, 3: 4})
    >>> pol.strategy()[0]["moves"]
    [[1, 2]]
    """
    model = game.model
    K, N = model.num_graphs, model.num_nodes
    per_graph = bool(table) and all(str(key) in map(str, model.graphs)
                                    and isinstance(v, Mapping) for key, v in table.items())
    kern = np.zeros((K, N, N))
    for k in range(K):
        sub = table
        if per_graph:
            sub = next((v for key, v in table.items() if str(key) == str(model.graphs[k])),
                       {})
        kern[k, np.arange(N), np.arange(N)] = 1.0
        for src, dst in sub.items():
            i = _node(model, src, "table")
            kern[k, i] = 0.0
            dist = dst if isinstance(dst, Mapping) else {dst: 1.0}
            for d, q in dist.items():
                j = _node(model, d, f"table[{src!r}]")
                if not np.isfinite(model.W[k, i, j]) or i == model.goal and j != i:
                    raise PolicyError(f"table[{src!r}]: {src!r} -> {d!r} is not an edge")
                kern[k, i, j] += float(q)
        kern[k, model.goal] = 0.0
        kern[k, model.goal, model.goal] = 1.0
        stay_bad = (np.diag(kern[k]) > 0) & ~np.isfinite(np.diag(model.W[k]))
        if stay_bad.any():
            lab = model.nodes[int(np.flatnonzero(stay_bad)[0])]
            raise PolicyError(f"table: no move given for node {lab!r}, which has no "
                              "self-loop to wait on")
    return blue_from_robot_kernel(game, kern, name=name)


def _joint_entry(game: JointStateGraph, a: int, k: int, p: int, nxt_labels: Any
                 ) -> tuple[int, float]:
    """The global action and its stage cost of robots' next nodes given as labels."""
    model = game.model
    labels = game.state_labels(a, k, p)
    nxt_labels = nxt_labels if isinstance(nxt_labels, tuple | list) else (nxt_labels,)
    if len(nxt_labels) != model.robots:
        raise PolicyError(f"blue policy at {labels}: expected {model.robots} next "
                          f"nodes, got {list(nxt_labels)}")
    nodes = game.positions[p]
    nxt = np.array([_node(model, x, f"blue policy at {labels}") for x in nxt_labels])
    c = model.W[k, nodes, nxt]
    if not np.all(np.isfinite(c)) or np.any((nodes == model.goal) & (nxt != model.goal)):
        raise PolicyError(f"blue policy at {labels}: moves to {list(nxt_labels)} are not "
                          "edges")
    j = _find_actions(game, p, _position_of(game, nxt[None, :]))[0]
    return int(j), float(c.sum())


def blue_from_callable(game: JointStateGraph, f: Callable[..., Any], *,
                       name: str = "user") -> BluePolicy:
    """A joint strategy given by a function of the state labels.

    ``f(positions, graph, ammo)`` is called at every non-terminal state, with
    ``positions`` a tuple of node labels (sorted by node index in a reduced game). It
    returns the robots' next nodes (a sequence of labels aligned with ``positions``) or a
    mapping ``{tuple of next nodes: probability}``. The stage cost is that of the given
    per-robot moves.

    Raises
    ------
    PolicyError
        If a move is not an edge or the probabilities do not sum to 1 (names the state).
    """
    st, ac, pr, co = [], [], [], []
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            for p in range(game.num_positions):
                if p == game.terminal:
                    continue
                out = f(*game.state_labels(a, k, p))
                dist = out if isinstance(out, Mapping) else {tuple(out): 1.0}
                s = game.flat_index(a, k, p)
                for nxt_labels, q in dist.items():
                    j, c = _joint_entry(game, a, k, p, nxt_labels)
                    st.append(s)
                    ac.append(j)
                    pr.append(float(q))
                    co.append(c)
    return blue_from_entries(game, np.array(st, dtype=np.int64), np.array(ac, dtype=np.int64),
                             np.array(pr), np.array(co), name=name)


def blue_from_table(game: JointStateGraph, table: Mapping, *,
                    default: BluePolicy | None = None, name: str = "table") -> BluePolicy:
    """A joint strategy from a table ``{(positions, graph, ammo): next nodes or
    {next nodes: probability}}`` (values as for :func:`blue_from_callable`).

    States missing from the table use ``default``; without one they raise PolicyError.
    """
    index = {game.state_index(key): value for key, value in table.items()}

    def f(positions, graph, ammo):
        key = game.state_index((list(positions), graph, ammo))
        if key in index:
            return index[key]
        if default is None:
            raise PolicyError(f"blue policy: state {(list(positions), graph, ammo)} is "
                              "missing from the table (give it or pass default=)")
        acts, probs = default.at(*key)
        out: dict = {}
        for j, q in zip(acts.tolist(), probs.tolist(), strict=True):
            mv = tuple(game.model.nodes[v] for _, v in game.moves(key[2], j, key[1]))
            out[mv] = out.get(mv, 0.0) + q
        return out

    return blue_from_callable(game, f, name=name)


# ---------------------------------------------------------------------- red
def _red_allowed(game: JointStateGraph) -> NDArray[np.bool_]:
    """``allowed[a, k, k2]``: whether k2 is a move of red in graph k with ammo a (read-only;
    computed once per game: every red policy is validated against it)."""
    allowed = _RED_ALLOWED.get(game)
    if allowed is None:
        A1, K = game.num_ammo, game.num_graphs
        allowed = np.zeros((A1, K, K), dtype=bool)
        for a in range(A1):
            for k in range(K):
                allowed[a, k, list(game.red_rows(k, a))] = True
        allowed.flags.writeable = False
        _RED_ALLOWED[game] = allowed
    return allowed


#: :func:`_red_allowed` per game (the game is frozen; entries go with it).
_RED_ALLOWED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass(frozen=True, eq=False)
class RedPolicy:
    """A stationary mixed strategy of red: the probability of each next graph.

    The constructor validates ``prob`` and keeps it as given; build policies from user data
    with :func:`red_policy` (or the other builders), which clip and renormalise first.

    Attributes
    ----------
    game : JointStateGraph
    prob : ndarray, shape (ammo + 1, K, P, K)
        ``prob[a, k, p, k2]``: probability that red picks graph ``k2`` at state (a, k, p).
        Mass (above 1e-6) is allowed only on red's moves ``game.red_rows(k, a)`` (staying
        when a = 0); rows sum to 1 within 1e-6.
    name : str
        A label used in reports.

    Raises
    ------
    PolicyError
        For a wrong shape, a negative probability, mass on a forbidden move or rows that do
        not sum to 1 (within 1e-6).
    """

    game: JointStateGraph = field(repr=False)
    prob: NDArray[np.float64] = field(repr=False)
    name: str = "user"

    def __post_init__(self) -> None:
        game = self.game
        A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
        if not isinstance(self.prob, np.ndarray):
            raise PolicyError("red policy.prob: must be a numpy array (build from lists with "
                              "adgt.policy.red_policy)")
        if self.prob.shape != (A1, K, P, K):
            raise PolicyError(f"red policy.prob: expected shape ({A1}, {K}, {P}, {K}), got "
                              f"{self.prob.shape}")
        _red_normalised(game, self.prob)

    def at(self, a: int, k: int, p: int) -> NDArray[np.float64]:
        """Probabilities of each next graph at state indices ``(a, k, p)``, shape (K,)."""
        return self.prob[a, k, p]

    def strategy(self, state: State | None = None) -> list[dict]:
        """The strategy at a state: ``[{"graph": name, "probability": q}, ...]`` (see
        :meth:`JointStateGraph.label_red`)."""
        a, k, p = self.game.state_index(state)
        return self.game.label_red(self.prob[a, k, p])

    def is_deterministic(self) -> bool:
        """Whether red picks one graph with probability 1 at every state."""
        return bool(np.all(np.isclose(self.prob.max(axis=3), 1.0)))


def _red_normalised(game: JointStateGraph, prob: NDArray[np.float64]) -> NDArray[np.float64]:
    """A validated, clipped and renormalised copy of red's probabilities (PolicyError)."""
    if not np.all(np.isfinite(prob)) or np.any(prob < -_SUM_TOL):
        raise PolicyError("red policy.prob: probabilities must be finite and >= 0")
    prob = np.maximum(prob, 0.0)
    allowed = _red_allowed(game)
    bad = (prob > _SUM_TOL) & ~allowed[:, :, None, :]
    if bad.any():
        a, k, p, k2 = map(int, np.argwhere(bad)[0])
        raise PolicyError(f"red policy.prob: graph {game.model.graphs[k2]!r} is not a move "
                          f"of red at state {game.state_labels(a, k, p)}")
    prob = np.where(allowed[:, :, None, :], prob, 0.0)
    sums = prob.sum(axis=3)
    if np.any(np.abs(sums - 1.0) > _SUM_TOL):
        a, k, p = map(int, np.argwhere(np.abs(sums - 1.0) > _SUM_TOL)[0])
        raise PolicyError(f"red policy.prob: probabilities at state "
                          f"{game.state_labels(a, k, p)} sum to {sums[a, k, p]:.12g}")
    return prob / sums[..., None]


def red_policy(game: JointStateGraph, prob: Any, *, name: str = "user") -> RedPolicy:
    """A :class:`RedPolicy` from probabilities ``(ammo + 1, K, P, K)``, clipped (round-off
    negatives and mass below 1e-6 on forbidden moves become 0) and renormalised per state.

    Raises
    ------
    PolicyError
        As :class:`RedPolicy`.
    """
    prob = np.array(prob, dtype=np.float64)
    RedPolicy(game, prob, name=name)  # validate the data as given
    prob = _red_normalised(game, prob)
    _frozen(prob)
    return RedPolicy(game, prob, name=name)


def red_from_callable(game: JointStateGraph, f: Callable[..., Any], *,
                      name: str = "user") -> RedPolicy:
    """Red's strategy from ``f(positions, graph, ammo)`` returning a graph name or
    ``{graph: probability}``; called only where red has a choice (ammo > 0, some blue
    robot off the goal). Elsewhere red stays."""
    prob = _stay(game)
    for a in range(1, game.num_ammo):
        for k in range(game.num_graphs):
            for p in range(game.num_positions):
                if p == game.terminal:
                    continue
                out = f(*game.state_labels(a, k, p))
                dist = out if isinstance(out, Mapping) else {out: 1.0}
                prob[a, k, p] = 0.0
                for g, q in dist.items():
                    try:
                        prob[a, k, p, game.model.graph_index(g)] += float(q)
                    except ModelError as exc:
                        raise PolicyError(f"red policy at {game.state_labels(a, k, p)}: "
                                          f"{exc}") from None
    return red_policy(game, prob, name=name)


def red_from_table(game: JointStateGraph, table: Mapping, *, name: str = "table"
                   ) -> RedPolicy:
    """Red's strategy from ``{(positions, graph, ammo): graph or {graph: probability}}``;
    states missing from the table stay on the current graph."""
    index = {game.state_index(key): value for key, value in table.items()}

    def f(positions, graph, ammo):
        return index.get(game.state_index((list(positions), graph, ammo)), graph)

    return red_from_callable(game, f, name=name)


def _stay(game: JointStateGraph) -> NDArray[np.float64]:
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    prob = np.zeros((A1, K, P, K))
    for k in range(K):
        prob[:, k, :, k] = 1.0
    return prob


# ---------------------------------------------------------------------- constructors
def equilibrium_policies(sol: Any) -> tuple[BluePolicy, RedPolicy]:
    """Both players' equilibrium strategies of a :class:`~adgt.result.SolveResult`:
    ``(sol.blue, sol.red)``.

    The solver stores its LP strategies clipped at 0 and renormalised per state (they sum to
    1 within the LP tolerance before), so these are the strategies its bracket certifies.

    Examples
    --------
    >>> import adgt
    >>> sol = adgt.solve(adgt.load_model("models/two-branches.yaml"))
    >>> blue, red = equilibrium_policies(sol)
    >>> [round(e["probability"], 6) for e in blue.strategy()]
    [0.5, 0.5]
    """
    return sol.blue, sol.red


def _argmin_kernel(model, W: NDArray[np.float64], d: NDArray[np.float64],
                   ties: str) -> NDArray[np.float64]:
    """Single-robot kernel (K, N, N): each node moves to a minimiser of ``W[k, i, j] + d[j]``."""
    if ties not in TIES:
        raise OptionError(f"ties: unknown rule {ties!r}; choose one of {', '.join(TIES)}")
    K, N = W.shape[0], W.shape[1]
    kern = np.zeros((K, N, N))
    for k in range(K):
        score = W[k] + d[None, :]
        for i in range(N):
            if i == model.goal:
                kern[k, i, i] = 1.0
                continue
            best = score[i].min()
            tie = np.flatnonzero(score[i] <= best + _TIE_REL * max(1.0, abs(best)))
            if ties == "uniform":
                kern[k, i, tie] = 1.0 / tie.size
            else:
                j = tie[np.lexsort((tie, d[tie]))[0]]
                kern[k, i, j] = 1.0
    return kern


#: Security strategies by game and tie rule: a game and a BluePolicy are immutable (frozen
#: dataclasses, read-only arrays), so one is computed once per game; weak keys let games go.
_SECURITY: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def security_policy(game: JointStateGraph, *, ties: str = "progress") -> BluePolicy:
    """Blue's security strategy (paper, eq. (7)) applied to each robot.

    A robot at node i on the current graph k moves to
    :math:`\\arg\\min_j W^k_{ij} + d_{\\bar G}(j, N)`. Since costs and distances add over
    robots this is also the joint security action, so by Theorem 1 the strategy costs at most
    :math:`\\bar J(s)` against every red strategy. See the module notes for ``ties``.
    It is computed once per game and tie rule (the policy is immutable).

    Examples
    --------
    >>> from adgt import load_model, JointStateGraph
    >>> game = JointStateGraph.from_model(load_model("models/two-branches.yaml"))
    >>> security_policy(game).strategy()[0]["moves"]
    [[1, 2]]
    """
    cached = _SECURITY.setdefault(game, {})
    if ties not in cached:
        model = game.model
        kern = _argmin_kernel(model, model.W, worst_case_distances(model), ties)
        cached[ties] = blue_from_robot_kernel(game, kern, name="security")
    return cached[ties]


def naive_policy(game: JointStateGraph, *, ties: str = "progress") -> BluePolicy:
    """The paper's naive blue strategy: every robot follows a shortest path to the goal on the
    best-case graph :math:`\\min_k W^k` (every edge at its smallest weight), whatever the
    current graph; it pays the current graph's weights. See the module notes for ``ties``."""
    model = game.model
    W_min = model.W.min(axis=0)
    d = shortest_distances(model, W_min)
    kern = _argmin_kernel(model, np.broadcast_to(W_min, model.W.shape), d, ties)
    return blue_from_robot_kernel(game, kern, name="naive")


def stay_policy(game: JointStateGraph) -> RedPolicy:
    """Red never switches the graph."""
    return red_policy(game, _stay(game), name="stay")


def red_security_policy(game: JointStateGraph) -> RedPolicy:
    """Red's security strategy (paper, eq. (10)).

    At (alpha, k, p) red picks :math:`\\arg\\max_{k^+} \\min_{p^+} C_k(p, p^+) +
    \\gamma^{N'-1} D_{k^+}(p^+)` over its moves (:func:`adgt.bounds.red_security_scores`, with
    N' the number of nodes of the joint graph, as :func:`adgt.bounds.lower_bound`), where
    :math:`D_{k}(p) = \\sum_m d_{G^k}(p_m, N)`. Ties go to
    staying, then to the lowest graph index. By Theorem 2 (one robot, discount condition) it
    guarantees red at least :math:`\\underline J(s)` against every blue strategy.
    """
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    inner = red_security_scores(game)  # (K, K, P), the one implementation of the bound
    prob = _stay(game)
    for a in range(1, A1):
        for k in range(K):
            rows = np.array(game.red_rows(k, a))
            vals = inner[k, rows, :]  # (m, P)
            best = vals.max(axis=0)
            tie = vals >= best - _TIE_REL * np.maximum(1.0, np.abs(best))
            stay_i = int(np.flatnonzero(rows == k)[0])
            pick = np.where(tie[stay_i], stay_i, np.argmax(tie, axis=0))
            prob[a, k] = 0.0
            prob[a, k, np.arange(P), rows[pick]] = 1.0
    prob[:, :, game.terminal, :] = 0.0
    for k in range(K):
        prob[:, k, game.terminal, k] = 1.0
    return red_policy(game, prob, name="security")
