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
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ModelError, OptionError, StateError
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


def count_joint_game(model: Model, *, reduce: bool = True,
                     stop: Callable[[int, int], bool] | None = None,
                     workers: int = 1) -> tuple[int, int]:
    """Exact numbers of joint positions P and joint actions A, without building the game.

    The same breadth-first search as :meth:`JointStateGraph.from_model`, keeping only the
    positions and a count of actions per position: memory :math:`O(P M)` plus the candidates
    of one batch (:data:`BATCH_CANDIDATES`), instead of the :math:`O(A K)` arrays of the
    built game. ``stop(P, A)``, called with the positions found and the actions counted so
    far (lower bounds of the final counts) after each batch, ends the search early when it
    returns true, with those partial counts: the memory guard's way of refusing a game
    without counting all of it. ``workers`` threads expand each batch, as in
    :meth:`JointStateGraph.from_model`: the same counts; ``stop`` is called after fewer
    batches (``workers`` times larger), so a stopped count's partial numbers may differ.
    """
    return JointStateGraph._explore(model, reduce, keep_actions=False, stop=stop,
                                    workers=workers)


def check_workers(workers: object) -> None:
    """Raise :class:`~adgt.errors.OptionError` (a ValueError) unless ``workers`` is an integer
    >= 1 (not a bool): the thread count of the build, the count and :func:`adgt.solve`."""
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise OptionError(f"workers: must be an integer >= 1, got {workers!r}")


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
        self.base_list = self.base.tolist()

    def key(self, row: list[int]) -> int:
        """The key of one joint position (a list of node indices, sorted if reduced)."""
        base = self.base_list
        if self.positional:
            return sum(v * b for v, b in zip(row, base, strict=True))
        return sum(base[v] for v in row)

    def __call__(self, rows: NDArray[np.int64]) -> NDArray[np.int64]:
        if self.positional:
            return rows @ self.base
        one_hot = rows[..., :, None] == np.arange(self.n)  # (..., M, n)
        return one_hot.sum(axis=-2, dtype=np.int64) @ self.base


class _Moves:
    """Every node's moves and, for c robots on one node, their multisets of targets.

    The successors of node v are its out-edges in the order of ``model.edges`` (the goal keeps
    only its zero loop); ``group(c)`` gives, for every node v, the multisets of c successors
    (rows of :func:`_multichoose`, built on first use, for the nodes asked for) with their
    targets and the summed weights of their c edges per graph. The sums are taken exactly as
    ``W[:, v, targets].sum(axis=2)`` on the dense weights (same operands, same order, same
    memory layout), so every stage cost is bit for bit that of the dense formula.
    """

    def __init__(self, model: Model) -> None:
        n, goal = model.num_nodes, model.goal
        ptr, order = model.out_edges
        deg = np.diff(ptr)
        tails, heads = model.edges[:, 0], model.edges[:, 1]
        loop = int(np.flatnonzero((tails == goal) & (heads == goal))[0])
        keep = np.ones(order.size, dtype=bool)
        keep[ptr[goal]:ptr[goal + 1]] = False
        eid = order[keep]
        deg = deg.copy()
        deg[goal] = 1
        self.ptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(deg, out=self.ptr[1:])
        self.eid = np.insert(eid, self.ptr[goal], loop)  # edge of each (node, successor) slot
        self.tgt = heads[self.eid]
        self.deg = deg
        self.w = np.ascontiguousarray(model.weights.T)[:, None, :]  # (K, 1, E)
        self.n, self.K = n, model.num_graphs
        self._tables: dict[int, _GroupTable] = {}
        self._flat: tuple | None = None

    def group(self, c: int, nodes: NDArray[np.int64]
              ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                         NDArray[np.float64]]:
        """``(off, size, targets, cost)`` for c robots, built at least for ``nodes``: the
        multisets of node v are rows ``off[v]:off[v] + size[v]`` of ``targets`` (G, c) and
        ``cost`` (G, K). Rows are only appended, so earlier offsets stay valid."""
        tab = self._tables.get(c)
        if tab is None:
            tab = self._tables[c] = _GroupTable(self.n, c, self.K)
        # sorted distinct values by counting (np.unique would import numpy.ma at start-up)
        missing = np.flatnonzero(np.bincount(nodes[tab.off[nodes] < 0], minlength=self.n))
        for d in np.flatnonzero(np.bincount(self.deg[missing])).tolist():
            vs = missing[self.deg[missing] == d]
            mc = _multichoose(d, c)  # (g, c) slots of v's successors
            slots = self.ptr[vs][:, None, None] + mc[None]  # (nv, g, c)
            if c == 1:
                cost = self.w[:, 0, self.eid[slots[:, :, 0]]]  # (K, nv, g)
            else:  # the layout of W[:, v, targets]: graphs innermost
                cost = self.w[:, np.zeros_like(slots), self.eid[slots]].sum(axis=3)
            tab.add(vs, self.tgt[slots].reshape(-1, c),
                    cost.transpose(1, 2, 0).reshape(-1, self.K), mc.shape[0])
        return tab.off, tab.size, *tab.arrays()

    def flat(self, M: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                                    NDArray[np.float64]]:
        """Every table built so far as one, for :func:`adgt._state_space_kernels.expand`:
        ``(off, size, targets, cost)`` with ``off[c, v]``, ``size[c, v]`` (shape (M + 1, n);
        ``size[0]`` is 1) the rows of c robots on node v in ``targets`` (R, M; the first c
        columns) and ``cost`` (R, K). Rebuilt only when a table grew."""
        stamp = tuple((c, t.rows) for c, t in sorted(self._tables.items()))
        if self._flat is not None and self._flat[0] == stamp:
            return self._flat[1]
        off = np.full((M + 1, self.n), -1, dtype=np.int64)
        size = np.ones((M + 1, self.n), dtype=np.int64)
        tgts, costs, at = [], [], 0
        for c, tab in sorted(self._tables.items()):
            t, cost = tab.arrays()
            off[c] = np.where(tab.off >= 0, tab.off + at, -1)
            size[c] = tab.size
            pad = np.zeros((t.shape[0], M), dtype=np.int64)
            pad[:, :c] = t
            tgts.append(pad)
            costs.append(cost)
            at += t.shape[0]
        flat = (off, size, np.ascontiguousarray(np.concatenate(tgts)),
                np.ascontiguousarray(np.concatenate(costs)))
        self._flat = (stamp, flat)
        return flat


class _GroupTable:
    """The multisets of c successors of the nodes built so far (see :meth:`_Moves.group`)."""

    def __init__(self, n: int, c: int, K: int) -> None:
        self.off = np.full(n, -1, dtype=np.int64)
        self.size = np.zeros(n, dtype=np.int64)
        self.parts: list[tuple[NDArray[np.int64], NDArray[np.float64]]] = [
            (np.empty((0, c), dtype=np.int64), np.empty((0, K)))]
        self.rows = 0

    def add(self, nodes: NDArray[np.int64], targets: NDArray[np.int64],
            cost: NDArray[np.float64], g: int) -> None:
        self.off[nodes] = self.rows + g * np.arange(nodes.size)
        self.size[nodes] = g
        self.rows += g * nodes.size
        self.parts.append((targets, cost))

    def arrays(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        if len(self.parts) > 1:
            self.parts = [(np.concatenate([t for t, _ in self.parts]),
                           np.concatenate([c for _, c in self.parts]))]
        return self.parts[0]


#: Actions sorted at a time by :meth:`JointStateGraph.action_indices` with distinguishable
#: robots (its memory: a few arrays of this many).
LOOKUP_CHUNK = 1 << 20
#: Largest key range :math:`N^M` looked up through a dense table (int32, 128 MiB at most).
DENSE_TABLE_MAX = 1 << 25
#: Candidate moves enumerated per batch of joint positions (bounds the batch's memory); with
#: ``workers`` threads a batch has ``workers`` times as many, about this many per thread.
BATCH_CANDIDATES = 1 << 18


def _kernels():
    """The builder's loops: compiled (numba, loaded on the first build), or run as Python
    for a small game (:func:`adgt._jit.kernels`, the same bits)."""
    from ._jit import kernels

    return kernels("adgt._state_space_kernels")


def _batch_moves(rows: NDArray[np.int64], moves: _Moves, base: _Keyer, reduce: bool,
                 with_cost: bool, budget: int, table: NDArray[np.int32] | None, num_pos: int,
                 work: dict, pool: ThreadPoolExecutor | None = None, workers: int = 1,
                 store: _ActionStore | None = None
                 ) -> tuple[int, NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                            NDArray[np.float64] | None, NDArray[np.int64]]:
    """Blue's moves from the first b of ``rows`` (b >= 1, at most ``budget`` candidates).

    Returns ``(b, counts, out, next_rows, costs, fresh)``, the moves position after position,
    as the per-position rule gives them: for robots on one node only the multisets of their
    successors are enumerated, groups combined by a Cartesian product (first group slowest)
    and costs summed group after group; reduced, moves to the same multiset are merged
    (sorted by key, the cheapest cost kept per graph). ``costs`` is (K, A_b). With a dense
    ``table`` ``out`` holds the next positions' indices, the new ones numbered from
    ``num_pos`` in order of appearance (entered in ``table``, their rows in ``fresh``), and
    ``next_rows`` is empty; without one ``out`` holds the next positions' keys. The loop is
    compiled (:func:`adgt._state_space_kernels.expand`); here the tables of every group of
    ``rows`` are built first. ``work`` keeps the kernel's output and scratch arrays from one
    batch to the next (grown when a batch needs more): ``counts``, ``next_rows`` and
    ``fresh`` are views of them, valid until the next batch. With a ``store`` (``with_cost``)
    ``out`` and ``costs`` are the store's views of the batch's actions
    (:meth:`_ActionStore.take`), else ``out`` too is the workspace's.

    With a ``pool`` of ``workers`` threads a batch of at least :data:`THREAD_MIN_CANDIDATES`
    candidates is expanded by :func:`_threaded_moves` instead: the same batch, the same
    arrays to the bit.
    """
    _state_space_kernels = _kernels()

    M = rows.shape[1]
    if reduce and M > 1:  # the robots on one node: runs of a sorted row
        first = np.ones(rows.shape, dtype=bool)
        first[:, 1:] = rows[:, 1:] != rows[:, :-1]
        count = np.zeros(rows.shape, dtype=np.int64)  # run length at a run's first slot
        nxt = np.full(rows.shape[0], M, dtype=np.int64)  # the next run's first slot
        for j in range(M - 1, -1, -1):
            count[:, j] = np.where(first[:, j], nxt - j, 0)
            nxt = np.where(first[:, j], j, nxt)
        for c in np.flatnonzero(np.bincount(count[first])).tolist():
            moves.group(c, rows[count == c])
    else:
        count = np.ones(rows.shape, dtype=np.int64)
        moves.group(1, rows.reshape(-1))
    off, size, tgt, cost = moves.flat(M)
    sizes = size[count, rows]  # 1 where no group starts (size[0] is 1)
    per_row = sizes.prod(axis=1)
    total = np.cumsum(per_row)
    b = max(1, int(np.searchsorted(total, budget, side="right")))
    starts = np.maximum(off[count[:b], rows[:b]], 0)
    if pool is not None and b > 1 and int(total[b - 1]) >= THREAD_MIN_CANDIDATES:
        return _threaded_moves(pool, workers, rows[:b], starts, sizes[:b], count[:b], tgt, cost,
                               reduce, base, with_cost, table, num_pos, work, total[:b],
                               per_row[:b], store)
    w = _workspace(work, int(total[b - 1]), max(int(per_row[:b].max()), M), M,
                   cost.shape[1], table is not None, with_cost, _merge_slots(base, reduce))
    out, nxt, acost, fresh = w[:4]
    counts = np.empty(b, dtype=np.int64)
    A, nf = _state_space_kernels.expand(
        rows[:b], starts, sizes[:b], count[:b], tgt, cost,
        reduce, base.positional, base.base, with_cost,
        _NO_TABLE if table is None else table, num_pos, counts, *w)
    if store is None:
        return b, counts, out[:A], nxt[:A], acost[:, :A] if with_cost else None, fresh[:nf]
    put_next, put_cost = store.take(A)
    put_next[:] = out[:A]
    put_cost[:] = acost[:, :A]
    return b, counts, put_next, nxt[:A], put_cost, fresh[:nf]


_NO_TABLE = np.empty(0, dtype=np.int32)

#: Largest key range :math:`N^M` over which the reduced build merges a position's candidate
#: moves through a table (int32, 16 MiB at most, per thread) as it enumerates them; above
#: it, and for the one-hot keys, it sorts all the candidates first (the same moves).
MERGE_TABLE_MAX = 1 << 22


def _merge_slots(base: _Keyer, reduce: bool) -> int:
    """Size of :func:`adgt._state_space_kernels.expand`'s ``slot`` table (0: none)."""
    keys = base.n ** base.M
    return keys if reduce and base.positional and keys <= MERGE_TABLE_MAX else 0

#: Fewest candidate moves of a batch that the threaded build splits among its threads.
THREAD_MIN_CANDIDATES = 1 << 13


def _threaded_moves(pool: ThreadPoolExecutor, workers: int, rows: NDArray[np.int64],
                    starts: NDArray[np.int64], sizes: NDArray[np.int64],
                    count: NDArray[np.int64], tgt: NDArray[np.int64], cost: NDArray[np.float64],
                    reduce: bool, base: _Keyer, with_cost: bool,
                    table: NDArray[np.int32] | None, num_pos: int, work: dict,
                    total: NDArray[np.int64], per_row: NDArray[np.int64],
                    store: _ActionStore | None = None
                    ) -> tuple[int, NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                               NDArray[np.float64] | None, NDArray[np.int64]]:
    """:func:`_batch_moves` of the b positions ``rows`` with ``workers`` threads.

    The positions are cut into at most ``workers`` runs of about equal numbers of candidates
    (``total`` is their running sum), each expanded by :func:`adgt._state_space_kernels.expand`
    in a thread of ``pool`` (the kernel releases the GIL) without a table, into the thread's
    own workspace: each position's moves do not depend on the others'. The moves are then
    numbered run after run in this thread (:func:`adgt._state_space_kernels.number`, or the
    caller's dictionary without a dense ``table``) while the threads copy their runs' costs
    out: the order of first appearance of the serial loop, so the same arrays to the bit.
    Memory: each thread's workspace holds its run's candidates, the batch's in all, plus
    this thread's ``fresh`` rows (as the serial dense loop). With a ``store`` the moves are
    numbered and their costs copied straight into it.
    """
    _state_space_kernels = _kernels()

    b, M = rows.shape
    K = cost.shape[1]
    dense = table is not None
    cuts = np.searchsorted(total, total[-1] * np.arange(1, workers) / workers, side="right")
    bounds = sorted({0, b, *(c for c in cuts.tolist() if 0 < c < b)})
    runs = list(zip(bounds[:-1], bounds[1:], strict=True))
    spaces = work.setdefault("threads", [])
    while len(spaces) < len(runs):
        spaces.append({})
    counts = np.empty(b, dtype=np.int64)
    slots = _merge_slots(base, reduce)

    def expand(t: int) -> int:
        lo, hi = runs[t]
        cand = int(total[hi - 1] - (total[lo - 1] if lo else 0))
        w = _workspace(spaces[t], cand, max(int(per_row[lo:hi].max()), M), M, K, False,
                       with_cost, slots)
        A, _ = _state_space_kernels.expand(
            rows[lo:hi], starts[lo:hi], sizes[lo:hi], count[lo:hi], tgt, cost, reduce,
            base.positional, base.base, with_cost, _NO_TABLE, num_pos, counts[lo:hi], *w)
        return A

    sizes_a = [f.result() for f in [pool.submit(expand, t) for t in range(len(runs))]]
    at = np.concatenate([[0], np.cumsum(sizes_a)]).tolist()
    A = at[-1]
    if store is not None:  # straight into the store
        out, acost = store.take(A)
    else:
        out, acost = np.empty(A, dtype=np.int64), np.empty((K, A)) if with_cost else None
    nxt = np.empty((0 if dense else A, M), dtype=np.int64)

    def copy(t: int) -> None:
        w, lo, hi = spaces[t]["arrays"], at[t], at[t + 1]
        if with_cost:
            acost[:, lo:hi] = w[2][:, :hi - lo]
        if not dense:
            out[lo:hi] = w[0][:hi - lo]
            nxt[lo:hi] = w[1][:hi - lo]

    copies = [pool.submit(copy, t) for t in range(len(runs))]
    nf = 0
    if dense:
        fresh = work.get("fresh")  # the calling thread's new rows, grown (doubled) as needed
        if fresh is None or fresh.shape[0] < A:
            fresh = work["fresh"] = np.empty(
                (max(A, 0 if fresh is None else 2 * fresh.shape[0]), M), dtype=np.int64)
        for t in range(len(runs)):
            w = spaces[t]["arrays"]
            keys = w[0][:at[t + 1] - at[t]]
            nf = _state_space_kernels.number(keys, w[1], table, num_pos, nf, fresh)
            out[at[t]:at[t + 1]] = keys
        fresh_rows = fresh[:nf].copy()
    else:
        fresh_rows = np.empty((0, M), dtype=np.int64)
    for f in copies:
        f.result()
    return b, counts, out, nxt, acost, fresh_rows


def _workspace(work: dict, moves: int, one: int, M: int, K: int, dense: bool,
               with_cost: bool, slots: int = 0) -> tuple[NDArray[Any], ...]:
    """The output and scratch arrays of :func:`adgt._state_space_kernels.expand` for up to
    ``moves`` candidates in a batch and ``one`` (>= M) of one position: kept in ``work`` from
    batch to batch, grown (at least doubled) when too small; the last, the kernel's ``slot``
    table of ``slots`` keys (all -1 between calls: the kernel resets what it used)."""
    if work.get("slot") is None or work["slot"].size != slots:
        work["slot"] = np.full(slots, -1, dtype=np.int32)
    return (*_arrays(work, moves, one, M, K, dense, with_cost), work["slot"])


def _arrays(work: dict, moves: int, one: int, M: int, K: int, dense: bool,
            with_cost: bool) -> tuple[NDArray[Any], ...]:
    """The arrays of :func:`_workspace` but the slot table."""
    have = work.get("size", (0, 0))
    if have[0] < moves or have[1] < one:
        n, s = max(moves, 2 * have[0]), max(one, 2 * have[1])
        work["size"] = (n, s)
        work["arrays"] = (np.empty(n, dtype=np.int64),  # out
                          np.empty((0 if dense else n, M), dtype=np.int64),  # nxt
                          np.empty((K, n if with_cost else 0)),  # acost
                          np.empty((n if dense else 0, M), dtype=np.int64),  # fresh
                          np.empty((6, s), dtype=np.int64),  # work
                          np.empty((s, M), dtype=np.int64),  # crow
                          np.empty((s if with_cost else 0, K)),  # ccost
                          np.empty((1 << 11) + 1, dtype=np.int64),  # bucket
                          np.empty(M, dtype=np.int64), np.empty((M, K)))  # prow, pcost
    return work["arrays"]


#: Bytes of one block of :class:`_ActionStore`: above glibc's largest threshold for serving an
#: allocation by its own mapping (32 MiB), so that every block is returned to the system as
#: soon as it is moved into the game's arrays (smaller pieces freed amid the heap stay
#: resident).
STORE_BLOCK_BYTES = 64 << 20


class _ActionStore:
    """The actions' next positions and K costs, batch after batch, in blocks of up to
    :data:`STORE_BLOCK_BYTES` (one allocation each: the next positions, then the costs graph
    after graph; each block as large as all before it, so a small game takes little), then
    moved into the game's two arrays block after block, each block dropped once moved: the
    build's peak is the game plus one block, where pieces per batch concatenated at the end
    would hold the actions twice."""

    def __init__(self, K: int) -> None:
        self.K = K
        self.cap = max(1, STORE_BLOCK_BYTES // (8 * (K + 1)))  # actions per block
        self.blocks: list[tuple[NDArray[np.int64], NDArray[np.float64], int] | None] = []
        self.size = 0

    def take(self, n: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Storage for the next ``n`` actions: views ``(next (n,), costs (K, n))`` to fill.
        A batch that does not fit the last block starts a new one (of ``n`` if larger): its
        pages never written stay unallocated."""
        last = self.blocks[-1] if self.blocks else None
        if last is None or last[2] + n > last[0].size:
            cap = max(min(self.cap, max(self.size, 1 << 16)), n)  # doubling up to a full block
            raw = np.empty((self.K + 1) * cap, dtype=np.float64)
            last = (raw[:cap].view(np.int64), raw[cap:].reshape(self.K, cap), 0)
            self.blocks.append(last)
        nxt, cost, used = last
        self.blocks[-1] = (nxt, cost, used + n)
        self.size += n
        return nxt[used:used + n], cost[:, used:used + n]

    def move(self, pool: ThreadPoolExecutor | None = None, workers: int = 1
             ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """The (A,) next positions and (A, K) column-major costs (each graph's column
        contiguous), filled block after block (with a ``pool``, ``workers`` threads moving
        runs of blocks: NumPy's copies release the GIL), each block dropped once copied."""
        A, K = self.size, self.K
        nxt, cost = np.empty(A, dtype=np.int64), np.empty((A, K), order="F")
        at = np.concatenate([[0], np.cumsum([b[2] for b in self.blocks], dtype=np.int64)])

        def fill(lo: int, hi: int) -> None:
            for i in range(lo, hi):
                bn, bc, used = self.blocks[i]
                nxt[at[i]:at[i + 1]] = bn[:used]
                cost[at[i]:at[i + 1]] = bc[:, :used].T
                self.blocks[i] = None  # the block's mapping goes back to the system

        if pool is None:
            fill(0, len(self.blocks))
        else:
            cuts = np.searchsorted(at[1:], A * np.arange(1, workers) / workers, side="right")
            bounds = sorted({0, len(self.blocks), *cuts.tolist()})
            for f in [pool.submit(fill, lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:],
                                                                   strict=True)]:
                f.result()
        self.blocks = []
        return nxt, cost


@lru_cache(maxsize=4096)
def _red_row_index(rows: tuple[int, ...], k: int, alpha: int
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:meth:`JointStateGraph.red_row_index` of red's moves ``rows`` (read-only, cached)."""
    layer = np.array([alpha if r == k else alpha - 1 for r in rows], dtype=np.int64)
    graph = np.array(rows, dtype=np.int64)
    layer.flags.writeable = graph.flags.writeable = False
    return layer, graph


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
        Next joint position of each action; in a reduced game a position's actions are in
        increasing key order of their next positions (:meth:`action_indices` relies on it).
    act_cost : ndarray, shape (A, K)
        Stage cost of each action in each graph, column-major (Fortran order), so that one
        graph's costs ``act_cost[:, k]`` are contiguous: every sweep reads them graph by graph.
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
    def from_model(cls, model: Model, *, reduce: bool = True,
                   workers: int = 1) -> JointStateGraph:
        """Build the joint state graph reachable from the model's start positions.

        Notes
        -----
        Breadth-first search over joint positions (the start is 0), expanding batches of
        positions at once. For the c robots on one node only the multisets of c of its
        successors are enumerated (tables per node, built once in NumPy), the groups are
        combined by a Cartesian product, the next positions sorted into multisets when
        ``reduce``, keyed as integers in base N and de-duplicated per position by a stable
        radix sort (keeping the cheapest assignment per graph), all in one compiled loop
        (:func:`adgt._state_space_kernels.expand`). Keys are mapped to position indices
        through a dense lookup table, in the same loop, when :math:`N^M \\le 2^{25}`, a
        dictionary (one look-up per distinct key of a batch) above that. The dense weights
        ``model.W`` are never built: costs are gathered from ``model.weights``.

        With ``workers`` > 1 the positions of a batch are expanded by that many threads
        (:func:`_threaded_moves`: the kernel releases the GIL) and numbered in order in this
        one: every array is bit for bit that of ``workers=1``, which runs no thread.
        """
        return cls._explore(model, reduce, keep_actions=True, workers=workers)

    @classmethod
    def build_until(cls, model: Model, stop: Callable[[int, int], bool], *,
                    reduce: bool = True, workers: int = 1
                    ) -> tuple[JointStateGraph | None, int, int]:
        """:meth:`from_model` that counts as it builds and gives up when ``stop`` says so.

        ``stop(P, A)`` is called with the positions found and the actions built so far
        (lower bounds of the final counts) after each batch, exactly as by
        :func:`count_joint_game` (the same batches, so the same calls): the memory guard
        builds a game it must count instead of counting it first, so the positions are
        expanded once. Returns ``(game, P, A)``, the game that of :meth:`from_model` bit for
        bit; ``(None, P, A)`` with the partial counts when ``stop`` returned true (after the
        last batch too), the arrays built so far dropped.
        """
        out = cls._explore(model, reduce, keep_actions=True, stop=stop, workers=workers)
        if isinstance(out, tuple):
            return None, *out
        return out, out.num_positions, out.num_actions

    @classmethod
    def _explore(cls, model: Model, reduce: bool, keep_actions: bool,
                 stop: Callable[[int, int], bool] | None = None, workers: int = 1):
        """The breadth-first search of :meth:`from_model`; without ``keep_actions`` it only
        counts, returning ``(P, A)`` and keeping no action arrays. Either way it returns the
        partial ``(P, A)`` once ``stop`` says so (:func:`count_joint_game`,
        :meth:`build_until`).

        Positions are expanded in batches (:func:`_batch_moves`, at most
        :data:`BATCH_CANDIDATES` candidate moves each) in queue order, and the new positions
        of a batch numbered in the order they first appear in it: the same numbering as
        expanding one position at a time. ``workers`` > 1: a pool of that many threads
        expands each batch (:func:`_threaded_moves`) and copies the costs out; a batch then
        has up to ``workers`` times :data:`BATCH_CANDIDATES` candidates (about one serial
        batch per thread: a game of few positions with many moves each, one or two per serial
        batch, still gives every thread work), so ``stop`` is called after fewer, larger
        batches, with other partial counts (lower bounds all the same).
        """
        check_workers(workers)
        if workers == 1:
            return cls._search(model, reduce, keep_actions, stop, None, 1)
        with ThreadPoolExecutor(int(workers), thread_name_prefix="adgt-build") as pool:
            return cls._search(model, reduce, keep_actions, stop, pool, int(workers))

    @classmethod
    def _search(cls, model: Model, reduce: bool, keep_actions: bool,
                stop: Callable[[int, int], bool] | None, pool: ThreadPoolExecutor | None,
                workers: int):
        """The body of :meth:`_explore`, with its thread pool (None: serial)."""
        n, M = model.num_nodes, model.robots
        base = _Keyer(n, M, reduce)
        moves = _Moves(model)
        table = np.full(n**M, -1, dtype=np.int32) \
            if base.positional and n**M <= DENSE_TABLE_MAX else None
        index: dict[int, int] = {}
        work: dict = {}
        budget = BATCH_CANDIDATES if base.positional else max(1, BATCH_CANDIDATES // (M * n))
        budget *= workers  # threaded: a batch's candidates for each thread

        start_pos = np.array(sorted(model.start_positions) if reduce else model.start_positions,
                             dtype=np.int64)
        buf = np.empty((1024, M), dtype=np.int64)  # the queue: every position found so far
        buf[0] = start_pos
        start_key = int(base(start_pos))
        if table is not None:
            table[start_key] = 0
        else:
            index[start_key] = 0
        num_pos, q, window, total = 1, 0, 64, 0
        counts: list[NDArray[np.int64]] = []
        store = _ActionStore(model.num_graphs) if keep_actions else None
        while q < num_pos:
            rows = buf[q:min(num_pos, q + window)]
            b, cnt, idx, nxt, cost, fresh_rows = _batch_moves(
                rows, moves, base, reduce, keep_actions, budget, table, num_pos, work, pool,
                workers, store)
            window = min(1 << 14, max(64, 2 * b))
            if table is None:
                keys = idx
                ukeys, first, inv = np.unique(keys, return_index=True, return_inverse=True)
                found = np.empty(ukeys.size, dtype=np.int64)
                fresh_list = []
                for u in np.argsort(first, kind="stable").tolist():
                    key = int(ukeys[u])
                    j = index.get(key)
                    if j is None:
                        j = index[key] = num_pos + len(fresh_list)
                        fresh_list.append(int(first[u]))
                    found[u] = j
                idx[:] = found[inv.reshape(-1)]  # in place: in the store, keys to indices
                fresh_rows = nxt[np.array(fresh_list, dtype=np.int64)]
            if fresh_rows.shape[0]:
                while num_pos + fresh_rows.shape[0] > buf.shape[0]:
                    buf = np.concatenate([buf, np.empty_like(buf)])
                buf[num_pos:num_pos + fresh_rows.shape[0]] = fresh_rows
                num_pos += fresh_rows.shape[0]
            counts.append(cnt)
            q += b
            if stop is not None:
                total += int(cnt.sum())
                if stop(num_pos, total):
                    return num_pos, total
        counts_all = np.concatenate(counts)
        if not keep_actions:
            return num_pos, int(counts_all.sum())
        act_next, act_cost = store.move(pool, workers)
        pos = buf[:num_pos].copy()
        keys = base(pos)
        order = np.argsort(keys, kind="stable")
        lookup = {"keys": keys[order], "index": order, "_base": base}
        game = cls(
            model=model,
            reduced=reduce,
            positions=pos,
            act_ptr=np.concatenate([[0], np.cumsum(counts_all)]).astype(np.int64),
            act_next=act_next,
            act_cost=act_cost,
            terminal=-1,
            start=0,
            _index=lookup,
        )
        terminal = game._lookup(base(np.full((1, M), model.goal)))[0]
        if terminal < 0:  # pragma: no cover - validation guarantees reachability
            raise ModelError("goal: not reachable by every robot")
        object.__setattr__(game, "terminal", int(terminal))
        return game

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
        if rows.shape[0] <= 4:  # a few rows (one per call in the policies): no array work
            known, index, base = self._index["keys"], self._index["index"], self._index["_base"]
            found = []
            for row in rows.tolist():
                key = base.key(sorted(row) if self.reduced else row)
                at = int(known.searchsorted(key))
                if at == known.size or int(known[at]) != key:
                    labels = [self.model.nodes[v] for v in (sorted(row) if self.reduced
                                                            else row)]
                    raise StateError(f"{what}: {labels} is not reachable from the start "
                                     "positions")
                found.append(int(index[at]))
            return np.array(found, dtype=np.int64)
        if self.reduced:
            rows = np.sort(rows, axis=1)
        out = self._lookup(self.position_keys(rows))
        bad = np.flatnonzero(out < 0)
        if bad.size:
            labels = [self.model.nodes[v] for v in rows[bad[0]]]
            raise StateError(f"{what}: {labels} is not reachable from the start positions")
        return out

    def _lookup(self, keys: NDArray[np.int64]) -> NDArray[np.int64]:
        """Position indices of integer keys, -1 for a key of no position."""
        known, index = self._index["keys"], self._index["index"]
        at = np.minimum(np.searchsorted(known, keys), known.size - 1)
        return np.where(known[at] == keys, index[at], -1)

    def action_indices(self, p: Any, q: Any) -> NDArray[np.int64]:
        """Global indices of the actions from joint positions ``p`` to next positions ``q``.

        ``p`` and ``q`` are position indices (integer arrays, broadcast together); -1 where
        no action of ``p`` leads to ``q`` (or an index is out of range). No array over all
        the actions is made: in a reduced game the actions of a position are in increasing
        key order of their next positions (the builder's order), so each query is a binary
        search in its position's actions, vectorised over the queries; with distinguishable
        robots the positions' actions are sorted a chunk of about :data:`LOOKUP_CHUNK` at a
        time.
        """
        p, q = np.broadcast_arrays(np.asarray(p, dtype=np.int64), np.asarray(q, dtype=np.int64))
        shape, p, q = p.shape, p.ravel(), q.ravel()
        P, A, ptr, nxt = self.num_positions, self.num_actions, self.act_ptr, self.act_next
        ok = (p >= 0) & (p < P) & (q >= 0) & (q < P)
        p, q = np.where(ok, p, 0), np.where(ok, q, 0)
        if A == 0:
            return np.full(shape, -1, dtype=np.int64)
        if self.reduced:
            rank = np.empty(P, dtype=np.int64)  # each position's place in key order
            rank[self._index["index"]] = np.arange(P)
            want, lo, end = rank[q], ptr[p], ptr[p + 1]
            hi = end.copy()
            while True:  # lo: the first action of p whose next position's key is >= q's
                live = np.flatnonzero(lo < hi)
                if not live.size:
                    break
                mid = (lo[live] + hi[live]) // 2
                below = rank[nxt[mid]] < want[live]
                lo[live[below]] = mid[below] + 1
                hi[live[~below]] = mid[~below]
            at = np.minimum(lo, A - 1)
            found = ok & (lo < end) & (nxt[at] == q)
            return np.where(found, at, -1).reshape(shape)
        out = np.full(p.size, -1, dtype=np.int64)
        order = np.argsort(p, kind="stable")
        ps = p[order]
        cuts = np.searchsorted(ptr, np.arange(LOOKUP_CHUNK, A, LOOKUP_CHUNK))
        bounds = np.unique(np.concatenate([[0], cuts, [P]]))
        for p0, p1 in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
            q0, q1 = np.searchsorted(ps, [p0, p1])
            if q0 == q1:
                continue
            lo, hi = int(ptr[p0]), int(ptr[p1])
            keys = np.repeat(np.arange(p0, p1), np.diff(ptr[p0:p1 + 1])) * P + nxt[lo:hi]
            srt = np.argsort(keys, kind="stable")
            keys = keys[srt]
            sel = order[q0:q1]
            want = p[sel] * P + q[sel]
            i = np.minimum(np.searchsorted(keys, want), max(keys.size - 1, 0))
            hit = (keys[i] == want) if keys.size else np.zeros(sel.size, dtype=bool)
            out[sel] = np.where(hit & ok[sel], lo + srt[i] if keys.size else -1, -1)
        return out.reshape(shape)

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

    def red_row_index(self, k: int, alpha: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The (ammo, graph) indices of the continuation values of block (k, alpha): for a
        value array V of shape (ammo + 1, K, P), ``V[game.red_row_index(k, alpha)]`` is the
        (m, P) array whose row i is :math:`V(\\cdot, k^+_i, \\alpha - [k^+_i \\ne k])` for
        red's i-th move ``red_rows(k, alpha)[i]`` (a fresh copy; the indices are cached and
        read-only)."""
        return _red_row_index(tuple(self.red_rows(k, alpha)), int(k), int(alpha))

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
        eptr, eorder = model.out_edges
        eids = [eorder[eptr[v]:eptr[v + 1]] for v in p_nodes.tolist()]
        eids = [e[model.edges[e, 1] == model.goal] if v == model.goal else e
                for v, e in zip(p_nodes.tolist(), eids, strict=True)]  # the goal's zero loop
        egrid = np.meshgrid(*eids, indexing="ij")
        edge = np.stack([g.ravel() for g in egrid], axis=1)  # (C, M): the edges of cand
        w = model.weights.T[:, None, :]  # (K, 1, E): the layout of W[:, p_nodes, cand]
        cost = w[:, np.zeros_like(edge), edge].sum(axis=2).T  # (C, K)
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
