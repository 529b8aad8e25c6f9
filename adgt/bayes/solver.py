"""Heuristic search value iteration for the typed game, with proved bounds at every step.

The upper and lower bounds of :mod:`adgt.bayes.bounds` start from the full-information
corners; trials (Smith and Simmons' HSVI, in the one-sided form of Horák, Bošanský, Kovařík and
Kiekintveld, *AIJ* 2023) then walk from the start state and prior, backing up both bounds at
every public state and belief they meet (:mod:`adgt.bayes.backup`), following the move and
red pick whose posterior carries the largest weighted gap, and backing up again on the way
back. Only proved numbers enter the bounds, so the bracket at the prior is proved after every
trial, whether or not it has closed; the search stops once
:math:`U - L \\le \\text{tol} \\cdot \\max(U, \\text{floor})` at the prior.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from .._brackets import value_floor
from ..errors import OptionError
from ..model import Model
from ..shapley import solve
from ..state_space import JointStateGraph
from .backup import lower_backup, upper_backup
from .bounds import BeliefBounds
from .controller import BlueController
from .lp import BACKENDS
from .public_game import PublicGame
from .result import BayesResult

__all__ = ["solve_typed"]

#: Full-information solves of the corners use this fraction of the requested tolerance.
CORNER_TOL_FRACTION = 1e-3
#: Probabilities below this are not followed by the search (they still enter the bounds).
FOLLOW_CUTOFF = 1e-12
#: At each state of a trial, the next states with the largest weighted gaps backed up (the
#: largest is followed).
BREADTH = 8


def _backend(solver: str) -> str:
    """The backups' LP backend of a stage-game solver name."""
    if solver == "exact":
        return "simplex"
    if solver in BACKENDS:
        return solver
    raise OptionError(f"solver: unknown {solver!r} (choose from exact, clarabel, highs)")


def public_game(model: Model, *, solver: str = "exact", tol: float = 1e-7,
                **options) -> PublicGame:
    """The public game of a typed model with every type's full-information solution."""
    # one type is the full-information game: its own tolerance; several: tighter corners,
    # whose widths enter the bracket at the prior
    ctol = tol if len(model.red_types) == 1 else max(tol * CORNER_TOL_FRACTION, 1e-12)
    capable_model = model.capable_model()
    game = JointStateGraph.from_model(capable_model, reduce=options.get("reduce", True),
                                      workers=options.get("workers", 1))
    capable = solve(capable_model, solver=solver, tol=ctol, game=game, **options)
    full = []
    for i, t in enumerate(model.red_types):
        if t.ammo == model.ammo and t.moves == model.red_moves:
            full.append(capable)
        else:
            full.append(solve(model.type_model(i), solver=solver, tol=ctol, **options))
    prior = np.array([t.probability for t in model.red_types], dtype=np.float64)
    return PublicGame(model=model, game=game, prior=prior, full=full, capable=capable)


class _Search:
    """The state of one solve: bounds, controller, counters."""

    def __init__(self, pg: PublicGame, backend: str, tol: float) -> None:
        self.pg, self.backend = pg, backend
        self.bounds = BeliefBounds(pg)
        self.controller = BlueController(pg)
        self.floor = value_floor(pg.model)
        self.tol = tol
        self.lps = 0
        self.failed = 0
        self._cands: dict[tuple[int, int, int], set[int]] = {}

    def candidates(self, c: int, k: int, p: int) -> set[int]:
        """Blue's actions (local indices) the backups at a state start from: those of the
        full-information equilibria there, then every action a lower backup's blue
        mixture has used."""
        key = (c, k, p)
        got = self._cands.get(key)
        if got is None:
            pg = self.pg
            lo0 = pg.game.act_ptr[p]
            got = set()
            for sol, ammo in [(pg.capable, pg.model.ammo),
                              *((s, t.ammo) for s, t in
                                zip(pg.full, pg.model.red_types, strict=True))]:
                acts, probs = sol.blue.at(max(ammo - c, 0), k, p)
                got.update(int(a - lo0) for a in acts[probs > 0])
            self._cands[key] = got
        return got

    def backup(self, c: int, k: int, p: int, b: NDArray[np.float64]):
        """Back both bounds up at (c, k, p, b); returns the two backups (None if failed)."""
        cand = self.candidates(c, k, p)
        lo = lower_backup(self.bounds, c, k, p, b, self.backend,
                          np.fromiter(cand, dtype=np.int64))
        if lo is not None and lo.blue_x is not None:
            cand.update(int(i) for i in np.flatnonzero(lo.blue_x > FOLLOW_CUTOFF))
            cand.update(int(i) for i in lo.short)
        up = upper_backup(self.bounds, c, k, p, b, self.backend,
                          np.fromiter(cand, dtype=np.int64))
        self.lps += 2
        if lo is None or up is None:
            self.failed += 1
        if lo is not None:
            self.bounds.add_point(c, k, p, b, lo.value)
        if up is not None and np.isfinite(up.value):
            node = self.controller.add((c, k, p), up)
            self.bounds.add_alpha(c, k, p, up.alpha, node)  # the node stays, even if dominated
        return lo, up

    def gap(self, c: int, k: int, p: int, b: NDArray[np.float64]) -> float:
        """U - L at (c, k, p, b)."""
        return self.bounds.upper(c, k, p, b)[0] - self.bounds.lower(c, k, p, b)

    def trial(self, eps: float, max_depth: int) -> int:
        """One HSVI trial from the start; returns its depth."""
        pg = self.pg
        (c, k, p), b = pg.start, pg.prior.copy()
        path = []
        for _ in range(max_depth):
            if pg.is_terminal(p) or np.count_nonzero(b) <= 1:
                break
            lo, up = self.backup(c, k, p, b)
            path.append((c, k, p, b))
            if lo is None or up is None or self.gap(c, k, p, b) <= eps:
                break
            # U - L <= F_U(x_L, y_U) - F_L(x_L, y_U): blue's mixture against the lower bound,
            # red's split against the upper one, tell where the gap lies; the lower bound
            # itself rises only at the posteriors of its own split, so those are backed up too
            # every candidate's gap is bounded by U minus the corners' interpolation (no LP);
            # the exact gaps (one small LP each) are computed in that order, only while the
            # bound can still reach the BREADTH largest found
            rough = []
            _, q_of = pg.actions(p)
            x_up = np.zeros(q_of.size)
            x_up[up.acts - pg.game.act_ptr[p]] = up.x
            xmax = np.max([x for x in (lo.blue_x, x_up) if x is not None], axis=0)
            for split in (up.red_weights, lo.weights):
                if split is None:
                    continue
                mass = split.sum(axis=1)
                for i in np.flatnonzero(xmax > FOLLOW_CUTOFF):
                    q = int(q_of[i])
                    if pg.is_terminal(q):
                        continue
                    for r in np.flatnonzero(mass > FOLLOW_CUTOFF):
                        b2 = split[r] / mass[r]
                        if np.count_nonzero(b2) <= 1:
                            continue
                        c2, k2, p2 = pg.successor(c, k, q, int(r))
                        weight = float(xmax[i]) * mass[r]
                        up2, _ = self.bounds.upper(c2, k2, p2, b2)
                        bound = weight * (up2 - float(b2 @ pg.lower_corner[c2, k2, p2]))
                        rough.append((bound, weight, (c2, k2, p2, b2)))
            rough.sort(key=lambda e: -e[0])
            cands = []
            for bound, weight, nxt in rough:
                if len(cands) >= BREADTH and bound <= cands[BREADTH - 1][0]:
                    break
                cands.append((weight * self.gap(*nxt), nxt))
                cands.sort(key=lambda e: -e[0])
            for score, (c2, k2, p2, b2) in cands[1:BREADTH]:
                if score > eps:
                    self.backup(c2, k2, p2, b2)
            best, nxt = cands[0] if cands else (0.0, None)
            if nxt is None or best <= eps * 1e-3:
                break
            c, k, p, b = nxt
        for c, k, p, b in reversed(path):
            self.backup(c, k, p, b)
        return len(path)


def solve_typed(model: Model, *, solver: str = "exact", tol: float = 1e-7,
                max_iter: int = 10_000, time_limit: float | None = None,
                **options) -> BayesResult:
    """Solve the game in which blue does not know red's type (``red.types``).

    Parameters
    ----------
    model : Model
        A model with ``red.types``.
    solver : {"exact", "clarabel", "highs"}
        Backend of the full-information solves and of the backups' linear programs
        (``"exact"``: adgt's exact stage games and HiGHS's simplex through scipy for the
        backups; the others: the cvxpy forms).
    tol : float
        Stop once :math:`U - L \\le \\text{tol} \\cdot \\max(U, \\text{floor})` at the prior.
    max_iter : int
        Largest number of search trials.
    time_limit : float, optional
        Seconds after which the search stops (the bracket is proved, maybe not closed).
    **options
        Passed to the full-information solves (:func:`adgt.solve`).

    Returns
    -------
    BayesResult
    """
    if not model.is_typed:
        raise OptionError("model: has no red.types (use adgt.solve for the full-information "
                          "game)")
    backend = _backend(solver)
    t0 = time.perf_counter()
    pg = public_game(model, solver=solver, tol=tol, **options)
    build = time.perf_counter() - t0
    search = _Search(pg, backend, tol)
    (c, k, p), b0 = pg.start, pg.prior
    max_depth = max(50, 4 * pg.num_positions * pg.num_graphs)
    history, it, converged = [], 0, False
    while True:
        up, _ = search.bounds.upper(c, k, p, b0)
        lo = search.bounds.lower(c, k, p, b0)
        history.append(up - lo)
        if up - lo <= tol * max(up, search.floor):
            converged = True
            break
        if it >= max_iter or (time_limit is not None
                              and time.perf_counter() - t0 > time_limit):
            break
        search.trial(0.5 * tol * max(up, search.floor), max_depth)
        it += 1
    return BayesResult(public=pg, bounds=search.bounds, controller=search.controller,
                       converged=converged, num_iter=it, tol=tol, solver=solver,
                       wall_time_s=time.perf_counter() - t0, build_time_s=build,
                       history=history,
                       stats={"linear_programs": search.lps, "failed_backups": search.failed,
                              "points": sum(s.lv.size for s in search.bounds.states.values()),
                              "alpha_vectors": sum(s.alpha.shape[0]
                                                   for s in search.bounds.states.values()),
                              "states_visited": len(search.bounds.states)})
