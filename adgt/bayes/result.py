"""The result of solving a typed model: the proved bracket at the prior and what it says."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..certify import round_down, round_up
from ..model import Model
from .bounds import BeliefBounds
from .controller import BlueController
from .public_game import PublicGame

__all__ = ["BayesResult"]


@dataclass(frozen=True, kw_only=True)
class BayesResult:
    """Result of :func:`adgt.solve` on a model with ``red.types``.

    The value is that of the game in which red's type is drawn from the prior and blue never
    sees it (only the switches it causes). Where it makes sense the API is that of
    :class:`~adgt.result.SolveResult`: :meth:`value`, :meth:`interval`, ``converged``,
    ``num_iter``, ``tol``, :meth:`to_dict`, :meth:`summary`.

    Attributes
    ----------
    public : PublicGame
        The public states and every type's full-information solution.
    bounds : BeliefBounds
        The proved lower points and upper alpha-vectors at every state met.
    controller : BlueController
        Blue's strategy; :meth:`blue_node` is the node to start it with.
    converged : bool
        Whether the bracket at the prior closed to ``tol``.
    """

    public: PublicGame = field(repr=False)
    bounds: BeliefBounds = field(repr=False)
    controller: BlueController = field(repr=False)
    converged: bool
    num_iter: int
    tol: float
    solver: str
    wall_time_s: float
    build_time_s: float = 0.0
    history: list[float] = field(default_factory=list, repr=False)
    stats: dict = field(default_factory=dict)

    @property
    def model(self) -> Model:
        """The typed model."""
        return self.public.model

    @property
    def prior(self) -> NDArray[np.float64]:
        """The prior :math:`b_0` over the types."""
        return self.public.prior

    @property
    def method(self) -> str:
        """The search: heuristic search value iteration."""
        return "hsvi"

    def _normalised(self, lo: float, up: float) -> tuple[float, float]:
        """A bracket of weights b0 as one of the probabilities b0 / sum(b0)."""
        s = float(self.prior.sum())
        if s == 1.0:
            return lo, up
        T = self.prior.size
        return (float(round_down(lo / float(round_up(s, T)), 1)),
                float(round_up(up / float(round_down(s, T)), 1)))

    def interval(self, belief: Any = None) -> tuple[float, float]:
        """The proved bracket :math:`[L, U]` of the value at the start state (and the prior,
        or another ``belief`` over the types, in their order)."""
        pg = self.public
        c, k, p = pg.start
        b = self.prior if belief is None else _belief(belief, pg.num_types)
        up, _ = self.bounds.upper(c, k, p, b)
        lo = min(self.bounds.lower(c, k, p, b), up)
        return self._normalised(lo, up) if belief is None else (lo, up)

    def value(self, belief: Any = None) -> float:
        """The midpoint of :meth:`interval`."""
        lo, up = self.interval(belief)
        return 0.5 * (lo + up)

    def full_information(self) -> list[dict]:
        """Each type's full-information value bracket at the start (blue told the type)."""
        pg = self.public
        _, k, p = pg.start
        out = []
        for _t, (rt, sol) in enumerate(zip(self.model.red_types, pg.full, strict=False)):
            out.append({"type": rt.name, "probability": rt.probability, "ammo": rt.ammo,
                        "value_interval": [float(sol.v_lower[rt.ammo, k, p]),
                                           float(sol.v_upper[rt.ammo, k, p])]})
        return out

    def value_of_information(self) -> tuple[float, float]:
        """A proved bracket of :math:`V - \\sum_\\theta b_\\theta V_\\theta \\ge 0`: what blue
        would pay to be told red's type."""
        lo, up = self.interval()
        fi = self.full_information()
        b = self.prior / self.prior.sum()
        T = b.size
        lows = [f["value_interval"][0] for f in fi]
        ups = [f["value_interval"][1] for f in fi]
        sum_lo = float(round_down(float(np.dot(b, lows)), 2 * T))
        sum_up = float(round_up(float(np.dot(b, ups)), 2 * T))
        low = max(0.0, float(round_down(lo - sum_up, 1)))
        return low, max(0.0, float(round_up(up - sum_lo, 1)))

    def worst_type_premium(self) -> tuple[float, float]:
        """A proved bracket of :math:`V_{\\theta_{max}} - V \\ge 0`: what planning for the most
        capable red costs blue beyond the Bayesian plan (its full-information value)."""
        pg = self.public
        _, k, p = pg.start
        a = self.model.ammo
        wlo, wup = float(pg.capable.v_lower[a, k, p]), float(pg.capable.v_upper[a, k, p])
        lo, up = self.interval()
        return max(0.0, float(round_down(wlo - up, 1))), max(0.0, float(round_up(wup - lo, 1)))

    def blue_node(self) -> int:
        """The controller node whose alpha-vector attains the upper end at the prior."""
        c, k, p = self.public.start
        return self.bounds.upper(c, k, p, self.prior)[1]

    def check(self) -> dict:
        """Red's exact best reply to blue's returned strategy, type by type and over the prior.

        Blue's strategy is the controller started at :meth:`blue_node`. Red's best reply is
        computed with sight of blue's controller node (:meth:`BlueController.red_best_reply`):
        exact when the controller is public, an upper bound of red's best reply otherwise
        (``meaning`` says which). Blue's best reply to red's strategy is a POMDP and is not
        computed: the proved lower end :math:`L` bounds it, so blue's exploitability is at
        most ``expected - L`` and red's at most ``U - L``.
        """
        V = self.controller.red_best_reply()[self.blue_node()]
        b = self.prior / self.prior.sum()
        exp = float(V @ b)
        lo, _ = self.interval()
        public = self.controller.is_public()
        names = [t.name for t in self.model.red_types]
        return {"per_type": {n: float(v) for n, v in zip(names, V, strict=True)},
                "expected": exp, "exploitability_at_most": max(0.0, exp - lo),
                "exact": public,
                "meaning": "exact: blue's controller is public" if public else
                "an upper bound: red is shown blue's private continuation draws"}

    def to_dict(self) -> dict:
        """JSON-safe summary (what ``adgt solve --json`` prints for a typed model)."""
        model, pg = self.model, self.public
        c, k, p = pg.start
        lo, up = self.interval()
        nodes = [model.nodes[i] for i in pg.game.positions[p]]
        voi, prem = self.value_of_information(), self.worst_type_premium()
        return {
            "model": model.name,
            "discount": model.discount,
            "robots": model.robots,
            "start": {"positions": nodes, "graph": model.graphs[k], "switches": c},
            "prior": {t.name: t.probability for t in model.red_types},
            "value": 0.5 * (lo + up) if self.converged else None,
            "value_interval": [lo, up],
            "converged": self.converged,
            "full_information": self.full_information(),
            "value_of_information": {"lower": voi[0], "upper": voi[1]},
            "worst_type_premium": {"lower": prem[0], "upper": prem[1]},
            "solver": {"method": self.method, "backend": self.solver,
                       "iterations": self.num_iter, "seconds": self.wall_time_s,
                       "tolerance": self.tol, **self.stats},
        }

    def summary(self) -> str:
        """Aligned ``key: value`` lines."""
        d = self.to_dict()
        lo, up = d["value_interval"]
        lines = [f"model: {d['model']}", f"discount: {d['discount']!r}",
                 "prior: " + ", ".join(f"{k} {v:g}" for k, v in d["prior"].items()),
                 f"value interval: [{lo!r}, {up!r}]", f"converged: {d['converged']}"]
        for f in d["full_information"]:
            a, b = f["value_interval"]
            lines.append(f"full information, type {f['type']} (ammo {f['ammo']}, "
                         f"p {f['probability']:g}): [{a!r}, {b!r}]")
        v, w = d["value_of_information"], d["worst_type_premium"]
        lines.append(f"value of information: [{v['lower']!r}, {v['upper']!r}]")
        lines.append(f"worst-type premium: [{w['lower']!r}, {w['upper']!r}]")
        s = d["solver"]
        lines.append(f"solver: {s['method']}, {s['iterations']} trials, "
                     f"{s['linear_programs']} LPs, {s['seconds']:.3f} s")
        return "\n".join(lines)

    def to_html(self, path: str | os.PathLike[str], **options: Any) -> Path:
        """Write the equilibrium explorer of the typed game, one self-contained HTML page, to
        ``path``: the bracket at the prior, the per-type brackets, the value of information,
        the worst-type premium and sampled plays with blue's belief.

        A thin wrapper of :func:`adgt.explorer.write_html` (``options``: ``seeds``,
        ``max_steps``, ``compare`` of :func:`adgt.explorer.typed_page_data`); returns the path
        written.
        """
        from ..explorer import write_html  # the explorer builds on this module

        return write_html(self, path, **options)

    def __repr__(self) -> str:
        lo, up = self.interval()
        return (f"BayesResult(model={self.model.name!r}, interval=[{lo!r}, {up!r}], "
                f"converged={self.converged}, num_iter={self.num_iter})")


def _belief(belief: Any, T: int) -> NDArray[np.float64]:
    b = np.asarray(belief, dtype=np.float64)
    if b.shape != (T,) or not np.all(np.isfinite(b)) or np.any(b < 0) or not b.sum() > 0:
        from ..errors import OptionError

        raise OptionError(f"belief: expected {T} non-negative probabilities, got {belief!r}")
    return b
