"""The compiled state graph builder against the same construction in NumPy.

``_numpy_explore`` is :meth:`JointStateGraph._explore` without the compiled kernel
(:func:`adgt._state_space_kernels.expand`): the same batches, with the enumeration, the sorts,
the merge of duplicate moves (``np.minimum.reduceat``) and the numbering in NumPy. On
hypothesis-drawn small models (spread starts, float weights that round by order, signed
zeros), every batch size and both look-up paths, the built arrays and the counts (with a
``stop`` callback too) must equal it bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adgt import state_space
from adgt.model import Model
from adgt.state_space import JointStateGraph, _Keyer, _Moves, count_joint_game
from conftest import examples


def _patterns(rows, reduce):
    b, M = rows.shape
    if not reduce or M == 1:
        return [(np.arange(b), tuple(range(M)), (1,) * M)]
    first = np.ones((b, M), dtype=bool)
    first[:, 1:] = rows[:, 1:] != rows[:, :-1]
    length = np.zeros((b, M), dtype=np.int64)
    nxt = np.full(b, M, dtype=np.int64)
    for j in range(M - 1, -1, -1):
        length[:, j] = np.where(first[:, j], nxt - j, 0)
        nxt = np.where(first[:, j], j, nxt)
    kinds, inv = np.unique(length, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    out = []
    for t, kind in enumerate(kinds.tolist()):
        slots = tuple(j for j, c in enumerate(kind) if c)
        out.append((np.flatnonzero(inv == t), slots, tuple(kind[j] for j in slots)))
    return out


def _numpy_batch(rows, moves, base, reduce, with_cost, budget):
    """The NumPy ``_batch_moves``: ``(b, counts, keys, next_rows, costs (A_b, K))``."""
    sizes = np.ones(rows.shape[0], dtype=np.int64)
    groups = []
    for idx, slots, counts in _patterns(rows, reduce):
        tabs = []
        for s, c in zip(slots, counts, strict=True):
            v = rows[idx, s]
            off, size, tgt, cost = moves.group(c, v)
            tabs.append((v, off, size, tgt, cost))
            sizes[idx] *= size[v]
        groups.append((idx, tabs))
    b = max(1, int(np.searchsorted(np.cumsum(sizes), budget, side="right")))
    parts_pos, parts_next, parts_cost = [], [], []
    for idx, tabs in groups:
        sel = idx < b
        if not sel.any():
            continue
        idx = idx[sel]
        S = np.stack([t[2][t[0][sel]] for t in tabs], axis=1)
        n = sizes[idx]
        rep = np.repeat(np.arange(idx.size), n)
        rest = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        digit = [None] * len(tabs)
        for j in range(len(tabs) - 1, -1, -1):
            rest, digit[j] = np.divmod(rest, S[rep, j])
        nxt, cost = [], None
        for (v, off, _, tgt, gc), d in zip(tabs, digit, strict=True):
            row = off[v[sel][rep]] + d
            nxt.append(tgt[row])
            if with_cost:
                cost = gc[row] if cost is None else cost + gc[row]
        parts_pos.append(idx[rep])
        parts_next.append(np.concatenate(nxt, axis=1) if len(nxt) > 1 else nxt[0])
        parts_cost.append(cost)
    pos = np.concatenate(parts_pos)
    nxt = np.concatenate(parts_next)
    cost = np.concatenate(parts_cost) if with_cost else None
    if reduce:
        nxt = np.sort(nxt, axis=1)
        keys = base(nxt)
        order = np.lexsort((keys, pos))
        keys, pos = keys[order], pos[order]
        first = np.ones(keys.size, dtype=bool)
        first[1:] = (keys[1:] != keys[:-1]) | (pos[1:] != pos[:-1])
        starts = np.flatnonzero(first)
        if with_cost:
            cost = np.minimum.reduceat(cost[order], starts, axis=0)
        keys, pos, nxt = keys[starts], pos[starts], nxt[order[starts]]
    else:
        keys = base(nxt)
    return b, np.bincount(pos, minlength=b), keys, nxt, cost


def _numpy_explore(model, reduce, keep_actions, stop=None, budget=1 << 18):
    """The NumPy breadth-first search: ``(positions, act_ptr, act_next, act_cost)`` or
    ``(P, A)`` without ``keep_actions``, plus the ``stop`` calls' arguments."""
    n, M = model.num_nodes, model.robots
    base, moves = _Keyer(n, M, reduce), _Moves(model)
    if not base.positional:
        budget = max(1, budget // (M * n))
    start = np.array(sorted(model.start_positions) if reduce else model.start_positions,
                     dtype=np.int64)
    index = {int(base(start)): 0}  # the dense table and the dictionary number alike
    rows, counts, nexts, costs, calls = [start], [], [], [], []
    q, window, total = 0, 64, 0
    while q < len(rows):
        b, cnt, keys, nxt, cost = _numpy_batch(np.array(rows[q:q + window]), moves, base,
                                               reduce, keep_actions, budget)
        window = min(1 << 14, max(64, 2 * b))
        idx = np.empty(keys.size, dtype=np.int64)
        for i, key in enumerate(keys.tolist()):
            if key not in index:
                index[key] = len(rows)
                rows.append(nxt[i])
            idx[i] = index[key]
        nexts.append(idx)
        costs.append(cost)
        counts.append(cnt)
        q += b
        if stop is not None and not keep_actions:
            total += int(cnt.sum())
            calls.append((len(rows), total))
            if stop(len(rows), total):
                return (len(rows), total), calls
    if not keep_actions:
        return (len(rows), int(np.concatenate(counts).sum())), calls
    return (np.array(rows).reshape(-1, M), np.concatenate([[0], np.cumsum(np.concatenate(counts))]),
            np.concatenate(nexts), np.concatenate(costs)), calls


def _check(model: Model, reduce: bool, budget: int = 1 << 18, dense: bool = True) -> None:
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(state_space, "BATCH_CANDIDATES", budget)
        if not dense:
            mp.setattr(state_space, "DENSE_TABLE_MAX", 0)
        game = JointStateGraph.from_model(model, reduce=reduce)
        (pos, ptr, nxt, cost), _ = _numpy_explore(model, reduce, True, budget=budget)
        assert np.array_equal(game.positions, pos) and game.positions.dtype == np.int64
        assert np.array_equal(game.act_ptr, ptr) and game.act_ptr.dtype == np.int64
        assert np.array_equal(game.act_next, nxt) and game.act_next.dtype == np.int64
        assert game.act_cost.shape == cost.shape and game.act_cost.flags.f_contiguous
        assert game.act_cost.tobytes(order="C") == np.ascontiguousarray(cost).tobytes()
        assert game.start == 0
        assert np.array_equal(game.positions[game.terminal], np.full(model.robots, model.goal))
        assert count_joint_game(model, reduce=reduce) == (pos.shape[0], nxt.size)
        for limit in (0, nxt.size // 3, nxt.size):
            seen = []

            def stop(p, a, seen=seen, limit=limit):
                seen.append((p, a))
                return a > limit

            want, calls = _numpy_explore(model, reduce, False,
                                         stop=lambda p, a, limit=limit: a > limit, budget=budget)
            assert count_joint_game(model, reduce=reduce, stop=stop) == want
            assert seen == calls


_WEIGHTS = st.sampled_from([0.0, -0.0, 0.1, 0.2, 0.3, 0.7, 1.0, 1 / 3, 2.5, 1e-3, 4.0])


@st.composite
def models(draw):
    """A small model: a chain to the goal plus random edges, float (or signed zero) weights,
    optional waiting, robots started together or apart."""
    n = draw(st.integers(2, 6))
    K = draw(st.integers(1, 3))
    M = draw(st.integers(1, 4))
    goal = n - 1
    pairs = [(i, j) for i in range(n - 1) for j in range(n) if i != j]
    extra = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs))) \
        if pairs else []
    edges = sorted(set(extra) | {(i, i + 1) for i in range(n - 1)})
    spec = {"name": "h", "goal": goal, "graphs": [f"g{k}" for k in range(K)],
            "edges": [{"from": i, "to": j, "weights": draw(st.lists(_WEIGHTS, min_size=K,
                                                                     max_size=K))}
                      for i, j in edges],
            "red": {"ammo": 1}, "robots": M,
            "start": {"positions": draw(st.lists(st.integers(0, n - 1), min_size=M,
                                                 max_size=M)) if draw(st.booleans()) else [0]}}
    if draw(st.booleans()):
        spec["wait_cost"] = draw(_WEIGHTS)
    return Model.from_dict(spec)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::adgt.errors.ModelWarning")
@settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(model=models(), reduce=st.booleans(), budget=st.sampled_from([1, 7, 50, 1 << 18]),
       dense=st.booleans())
def test_kernel_matches_the_numpy_batches(model, reduce, budget, dense):
    _check(model, reduce, budget, dense)


@pytest.mark.filterwarnings("ignore::adgt.errors.ModelWarning")
def test_signed_zero_costs_merge_as_numpy():
    """Two assignments to one multiset costing -0.0 and 0.0: the sign np.minimum keeps."""
    edges = [(0, 1, [-0.0, 0.0]), (0, 2, [0.0, -0.0]), (1, 3, [-0.0, 1.0]),
             (2, 3, [0.0, -0.0]), (1, 2, [0.0, -0.0]), (2, 1, [-0.0, 0.0])]
    for wait in (0.0, -0.0):
        model = Model.from_dict({
            "name": "z", "goal": 3, "graphs": ["a", "b"], "wait_cost": wait,
            "edges": [{"from": i, "to": j, "weights": w} for i, j, w in edges],
            "red": {"ammo": 1}, "robots": 2, "start": {"positions": [1, 2]}})
        for reduce in (True, False):
            _check(model, reduce)
        assert np.signbit(JointStateGraph.from_model(model).act_cost).any()
