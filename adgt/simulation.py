"""Sampled play of stationary strategies: trajectories and Monte Carlo estimates.

At each step blue's joint action and red's next graph are drawn independently from their
strategies at the current state :math:`s(t) = (p, k, \\alpha)`; blue pays the stage cost of its
action on the current graph k, then :math:`s(t+1) = (p^+, k^+, \\alpha - [k^+ \\ne k])`. A run
ends when every robot is at the goal or after ``max_steps`` steps.

Randomness is one argument, ``seed: int | numpy.random.Generator | None``, normalised with
:func:`numpy.random.default_rng`, so a fixed seed gives the same runs.

The Monte Carlo estimate uses the *discounted* cost :math:`\\sum_t \\gamma^t C(t)`, the quantity
:func:`adgt.evaluation.evaluate` computes exactly; trajectories also record the undiscounted
cumulative cost, as in the paper's trajectory table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import OptionError, PolicyError
from .policy import BluePolicy, RedPolicy
from .state_space import JointStateGraph

__all__ = ["Trajectory", "MonteCarloSummary", "simulate", "monte_carlo", "DEFAULT_MAX_STEPS"]

#: Default cap on the length of a run.
DEFAULT_MAX_STEPS = 10_000


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One sampled run (the paper's trajectory table).

    Row ``t`` is the state at time t and the cost paid before it.

    Attributes
    ----------
    positions : list of tuple
        Node label of each robot at each time (robots keep their identity; robots on the
        same node are interchangeable).
    graphs : list of str
        Current graph at each time.
    ammo : list of int
        Red's remaining ammo at each time.
    cost : list of float
        Cumulative undiscounted cost :math:`\\sum_{t' < t} C(t')`.
    discounted_cost : list of float
        Cumulative discounted cost :math:`\\sum_{t' < t} \\gamma^{t'} C(t')`.
    reached_goal : bool
        Whether every robot reached the goal within ``max_steps``.
    """

    positions: list[tuple]
    graphs: list[str]
    ammo: list[int]
    cost: list[float]
    discounted_cost: list[float]
    reached_goal: bool
    model: str = ""
    blue: str = field(default="", repr=False)
    red: str = field(default="", repr=False)

    @property
    def num_steps(self) -> int:
        """Number of steps taken."""
        return len(self.graphs) - 1

    @property
    def total_cost(self) -> float:
        """Undiscounted cost of the run."""
        return self.cost[-1]

    def rows(self) -> list[dict]:
        """One dict per time: ``t``, ``positions``, ``graph``, ``ammo``, ``cost``."""
        return [{"t": t, "positions": list(self.positions[t]), "graph": self.graphs[t],
                 "ammo": self.ammo[t], "cost": self.cost[t],
                 "discounted_cost": self.discounted_cost[t]} for t in range(len(self.graphs))]

    def table(self) -> str:
        """The run as an aligned text table (columns t, p(t), G(t), ammo, cost)."""
        head = ("t", "positions", "graph", "ammo", "cost")
        body = [(str(r["t"]), "[" + ", ".join(map(str, r["positions"])) + "]", str(r["graph"]),
                 str(r["ammo"]), f"{r['cost']:.10g}") for r in self.rows()]
        widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
        lines = ["  ".join(x.rjust(w) for x, w in zip(row, widths, strict=True))
                 for row in [head, *body]]
        if not self.reached_goal:
            lines.append(f"(stopped after {self.num_steps} steps before reaching the goal)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-safe dict."""
        return {"model": self.model, "blue": self.blue, "red": self.red,
                "reached_goal": self.reached_goal, "steps": self.num_steps,
                "total_cost": self.total_cost, "trajectory": self.rows()}


@dataclass(frozen=True)
class MonteCarloSummary:
    """Monte Carlo estimate of the expected discounted cost.

    Attributes
    ----------
    mean, std, stderr : float
        Sample mean, standard deviation and standard error of the discounted cost.
    ci : tuple of float
        Normal-approximation confidence interval at level ``confidence``.
    confidence : float
    runs : int
    goal_fraction : float
        Fraction of runs that reached the goal within ``max_steps`` (the others are truncated,
        so ``mean`` under-estimates their cost).
    mean_steps : float
        Mean number of steps of a run.
    max_steps : int
    """

    mean: float
    std: float
    stderr: float
    ci: tuple[float, float]
    confidence: float
    runs: int
    goal_fraction: float
    mean_steps: float
    max_steps: int
    blue: str = ""
    red: str = ""

    def to_dict(self) -> dict:
        """JSON-safe dict (``mean`` is also given as ``expected_cost``)."""
        return {"blue": self.blue, "red": self.red, "runs": self.runs,
                "expected_cost": self.mean, "mean": self.mean, "std": self.std,
                "stderr": self.stderr, "ci": list(self.ci), "confidence": self.confidence,
                "goal_fraction": self.goal_fraction, "mean_steps": self.mean_steps,
                "max_steps": self.max_steps}

    def summary(self) -> str:
        """Aligned ``key: value`` lines."""
        return "\n".join([
            f"blue:            {self.blue}",
            f"red:             {self.red}",
            f"runs:            {self.runs}",
            f"mean cost:       {self.mean:.10g}",
            f"{100 * self.confidence:g}% interval:  [{self.ci[0]:.10g}, {self.ci[1]:.10g}]",
            f"std error:       {self.stderr:.4g}",
            f"reached goal:    {self.goal_fraction:.6g}",
            f"mean steps:      {self.mean_steps:.6g}",
        ])


def _check(game: JointStateGraph, blue: BluePolicy, red: RedPolicy, max_steps: int) -> None:
    for pol in (blue, red):
        if pol.game.num_states != game.num_states or pol.game.model is not game.model:
            raise PolicyError(f"{type(pol).__name__} '{pol.name}': defined on another game")
    if not (isinstance(max_steps, int | np.integer) and max_steps >= 1):
        raise OptionError(f"max_steps: must be an integer >= 1, got {max_steps!r}")


class _Sampler:
    """Vectorised draws of blue's entry and red's next graph at flat states."""

    def __init__(self, game: JointStateGraph, blue: BluePolicy, red: RedPolicy) -> None:
        S, K = game.num_states, game.num_graphs
        s_of = np.repeat(np.arange(S), np.diff(blue.ptr))
        cum = np.cumsum(blue.prob)
        start = np.concatenate([[0.0], cum])[blue.ptr[:-1]]
        within = cum - start[s_of]
        within[blue.ptr[1:] - 1] = 1.0  # close every state's distribution exactly
        self.key = s_of + within  # increasing; state s owns (s, s + 1]
        self.ptr = blue.ptr
        rc = np.cumsum(red.prob.reshape(S, K), axis=1)
        rc[:, -1] = 1.0
        self.red_cum = rc

    def blue(self, s: NDArray[np.int64], u: NDArray[np.float64]) -> NDArray[np.int64]:
        e = np.searchsorted(self.key, s + u, side="right")
        return np.clip(e, self.ptr[s], self.ptr[s + 1] - 1)

    def red(self, s: NDArray[np.int64], u: NDArray[np.float64]) -> NDArray[np.int64]:
        return np.argmax(self.red_cum[s] > u[:, None], axis=1)


def simulate(game: JointStateGraph, blue: BluePolicy, red: RedPolicy, *,
             seed: int | np.random.Generator | None = None,
             max_steps: int = DEFAULT_MAX_STEPS, start: Any = None) -> Trajectory:
    """Sample one run of ``blue`` against ``red``.

    Parameters
    ----------
    game : JointStateGraph
    blue, red : BluePolicy, RedPolicy
    seed : int, numpy.random.Generator or None
    max_steps : int
        Cap on the number of steps.
    start : state labels ``(positions, graph, ammo)``, optional
        Default: the model's start state.

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> import adgt
    >>> from adgt.policy import security_policy, stay_policy
    >>> game = adgt.JointStateGraph.from_model(adgt.load_model("models/two-branches.yaml"))
    >>> run = simulate(game, security_policy(game), stay_policy(game), seed=0)
    >>> run.positions, run.cost
    ([(1,), (2,), (4,)], [0.0, 1.0, 9.0])
    """
    _check(game, blue, red, max_steps)
    rng = np.random.default_rng(seed)
    model = game.model
    gamma = model.discount
    a, k, p = game.state_index(start)
    # robots keep their identity in the table: start from the model's own order
    robots = (list(model.start_positions) if start is None
              else [int(v) for v in game.positions[p]])
    sampler = _Sampler(game, blue, red)
    pos_l = [tuple(model.nodes[v] for v in robots)]
    graphs, ammo, cost, dcost = [model.graphs[k]], [a], [0.0], [0.0]
    disc = 1.0
    entry_cost = blue.entry_cost
    for _ in range(max_steps):
        if p == game.terminal:
            break
        s = game.flat_index(a, k, p)
        u = rng.random(2)
        e = int(sampler.blue(np.array([s]), u[:1])[0])
        k2 = int(sampler.red(np.array([s]), u[1:])[0])
        j = int(blue.act[e])
        c = float(entry_cost[e])
        # keep robot identities: give each move to a robot standing on its from-node
        free = list(range(len(robots)))
        new = robots[:]
        for frm, to in game.moves(p, j, k):
            m = next(i for i in free if robots[i] == frm)
            free.remove(m)
            new[m] = to
        robots = new
        cost.append(cost[-1] + c)
        dcost.append(dcost[-1] + disc * c)
        disc *= gamma
        a = a - (k2 != k)
        k, p = k2, int(game.act_next[j])
        pos_l.append(tuple(model.nodes[v] for v in robots))
        graphs.append(model.graphs[k])
        ammo.append(a)
    return Trajectory(positions=pos_l, graphs=graphs, ammo=ammo, cost=cost,
                      discounted_cost=dcost, reached_goal=p == game.terminal, model=model.name,
                      blue=blue.name, red=red.name)


def monte_carlo(game: JointStateGraph, blue: BluePolicy, red: RedPolicy, *, runs: int = 1000,
                seed: int | np.random.Generator | None = None,
                max_steps: int = DEFAULT_MAX_STEPS, start: Any = None,
                confidence: float = 0.95) -> MonteCarloSummary:
    """Estimate the expected discounted cost of ``blue`` against ``red`` from ``runs`` runs.

    All runs advance together (vectorised over runs). The confidence interval is the normal
    approximation ``mean +- z * std / sqrt(runs)``.

    Raises
    ------
    OptionError
        For ``runs < 1``, ``max_steps < 1`` or ``confidence`` outside (0, 1).

    Examples
    --------
    >>> import adgt
    >>> from adgt.policy import security_policy, stay_policy
    >>> game = adgt.JointStateGraph.from_model(adgt.load_model("models/two-branches.yaml"))
    >>> round(monte_carlo(game, security_policy(game), stay_policy(game), runs=10,
    ...                   seed=1).mean, 6)
    9.0
    """
    _check(game, blue, red, max_steps)
    if not (isinstance(runs, int | np.integer) and runs >= 1):
        raise OptionError(f"runs: must be an integer >= 1, got {runs!r}")
    if not (isinstance(confidence, float) and 0 < confidence < 1):
        raise OptionError(f"confidence: must be a number in (0, 1), got {confidence!r}")
    from scipy.stats import norm

    rng = np.random.default_rng(seed)
    gamma = game.model.discount
    sampler = _Sampler(game, blue, red)
    s = np.full(runs, game.flat_index(*game.state_index(start)), dtype=np.int64)
    total = np.zeros(runs)
    steps = np.zeros(runs, dtype=np.int64)
    active = np.flatnonzero(game.split_index(s)[2] != game.terminal)
    entry_cost = blue.entry_cost
    disc = 1.0
    for _ in range(max_steps):
        if active.size == 0:
            break
        sa = s[active]
        u = rng.random((2, active.size))
        e = sampler.blue(sa, u[0])
        k2 = sampler.red(sa, u[1])
        total[active] += disc * entry_cost[e]
        disc *= gamma
        a, k, _ = game.split_index(sa)
        a = a - (k2 != k)
        nxt = game.act_next[blue.act[e]]
        s[active] = game.flat_index(a, k2, nxt)
        steps[active] += 1
        active = active[nxt != game.terminal]
    done = game.split_index(s)[2] == game.terminal
    mean = float(total.mean())
    std = float(total.std(ddof=1)) if runs > 1 else 0.0
    stderr = std / math.sqrt(runs)
    z = float(norm.ppf(0.5 + confidence / 2))
    return MonteCarloSummary(mean=mean, std=std, stderr=stderr,
                             ci=(mean - z * stderr, mean + z * stderr), confidence=confidence,
                             runs=int(runs), goal_fraction=float(done.mean()),
                             mean_steps=float(steps.mean()), max_steps=int(max_steps),
                             blue=blue.name, red=red.name)
