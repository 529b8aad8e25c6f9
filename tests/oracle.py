"""An exact, independent reference solver for small adversarial graph-traversal games.

Built from the :class:`adgt.Model`'s public data only (``W``, ``goal``, ``red_moves``,
``ammo``, ``robots``, ``start_positions``, ``start_graph``, ``discount``), never from adgt's
joint state graph or solver. The game is the paper's: at state :math:`(p, k, \\alpha)` blue
picks the robots' next nodes :math:`p^+` (out-neighbours, self-loops included; robots at the
goal stay there), red simultaneously picks the next graph :math:`k^+` in ``red_moves[k]`` (only
:math:`k` when :math:`\\alpha = 0`); blue pays :math:`\\sum_m W^k_{p_m p^+_m}` and the ammo drops
by one when :math:`k^+ \\ne k`. The state with every robot at the goal is absorbing with value
0. Robots are kept distinguishable (ordered joint positions): the value is the same.

The exact game uses the exact rational values of the model's floats: :math:`\\gamma =`
``Fraction(model.discount)`` and :math:`W^k_{ij} =` ``Fraction(W[k, i, j])``.

Method
------
The ammo layers are solved in order. Layer 0 is a discounted shortest-path problem; at layer
:math:`\\alpha` the K sub-games (one per graph k) are independent: red's switching rows end the
sub-game with the known value of layer :math:`\\alpha - 1`.

1. Each sub-game is solved approximately in ``mpmath`` (``DPS`` digits plus the decimal range
   of the weights and of 1 / (1 - gamma)): Hoffman-Karp strategy iteration (blue's stage
   strategies from the current values, each stage matrix game by a small simplex; then the
   value of red's best response to them, an optimal-stopping MDP, by policy iteration with
   ``mpmath`` linear solves), each step raced against a Newton step (the value of the stage
   strategy pair), keeping the one with the smaller Shapley residual, down to 1e-42.
2. The proof: blue's and red's final stage strategies are converted to exact ``Fraction``
   probabilities (exactly normalised; the full-precision conversion, ``limit_denominator``
   snaps, the pure mode and a support-spread variant are all tried, and the tightest bound
   kept at each state) and the exact values of the opponents' best
   responses are computed in rational arithmetic (policy iteration with exact linear solves,
   stopped only when the Bellman optimality inequalities hold exactly). Red's best response
   to blue's strategy, with the terminal values ``U`` of layer :math:`\\alpha - 1`, is an
   exact upper bound of :math:`V^*`; blue's best response to red's strategy, with the
   terminal values ``L``, a lower bound (the sub-game value is monotone in its terminal
   values). At :math:`\\gamma = 1` blue's strategy is first checked to be proper (it reaches
   the goal while red stays, the only way red can avoid ending the sub-game); an improper one
   gives ``U = inf``.

So ``L <= V* <= U`` holds exactly, whatever the floating-point iteration did. Bounds whose
denominators grow past 2**400 are rounded outward to 300 significant bits between layers.
Keep games small (tens of states). :func:`best_responses` gives the exact best-response values
to any given pair of stationary strategies (e.g. adgt's), with the same machinery.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from fractions import Fraction

import mpmath

__all__ = ["OracleResult", "best_responses", "joint_actions", "solve_exact"]

#: Working precision (decimal digits) of the strategy iteration, plus the decimal range of
#: the weights and of 1 / (1 - gamma) (see :func:`_digits`).
DPS = 60
#: The strategy iteration stops at a relative Shapley residual of 10**-(DPS - STOP_DIGITS).
STOP_DIGITS = 18
#: Probabilities below 10**-(DPS - FLOOR_DIGITS) are dropped before a strategy is made exact.
FLOOR_DIGITS = 15

INF = math.inf


@dataclass(frozen=True)
class OracleResult:
    """Exact bracket of the value at every state.

    Attributes
    ----------
    lower, upper : dict
        ``{(alpha, k, p): Fraction}`` with ``p`` the tuple of robot node indices (ordered);
        ``upper`` may hold ``math.inf`` (a strategy that was not proper at gamma = 1).
    approx : dict
        ``{(alpha, k, p): mpf}``: the strategy iteration's value (not a bound).
    start : tuple
        The start state ``(ammo, start_graph, start_positions)``.
    """

    lower: dict
    upper: dict
    approx: dict
    start: tuple

    def interval(self, state: tuple | None = None) -> tuple[Fraction, Fraction]:
        """The exact bracket ``(L_or, U_or)`` at a state (default: the start state)."""
        s = self.start if state is None else state
        return self.lower[s], self.upper[s]

    def value(self, state: tuple | None = None) -> mpmath.mpf:
        """The high-precision approximation of the value at a state."""
        return self.approx[self.start if state is None else state]


# --------------------------------------------------------------------------- the game
class _Game:
    """Joint positions, blue's joint actions and their exact and mp costs."""

    def __init__(self, model) -> None:
        W = model.W
        self.K, n = W.shape[0], W.shape[1]
        self.goal = int(model.goal)
        self.gamma = Fraction(model.discount)
        self.red_moves = tuple(tuple(int(r) for r in rm) for rm in model.red_moves)
        self.ammo = int(model.ammo)
        succ = [[j for j in range(n) if math.isfinite(W[0, i, j])] for i in range(n)]
        succ[self.goal] = [self.goal]
        wf = {(k, i, j): Fraction(float(W[k, i, j]))
              for k in range(self.K) for i in range(n) for j in succ[i]}
        wf.update({(k, self.goal, self.goal): Fraction(0) for k in range(self.K)})
        start = tuple(int(v) for v in model.start_positions)
        self.terminal = (self.goal,) * len(start)
        # breadth-first search over ordered joint positions
        order, seen = [start], {start}
        self.actions: dict[tuple, list[tuple]] = {}  # p -> [(next position, costs per k)]
        i = 0
        while i < len(order):
            p = order[i]
            i += 1
            if p == self.terminal:
                continue
            acts = []
            for q in itertools.product(*(succ[v] for v in p)):
                costs = tuple(sum((wf[(k, a, b)] for a, b in zip(p, q, strict=True)),
                                  Fraction(0)) for k in range(self.K))
                acts.append((q, costs))
                if q not in seen:
                    seen.add(q)
                    order.append(q)
            self.actions[p] = acts
        self.positions = [p for p in order if p != self.terminal]
        self.start = (self.ammo, int(model.start_graph), start)
        positive = [w for w in wf.values() if w > 0]
        self.w_min = min(positive, default=Fraction(1))
        self.w_max = max(positive, default=Fraction(1))
        # blue's proper fallback: every robot moves one hop closer to the goal
        hops = _hops(succ, self.goal)
        self.hop_action = {}
        for p in self.positions:
            for ai, (q, _) in enumerate(self.actions[p]):
                if all(v == self.goal or hops[w] == hops[v] - 1 for v, w in zip(p, q, strict=True)):
                    self.hop_action[p] = ai
                    break

    def rows(self, k: int, alpha: int) -> tuple[int, ...]:
        return self.red_moves[k] if alpha > 0 else (k,)


def _hops(succ: list[list[int]], goal: int) -> list[int]:
    n = len(succ)
    d = [None] * n
    d[goal] = 0
    frontier = [goal]
    while frontier:
        nxt = []
        for v in range(n):
            if d[v] is None and any(d[w] is not None and w in frontier for w in succ[v]):
                d[v] = d[frontier[0]] + 1
                nxt.append(v)
        frontier = nxt
    return d


# --------------------------------------------------------------------------- mp matrix games
def _matrix_game(Q: list[list]) -> tuple[list, list, mpmath.mpf]:
    """Equilibrium of the matrix game Q (rows: red maximises; columns: blue minimises).

    Blue's LP ``max sum z, Q' z <= 1, z >= 0`` with ``Q' = Q - min Q + 1 > 0`` by a dense
    simplex with Bland's rule; red's strategy is the dual. Returns ``(x, y, value)``.
    """
    m, n = len(Q), len(Q[0])
    if m == 1:
        j = min(range(n), key=lambda a: Q[0][a])
        return [mpmath.mpf(int(a == j)) for a in range(n)], [mpmath.mpf(1)], Q[0][j]
    lo = min(min(row) for row in Q)
    hi = max(max(row) for row in Q)
    scale = hi - lo if hi > lo else mpmath.mpf(1)
    eps = mpmath.mpf(10) ** (-(mpmath.mp.dps - 12))
    # tableau rows: [Q'_r (n), slack (m), rhs]
    T = [[(Q[r][a] - lo) / scale + 1 for a in range(n)]
         + [mpmath.mpf(int(r == s)) for s in range(m)] + [mpmath.mpf(1)] for r in range(m)]
    d = [mpmath.mpf(1)] * n + [mpmath.mpf(0)] * m + [mpmath.mpf(0)]  # reduced costs, -objective
    basis = [n + r for r in range(m)]
    for _ in range(200):
        enter = next((j for j in range(n + m) if d[j] > eps), None)
        if enter is None:
            break
        best, leave = None, None
        for i in range(m):
            if T[i][enter] > eps:
                ratio = T[i][-1] / T[i][enter]
                if best is None or ratio < best - eps or (abs(ratio - best) <= eps
                                                          and basis[i] < basis[leave]):
                    best, leave = ratio, i
        piv = T[leave][enter]
        T[leave] = [t / piv for t in T[leave]]
        for i in range(m):
            if i != leave and T[i][enter] != 0:
                f = T[i][enter]
                T[i] = [a - f * b for a, b in zip(T[i], T[leave], strict=True)]
        f = d[enter]
        d = [a - f * b for a, b in zip(d, T[leave], strict=True)]
        basis[leave] = enter
    else:  # pragma: no cover - Bland's rule terminates
        raise RuntimeError("matrix game: simplex did not terminate")
    z = [mpmath.mpf(0)] * n
    for i, j in enumerate(basis):
        if j < n:
            z[j] = T[i][-1]
    total = sum(z)
    x = [max(v, mpmath.mpf(0)) / total for v in z]
    u = [max(-d[n + r], mpmath.mpf(0)) for r in range(m)]
    y = [v / sum(u) for v in u]
    value = (1 / total - 1) * scale + lo
    return x, y, value


# --------------------------------------------------------------------------- exact linear algebra
def _solve_exact(A: list[dict], b: list) -> list:
    """Solve ``A v = b`` exactly (A given as sparse rows {col: Fraction}), Gauss-Jordan."""
    n = len(b)
    rows = [dict(r) for r in A]
    rhs = list(b)
    for c in range(n):
        piv = next(i for i in range(c, n) if rows[i].get(c, 0) != 0)
        rows[c], rows[piv] = rows[piv], rows[c]
        rhs[c], rhs[piv] = rhs[piv], rhs[c]
        pr, pv = rows[c], rows[c][c]
        for i in range(n):
            if i != c and rows[i].get(c, 0) != 0:
                f = rows[i][c] / pv
                ri = rows[i]
                for j, a in pr.items():
                    nv = ri.get(j, 0) - f * a
                    if nv:
                        ri[j] = nv
                    else:
                        ri.pop(j, None)
                rhs[i] -= f * rhs[c]
    return [rhs[i] / rows[i][i] for i in range(n)]


def _outward(x, up: bool):
    """Round an exact bound outward to 300 significant bits when its denominator is huge."""
    if x == INF or x <= 0 or x.denominator < 2**400:
        return x
    shift = 300 - (x.numerator.bit_length() - x.denominator.bit_length())
    s = x * Fraction(2) ** shift
    n = -((-s.numerator) // s.denominator) if up else s.numerator // s.denominator
    return Fraction(n) / Fraction(2) ** shift


def _to_fraction(v: mpmath.mpf) -> Fraction:
    man, exp = v.man_exp
    return Fraction(int(man)) * Fraction(2) ** int(exp)


def _exact_strategies(probs: list) -> list[list[Fraction]]:
    """Exact versions of an mp strategy: full precision, two ``limit_denominator`` snaps
    (which recover simple rational equilibria exactly) and the pure mode (which is exact
    where the game is degenerate and a pure strategy is optimal too)."""
    floor = mpmath.mpf(10) ** (-(DPS - FLOOR_DIGITS))
    kept = [mpmath.mpf(0) if v < floor else v for v in probs]
    out = []
    for snap in (None, 10**6, 10**12):
        f = [_to_fraction(v) for v in kept]
        if snap is not None:
            f = [v.limit_denominator(snap) for v in f]
        total = sum(f)
        out.append([v / total for v in f] if total > 0 else out[0])
    mode = max(range(len(probs)), key=lambda a: probs[a])
    out.append([Fraction(int(a == mode)) for a in range(len(probs))])
    # a little mass spread over the support: where the value is attained by an action whose
    # payoff does not depend on the opponent, this makes every tied deviation strictly worse
    support = [a for a, v in enumerate(out[0]) if v > 0]
    delta = Fraction(1, 10 ** (DPS - FLOOR_DIGITS))
    out.append([(1 - delta) * v + (delta / len(support) if a in support else 0)
                for a, v in enumerate(out[0])])
    return out


# --------------------------------------------------------------------------- the sub-game
class _SubGame:
    """Sub-game (k, alpha): positions, stage payoffs, and best responses."""

    def __init__(self, game: _Game, k: int, alpha: int, below_mp, below_lo, below_up) -> None:
        self.g, self.k, self.alpha = game, k, alpha
        self.rows = game.rows(k, alpha)
        self.exits = [r for r in self.rows if r != k]
        self.below_mp, self.below_lo, self.below_up = below_mp, below_lo, below_up
        self.pos = game.positions
        self.idx = {p: i for i, p in enumerate(self.pos)}
        self.gmp = mpmath.mpf(game.gamma.numerator) / game.gamma.denominator
        self.stop = mpmath.mpf(10) ** (-(DPS - STOP_DIGITS))
        self.floor = mpmath.mpf(game.w_min.numerator) / game.w_min.denominator * self.stop
        self.cmp = {p: [mpmath.mpf(c[k].numerator) / c[k].denominator for _, c in game.actions[p]]
                    for p in self.pos}

    def _term(self, table, r: int, q: tuple):
        return 0 if q == self.g.terminal else table[(r, q)]

    # ---- mp stage games
    def stage(self, v: dict, p: tuple) -> list[list]:
        rows = []
        for r in self.rows:
            row = []
            for (q, _), c in zip(self.g.actions[p], self.cmp[p], strict=True):
                nxt = (0 if q == self.g.terminal else v[q]) if r == self.k \
                    else self._term(self.below_mp, r, q)
                row.append(c + self.gmp * nxt)
            rows.append(row)
        return rows

    # ---- mp red best response (optimal stopping) to blue's x
    def red_value_mp(self, x: dict, stop: dict | None = None) -> tuple[dict, dict]:
        g = self.g
        exit_val = {}
        for p in self.pos:
            best = None
            for r in self.exits:
                val = sum(xa * (c + self.gmp * self._term(self.below_mp, r, q))
                          for xa, (q, _), c in zip(x[p], g.actions[p], self.cmp[p], strict=True))
                best = val if best is None else max(best, val)
            exit_val[p] = best
        stop = stop or {p: False for p in self.pos}
        for _ in range(100):
            cont = [p for p in self.pos if not stop[p]]
            ci = {p: i for i, p in enumerate(cont)}
            v = {p: exit_val[p] for p in self.pos if stop[p]}
            if cont:
                A = mpmath.eye(len(cont))
                b = mpmath.matrix(len(cont), 1)
                for p in cont:
                    i = ci[p]
                    for xa, (q, _), c in zip(x[p], g.actions[p], self.cmp[p], strict=True):
                        if xa == 0:
                            continue
                        b[i] += xa * c
                        if q == g.terminal:
                            continue
                        if q in ci:
                            A[i, ci[q]] -= self.gmp * xa
                        else:
                            b[i] += self.gmp * xa * v[q]
                sol = mpmath.lu_solve(A, b)
                for p in cont:
                    v[p] = sol[ci[p]]
            changed = False
            for p in self.pos:
                cv = sum(xa * (c + self.gmp * (0 if q == g.terminal else v[q]))
                         for xa, (q, _), c in zip(x[p], g.actions[p], self.cmp[p], strict=True))
                tol = self.stop * (abs(v[p]) + self.floor)
                if exit_val[p] is not None and not stop[p] and exit_val[p] > cv + tol:
                    stop[p], changed = True, True
                elif stop[p] and cv > exit_val[p] + tol:
                    stop[p], changed = False, True
            if not changed:
                return v, stop
        raise RuntimeError("oracle: red policy iteration did not converge")  # pragma: no cover

    # ---- the value of a stationary pair (x, y): a Newton step on v = val Q(v)
    def pair_value_mp(self, x: dict, y: dict) -> dict | None:
        g, k = self.g, self.k
        ri = {r: i for i, r in enumerate(self.rows)}
        A = mpmath.eye(len(self.pos))
        b = mpmath.matrix(len(self.pos), 1)
        for p in self.pos:
            i = self.idx[p]
            stay = y[p][ri[k]]
            for xa, (q, _), c in zip(x[p], g.actions[p], self.cmp[p], strict=True):
                if xa == 0:
                    continue
                b[i] += xa * (c + self.gmp * sum((y[p][ri[r]] * self._term(self.below_mp, r, q)
                                                  for r in self.exits), mpmath.mpf(0)))
                if q != g.terminal:
                    A[i, self.idx[q]] -= self.gmp * xa * stay
        try:
            sol = mpmath.lu_solve(A, b)
        except ZeroDivisionError:  # an improper pair at gamma = 1
            return None
        return {p: sol[self.idx[p]] for p in self.pos}

    def residual(self, v: dict) -> tuple[mpmath.mpf, dict, dict]:
        """max |val Q(v) - v| (relative) and the stage strategies at v."""
        x, y, res = {}, {}, mpmath.mpf(0)
        for p in self.pos:
            x[p], y[p], val = _matrix_game(self.stage(v, p))
            res = max(res, abs(val - v[p]) / (abs(v[p]) + self.floor))
        return res, x, y

    # ---- strategy iteration
    def solve_mp(self) -> tuple[dict, dict, dict]:
        """Hoffman-Karp steps (red's best response to blue's stage strategies), each raced
        against a Newton step (the value of the stage strategy pair); the step with the
        smaller Shapley residual is kept. Only an approximation: the bounds are proved later."""
        g = self.g
        x = {p: [mpmath.mpf(int(a == g.hop_action[p])) for a in range(len(g.actions[p]))]
             for p in self.pos}
        v, stop = self.red_value_mp(x)
        res, x, y = self.residual(v)
        for _ in range(300):
            if res <= self.stop:
                return v, x, y
            v_hk, stop = self.red_value_mp(x, stop)
            best = (*self.residual(v_hk), v_hk)
            v_n = self.pair_value_mp(x, y)
            if v_n is not None and all(mpmath.isfinite(t) for t in v_n.values()):
                cand = (*self.residual(v_n), v_n)
                if cand[0] < best[0]:
                    best = cand
            res, x, y, v = best
        raise RuntimeError("oracle: strategy iteration did not converge")  # pragma: no cover

    # ---- exact red best response to an exact blue strategy: an upper bound
    def proper(self, x: dict) -> bool:
        """Whether blue's x reaches the goal with probability 1 while red stays (gamma = 1)."""
        g = self.g
        good = {g.terminal}
        changed = True
        while changed:
            changed = False
            for p in self.pos:
                if p not in good and any(xa > 0 and q in good
                                         for xa, (q, _) in zip(x[p], g.actions[p], strict=True)):
                    good.add(p)
                    changed = True
        return len(good) == len(self.pos) + 1

    def red_value_exact(self, x: dict, stop: dict) -> dict:
        g, gam, k = self.g, self.g.gamma, self.k
        if gam == 1 and not self.proper(x):
            return {p: INF for p in self.pos}
        pay = {p: [(xa, q, c[k]) for xa, (q, c) in zip(x[p], g.actions[p], strict=True) if xa]
               for p in self.pos}
        exit_val = {}
        for p in self.pos:
            vals = [sum(xa * (c + gam * self._term(self.below_up, r, q)) for xa, q, c in pay[p])
                    for r in self.exits]
            exit_val[p] = max(vals) if vals else None
        stop = dict(stop)
        for _ in range(100):
            if any(ev == INF for ev in exit_val.values() if ev is not None):
                return {p: INF for p in self.pos}
            cont = [p for p in self.pos if not stop[p]]
            ci = {p: i for i, p in enumerate(cont)}
            v = {p: exit_val[p] for p in self.pos if stop[p]}
            A, b = [], []
            for p in cont:
                row = {ci[p]: Fraction(1)}
                rhs = Fraction(0)
                for xa, q, c in pay[p]:
                    rhs += xa * c
                    if q == g.terminal:
                        continue
                    if q in ci:
                        row[ci[q]] = row.get(ci[q], 0) - gam * xa
                    else:
                        rhs += gam * xa * v[q]
                A.append(row)
                b.append(rhs)
            if cont:
                for p, val in zip(cont, _solve_exact(A, b), strict=True):
                    v[p] = val
            changed = False
            for p in self.pos:
                cv = sum(xa * (c + gam * (0 if q == g.terminal else v[q])) for xa, q, c in pay[p])
                if not stop[p] and exit_val[p] is not None and exit_val[p] > cv:
                    stop[p], changed = True, True
                elif stop[p] and cv > exit_val[p]:
                    stop[p], changed = False, True
            if not changed:
                return v
        raise RuntimeError("oracle: exact red policy iteration did not converge")

    # ---- exact blue best response to an exact red strategy: a lower bound
    def blue_value_exact(self, y: dict, start_policy: dict) -> dict:
        g, gam, k = self.g, self.g.gamma, self.k
        ri = {r: i for i, r in enumerate(self.rows)}
        stay = {p: y[p][ri[k]] for p in self.pos}
        # b(p, a) = C + gam * sum_{r != k} y_r L_r(q); beta(p) = gam * y_k
        const = {p: [c[k] + gam * sum((y[p][ri[r]] * self._term(self.below_lo, r, q)
                                       for r in self.exits if y[p][ri[r]]), Fraction(0))
                     for q, c in g.actions[p]] for p in self.pos}

        def step(s, pol, v):
            nxt = v[g.actions[s][pol[s]][0]]
            if not stay[s]:
                return const[s][pol[s]]
            return INF if nxt == INF else const[s][pol[s]] + gam * stay[s] * nxt

        def evaluate(pol: dict) -> dict:
            """Exact value of a deterministic policy: a functional graph, cycles closed form."""
            v: dict = {g.terminal: Fraction(0)}
            for p0 in self.pos:
                path, on_path, p = [], {}, p0
                while p not in v and p not in on_path:
                    on_path[p] = len(path)
                    path.append(p)
                    p = g.actions[p][pol[p]][0]
                rest = path
                if p not in v:  # the walk closed the cycle path[on_path[p]:]
                    cyc = path[on_path[p]:]
                    num, prod = Fraction(0), Fraction(1)
                    for s in cyc:
                        num += prod * const[s][pol[s]]
                        prod *= gam * stay[s]
                    v[cyc[0]] = INF if prod == 1 else num / (1 - prod)
                    rest = path[:on_path[p]] + cyc[1:]
                for s in reversed(rest):
                    v[s] = step(s, pol, v)
            return v

        def q_value(v, p, a):
            nxt = v[g.actions[p][a][0]]
            if nxt == INF:
                return INF if stay[p] else const[p][a]
            return const[p][a] + gam * stay[p] * nxt

        pol = dict(start_policy)
        v = evaluate(pol)
        if any(v[p] == INF for p in self.pos):
            pol = dict(g.hop_action)
            v = evaluate(pol)
        for _ in range(200):
            changed = False
            for p in self.pos:
                cur = q_value(v, p, pol[p])
                for a in range(len(g.actions[p])):
                    qa = q_value(v, p, a)
                    if qa < cur:
                        pol[p], cur, changed = a, qa, True
            if not changed:
                return {p: v[p] for p in self.pos}
            v = evaluate(pol)
        raise RuntimeError("oracle: exact blue policy iteration did not converge")


# --------------------------------------------------------------------------- driver
def _digits(game: _Game) -> int:
    """Working digits: DPS plus the decimal range of the weights and of 1 / (1 - gamma)."""
    def log10(x: Fraction) -> float:
        return math.log10(x.numerator) - math.log10(x.denominator)

    spread = log10(game.w_max / game.w_min)
    horizon = -log10(1 - game.gamma) if game.gamma < 1 else 0.0
    return DPS + math.ceil(spread + horizon)



def solve_exact(model) -> OracleResult:
    """Exact bracket ``L_or <= V* <= U_or`` at every state of a small model.

    Parameters
    ----------
    model : adgt.Model
        A validated model (tens of joint states at most).

    Returns
    -------
    OracleResult
    """
    game = _Game(model)
    with mpmath.workdps(_digits(game)):
        lower, upper, approx = {}, {}, {}
        for alpha in range(game.ammo + 1):
            below_mp = {(r, p): approx[(alpha - 1, r, p)] for r in range(game.K)
                        for p in game.positions} if alpha else {}
            below_lo = {(r, p): lower[(alpha - 1, r, p)] for r in range(game.K)
                        for p in game.positions} if alpha else {}
            below_up = {(r, p): upper[(alpha - 1, r, p)] for r in range(game.K)
                        for p in game.positions} if alpha else {}
            for k in range(game.K):
                sub = _SubGame(game, k, alpha, below_mp, below_lo, below_up)
                v, x, y = sub.solve_mp()
                _, stop = sub.red_value_mp(x)
                start_pol = {p: max(range(len(x[p])), key=lambda a, p=p: x[p][a])
                             for p in game.positions}
                up = {p: INF for p in game.positions}
                for xs in _candidates(x, game.positions):
                    vals = sub.red_value_exact(xs, stop)
                    up = {p: min(up[p], vals[p]) for p in game.positions}
                lo = {p: -INF for p in game.positions}
                for ys in _candidates(y, game.positions):
                    vals = sub.blue_value_exact(ys, start_pol)
                    lo = {p: max(lo[p], vals[p]) for p in game.positions}
                for p in game.positions:
                    if lo[p] > up[p]:  # pragma: no cover - would be a bug of the oracle
                        raise AssertionError(f"oracle: crossed bounds at {(alpha, k, p)}")
                    lower[(alpha, k, p)] = _outward(lo[p], up=False)
                    upper[(alpha, k, p)] = _outward(up[p], up=True)
                    approx[(alpha, k, p)] = v[p]
        return OracleResult(lower=lower, upper=upper, approx=approx, start=game.start)


def _candidates(strategy: dict, positions: list) -> list[dict]:
    """Exact strategies from an mp one: each candidate applies one conversion everywhere."""
    per = {p: _exact_strategies(strategy[p]) for p in positions}
    out: list[dict] = []
    for i in range(len(per[positions[0]])):
        cand = {p: per[p][i] for p in positions}
        if cand not in out:
            out.append(cand)
    return out


def joint_actions(model) -> dict[tuple, list[tuple]]:
    """Blue's joint actions at each ordered joint position: ``[(next position, costs per k)]``
    with exact costs; the order that :func:`best_responses` expects strategies in."""
    return _Game(model).actions


def best_responses(model, blue, red) -> tuple[dict, dict]:
    """Exact values of the best responses to a pair of stationary strategies, at every state.

    Parameters
    ----------
    model : adgt.Model
    blue : callable
        ``blue(alpha, k, p)`` -> exact probabilities over ``joint_actions(model)[p]``.
    red : callable
        ``red(alpha, k, p)`` -> ``{next graph: exact probability}`` over red's rows.

    Returns
    -------
    (red_br, blue_br) : dict, dict
        ``{(alpha, k, p): Fraction}``: red's best response to ``blue`` (``inf`` when blue's
        strategy is not proper at gamma = 1) and blue's best response to ``red``; the
        exploitability of the pair is ``red_br - blue_br``.
    """
    game = _Game(model)
    red_br, blue_br = {}, {}
    for alpha in range(game.ammo + 1):
        below_up = {(r, p): red_br[(alpha - 1, r, p)] for r in range(game.K)
                    for p in game.positions} if alpha else {}
        below_lo = {(r, p): blue_br[(alpha - 1, r, p)] for r in range(game.K)
                    for p in game.positions} if alpha else {}
        for k in range(game.K):
            sub = _SubGame(game, k, alpha, {}, below_lo, below_up)
            x = {p: [Fraction(v) for v in blue(alpha, k, p)] for p in game.positions}
            y = {}
            for p in game.positions:
                probs = red(alpha, k, p)
                if any(v and r not in sub.rows for r, v in probs.items()):
                    raise ValueError(f"red's strategy at {(alpha, k, p)} uses a graph it cannot "
                                     f"move to: {probs}")
                y[p] = [Fraction(probs.get(r, 0)) for r in sub.rows]
            up = sub.red_value_exact(x, {p: False for p in game.positions})
            lo = sub.blue_value_exact(y, dict(game.hop_action))
            for p in game.positions:
                red_br[(alpha, k, p)] = up[p]
                blue_br[(alpha, k, p)] = lo[p]
    return red_br, blue_br
