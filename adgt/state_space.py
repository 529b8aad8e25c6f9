"""The joint state graph of M robots (paper, Sec. "Handling Multiple Blue Robots").

A joint position ``p`` is the vector of the robots' nodes; with indistinguishable robots
(``reduce=True``, the default) it is the sorted vector, i.e. a multiset. The game state is
:math:`s = (p, k, \\alpha)`: joint position, current graph, remaining ammo. Values are stored as
arrays of shape ``(ammo + 1, K, P)`` indexed ``[alpha, k, p]``.

Blue's joint actions at ``p`` are the distinct next joint positions ``p+``. Several robot
assignments can lead to the same multiset ``p+`` in the reduced game; they share the next state
for every red action, so only the cheapest one (per current graph k) matters: the others are
dominated columns of every state's matrix game, and dropping them is exact.

Actions are stored in CSR form over positions: the actions of ``p`` are
``act_ptr[p]:act_ptr[p + 1]``, each with its next position ``act_next`` and its stage cost
``act_cost[:, k]`` :math:`= C(s, a) = \\sum_m W^k_{p_m p^+_m}` for every graph k.

State addressing
----------------
This module is the one place that turns a state into an index and back; every other module
asks the :class:`JointStateGraph`:

* labels ``(positions, graph, ammo)`` to indices ``(alpha, k, p)``:
  :meth:`JointStateGraph.state_index` (one rule for every caller) and back,
  :meth:`JointStateGraph.state_labels`;
* indices to the flat state ``s = (alpha * K + k) * P + p`` of the strategies' CSR arrays
  and of the evaluation's linear systems: :meth:`JointStateGraph.flat_index` and back,
  :meth:`JointStateGraph.split_index` (both vectorised);
* node rows to joint positions: :meth:`JointStateGraph.position_index` (one position) and
  :meth:`JointStateGraph.position_indices` (rows);
* a mixed strategy at a state to labelled entries: :meth:`JointStateGraph.label_blue` and
  :meth:`JointStateGraph.label_red`, which leave out entries below :data:`STRATEGY_CUTOFF`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ModelError, StateError
from .model import Model

__all__ = ["STRATEGY_CUTOFF", "JointStateGraph", "State", "count_joint_game",
           "count_joint_positions"]

#: A state as labels: ``(positions, graph, ammo)``; ``positions`` is one node label per robot,
#: or a single label for every robot.
State = tuple[Any, Any, int]

#: Strategy entries with a probability below this are left out of every labelled strategy
#: (:meth:`JointStateGraph.label_blue`, :meth:`JointStateGraph.label_red`): what
#: ``SolveResult.strategies``, ``BluePolicy.strategy``, the tables, the explorer and the CLI
#: show. The JSON export passes its own smaller cut-off to the same functions.
STRATEGY_CUTOFF = 1e-9


@lru_cache(maxsize=256)
def _multichoose(d: int, c: int) -> NDArray[np.int64]:
    """All multisets of size c from range(d) as sorted rows, shape (C(d + c - 1, c), c)."""
    return np.array(list(itertools.combinations_with_replacement(range(d), c)),
                    dtype=np.int64).reshape(-1, c)


def _multiset_moves(p: NDArray[np.int64], succ: list[NDArray[np.int64]],
                    W: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Candidate next positions of the sorted joint position ``p`` and their costs (C, K).

    Robots on the same node are interchangeable, so for a group of c robots on node v only the
    multisets of c successors of v are enumerated (not the :math:`d^c` ordered choices); the
    groups are then combined by a Cartesian product. Rows are not sorted and may repeat
    (robots on different nodes can swap targets); the caller de-duplicates.
    """
    nodes, mult = np.unique(p, return_counts=True)
    parts_next, parts_cost = [], []
    for v, c in zip(nodes.tolist(), mult.tolist(), strict=True):
        tgt = succ[v][_multichoose(succ[v].size, c)]  # (g, c)
        parts_next.append(tgt)
        parts_cost.append(W[:, v, tgt].sum(axis=2).T)  # (g, K)
    if len(parts_next) == 1:
        return parts_next[0], parts_cost[0]
    grids = np.meshgrid(*[np.arange(t.shape[0]) for t in parts_next], indexing="ij")
    sel = [g.ravel() for g in grids]
    nxt = np.concatenate([t[i] for t, i in zip(parts_next, sel, strict=True)], axis=1)
    cost = parts_cost[0][sel[0]]
    for pc, i in zip(parts_cost[1:], sel[1:], strict=True):
        cost = cost + pc[i]
    return nxt, cost


def count_joint_game(model: Model, *, reduce: bool = True) -> tuple[int, int]:
    """Exact numbers of joint positions P and joint actions A, without building the game.

    The same breadth-first search as :meth:`JointStateGraph.from_model`, keeping only the
    positions and a count of actions per position: memory :math:`O(P M)` plus the candidates
    of one position, instead of the :math:`O(A K)` arrays of the built game.
    """
    return JointStateGraph._explore(model, reduce, keep_actions=False)


def count_joint_positions(num_nodes: int, robots: int, reduce: bool = True) -> int:
    """Upper bound on the number of joint positions: C(N+M-1, M) reduced, N**M otherwise."""
    from math import comb

    return comb(num_nodes + robots - 1, robots) if reduce else num_nodes**robots


class _Keyer:
    """Integer keys of joint positions.

    Positional base-N digits (:math:`N^M < 2^{62}`), or, for multisets that do not fit, the
    robot count of each node in base M + 1 (:math:`(M+1)^N < 2^{62}`: e.g. 40 robots on
    3 nodes).
    """

    def __init__(self, n: int, M: int, reduce: bool) -> None:
        self.n, self.M = n, M
        self.positional = n**M < 2**62
        if self.positional:
            self.base = n ** np.arange(M, dtype=np.int64)
        elif reduce and (M + 1) ** n < 2**62:
            self.base = (M + 1) ** np.arange(n, dtype=np.int64)
        else:
            raise ModelError(f"robots: {M} robots on {n} nodes is too large a joint state space")

    def __call__(self, rows: NDArray[np.int64]) -> NDArray[np.int64]:
        if self.positional:
            return rows @ self.base
        one_hot = rows[..., :, None] == np.arange(self.n)  # (..., M, n)
        return one_hot.sum(axis=-2, dtype=np.int64) @ self.base


def _joint_moves(p: NDArray[np.int64], succ: list[NDArray[np.int64]], W: NDArray[np.float64],
                 base: _Keyer, reduce: bool
                 ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Blue's moves from joint position ``p``: keys, next joint positions ``(C, M)`` and stage
    costs ``(C, K)``. Reduced, moves to the same multiset are merged (sorted by key, the
    cheapest cost kept per graph)."""
    if reduce:
        nxt, cost = _multiset_moves(p, succ, W)
    else:
        grids = np.meshgrid(*[succ[int(v)] for v in p], indexing="ij")
        nxt = np.stack([g.ravel() for g in grids], axis=1)  # (C, M)
        cost = W[:, p[0], nxt[:, 0]].T.copy()
        for m in range(1, p.size):
            cost += W[:, p[m], nxt[:, m]].T
    if reduce:
        nxt = np.sort(nxt, axis=1)
        keys = base(nxt)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        first = np.ones(keys.size, dtype=bool)
        first[1:] = keys[1:] != keys[:-1]
        starts = np.flatnonzero(first)
        cost = np.minimum.reduceat(cost[order], starts, axis=0)
        keys = keys[starts]
        nxt = nxt[order[starts]]
    else:
        keys = base(nxt)
    return keys, nxt, cost


@dataclass(frozen=True, eq=False)
class JointStateGraph:
    """Joint positions, blue's joint actions and red's moves of a model.

    Attributes
    ----------
    model : Model
        The scenario.
    reduced : bool
        Whether robots are indistinguishable (positions are sorted tuples).
    positions : ndarray, shape (P, M)
        Node index of each robot at each joint position (reachable from the start only).
    act_ptr : ndarray, shape (P + 1,)
        CSR pointer: actions of position ``p`` are ``act_ptr[p]:act_ptr[p+1]``.
    act_next : ndarray, shape (A,)
        Next joint position of each action.
    act_cost : ndarray, shape (A, K)
        Stage cost of each action in each graph.
    terminal : int
        Index of the joint position with every robot at the goal (value 0).
    start : int
        Index of the start joint position.
    """

    model: Model
    reduced: bool
    positions: NDArray[np.int64] = field(repr=False)
    act_ptr: NDArray[np.int64] = field(repr=False)
    act_next: NDArray[np.int64] = field(repr=False)
    act_cost: NDArray[np.float64] = field(repr=False)
    terminal: int
    start: int
    _index: dict = field(repr=False, default_factory=dict)

    @classmethod
    def from_model(cls, model: Model, *, reduce: bool = True) -> JointStateGraph:
        """Build the joint state graph reachable from the model's start positions.

        Notes
        -----
        Breadth-first search over joint positions (the start is 0). At each position the
        robots' successor combinations are enumerated with ``np.meshgrid`` (small, so it stays
        in cache), sorted into multisets when ``reduce``, keyed as integers in base N and
        de-duplicated by one sort (keeping the cheapest assignment per graph). Keys are mapped
        to position indices through a dense lookup table when :math:`N^M \\le 2^{25}`, so no
        Python loop runs per action; a dictionary is used above that.
        """
        return cls._explore(model, reduce, keep_actions=True)

    @classmethod
    def _explore(cls, model: Model, reduce: bool, keep_actions: bool):
        """The breadth-first search of :meth:`from_model`; without ``keep_actions`` it only
        counts, returning ``(P, A)`` and keeping no action arrays."""
        n, M = model.num_nodes, model.robots
        base = _Keyer(n, M, reduce)
        K = model.num_graphs
        W = model.W  # (K, n, n), inf where no edge
        succ = [model.out_neighbors(i) for i in range(n)]
        succ[model.goal] = np.array([model.goal])
        table = np.full(n**M, -1, dtype=np.int64) if base.positional and n**M <= 2**25 \
            else None
        index: dict[int, int] = {}

        start_pos = np.array(sorted(model.start_positions) if reduce else model.start_positions,
                             dtype=np.int64)
        positions: list[NDArray[np.int64]] = [start_pos[None, :]]
        flat_rows: list[NDArray[np.int64]] = [start_pos]  # one row per position, for the queue
        start_key = int(base(start_pos))
        if table is not None:
            table[start_key] = 0
        else:
            index[start_key] = 0
        num_pos = 1
        counts: list[int] = []
        nexts: list[NDArray[np.int64]] = []
        costs: list[NDArray[np.float64]] = []
        q = 0
        while q < num_pos:
            p = flat_rows[q]
            keys, nxt, cost = _joint_moves(p, succ, W, base, reduce)
            if table is not None:
                idx = table[keys]
                new = np.flatnonzero(idx < 0)
                if new.size:
                    idx[new] = num_pos + np.arange(new.size)
                    table[keys[new]] = idx[new]
                    num_pos += new.size
                    positions.append(nxt[new])
                    flat_rows.extend(nxt[new])
            else:
                idx = np.empty(keys.size, dtype=np.int64)
                for i, key in enumerate(keys.tolist()):
                    j = index.get(key)
                    if j is None:
                        j = index[key] = num_pos
                        num_pos += 1
                        positions.append(nxt[i][None, :])
                        flat_rows.append(nxt[i])
                    idx[i] = j
            if keep_actions:
                nexts.append(idx)
                costs.append(cost)
            counts.append(idx.size)
            q += 1
        if not keep_actions:
            return num_pos, int(sum(counts))
        pos = np.concatenate(positions).reshape(-1, M)
        if table is not None:
            keys = base(pos)
            index = dict(zip(keys.tolist(), table[keys].tolist(), strict=True))
        goal_key = int(base(np.full(M, model.goal)))
        if goal_key not in index:  # pragma: no cover - validation guarantees reachability
            raise ModelError("goal: not reachable by every robot")
        return cls(
            model=model,
            reduced=reduce,
            positions=pos,
            act_ptr=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            act_next=np.concatenate(nexts),
            act_cost=np.concatenate(costs, axis=0).reshape(-1, K),
            terminal=index[goal_key],
            start=0,
            _index={**index, "_base": base},
        )

    # ------------------------------------------------------------------ sizes
    @property
    def num_positions(self) -> int:
        """Number of joint positions P."""
        return self.positions.shape[0]

    @property
    def num_graphs(self) -> int:
        """Number of graphs K."""
        return self.model.num_graphs

    @property
    def num_ammo(self) -> int:
        """Number of ammo levels, ``ammo + 1``."""
        return self.model.ammo + 1

    @property
    def num_states(self) -> int:
        """Number of game states ``(ammo + 1) * K * P``."""
        return self.num_ammo * self.num_graphs * self.num_positions

    @property
    def num_actions(self) -> int:
        """Total number of blue joint actions over all positions."""
        return int(self.act_next.size)

    @property
    def start_state(self) -> tuple[int, int, int]:
        """The start state as ``(ammo, graph, position)`` indices."""
        return (self.model.ammo, self.model.start_graph, self.start)

    def num_actions_at(self, p: int) -> int:
        """Number of blue joint actions at joint position ``p``."""
        return int(self.act_ptr[p + 1] - self.act_ptr[p])

    # ------------------------------------------------------------------ lookups
    def position_index(self, nodes: list[int] | tuple[int, ...] | NDArray[np.int64]) -> int:
        """Index of a joint position given as node indices (one per robot)."""
        arr = np.asarray(nodes, dtype=np.int64)
        if arr.shape != (self.model.robots,):
            raise StateError(f"positions: expected {self.model.robots} nodes, got {arr.size}")
        return int(self.position_indices(arr[None, :], what="positions")[0])

    def position_indices(self, rows: NDArray[np.int64], *, what: str = "positions"
                         ) -> NDArray[np.int64]:
        """Joint position indices of rows of node indices, shape (R, M) -> (R,).

        Rows are sorted first in a reduced game. ``what`` starts the error message.

        Raises
        ------
        StateError
            Naming the first row that is not a joint position reachable from the start.
        """
        rows = np.asarray(rows, dtype=np.int64)
        if self.reduced:
            rows = np.sort(rows, axis=1)
        keys = self.position_keys(rows)
        out = np.empty(rows.shape[0], dtype=np.int64)
        for i, key in enumerate(keys.tolist()):
            j = self._index.get(int(key))
            if j is None:
                labels = [self.model.nodes[v] for v in rows[i]]
                raise StateError(f"{what}: {labels} is not reachable from the start positions")
            out[i] = j
        return out

    def position_keys(self, rows: NDArray[np.int64]) -> NDArray[np.int64]:
        """Integer keys of joint positions (rows of node indices, sorted if reduced)."""
        return self._index["_base"](np.asarray(rows, dtype=np.int64))

    # ------------------------------------------------------------------ states
    def flat_index(self, a: Any, k: Any, p: Any) -> Any:
        """Flat state index :math:`s = (\\alpha K + k) P + p` (ints or integer arrays)."""
        return (a * self.num_graphs + k) * self.num_positions + p

    def split_index(self, s: Any) -> tuple[Any, Any, Any]:
        """The indices ``(alpha, k, p)`` of flat states ``s`` (an int or an integer array)."""
        K, P = self.num_graphs, self.num_positions
        return s // (K * P), (s // P) % K, s % P

    def state_index(self, state: State | None = None) -> tuple[int, int, int]:
        """``(alpha, k, p)`` indices of a state given by labels; ``None`` is the start state.

        Parameters
        ----------
        state : tuple or None
            ``(positions, graph, ammo)``: one node label per robot (a list or tuple) or a
            single label for every robot, a graph name, and an integer ammo level (a Python
            or numpy integer) in ``[0, ammo]``. An already indexed state can be passed as
            ``("index", alpha, k, p)``. This is the one rule of every method that takes a
            state (results, policies, evaluations, simulations, plots).

        Raises
        ------
        StateError
            Naming the unknown node or graph, the unreachable joint position or the
            out-of-range ammo.
        """
        if state is None:
            return self.start_state
        if isinstance(state, tuple) and len(state) == 4 and state[0] == "index":
            return int(state[1]), int(state[2]), int(state[3])
        if not (isinstance(state, tuple | list) and len(state) == 3):
            raise StateError("state: expected (positions, graph, ammo)")
        positions, graph, ammo = state
        model = self.model
        if not isinstance(positions, list | tuple | np.ndarray):
            positions = [positions]
        try:
            idx = [model.node_index(x) for x in positions]
            k = model.graph_index(graph)
        except ModelError as exc:
            raise StateError(str(exc)) from None
        if len(idx) == 1:
            idx = idx * model.robots
        p = self.position_index(idx)
        if isinstance(ammo, bool) or not (isinstance(ammo, int | np.integer)
                                          and 0 <= ammo <= model.ammo):
            raise StateError(f"state.ammo: must be an integer in [0, {model.ammo}], "
                             f"got {ammo!r}")
        return int(ammo), k, p

    def state_labels(self, a: int, k: int, p: int) -> tuple[tuple, Any, int]:
        """The labels ``(positions, graph, ammo)`` of the state with indices ``(a, k, p)``."""
        model = self.model
        return (tuple(model.nodes[i] for i in self.positions[p]), model.graphs[k], int(a))

    def describe(self, a: int, k: int, p: int) -> str:
        """A state for messages: ``(positions [..], graph g, ammo a)``."""
        pos, g, alpha = self.state_labels(a, k, p)
        return f"(positions {list(pos)}, graph {g}, ammo {alpha})"

    # ------------------------------------------------------------------ strategies
    def label_blue(self, p: int, k: int, acts: NDArray[np.int64], probs: NDArray[np.float64],
                   *, cutoff: float = STRATEGY_CUTOFF, with_next: bool = False) -> list[dict]:
        """Blue's mixed strategy at joint position ``p`` in graph ``k``, with labels.

        ``acts`` are global action indices, ``probs`` their probabilities (repeated actions
        are summed). Returns ``[{"moves": [[from, to], ...], "probability": q}, ...]`` by
        decreasing probability (ties in action order), leaving out ``q < cutoff``; with
        ``with_next`` each entry starts with ``"next"``, the next joint position's labels.
        """
        agg: dict[int, float] = {}
        for j, q in zip(np.asarray(acts).tolist(), np.asarray(probs).tolist(), strict=True):
            agg[j] = agg.get(j, 0.0) + q
        nodes = self.model.nodes
        out = []
        for j, q in sorted(agg.items(), key=lambda t: -t[1]):
            if q < cutoff:
                continue
            moves = [[nodes[u], nodes[v]] for u, v in self.moves(p, j, k)]
            entry = {"moves": moves, "probability": float(q)}
            if with_next:
                entry = {"next": [nodes[i] for i in self.positions[int(self.act_next[j])]],
                         **entry}
            out.append(entry)
        return out

    def label_red(self, probs: NDArray[np.float64], *, cutoff: float = STRATEGY_CUTOFF
                  ) -> list[dict]:
        """Red's mixed strategy (one probability per next graph), with labels.

        Returns ``[{"graph": name, "probability": q}, ...]`` in graph order, leaving out
        ``q < cutoff``.
        """
        graphs = self.model.graphs
        return [{"graph": graphs[g], "probability": float(q)}
                for g, q in enumerate(np.asarray(probs).tolist()) if q >= cutoff]

    def red_rows(self, k: int, alpha: int) -> tuple[int, ...]:
        """Red's actions (next graphs) in graph ``k`` with ammo ``alpha``."""
        return self.model.red_moves[k] if alpha > 0 else (k,)

    def moves(self, p: int, action: int, k: int) -> list[tuple[int, int]]:
        """Per-robot moves ``(from, to)`` (node indices) realising joint action ``action``.

        ``action`` is a global action index in ``act_ptr[p]:act_ptr[p+1]``. In the reduced
        game several assignments reach the same multiset; the cheapest one in graph ``k`` is
        returned (ties broken by the lowest robot-by-robot successor order).
        """
        targets, _ = self.assignments(p)
        j = action - int(self.act_ptr[p])
        return [(int(a), int(b)) for a, b in zip(self.positions[p], targets[j, k], strict=True)]

    def assignments(self, p: int) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """The cheapest robot assignment of every action at joint position ``p`` in every graph.

        Returns
        -------
        targets : ndarray, shape (A_p, K, M)
            ``targets[j, k, m]``: the node robot m (at ``positions[p, m]``) moves to under the
            p's j-th action in graph k; ties broken by the lowest robot-by-robot successor
            order.
        tied : ndarray of bool, shape (A_p, K)
            Whether another assignment of the same cost uses a different multiset of edges
            (then the stage cost :math:`C_k(p, p^+)`, a minimum of sums of weights, has a kink
            in the weights).
        """
        model = self.model
        p_nodes = self.positions[p]
        M, K = p_nodes.size, model.num_graphs
        succ = [model.out_neighbors(int(v)) if v != model.goal else np.array([model.goal])
                for v in p_nodes]
        grids = np.meshgrid(*succ, indexing="ij")
        cand = np.stack([g.ravel() for g in grids], axis=1)  # (C, M), robot-by-robot order
        acts = np.arange(self.act_ptr[p], self.act_ptr[p + 1])
        if self.reduced:
            keys = self.position_keys(np.sort(cand, axis=1))
            want = self.position_keys(np.sort(self.positions[self.act_next[acts]], axis=1))
        else:
            keys = self.position_keys(cand)
            want = self.position_keys(self.positions[self.act_next[acts]])
        order = np.argsort(want)
        pos = np.searchsorted(want[order], keys)
        pos = np.minimum(pos, want.size - 1)
        j_of = order[pos]  # (C,): the action index (within p) each candidate realises
        W = model.W  # (K, n, n)
        cost = W[:, p_nodes[None, :], cand].sum(axis=2).T  # (C, K)
        targets = np.empty((acts.size, K, M), dtype=np.int64)
        tied = np.zeros((acts.size, K), dtype=bool)
        n = model.num_nodes
        edge_key = np.sort(p_nodes[None, :] * n + cand, axis=1)  # multiset of edges used
        for j in range(acts.size):
            rows = np.flatnonzero(j_of == j)
            c = cost[rows]  # (r, K)
            best = np.argmin(c, axis=0)  # first minimum: lowest successor order
            targets[j] = cand[rows[best]]
            if rows.size > 1:
                cmin = c[best, np.arange(K)]
                for kk in range(K):
                    at_min = rows[c[:, kk] <= cmin[kk] * (1 + 1e-12)]
                    if at_min.size > 1 and np.any(edge_key[at_min] != edge_key[at_min[0]]):
                        tied[j, kk] = True
        return targets, tied
