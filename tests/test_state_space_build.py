"""The batched joint state graph construction against the per-position reference.

``_reference_build`` is the construction without the batched breadth-first search
(one position at a time, costs from the dense weights ``model.W``); the arrays of
:meth:`JointStateGraph.from_model` must equal it bit for bit: same positions in the same
order, same actions, same costs (compared as bytes, so even the sign of a zero counts).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt import state_space
from adgt.generators import grid_model, random_model
from adgt.model import Model
from adgt.state_space import JointStateGraph, _Keyer, count_joint_game
from conftest import tiny_random_model

MODELS = sorted(p for p in (Path(__file__).parent.parent / "models").glob("*.yaml")
                if not p.name.endswith(".study.yaml"))


def _ref_multiset_moves(p, succ, W):
    nodes, mult = np.unique(p, return_counts=True)
    parts_next, parts_cost = [], []
    for v, c in zip(nodes.tolist(), mult.tolist(), strict=True):
        combos = np.array(list(itertools.combinations_with_replacement(range(succ[v].size), c)),
                          dtype=np.int64).reshape(-1, c)
        tgt = succ[v][combos]
        parts_next.append(tgt)
        parts_cost.append(W[:, v, tgt].sum(axis=2).T)
    if len(parts_next) == 1:
        return parts_next[0], parts_cost[0]
    grids = np.meshgrid(*[np.arange(t.shape[0]) for t in parts_next], indexing="ij")
    sel = [g.ravel() for g in grids]
    nxt = np.concatenate([t[i] for t, i in zip(parts_next, sel, strict=True)], axis=1)
    cost = parts_cost[0][sel[0]]
    for pc, i in zip(parts_cost[1:], sel[1:], strict=True):
        cost = cost + pc[i]
    return nxt, cost


def _ref_joint_moves(p, succ, W, base, reduce):
    if reduce:
        nxt, cost = _ref_multiset_moves(p, succ, W)
        nxt = np.sort(nxt, axis=1)
        keys = base(nxt)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        first = np.ones(keys.size, dtype=bool)
        first[1:] = keys[1:] != keys[:-1]
        starts = np.flatnonzero(first)
        return keys[starts], nxt[order[starts]], np.minimum.reduceat(cost[order], starts, axis=0)
    grids = np.meshgrid(*[succ[int(v)] for v in p], indexing="ij")
    nxt = np.stack([g.ravel() for g in grids], axis=1)
    cost = W[:, p[0], nxt[:, 0]].T.copy()
    for m in range(1, p.size):
        cost += W[:, p[m], nxt[:, m]].T
    return base(nxt), nxt, cost


def _reference_build(model: Model, reduce: bool):
    """(positions, act_ptr, act_next, act_cost, terminal): one position at a time."""
    n, M = model.num_nodes, model.robots
    base = _Keyer(n, M, reduce)
    W = model.W
    succ = [model.edges[model.edges[:, 0] == i, 1] for i in range(n)]
    succ[model.goal] = np.array([model.goal])
    start = np.array(sorted(model.start_positions) if reduce else model.start_positions,
                     dtype=np.int64)
    index = {int(base(start)): 0}
    rows, counts, nexts, costs = [start], [], [], []
    q = 0
    while q < len(rows):
        keys, nxt, cost = _ref_joint_moves(rows[q], succ, W, base, reduce)
        idx = np.empty(keys.size, dtype=np.int64)
        for i, key in enumerate(keys.tolist()):
            j = index.get(key)
            if j is None:
                j = index[key] = len(rows)
                rows.append(nxt[i])
            idx[i] = j
        nexts.append(idx)
        costs.append(cost)
        counts.append(idx.size)
        q += 1
    terminal = index[int(base(np.full(M, model.goal)))]
    return (np.array(rows).reshape(-1, M), np.concatenate([[0], np.cumsum(counts)]),
            np.concatenate(nexts), np.concatenate(costs).reshape(-1, model.num_graphs), terminal)


def _assert_same(model: Model, reduce: bool) -> JointStateGraph:
    game = JointStateGraph.from_model(model, reduce=reduce)
    pos, ptr, nxt, cost, terminal = _reference_build(model, reduce)
    assert game.positions.dtype == np.int64 and game.act_next.dtype == np.int64
    assert game.act_ptr.dtype == np.int64 and game.act_cost.dtype == np.float64
    assert np.array_equal(game.positions, pos)
    assert np.array_equal(game.act_ptr, ptr)
    assert np.array_equal(game.act_next, nxt)
    assert game.act_cost.shape == cost.shape
    assert game.act_cost.tobytes() == np.ascontiguousarray(cost).tobytes()
    assert game.act_cost.flags.f_contiguous  # each graph's column is read contiguously
    assert game.terminal == terminal and game.start == 0
    assert count_joint_game(model, reduce=reduce) == (pos.shape[0], nxt.size)
    assert np.array_equal(game.position_indices(pos), np.arange(pos.shape[0]))
    _assert_same_game(JointStateGraph.build_until(model, lambda p, a: False, reduce=reduce),
                      game)
    return game


def _assert_same_game(built, game: JointStateGraph) -> None:
    """``built`` (``build_until``'s ``(game, P, A)``) holds ``game``'s arrays, to the byte."""
    other, P, A = built
    assert (game.num_positions, game.num_actions) == (P, A)
    for name in ("positions", "act_ptr", "act_next", "act_cost"):
        a, b = getattr(other, name), getattr(game, name)
        assert a.dtype == b.dtype and a.shape == b.shape and a.strides == b.strides, name
        assert a.tobytes(order="A") == b.tobytes(order="A"), name
    assert (other.terminal, other.start, other.reduced) == (game.terminal, game.start,
                                                            game.reduced)
    assert np.array_equal(other._index["keys"], game._index["keys"])
    assert np.array_equal(other._index["index"], game._index["index"])


def _float_weights(model: Model, seed: int) -> Model:
    """The model with irrational-ish weights, so that sums round differently by order."""
    rng = np.random.default_rng(seed)
    spec = model.to_dict()
    for e in spec["edges"]:
        e["weights"] = [0.0 if e["from"] == e["to"] == spec["goal"] else
                        float(rng.uniform(0.1, 3.0)) for _ in e["weights"]]
    if spec.get("wait_cost") is not None:
        spec["wait_cost"] = 0.7 + 1e-9 * seed
    return Model.from_dict(spec)


@pytest.mark.slow
@pytest.mark.parametrize("path", MODELS, ids=lambda p: p.stem)
@pytest.mark.parametrize("reduce", [True, False])
def test_library_models(path, reduce):
    model = adgt.load_model(path)
    for robots in sorted({model.robots, 1, 2, 3}):
        _assert_same(model.with_(robots=robots), reduce)


@pytest.mark.slow
@pytest.mark.parametrize("robots", [1, 2, 3, 4])
@pytest.mark.parametrize("reduce", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_random_models(robots, reduce, seed):
    n = 7 if robots <= 2 else 5
    model = random_model(n, seed=seed, robots=robots, ammo=1,
                         edge_probability=0.3 + 0.1 * (seed % 4))
    _assert_same(model, reduce)
    _assert_same(_float_weights(model, seed), reduce)
    _assert_same(tiny_random_model(5, seed=seed, K=2, ammo=1, robots=robots), reduce)


@pytest.mark.slow
@pytest.mark.parametrize("reduce", [True, False])
def test_spread_start_and_grids(reduce):
    """Robots starting apart, a road grid and float weights on it."""
    model = grid_model(4, 5, seed=3, robots=3, ammo=1)
    _assert_same(model.with_(positions=[1, 7, 12]), reduce)
    _assert_same(_float_weights(grid_model(3, 4, seed=1, robots=2, ammo=1), 5), reduce)


def test_many_robots_on_one_node():
    """Groups of 8 or more robots (sums of 8+ weights) and the one-hot keys of 62 robots."""
    line = {"name": "line", "goal": 3, "graphs": ["a", "b"], "wait_cost": 0.3,
            "edges": [{"from": 1, "to": 2, "weights": [0.1, 0.7]},
                      {"from": 2, "to": 3, "weights": [0.2, 0.3]},
                      {"from": 1, "to": 3, "weights": [0.35, 1.3]},
                      {"from": 2, "to": 1, "weights": [0.15, 0.45]}],
            "red": {"ammo": 1}, "start": {"positions": [1]}}
    for robots in (9, 12):
        _assert_same(Model.from_dict({**line, "robots": robots}), True)
    pair = {**line, "goal": 2, "edges": line["edges"][:1], "robots": 62}
    game = _assert_same(Model.from_dict(pair), True)
    assert not game._index["_base"].positional


@pytest.mark.parametrize("seed", range(3))
def test_merge_table_and_sort_give_the_same_bits(monkeypatch, seed):
    """Candidates merged through the slot table as they are enumerated, or all sorted first
    (key ranges above ``MERGE_TABLE_MAX``): the reference's arrays either way, float
    weights included (the cheapest of equal keys kept in the same order)."""
    model = random_model(7, seed=seed, robots=3, ammo=1, edge_probability=0.6)
    for m in (model, _float_weights(model, seed)):
        assert state_space._merge_slots(_Keyer(m.num_nodes, 3, True), True) > 0
        _assert_same(m, True)
    monkeypatch.setattr(state_space, "MERGE_TABLE_MAX", 0)
    for m in (model, _float_weights(model, seed)):
        _assert_same(m, True)


def test_batches_and_dictionary_path(monkeypatch):
    """Tiny batches and the dictionary look-up (no dense table) give the same arrays."""
    model = random_model(7, seed=2, robots=3, ammo=1)
    monkeypatch.setattr(state_space, "BATCH_CANDIDATES", 5)
    _assert_same(model, True)
    monkeypatch.setattr(state_space, "DENSE_TABLE_MAX", 1)
    _assert_same(model, True)
    _assert_same(model, False)
    monkeypatch.setattr(state_space, "MERGE_TABLE_MAX", 0)
    _assert_same(model, True)
    monkeypatch.setattr(state_space, "BATCH_CANDIDATES", 1 << 18)
    _assert_same(random_model(8, seed=5, robots=2, ammo=1), True)


def test_position_indices_names_the_unreachable_row():
    model = adgt.load_model(MODELS[0]).with_(robots=2)
    game = JointStateGraph.from_model(model)
    rows = np.array([game.positions[0], game.positions[-1]])
    assert game.position_indices(rows).tolist() == [0, game.num_positions - 1]
    missing = [v for v in range(model.num_nodes)
               if game.position_keys(np.full((1, 2), v))[0] not in set(
                   game.position_keys(game.positions).tolist())]
    if missing:
        with pytest.raises(adgt.StateError, match="is not reachable"):
            game.position_indices(np.full((1, 2), missing[0]))


@pytest.mark.parametrize("workers", [1, 2])
def test_build_until_stops_where_the_count_stops(monkeypatch, workers):
    """The build that counts calls ``stop`` with the count's partial numbers, batch after
    batch, and gives up at the same one; never stopped it is ``from_model``'s game."""
    monkeypatch.setattr(state_space, "BATCH_CANDIDATES", 64)
    model = random_model(8, seed=3, robots=3, ammo=1)
    game = JointStateGraph.from_model(model, workers=workers)
    seen_count, seen_build = [], []
    count_joint_game(model, stop=lambda p, a: seen_count.append((p, a)) or False,
                     workers=workers)
    built = JointStateGraph.build_until(model, lambda p, a: seen_build.append((p, a)) or False,
                                        workers=workers)
    assert len(seen_count) > 3 and seen_build == seen_count
    assert seen_count[-1] == (game.num_positions, game.num_actions)
    _assert_same_game(built, game)
    limit = seen_count[len(seen_count) // 2][1]
    assert JointStateGraph.build_until(model, lambda p, a: a >= limit, workers=workers) == \
        (None, *count_joint_game(model, stop=lambda p, a: a >= limit, workers=workers))
    # stopped after the last batch: refused on the full counts
    last = seen_count[-1]
    assert JointStateGraph.build_until(model, lambda p, a: (p, a) == last) == (None, *last)


@pytest.mark.parametrize(("n", "robots", "seed", "reduce"),
                         [(8, 3, 0, True), (9, 2, 4, True), (10, 3, 1, True)])
def test_guard_builds_the_game_it_counts(n, robots, seed, reduce):
    """Where the memory guard must count, ``check_and_build`` builds instead: the same size
    and refusals as ``check_resources``, and ``from_model``'s arrays."""
    from adgt import resources

    model = random_model(n, seed=seed, robots=robots, ammo=2)
    bound = resources.game_size(model, reduce=reduce)
    exact = resources.game_size(model, reduce=reduce, exact=True)
    size, built = resources.check_and_build(model, reduce=reduce, budget=bound.memory_bytes)
    assert built is None and size == resources.check_resources(model, reduce=reduce,
                                                               budget=bound.memory_bytes)
    assert exact.memory_bytes < bound.memory_bytes
    between = (exact.memory_bytes + bound.memory_bytes) // 2
    size, built = resources.check_and_build(model, reduce=reduce, budget=between)
    assert size == resources.check_resources(model, reduce=reduce, budget=between)
    assert size.exact and size == exact
    game = JointStateGraph.from_model(model, reduce=reduce)
    _assert_same_game((built, size.num_positions, size.num_actions), game)
    for budget in (exact.memory_bytes - 1, exact.memory_bytes // 2):
        with pytest.raises(adgt.ResourceError) as refused:
            resources.check_resources(model, reduce=reduce, budget=budget)
        with pytest.raises(adgt.ResourceError) as built_refused:
            resources.check_and_build(model, reduce=reduce, budget=budget)
        assert str(built_refused.value) == str(refused.value)


@pytest.mark.parametrize("reduce", [True, False])
def test_action_indices_find_every_action_and_only_those(monkeypatch, reduce):
    """``action_indices(p, q)``: each action's index from its position and next position
    (a binary search in a reduced game, chunked sorts otherwise), -1 for any other pair."""
    monkeypatch.setattr(state_space, "LOOKUP_CHUNK", 97)  # several chunks
    game = JointStateGraph.from_model(random_model(7, seed=4, robots=3, ammo=1), reduce=reduce)
    P, ptr = game.num_positions, game.act_ptr
    pos_of = np.repeat(np.arange(P), np.diff(ptr))
    rng = np.random.default_rng(0)
    perm = rng.permutation(game.num_actions)  # queries in any order
    assert np.array_equal(game.action_indices(pos_of[perm], game.act_next[perm]), perm)
    p, q = rng.integers(-1, P + 1, size=(2, 4000))
    got = game.action_indices(p, q)
    want = np.full(p.size, -1)
    for i, (a, b) in enumerate(zip(p.tolist(), q.tolist(), strict=True)):
        if 0 <= a < P:
            hit = np.flatnonzero(game.act_next[ptr[a]:ptr[a + 1]] == b)
            want[i] = ptr[a] + hit[0] if hit.size else -1
    assert (want >= 0).any() and (want < 0).any()
    assert np.array_equal(got, want)
    assert game.action_indices(np.int64(0), game.act_next[:1]).shape == (1,)
