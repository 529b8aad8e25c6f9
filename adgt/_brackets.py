"""The solver's bookkeeping between its blocks and the result.

The relative width of a bracket (the stopping rule ``U - L <= tol * max(U, floor)``, with its
absolute floor) and both players' strategies assembled from the per-(alpha, k) blocks into
the arrays that :mod:`adgt.certify` checks and the policies a
:class:`~adgt.result.SolveResult` holds. Used by the solver (:mod:`adgt.shapley`), its
bracket polish (:mod:`adgt.polish`) and the import of saved results (:mod:`adgt.export`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .model import Model
from .policy import BluePolicy, RedPolicy, blue_policy, red_policy
from .state_space import JointStateGraph

__all__ = ["value_floor", "relative_gap", "strategy_arrays", "block_strategy_arrays",
           "strategy_policies"]


def value_floor(model: Model) -> float:
    """The absolute floor of the stopping rule: the smallest positive weight (1 if none).

    The rule is ``U - L <= tol * max(U, floor)`` at every state, so a value of 0 (or one far
    below every cost) converges with an absolute width of ``tol * floor``.
    """
    w = model.weights[model.weights > 0]
    return float(w.min()) if w.size else 1.0


def relative_gap(v_lower: NDArray[np.float64], v_upper: NDArray[np.float64],
                 floor: float = 0.0) -> NDArray:
    """Bracket width relative to ``max(|U|, floor)`` per state (0 where ``L == U``)."""
    gap = v_upper - v_lower
    scale = np.maximum(np.abs(v_upper), max(floor, 1e-300))
    with np.errstate(invalid="ignore"):
        return np.where(gap == 0, 0.0, gap / scale)


def strategy_arrays(game: JointStateGraph, blocks) -> dict[str, NDArray]:
    """Both players' strategies as :class:`SolveResult` arrays.

    ``blocks`` yields ``(rows, x, y)`` per block in ``(alpha, k)`` order: red's moves, red's
    strategies (P, m) and blue's strategy, dense over all actions or sparse as a pair
    ``(actions, probabilities)`` (distinct global actions, any order). Returns ``red_prob``,
    ``blue_ptr``, ``blue_act`` and ``blue_prob``; the terminal position is pinned (red stays).
    """
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    red = np.zeros((A1 * K, P, K))
    counts, acts, probs = [], [], []
    for b, (rows, x, y) in enumerate(blocks):
        red[b][:, list(rows)] = x
        if isinstance(y, tuple):  # sparse: sorted by action, the zeros dropped
            act, prob = y
            order = np.argsort(act, kind="stable")
            act, prob = act[order], prob[order]
            nz = act[prob > 0]
            val = prob[prob > 0]
        else:
            nz = np.flatnonzero(y > 0)
            val = y[nz]
        pos = np.searchsorted(game.act_ptr, nz, side="right") - 1
        counts.append(np.bincount(pos, minlength=P))
        acts.append(nz)
        probs.append(val)
    red = red.reshape(A1, K, P, K)
    red[:, :, game.terminal, :] = 0.0
    for k in range(K):
        red[:, k, game.terminal, k] = 1.0
    ptr = np.concatenate([[0], np.cumsum(np.concatenate(counts))]).astype(np.int64)
    return {"red_prob": red, "blue_ptr": ptr, "blue_act": np.concatenate(acts),
            "blue_prob": np.concatenate(probs)}


def block_strategy_arrays(game: JointStateGraph, blocks: dict) -> dict[str, NDArray]:
    """:func:`strategy_arrays` of the solver's per-(alpha, k) blocks (``rows``, red's ``x``
    and blue's sparse ``y_col``, ``y_prob``)."""
    return strategy_arrays(game, ((blocks[(a, k)].rows, blocks[(a, k)].x,
                                   (blocks[(a, k)].y_col, blocks[(a, k)].y_prob))
                                  for a in range(game.num_ammo)
                                  for k in range(game.num_graphs)))


def strategy_policies(game: JointStateGraph, *, red_prob: NDArray[np.float64],
                      blue_ptr: NDArray[np.int64], blue_act: NDArray[np.int64],
                      blue_prob: NDArray[np.float64]) -> dict[str, BluePolicy | RedPolicy]:
    """The ``blue`` and ``red`` policies (named ``"equilibrium"``) of a result from the
    solver's strategy arrays (those of :func:`strategy_arrays`), for ``SolveResult(...)`` and
    ``dataclasses.replace``: the LP's strategies clipped at 0 and renormalised per state (they
    sum to 1 within the LP's tolerance), the one form that is certified, evaluated and
    returned.

    Raises
    ------
    PolicyError
        If the arrays are not strategies of ``game``.
    """
    return {"blue": blue_policy(game, blue_ptr, blue_act, blue_prob, name="equilibrium"),
            "red": red_policy(game, red_prob, name="equilibrium")}
