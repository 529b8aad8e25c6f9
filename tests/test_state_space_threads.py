"""The threaded joint state graph build (``workers`` > 1) against the serial one, bit for bit.

Every array of :meth:`JointStateGraph.from_model` (positions, CSR pointers, next positions,
costs compared as bytes, the look-up, terminal and start) must be that of ``workers=1`` for
every number of threads, and :func:`count_joint_game` must give the same counts and call its
``stop`` with the same partial counts. ``THREAD_MIN_CANDIDATES`` is set to 0 so that every
batch of two or more positions goes through the threads, also on small games.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from adgt import state_space
from adgt.generators import grid_model, random_model
from adgt.model import Model
from adgt.state_space import JointStateGraph, count_joint_game

sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))
try:
    from instances import paper_model
finally:
    sys.path.pop(0)

FIELDS = ("positions", "act_ptr", "act_next", "act_cost")


def _bits(a: np.ndarray) -> tuple:
    return a.dtype.str, a.shape, a.flags.f_contiguous, np.ascontiguousarray(a).view(np.uint8)


def _assert_identical(model: Model, reduce: bool, workers=(2, 3)) -> JointStateGraph:
    ref = JointStateGraph.from_model(model, reduce=reduce)
    want = (ref.num_positions, ref.num_actions)
    assert count_joint_game(model, reduce=reduce) == want
    for w in workers:
        game = JointStateGraph.from_model(model, reduce=reduce, workers=w)
        for name in FIELDS:
            a, b = _bits(getattr(ref, name)), _bits(getattr(game, name))
            assert a[:3] == b[:3], name
            assert np.array_equal(a[3], b[3]), name
        for name in ("keys", "index"):
            assert np.array_equal(_bits(ref._index[name])[3], _bits(game._index[name])[3])
        assert (game.terminal, game.start) == (ref.terminal, ref.start)
        assert count_joint_game(model, reduce=reduce, workers=w) == want
    return ref


@pytest.fixture
def threaded(monkeypatch):
    """Every batch of two or more positions through :func:`state_space._threaded_moves`;
    yields the list of the batch sizes it got."""
    calls: list[int] = []
    real = state_space._threaded_moves

    def spy(*args, **kwargs):
        calls.append(args[2].shape[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(state_space, "THREAD_MIN_CANDIDATES", 0)
    monkeypatch.setattr(state_space, "_threaded_moves", spy)
    return calls


MODELS = {
    "paper-6-2-2": lambda: paper_model(6, 2, 2, seed=3),
    "paper-8-3-4": lambda: paper_model(8, 3, 4),
    "grid-6x6-2": lambda: grid_model(6, 6, robots=2, ammo=2, seed=0),
}


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("reduce", [True, False])
def test_threads_give_the_serial_bits(threaded, name, reduce):
    _assert_identical(MODELS[name](), reduce)
    assert threaded and max(threaded) > 1  # the threads did expand batches


@pytest.mark.slow
def test_threads_with_small_batches_and_no_dense_table(threaded, monkeypatch):
    """Many batches (a few candidates each), then the dictionary look-up of big key ranges."""
    model = paper_model(8, 3, 4)
    monkeypatch.setattr(state_space, "BATCH_CANDIDATES", 50)
    _assert_identical(model, True)
    monkeypatch.setattr(state_space, "DENSE_TABLE_MAX", 0)
    _assert_identical(model, True)
    _assert_identical(model, False)
    monkeypatch.setattr(state_space, "BATCH_CANDIDATES", 1 << 18)
    _assert_identical(grid_model(6, 6, robots=2, ammo=2, seed=0), True)
    _assert_identical(random_model(7, seed=2, robots=3, ammo=1), False)
    assert len(threaded) > 20


def test_threads_with_one_hot_keys_and_groups(threaded):
    """Groups of 9 robots on one node, and 62 robots on two nodes (the one-hot keys)."""
    line = {"name": "line", "goal": 3, "graphs": ["a", "b"], "wait_cost": 0.3,
            "edges": [{"from": 1, "to": 2, "weights": [0.1, 0.7]},
                      {"from": 2, "to": 3, "weights": [0.2, 0.3]},
                      {"from": 1, "to": 3, "weights": [0.35, 1.3]},
                      {"from": 2, "to": 1, "weights": [0.15, 0.45]}],
            "red": {"ammo": 1}, "start": {"positions": [1]}}
    _assert_identical(Model.from_dict({**line, "robots": 9}), True)
    pair = {**line, "goal": 2, "edges": line["edges"][:1], "robots": 62}
    game = _assert_identical(Model.from_dict(pair), True)
    assert not game._index["_base"].positional


def test_threads_at_the_default_threshold():
    """Without the monkeypatch: the small first batches serial, the big ones threaded."""
    _assert_identical(paper_model(10, 4, 5), True, workers=(2,))


def test_count_stops_as_the_serial_count(threaded, monkeypatch):
    """Threaded batches are ``workers`` times larger, so ``stop`` sees other partial counts;
    a monotone ``stop`` still refuses exactly the games the serial count refuses, with lower
    bounds of the full counts, and lets the others through with the exact counts."""
    monkeypatch.setattr(state_space, "BATCH_CANDIDATES", 200)
    model = grid_model(6, 6, robots=2, ammo=2, seed=0)
    full = count_joint_game(model)
    for limit in (300, 5000, full[1] - 1, full[1], 10 ** 9):
        for w in (1, 2, 3):
            calls = []

            def stop(p, a, calls=calls, limit=limit):
                calls.append((p, a))
                return a > limit

            got = count_joint_game(model, stop=stop, workers=w)
            assert calls and calls[-1] == got
            if limit < full[1]:
                assert got[1] > limit and got[0] <= full[0] and got[1] <= full[1]
            else:
                assert got == full and not any(a > limit for _, a in calls)
            assert calls == sorted(calls)  # lower bounds, growing


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None])
def test_workers_must_be_a_positive_integer(bad):
    model = paper_model(6, 2, 2, seed=3)
    with pytest.raises(ValueError, match="workers"):
        JointStateGraph.from_model(model, workers=bad)
    with pytest.raises(ValueError, match="workers"):
        count_joint_game(model, workers=bad)


def test_numpy_integer_workers():
    model = paper_model(6, 2, 2, seed=3)
    ref = JointStateGraph.from_model(model)
    game = JointStateGraph.from_model(model, workers=np.int64(2))
    assert np.array_equal(ref.act_cost, game.act_cost)
