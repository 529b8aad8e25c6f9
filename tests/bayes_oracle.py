"""An exact, independent oracle for the game in which blue does not know red's ammo.

Built from the model's YAML mapping alone (``yaml.safe_load`` of the file), never from adgt's
game objects or solvers. It handles **acyclic** models: no waiting (no ``wait_cost``, no
self-loop except the goal's) and no cycle in the graph, so every play ends after at most as
many steps as the longest path to the goal, and the game is a finite extensive-form game.

The game
--------
Red has a private type ``theta`` (``red.types``: ``{name, probability, ammo, moves?}``; a
type without ``moves`` uses ``red.moves``; a model with ``red.ammo`` instead is one type of
probability 1). The prior is the types' probabilities taken as exact rationals and divided by
their exact sum (a no-op when they sum to 1 exactly, as in ``tests/bayes_games.py``). A state
is (robot positions, current graph, red's remaining ammo). At each step both move at once:
blue picks every robot's next node among its out-neighbours (robots at the goal stay there
at cost 0) and pays the sum of the current graph's weights of the edges taken, discounted by
``gamma**t``; red picks the next graph: staying, or, with ammo left, a graph its type's moves
allow from the current one, which costs one ammo. Play ends when every robot is at the goal.
Both players see the positions and the graph; blue never sees the type. Robots are kept
**distinguishable** (positions are ordered tuples, one entry per robot): the value is that of
the game with interchangeable robots. Weights, probabilities and the discount are the exact
rationals of the given numbers (``Fraction(x)``; a spec may hold ``Fraction`` values too).

Chance picks the type at the root; blue's information sets are the public histories
(positions and graphs so far, blue's own moves included), red's are (type, public history).
Both players have perfect recall, so the value is that of the sequence-form LP (Koller,
Megiddo and von Stengel, 1996)::

    min_{x, v}  v_0   s.t.  F^T v - A^T x >= 0,   E x = e,   x >= 0,

with ``x`` blue's realisation plan, ``v`` red's best-response values per information set and
``A[sigma, tau]`` the prior times the discounted cost of the step at which blue's sequence
``sigma`` ends, summed over the nodes where red's sequence so far is ``tau``.

What is proved
--------------
HiGHS (``scipy.optimize.linprog``) solves the LP in floating point. Its supports (blue's
sequences with ``x > 1e-9`` and red's with dual ``y > 1e-9``) are then turned into exact
rational strategies by solving the complementary-slackness equalities in ``Fraction``
arithmetic (blue's plan makes red's supported sequences tight, red's plan makes blue's
supported ones tight). Nothing of that is trusted: the bracket is

* ``upper`` = the exact value of red's best response, type by type, to blue's strategy, and
* ``lower`` = the exact value of blue's best response to red's strategies over the prior,

both computed by exact backward induction on the game tree, so ``lower <= V <= upper`` holds
for the exact game whatever the floating-point solve did. When the supports are right the two
meet and ``lower == upper == V`` exactly (:attr:`SequenceFormResult.exact`). Floating point
cannot see exact near-ties (a path of 1 + 1.2 + 2.8 against one of 5), so HiGHS may pick a
support that is optimal only to 1e-16; then the supports grow by the exact best responses
just computed and the equalities are solved again (``REPAIR_ROUNDS``). Should the bracket
still be open, it is reported as it is, proved, with ``exact`` false (every game of
``tests/bayes_games.py`` tried so far closes). Each best response is a proved bound, so the
tightest found are kept, the rounded floating-point plans included.
"""

from __future__ import annotations

import heapq
import math
from collections import defaultdict
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize
import scipy.sparse
import yaml

__all__ = ["SequenceFormResult", "full_information_values", "game_size", "load_spec",
           "sequence_form_value", "solve_sequence_form"]

#: Sequences whose floating-point realisation weight exceeds this are in the support.
SUPPORT_TOL = 1e-9
#: Refuse games whose public game tree has more nodes than this (the LP would be slow).
MAX_TREE_NODES = 200_000
#: Rounds of support repair when the first exact plans leave the bracket open.
REPAIR_ROUNDS = 3
#: Tolerance of the prior's sum (the issue's rule for ``red.types``).
PRIOR_SUM_TOL = 1e-9


# --------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class _Type:
    name: str
    prior: Fraction
    ammo: int
    moves: tuple[frozenset[int], ...]  # moves[k]: the graphs red may switch to from graph k


@dataclass(frozen=True)
class _Game:
    succ: tuple[tuple[int, ...], ...]  # out-neighbours of each node (the goal: itself)
    weight: dict[tuple[int, int], tuple[Fraction, ...]]  # (i, j) -> weight in each graph
    goal: int
    start: tuple[int, ...]
    start_graph: int
    gamma: Fraction
    types: tuple[_Type, ...]


def load_spec(path: str | Path) -> dict:
    """Read a model file into a plain mapping (``yaml.safe_load``)."""
    return yaml.safe_load(Path(path).read_text())


def _number(value: Any, field: str) -> Fraction:
    if isinstance(value, bool) or not isinstance(value, (int, float, Fraction)):
        raise ValueError(f"{field}: must be a number, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{field}: must be a finite number, got {value!r}")
    return Fraction(value)


def _moves(value: Any, graphs: dict, field: str) -> tuple[frozenset[int], ...]:
    K = len(graphs)
    if value == "complete":
        return tuple(frozenset(set(range(K)) - {k}) for k in range(K))
    if not isinstance(value, dict):
        raise ValueError(f"{field}: must be 'complete' or a mapping graph -> [graphs], "
                         f"got {value!r}")
    out = [set() for _ in range(K)]
    for g, targets in value.items():
        if g not in graphs:
            raise ValueError(f"{field}.{g}: unknown graph {g!r}")
        if not isinstance(targets, list):
            raise ValueError(f"{field}.{g}: must be a list of graph names, got {targets!r}")
        for i, t in enumerate(targets):
            if t not in graphs:
                raise ValueError(f"{field}.{g}[{i}]: unknown graph {t!r}")
            if t != g:
                out[graphs[g]].add(graphs[t])
    return tuple(frozenset(s) for s in out)


def _types(red: Any, graphs: dict) -> tuple[_Type, ...]:
    if not isinstance(red, dict):
        raise ValueError(f"red: expected a mapping, got {red!r}")
    default = _moves(red.get("moves", "complete"), graphs, "red.moves")
    if "types" not in red:
        ammo = red.get("ammo")
        if isinstance(ammo, bool) or not isinstance(ammo, int) or ammo < 0:
            raise ValueError(f"red.ammo: must be an integer >= 0, got {ammo!r}")
        return (_Type("default", Fraction(1), ammo, default),)
    if "ammo" in red:
        raise ValueError("red.ammo: give either red.ammo or red.types, not both")
    raw = red["types"]
    if not isinstance(raw, list) or not raw:
        raise ValueError(f"red.types: must be a non-empty list of "
                         f"{{name, probability, ammo, moves}}, got {raw!r}")
    types, names = [], set()
    for i, t in enumerate(raw):
        field = f"red.types[{i}]"
        if not isinstance(t, dict):
            raise ValueError(f"{field}: expected a mapping {{name, probability, ammo, moves}}")
        for key in t:
            if key not in ("name", "probability", "ammo", "moves"):
                raise ValueError(f"{field}.{key}: unknown key; allowed keys: "
                                 "name, probability, ammo, moves")
        name = t.get("name", f"type{i}")
        if name in names:
            raise ValueError(f"{field}.name: duplicate type name {name!r}")
        names.add(name)
        p = _number(t.get("probability"), f"{field}.probability")
        if p <= 0:
            raise ValueError(f"{field}.probability: must be > 0, got {t['probability']!r}")
        ammo = t.get("ammo")
        if isinstance(ammo, bool) or not isinstance(ammo, int) or ammo < 0:
            raise ValueError(f"{field}.ammo: must be an integer >= 0, got {ammo!r}")
        moves = _moves(t["moves"], graphs, f"{field}.moves") if "moves" in t else default
        types.append((name, p, ammo, moves))
    total = sum(p for _, p, _, _ in types)
    if abs(float(total) - 1.0) > PRIOR_SUM_TOL:
        raise ValueError(f"red.types: the probabilities must sum to 1, got {float(total)!r}")
    return tuple(_Type(n, p / total, a, m) for n, p, a, m in types)


def _game(spec: dict) -> _Game:
    """Parse and check the spec: an acyclic model without waiting."""
    if not isinstance(spec, dict):
        raise ValueError(f"model: expected a mapping, got {type(spec).__name__}")
    if spec.get("wait_cost") is not None:
        raise ValueError("wait_cost: the sequence-form oracle needs a model without waiting")
    graphs = {g: k for k, g in enumerate(spec["graphs"])}
    K = len(graphs)
    labels: dict = {}
    for n in spec.get("nodes", []):
        labels.setdefault(n, len(labels))
    goal_label = spec["goal"]
    weight_by_label = {}
    for i, e in enumerate(spec["edges"]):
        u, w = e["from"], e["to"]
        ws = tuple(_number(x, f"edges[{i}].weights[{k}]") for k, x in enumerate(e["weights"]))
        if len(ws) != K:
            raise ValueError(f"edges[{i}].weights: expected {K} weights, got {len(ws)}")
        if any(x < 0 for x in ws):
            raise ValueError(f"edges[{i}].weights: negative weight")
        if u == goal_label:
            if u == w and any(ws):
                raise ValueError(f"edges[{i}].weights: the goal's self-loop must weigh 0")
            continue  # robots at the goal stay there
        if u == w:
            raise ValueError(f"edges[{i}]: self-loop {u} -> {u} is waiting; the sequence-form "
                             "oracle needs a model without waiting")
        for n in (u, w):
            labels.setdefault(n, len(labels))
        if (u, w) in weight_by_label:
            raise ValueError(f"edges[{i}]: duplicate edge {u} -> {w}")
        weight_by_label[(u, w)] = ws
    if goal_label not in labels:
        raise ValueError(f"goal: {goal_label!r} is not a node of any edge")
    goal = labels[goal_label]
    succ = [[] for _ in labels]
    weight = {}
    for (u, w), ws in weight_by_label.items():
        succ[labels[u]].append(labels[w])
        weight[(labels[u], labels[w])] = ws
    succ[goal] = [goal]
    weight[(goal, goal)] = (Fraction(0),) * K
    # acyclic and every node reaches the goal: repeatedly remove nodes whose successors
    # are all removed, starting from the goal
    done, order = {goal}, True
    while order:
        order = [i for i in range(len(labels))
                 if i not in done and succ[i] and all(j in done for j in succ[i])]
        done.update(order)
    if len(done) < len(labels):
        bad = [lab for lab, i in labels.items() if i not in done]
        raise ValueError(f"edges: node(s) {', '.join(map(str, bad))} lie on a cycle or "
                         "cannot reach the goal; the sequence-form oracle needs an acyclic model")
    robots = spec.get("robots", 1)
    start = spec["start"]
    pos = start["positions"]
    pos = pos if isinstance(pos, list) else [pos]
    if len(pos) == 1:
        pos = pos * robots
    if len(pos) != robots:
        raise ValueError(f"start.positions: {len(pos)} nodes given for {robots} robots")
    for i, p in enumerate(pos):
        if p not in labels:
            raise ValueError(f"start.positions[{i}]: unknown node {p!r}")
    start_graph = start.get("graph", spec["graphs"][0])
    if start_graph not in graphs:
        raise ValueError(f"start.graph: unknown graph {start_graph!r}")
    discount = spec.get("discount", "auto")
    gamma = Fraction(1 - 1e-9) if discount == "auto" else _number(discount, "discount")
    if not 0 < gamma <= 1:
        raise ValueError(f"discount: must be 'auto' or a number in (0, 1], got {discount!r}")
    return _Game(tuple(tuple(s) for s in succ), weight, goal,
                 tuple(labels[p] for p in pos), graphs[start_graph], gamma,
                 _types(spec["red"], graphs))


# --------------------------------------------------------------------------- the game tree
class _Tree:
    """The public game tree: one node per public history, created parents first.

    Node ``h`` holds ``pos[h]`` (tuple of node indices), ``graph[h]``, the depth, the
    remaining ammo of each type (``None`` where the history is impossible for the type),
    blue's actions (next position tuples) with their discounted costs, red's moves per type,
    and the children ``child[h][(action index, next graph)]``.
    """

    def __init__(self, game: _Game) -> None:
        self.game = game
        nt = len(game.types)
        self.pos = [game.start]
        self.graph = [game.start_graph]
        self.depth = [0]
        self.rem: list[list[int | None]] = [[t.ammo for t in game.types]]
        self.parent: list[tuple[int, int, int] | None] = [None]  # (h, action, next graph)
        self.actions: list[list[tuple[int, ...]]] = []
        self.cost: list[list[Fraction]] = []
        self.red: list[list[list[int] | None]] = []
        self.child: list[dict[tuple[int, int], int]] = []
        h = 0
        while h < len(self.pos):
            p, k, t = self.pos[h], self.graph[h], self.depth[h]
            if all(q == game.goal for q in p):
                self.actions.append([])
                self.cost.append([])
                self.red.append([None] * nt)
                self.child.append({})
                h += 1
                continue
            acts = [()]
            for q in p:
                acts = [a + (n,) for a in acts for n in game.succ[q]]
            disc = game.gamma ** t
            self.actions.append(acts)
            self.cost.append([disc * sum(game.weight[(q, n)][k] for q, n in zip(p, a, strict=True))
                              for a in acts])
            moves = []
            for ti, ty in enumerate(game.types):
                r = self.rem[h][ti]
                moves.append(None if r is None else
                             [k] + (sorted(ty.moves[k]) if r > 0 else []))
            self.red.append(moves)
            nexts = sorted({g for m in moves if m is not None for g in m})
            kids = {}
            for ai, a in enumerate(acts):
                for g in nexts:
                    kids[(ai, g)] = len(self.pos)
                    self.pos.append(a)
                    self.graph.append(g)
                    self.depth.append(t + 1)
                    self.parent.append((h, ai, g))
                    self.rem.append([None if m is None or g not in m else
                                     self.rem[h][ti] - (g != k) for ti, m in enumerate(moves)])
            self.child.append(kids)
            if len(self.pos) > MAX_TREE_NODES:
                raise ValueError(f"model: the game tree has more than {MAX_TREE_NODES} "
                                 "public histories; too large for the sequence-form oracle")
            h += 1
        self.size = len(self.pos)


def game_size(spec: dict) -> int:
    """Number of public histories (nodes of the public game tree) of an acyclic model."""
    return _Tree(_game(spec)).size


# --------------------------------------------------------------------------- sequence form
class _SequenceForm:
    """Sequences, information sets and the payoff matrix of the tree (exact and float)."""

    def __init__(self, tree: _Tree) -> None:
        self.tree = tree
        types = tree.game.types
        # blue: sequence 0 is the empty one; bseq[h][ai]; bpar[h] the sequence leading to h
        self.bseq: dict[int, list[int]] = {}
        self.bpar: dict[int, int] = {}
        nb = 1
        # red: row 0 is the root; infoset (ti, h) has row rrow[(ti, h)];
        # rseq[(ti, h)][j] the sequence of red's j-th move there; rpar the one leading there
        self.rrow: dict[tuple[int, int], int] = {}
        self.rseq: dict[tuple[int, int], list[int]] = {}
        self.rpar: dict[tuple[int, int], int] = {}
        self.seq_row: list[int] = [0]  # red sequence -> row of its information set
        nr = 1
        for h in range(tree.size):
            if not tree.actions[h]:
                continue
            par = tree.parent[h]
            self.bpar[h] = 0 if par is None else self.bseq[par[0]][par[1]]
            self.bseq[h] = list(range(nb, nb + len(tree.actions[h])))
            nb += len(tree.actions[h])
            for ti, moves in enumerate(tree.red[h]):
                if moves is None:
                    continue
                row = len(self.rrow) + 1
                self.rrow[(ti, h)] = row
                self.rpar[(ti, h)] = 0 if par is None else \
                    self.rseq[(ti, par[0])][tree.red[par[0]][ti].index(par[2])]
                self.rseq[(ti, h)] = list(range(nr, nr + len(moves)))
                self.seq_row.extend([row] * len(moves))
                nr += len(moves)
        self.nb, self.nr, self.nrows = nb, nr, len(self.rrow) + 1
        # children: red sequence -> rows of the infosets it leads to; blue sequence -> the
        # (non-terminal) histories it leads to
        self.rkids: list[list[int]] = [[] for _ in range(nr)]
        for key, row in self.rrow.items():
            self.rkids[self.rpar[key]].append(row)
        self.bhist = {s: h for h, seqs in self.bseq.items() for s in seqs}
        self.bkids: list[list[int]] = [[] for _ in range(nb)]
        for h, s in self.bpar.items():
            self.bkids[s].append(h)
        # payoff: A[sigma][tau] = prior * discounted cost, sigma = (h, a), tau = rpar(ti, h)
        self.A: list[dict[int, Fraction]] = [defaultdict(Fraction) for _ in range(nb)]
        for h, seqs in self.bseq.items():
            for ti, moves in enumerate(tree.red[h]):
                if moves is None:
                    continue
                tau, p = self.rpar[(ti, h)], types[ti].prior
                for s, c in zip(seqs, tree.cost[h], strict=True):
                    if c:
                        self.A[s][tau] += p * c
        self.Acol: list[list[tuple[int, Fraction]]] = [[] for _ in range(nr)]
        for s, row in enumerate(self.A):
            for tau, a in row.items():
                self.Acol[tau].append((s, a))

    def solve_float(self) -> _FloatSolution:
        """HiGHS on the LP: both plans, both value vectors and the slacks."""
        nb, nr, nrows = self.nb, self.nr, self.nrows
        # variables: x (nb) then v (nrows); one inequality row per red sequence tau:
        #   -v[row(tau)] + sum_{rows I' after tau} v[I'] + sum_sigma A[sigma, tau] x[sigma] <= 0
        ri, ci, vals = [], [], []
        for tau in range(nr):
            ri.append(tau)
            ci.append(nb + self.seq_row[tau])
            vals.append(-1.0)
            for row in self.rkids[tau]:
                ri.append(tau)
                ci.append(nb + row)
                vals.append(1.0)
            for s, a in self.Acol[tau]:
                ri.append(tau)
                ci.append(s)
                vals.append(float(a))
        A_ub = scipy.sparse.csr_matrix((vals, (ri, ci)), shape=(nr, nb + nrows))
        # E x = e: x[0] = 1; for each history h: sum_a x[h, a] - x[bpar(h)] = 0
        ri, ci, vals = [0], [0], [1.0]
        for r, (h, seqs) in enumerate(self.bseq.items(), start=1):
            ri += [r] * (len(seqs) + 1)
            ci += seqs + [self.bpar[h]]
            vals += [1.0] * len(seqs) + [-1.0]
        A_eq = scipy.sparse.csr_matrix((vals, (ri, ci)), shape=(len(self.bseq) + 1, nb + nrows))
        b_eq = np.zeros(len(self.bseq) + 1)
        b_eq[0] = 1.0
        c = np.zeros(nb + nrows)
        c[nb] = 1.0
        bounds = [(0, None)] * nb + [(None, None)] * nrows
        res = scipy.optimize.linprog(c, A_ub=A_ub, b_ub=np.zeros(nr), A_eq=A_eq, b_eq=b_eq,
                                     bounds=bounds, method="highs")
        if res.status != 0:
            raise RuntimeError(f"sequence-form LP: HiGHS failed: {res.message}")
        return _FloatSolution(res.x[:nb], res.x[nb:], -np.asarray(res.ineqlin.marginals),
                              np.asarray(res.eqlin.marginals), np.asarray(res.ineqlin.residual),
                              np.asarray(res.lower.marginals[:nb]))

    # ---------------------------------------------------------------- exact strategies
    def _support(self, w: np.ndarray, blue: bool, extra: set[int]) -> set[int]:
        """Sequences of weight > SUPPORT_TOL (or in ``extra``) below supported parents."""
        sup = {0}
        keys = self.bseq if blue else self.rseq
        for key, seqs in keys.items():  # parents first: histories are numbered top-down
            par = self.bpar[key] if blue else self.rpar[key]
            if par not in sup:
                continue
            chosen = [s for s in seqs if w[s] > SUPPORT_TOL or s in extra]
            sup.update(chosen or [max(seqs, key=lambda s: w[s])])
        return sup

    def exact_plans(self, fs: _FloatSolution, tight: bool, extra_b: set[int],
                    extra_r: set[int]
                    ) -> tuple[dict[int, Fraction] | None, dict[int, Fraction] | None]:
        """Exact plans on HiGHS's supports from the complementary-slackness equalities.

        Blue's plan makes tight the constraints of red's supported sequences, red's plan
        those of blue's; with ``tight`` also every constraint HiGHS found tight (slack or
        reduced cost <= SUPPORT_TOL), which pins the free directions of a degenerate LP.
        """
        x, v, y, u = fs.x, fs.v, fs.y, fs.u
        sb, sr = self._support(x, True, extra_b), self._support(y, False, extra_r)
        tr, tb = set(sr), set(sb)
        if tight:
            tr.update(np.flatnonzero(fs.red_slack <= SUPPORT_TOL).tolist())
            tb.update(np.flatnonzero(fs.blue_slack <= SUPPORT_TOL).tolist())
        # blue's plan: E x = e on the support; red's supported sequences tight
        rows, rhs, guess = [{("x", 0): Fraction(1)}], [Fraction(1)], {}
        for h, seqs in self.bseq.items():
            if self.bpar[h] in sb:
                r = {("x", s): Fraction(1) for s in seqs if s in sb}
                r[("x", self.bpar[h])] = Fraction(-1)
                rows.append(r)
                rhs.append(Fraction(0))
        for tau in sorted(tr):
            r = defaultdict(Fraction)
            r[("v", self.seq_row[tau])] += 1
            for row in self.rkids[tau]:
                r[("v", row)] -= 1
            for s, a in self.Acol[tau]:
                if s in sb:
                    r[("x", s)] -= a
            rows.append(r)
            rhs.append(Fraction(0))
        guess.update({("x", s): _rational(x[s]) for s in sb})
        guess.update({("v", row): _rational(val) for row, val in enumerate(v)})
        xs = _solve_sparse(rows, rhs, guess)
        # red's plan: F y = f on the support; blue's supported sequences tight
        rows, rhs, guess = [{("y", 0): Fraction(1)}], [Fraction(1)], {}
        for key, seqs in self.rseq.items():
            if self.rpar[key] in sr:
                r = {("y", s): Fraction(1) for s in seqs if s in sr}
                r[("y", self.rpar[key])] = Fraction(-1)
                rows.append(r)
                rhs.append(Fraction(0))
        urow = {h: r for r, h in enumerate(self.bseq, start=1)}
        for s in sorted(tb):
            r = defaultdict(Fraction)
            r[("u", 0 if s == 0 else urow[self.bhist[s]])] += 1
            for h in self.bkids[s]:
                r[("u", urow[h])] -= 1
            for tau, a in self.A[s].items():
                if tau in sr:
                    r[("y", tau)] -= a
            rows.append(r)
            rhs.append(Fraction(0))
        guess.update({("y", s): _rational(y[s]) for s in sr})
        guess.update({("u", row): _rational(val) for row, val in enumerate(u)})
        ys = _solve_sparse(rows, rhs, guess)
        xe = None if xs is None else {k[1]: val for k, val in xs.items() if k[0] == "x"}
        ye = None if ys is None else {k[1]: val for k, val in ys.items() if k[0] == "y"}
        return xe, ye

    # ---------------------------------------------------------------- exact best responses
    def red_best_response(self, x: dict[int, Fraction]) -> tuple[Fraction, dict[int, Fraction]]:
        """Exact value of red's best response (each type) to blue's plan ``x`` (>= 0).

        Returns the value and the best response's (pure) realisation plan.
        """
        tree, types = self.tree, self.tree.game.types
        beta = self._behaviour(x, self.bseq.items())
        total, best = Fraction(0), {}
        for ti, ty in enumerate(types):
            W: dict[int, Fraction] = {}
            for h in range(tree.size - 1, -1, -1):
                moves = tree.red[h][ti]
                if moves is None or not tree.actions[h]:
                    continue
                probs, kids = beta[h], tree.child[h]
                mixed = [(ai, p, c) for ai, (p, c) in
                         enumerate(zip(probs, tree.cost[h], strict=True)) if p]
                vals = [sum(p * (c + W.get(kids[(ai, g)], 0)) for ai, p, c in mixed)
                        for g in moves]
                W[h] = max(vals)
                best[(ti, h)] = vals.index(W[h])
            total += ty.prior * W[0]
        return total, self._pure_plan(best, self.rseq.items(), self.rpar)

    def blue_best_response(self, y: dict[int, Fraction]) -> tuple[Fraction, dict[int, Fraction]]:
        """Exact value of blue's best response to red's plans ``y`` (>= 0) over the prior.

        Returns the value and the best response's (pure) realisation plan.
        """
        tree, types = self.tree, self.tree.game.types
        rho = self._behaviour(y, self.rseq.items())
        weight = [[Fraction(0)] * len(types) for _ in range(tree.size)]
        weight[0] = [t.prior for t in types]
        for h in range(tree.size):
            if not tree.actions[h]:
                continue
            for (_, g), c in tree.child[h].items():
                for ti, moves in enumerate(tree.red[h]):
                    if moves is not None and g in moves and weight[h][ti]:
                        weight[c][ti] = weight[h][ti] * rho[(ti, h)][moves.index(g)]
        B: dict[int, Fraction] = {}
        best = {}
        for h in range(tree.size - 1, -1, -1):
            if not tree.actions[h]:
                continue
            later = [Fraction(0)] * len(tree.actions[h])
            for (ai, _), kid in tree.child[h].items():
                later[ai] += B.get(kid, 0)
            mass = sum(weight[h])
            vals = [mass * c + b for c, b in zip(tree.cost[h], later, strict=True)]
            B[h] = min(vals)
            best[h] = vals.index(B[h])
        return B[0], self._pure_plan(best, self.bseq.items(), self.bpar)

    @staticmethod
    def _pure_plan(best: dict, infosets, parent: dict) -> dict[int, Fraction]:
        """The realisation plan of a pure strategy (``best[infoset]``: the action index)."""
        plan = {0: Fraction(1)}
        for key, seqs in infosets:  # parents first
            if parent[key] in plan:
                plan[seqs[best[key]]] = Fraction(1)
        return plan

    @staticmethod
    def _behaviour(plan: dict[int, Fraction], infosets) -> dict:
        """Behaviour strategies of a plan, normalised at each information set."""
        out = {}
        for key, seqs in infosets:
            w = [max(plan.get(s, Fraction(0)), Fraction(0)) for s in seqs]
            total = sum(w)
            out[key] = [p / total for p in w] if total else [Fraction(1)] + [Fraction(0)] * (
                len(seqs) - 1)
        return out


@dataclass(frozen=True)
class _FloatSolution:
    x: np.ndarray  # blue's realisation plan
    v: np.ndarray  # red's values per information-set row
    y: np.ndarray  # red's realisation plan (the duals of the inequalities)
    u: np.ndarray  # blue's values per row of E (the duals of E x = e)
    red_slack: np.ndarray  # slack of each red sequence's inequality
    blue_slack: np.ndarray  # reduced cost of each blue sequence


def _rational(v: float) -> Fraction:
    return Fraction(float(v)).limit_denominator(10**9)


def _solve_sparse(rows: list[dict], rhs: list[Fraction], guess: dict) -> dict | None:
    """Exact sparse Gaussian elimination; free unknowns take ``guess``; None if inconsistent.

    Each step pivots on the shortest remaining row, on its unknown that occurs in the fewest
    rows (little fill-in on the tree-shaped systems of the sequence form).
    """
    rows = [{k: a for k, a in r.items() if a} for r in rows]
    rhs = list(rhs)
    cols: dict[Any, set[int]] = defaultdict(set)
    for i, r in enumerate(rows):
        for k in r:
            cols[k].add(i)
    active = set(range(len(rows)))
    heap = [(len(r), i) for i, r in enumerate(rows)]
    heapq.heapify(heap)
    pivots = []
    while heap:
        n, i = heapq.heappop(heap)
        if i not in active or n != len(rows[i]):
            continue
        active.discard(i)
        r = rows[i]
        for k in r:
            cols[k].discard(i)
        if not r:
            if rhs[i]:
                return None
            continue
        c = min(r, key=lambda k: (len(cols[k]), str(k)))
        pv = r[c]
        for j in list(cols[c]):
            rj = rows[j]
            f = rj[c] / pv
            for k, a in r.items():
                nv = rj.get(k, 0) - f * a
                if nv:
                    if k not in rj:
                        cols[k].add(j)
                    rj[k] = nv
                else:
                    rj.pop(k, None)
                    cols[k].discard(j)
            rhs[j] -= f * rhs[i]
            heapq.heappush(heap, (len(rj), j))
        pivots.append((i, c))
    pivoted = {c for _, c in pivots}
    values = {k: guess.get(k, Fraction(0)) for k in cols if k not in pivoted}
    for i, c in reversed(pivots):
        s = rhs[i]
        for k, a in rows[i].items():
            if k != c:
                s -= a * values[k]
        values[c] = s / rows[i][c]
    return values


# --------------------------------------------------------------------------- the API
@dataclass(frozen=True)
class SequenceFormResult:
    """Proved bracket of the value of an acyclic typed model.

    Attributes
    ----------
    lower, upper : Fraction
        ``lower <= V <= upper`` exactly: blue's exact best response to red's strategies, and
        red's exact best response (type by type) to blue's strategy.
    lp_value : float
        HiGHS's floating-point optimum of the LP (not a bound).
    histories : int
        Nodes of the public game tree.
    blue_sequences, red_sequences : int
        Sizes of the sequence-form LP.
    """

    lower: Fraction
    upper: Fraction
    lp_value: float
    histories: int
    blue_sequences: int
    red_sequences: int

    @property
    def exact(self) -> bool:
        """Whether the bracket is a single point, the exact value."""
        return self.lower == self.upper

    @property
    def value(self) -> Fraction:
        """The exact value; ``ArithmeticError`` if the bracket did not close."""
        if not self.exact:
            raise ArithmeticError(f"sequence-form oracle: the bracket [{float(self.lower)!r}, "
                                  f"{float(self.upper)!r}] did not close")
        return self.lower


def solve_sequence_form(spec: dict) -> SequenceFormResult:
    """Solve an acyclic typed model by the sequence-form LP and prove its value.

    Parameters
    ----------
    spec : dict
        The model's YAML mapping (``red.types`` or ``red.ammo``; no waiting, no cycles).

    Returns
    -------
    SequenceFormResult
        The exact bracket (a point when the LP's supports were made exact).
    """
    tree = _Tree(_game(spec))
    sf = _SequenceForm(tree)
    fs = sf.solve_float()
    # Every best-response value below is a proved bound; the tightest are kept. First the
    # rounded floating-point plans (negative roundings count as 0), then exact plans on
    # HiGHS's supports; while the bracket is open, the supports grow by the best responses
    # found (floating point cannot see exact near-ties, e.g. 1.2 + 2.8 against 4).
    upper, red_br = sf.red_best_response({s: _rational(v) for s, v in enumerate(fs.x)})
    lower, blue_br = sf.blue_best_response({s: _rational(v) for s, v in enumerate(fs.y)})
    extra_b, extra_r = set(), set()
    for _ in range(REPAIR_ROUNDS):
        for tight in (False, True):
            if lower == upper:
                break
            xe, ye = sf.exact_plans(fs, tight, extra_b, extra_r)
            if xe is not None and min(xe.values()) >= 0:
                val, br = sf.red_best_response(xe)
                red_br.update(br)
                upper = min(upper, val)
            if ye is not None and min(ye.values()) >= 0:
                val, br = sf.blue_best_response(ye)
                blue_br.update(br)
                lower = max(lower, val)
        if lower == upper:
            break
        # the opponents' best responses are candidate strategies too
        upper = min(upper, sf.red_best_response(blue_br)[0])
        lower = max(lower, sf.blue_best_response(red_br)[0])
        extra_b.update(blue_br)
        extra_r.update(red_br)
    return SequenceFormResult(lower, upper, float(fs.v[0]), tree.size, sf.nb, sf.nr)


def sequence_form_value(spec: dict) -> Fraction:
    """Exact value of an acyclic typed model (``ArithmeticError`` if it cannot be proved)."""
    return solve_sequence_form(spec).value


def full_information_values(spec: dict) -> dict[str, Fraction]:
    """Exact full-information value of each type: the same oracle with a one-type prior.

    Returns
    -------
    dict
        ``{type name: Fraction}`` in the order of ``red.types`` (a model with ``red.ammo``
        has the one type ``"default"``).
    """
    red = spec["red"]
    if "types" not in red:
        return {"default": sequence_form_value(spec)}
    out = {}
    for i, t in enumerate(red["types"]):
        name = t.get("name", f"type{i}")
        one = {"name": name, "probability": 1, "ammo": t.get("ammo")}
        if "moves" in t:
            one["moves"] = t["moves"]
        out[name] = sequence_form_value({**spec, "red": {**red, "types": [one]}})
    return out
