"""What blue pays when it plans for the wrong ammo: assumed-ammo strategies evaluated exactly.

Blue plays the full-information equilibrium :math:`\\sigma_{\\hat\\alpha}` of an assumed ammo
:math:`\\hat\\alpha` (and moves): after c switches it plays that game's strategy at ammo
:math:`\\max(\\hat\\alpha - c, 0)`, a strategy of the public state. Against red of true ammo
:math:`\\alpha_\\theta` this is a stationary strategy of the true game at
:math:`(p, k, \\alpha)` (with :math:`c = \\alpha_\\theta - \\alpha`), and red's exact best reply
is an MDP per type (:func:`adgt.evaluation.red_best_response`). Its values are the table's
exact costs; raised until :func:`adgt.certify.inflate_upper` proves them, they are
alpha-vectors of the typed game's upper bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..best_response import red_best_response
from ..certify import inflate_upper
from ..errors import OptionError
from ..model import Model
from ..policy import BluePolicy
from ..result import SolveResult
from ..shapley import solve
from ..state_space import JointStateGraph

__all__ = ["CrossEvaluation", "assumed_blue", "best_assumption", "cross_evaluate",
           "misspecification_table"]


def assumed_blue(sol: SolveResult, game: JointStateGraph) -> BluePolicy:
    """Blue's strategy of ``sol`` (solved for its model's ammo) as a strategy of ``game``,
    whose red may have other ammo and moves: at ammo a of ``game`` (``A - a`` switches made)
    it plays ``sol``'s strategy at ammo ``max(sol_ammo - (A - a), 0)``."""
    src = sol.game
    if src.num_positions != game.num_positions or not np.array_equal(src.act_next,
                                                                      game.act_next):
        raise OptionError("assumed ammo: the two games have different positions or moves "
                          "(only red's ammo and moves may differ)")
    A_true, A_hat = game.num_ammo - 1, src.num_ammo - 1
    K, P = game.num_graphs, game.num_positions
    a, k, p = np.meshgrid(np.arange(A_true + 1), np.arange(K), np.arange(P), indexing="ij")
    a_hat = np.maximum(A_hat - (A_true - a), 0)
    src_s = src.flat_index(a_hat, k, p).ravel()
    ptr0 = sol.blue.ptr
    lens = ptr0[src_s + 1] - ptr0[src_s]
    ptr = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
    take = np.repeat(ptr0[src_s] - ptr[:-1], lens) + np.arange(ptr[-1])
    act, prob = sol.blue.act[take], sol.blue.prob[take]
    return BluePolicy(game, ptr, act, prob, name=f"equilibrium for ammo {A_hat}")


@dataclass(frozen=True)
class CrossEvaluation:
    """Red's exact best reply to an assumed-ammo blue strategy, and its proved upper end.

    Attributes
    ----------
    values : ndarray, shape (ammo + 1, K, P)
        The exact worst-case cost at every state of the true game (policy iteration).
    upper : ndarray, shape (ammo + 1, K, P)
        A proved upper bound of it (``inf`` where the proof failed).
    """

    values: NDArray[np.float64]
    upper: NDArray[np.float64]


def cross_evaluate(sol: SolveResult, game: JointStateGraph) -> CrossEvaluation:
    """Evaluate ``sol``'s blue strategy (see :func:`assumed_blue`) against red of ``game``."""
    blue = assumed_blue(sol, game)
    br = red_best_response(game, blue)
    J = np.asarray(br.values, dtype=np.float64)
    finite = np.isfinite(J)
    U, ok = inflate_upper(game, np.where(finite, J, 0.0), blue.ptr, blue.act, blue.prob)
    return CrossEvaluation(values=J, upper=np.where(ok & finite, U, np.inf))


def misspecification_table(model: Model, *, assumed: list[int] | None = None,
                           true: list[int] | None = None, solver: str = "exact",
                           tol: float = 1e-7) -> list[dict]:
    """Blue plays the equilibrium for an assumed ammo; red of a true ammo best-replies.

    For a typed model the rows and columns are its types (each with its own moves); for a
    plain model they are the ammo levels ``assumed`` and ``true`` (default 0..ammo).
    Returns one dict per (assumed, true) pair with the exact cost at the start and, for a
    typed model, the prior-weighted cost of each assumption (``expected``).
    """
    if model.is_typed:
        names = [t.name for t in model.red_types]
        models = [model.type_model(i) for i in range(len(names))]
        ammos = [t.ammo for t in model.red_types]
        prior = [t.probability for t in model.red_types]
        rows = cols = list(range(len(names)))
        if assumed is not None:  # the types with these ammo levels
            unknown = sorted(set(assumed) - set(ammos))
            if unknown:
                raise OptionError(f"assumed: no type has ammo {unknown[0]!r} (types' ammo: "
                                  f"{', '.join(map(str, ammos))})")
            rows = [i for i in rows if ammos[i] in assumed]
    else:
        levels = list(range(model.ammo + 1))
        rows = levels if assumed is None else list(assumed)
        cols = levels if true is None else list(true)
        for a in rows + cols:
            if not isinstance(a, int) or a < 0:
                raise OptionError(f"assumed, true: must be integers >= 0, got {a!r}")
        names = None
        models = {a: model.with_(ammo=a) for a in set(rows) | set(cols)}
        ammos = {a: a for a in models}
        prior = None
    sols = {i: solve(models[i], solver=solver, tol=tol) for i in set(rows) | set(cols)}
    out = []
    for i in rows:
        for j in cols:
            ce = cross_evaluate(sols[i], sols[j].game)
            g = sols[j].game
            _, k, p = g.start_state
            entry = {"assumed": names[i] if names else i, "true": names[j] if names else j,
                     "assumed_ammo": ammos[i], "true_ammo": ammos[j],
                     "cost": float(ce.values[ammos[j], k, p]),
                     "equilibrium_value": list(sols[j].interval())}
            if prior is not None:
                entry["probability"] = prior[j]
            out.append(entry)
    if prior is not None:
        for i in rows:
            exp = sum(e["cost"] * e["probability"] for e in out if e["assumed"] == names[i])
            for e in out:
                if e["assumed"] == names[i]:
                    e["expected"] = exp
    return out


def best_assumption(table: list[dict]) -> dict | None:
    """The assumption with the lowest prior-weighted cost (typed tables), or None."""
    rows = {e["assumed"]: e["expected"] for e in table if "expected" in e}
    if not rows:
        return None
    name = min(rows, key=rows.get)
    return {"assumed": name, "expected": rows[name]}
