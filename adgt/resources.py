"""Size of a game before it is built, a memory estimate and the memory budget.

Building the joint state graph of M robots and iterating on it costs memory in proportion to
the number of joint positions P and joint actions A (paper, Sec. "Handling Multiple Blue
Robots"). Both can be bounded *without* building the game, from the nodes reachable from the
start and their out-degrees:

* A joint position is a multiset of M reachable nodes (reduced game) or an M-tuple of them
  (distinguishable robots), so with R reachable nodes
  :math:`P \\le \\binom{R + M - 1}{M}` (reduced) and :math:`P \\le R^M`.
* A joint action at a position is a choice of one out-edge per robot. Summing, over all
  multisets of positions, the number of multisets of out-edges (the robots on one node choose
  a multiset of its :math:`d_v` edges: :math:`\\binom{d_v + c_v - 1}{c_v}` ways) gives the
  coefficient of :math:`x^M` in :math:`\\prod_v (1 - x)^{-d_v} = (1 - x)^{-D}` with
  :math:`D = \\sum_v d_v`, hence :math:`A \\le \\binom{D + M - 1}{M}` (reduced) and
  :math:`A \\le D^M`. The goal counts one edge (its zero loop).

When robots start on different nodes the per-robot reachable sets refine both bounds
(:math:`P \\le \\prod_m R_m`, :math:`A \\le \\prod_m D_m`). Both counts are exact for one
robot. For several robots starting on one node of a graph with wait loops the position count is
exact, and the action count an upper bound (assignments that reach the same multiset are one
action); in general both are upper bounds, so a refusal is conservative.
:func:`game_size` with ``exact=True`` counts exactly with one pass over the joint positions
(no game built; memory :math:`O(P M)`, :func:`count_memory`), and :func:`check_resources` does
so before refusing a game whose bounds do not fit.

The memory estimate (:func:`estimate_phases`) is an upper bound of the resident peak of each
phase ``adgt solve`` runs: building the joint state graph, value iteration, the bracket polish
and the equilibrium check, each what stays resident from the earlier phases (the interpreter,
the game, the solution) plus the phase's own arrays (:func:`phase_terms`: CSR actions with K
costs each, strategies and kept-column masks per block, value and bound arrays, the stage
payoffs of one chunk, the block-wise best responses, the Markov chain of the equilibrium)
times a calibration (:data:`SCALES`) fitted by ``benchmarks/bench_memory.py --calibrate`` to
measured resident peaks from 15 to 64.6 million joint actions (``docs/performance.md``).

The budget defaults to three quarters of the machine's memory (the smaller of physical memory
and a cgroup limit): the estimates are upper bounds of the measured peaks, so an admitted game
leaves a quarter to the system and other processes (and never more than is available when
the check runs, :func:`available_memory`); set ``ADGT_MEMORY_BUDGET`` (e.g. ``8G``,
``500M``, ``0`` for no limit) or use :func:`memory_budget` as a context manager.
:func:`check_resources` refuses a game with a :class:`~adgt.errors.ResourceError`;
:func:`adgt.solve` calls it as :func:`check_and_build`, which builds the game where the check
must count it exactly (the count and the build are one breadth-first search), so that the
positions are expanded once.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field

import networkx as nx

from .errors import OptionError, ResourceError
from .model import Model
from .state_space import (
    BATCH_CANDIDATES,
    MERGE_TABLE_MAX,
    STORE_BLOCK_BYTES,
    JointStateGraph,
    count_joint_game,
)

__all__ = [
    "GameSize",
    "game_size",
    "estimate_memory",
    "estimate_phases",
    "phase_terms",
    "phase_fits",
    "polish_fits",
    "machine_memory",
    "available_memory",
    "default_budget",
    "get_memory_budget",
    "memory_budget",
    "parse_bytes",
    "format_bytes",
    "format_count",
    "check_resources",
    "check_and_build",
    "equilibrium_check_fits",
    "count_memory",
    "count_fits",
    "count_seconds",
    "BUDGET_ENV",
    "CHUNK_ACTIONS",
    "POLISH_MAX_CHOICES",
]

#: Environment variable that sets the memory budget (bytes, or with a K/M/G/T suffix).
BUDGET_ENV = "ADGT_MEMORY_BUDGET"

_override: list[int | None] = []  # stack of budgets set by memory_budget()

#: The solver (:mod:`adgt.shapley`) processes blocks in chunks of whole positions of about
#: this many blue actions, which bounds the temporaries of a step (a few arrays of m x this
#: many floats). Defined here, below the solver, because the memory estimate depends on it.
CHUNK_ACTIONS = 1 << 20
#: ``solve(polish=None)`` polishes games with at most this many (state, blue action) pairs
#: ``(ammo + 1) K A``; above it the check computes the best responses itself. Since the best
#: responses are solved one (ammo, graph) block at a time the polish's memory is a few
#: hundred bytes per joint action of one block (checked against the budget by
#: :func:`polish_fits`), so this limit is about time: measured (``docs/performance.md``) the
#: polish took 1.6 times the value iteration at 16.5 M choices (10 s) and 2.1 times at 57 M
#: (31 s): above 20 M the polish would cost ``adgt.solve`` more than twice its value
#: iteration, while ``adgt solve``'s check computes the same best responses anyway.
#: Defined here because the estimates depend on it (:func:`game_size`).
POLISH_MAX_CHOICES = 20_000_000

_UNITS = {"": 1, "B": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


@dataclass(frozen=True)
class GameSize:
    """Counts of a game and its estimated memory.

    Attributes
    ----------
    num_nodes, num_graphs, num_robots, num_ammo : int
        N, K, M and the number of ammo levels ``ammo + 1``.
    reachable_nodes : int
        Nodes reachable from some robot's start node (the goal included).
    num_positions : int
        Joint positions P (an upper bound unless ``exact``).
    num_states : int
        Game states ``(ammo + 1) * K * P``.
    num_actions : int
        Blue joint actions summed over positions, A (an upper bound unless ``exact``).
    memory_bytes : int
        Estimated resident peak of building the game and value iteration (the larger of the
        ``build`` and ``solve`` phases): what :func:`check_resources` compares with the budget.
    reduced : bool
        Whether robots are indistinguishable (multiset joint positions).
    exact : bool
        Whether P and A are exact counts (by :func:`adgt.state_space.count_joint_game` or on
        the built joint state graph).
    polish_bytes : int
        Estimated resident peak of the bracket polish; 0 when ``adgt.solve`` does not polish
        a game of this size (more than :data:`POLISH_MAX_CHOICES` choices).
    check_bytes : int
        Estimated resident peak of ``adgt solve``'s equilibrium check: with the polish's best
        responses when the game is polished, else computing both itself.
    phases : dict
        Every phase's estimate (:func:`estimate_phases`).
    """

    num_nodes: int
    num_graphs: int
    num_robots: int
    num_ammo: int
    reachable_nodes: int
    num_positions: int
    num_states: int
    num_actions: int
    memory_bytes: int
    reduced: bool
    exact: bool
    polish_bytes: int = 0
    check_bytes: int = 0
    phases: dict = field(default_factory=dict)

    @property
    def num_choices(self) -> int:
        """(state, blue action) pairs ``(ammo + 1) K A``: the best-response MDPs' choices."""
        return self.num_ammo * self.num_graphs * self.num_actions

    def to_dict(self) -> dict:
        """JSON-safe counts (as printed by ``adgt info --json``).

        Counts of 2**63 or more (absurd games) are given as text, e.g. ``"over 10^4300"``.
        """
        def safe(v):
            if isinstance(v, dict):
                return {k: safe(x) for k, x in v.items()}
            return format_count(v) if isinstance(v, int) and not isinstance(v, bool) \
                and v >= 2**63 else v

        return {k: safe(v) for k, v in asdict(self).items()}


def _reachable(model: Model) -> list[set[int]]:
    """Nodes reachable from each robot's start node (the goal is absorbing)."""
    G = model.digraph()
    G.remove_edges_from(list(G.out_edges(model.goal)))  # none in a validated model
    cache: dict[int, set[int]] = {}
    out = []
    for s in model.start_positions:
        if s not in cache:
            cache[s] = nx.descendants(G, s) | {s}
        out.append(cache[s])
    return out


def _degrees(model: Model) -> list[int]:
    deg = [0] * model.num_nodes
    for a in model.edges[:, 0].tolist():
        deg[a] += 1
    deg[model.goal] = 1  # the goal only keeps its zero loop
    return deg


def phase_terms(num_positions: int, num_actions: int, *, num_graphs: int, num_robots: int,
                num_ammo: int, max_red_moves: int | None = None,
                num_nodes: int | None = None) -> dict[str, int]:
    """Bytes of the arrays of each phase of ``adgt solve``, before calibration.

    Parameters
    ----------
    num_positions, num_actions : int
        P and A.
    num_graphs, num_robots, num_ammo : int
        K, M and ``ammo + 1``.
    max_red_moves : int, optional
        Largest number of red moves in a state, m (default K).
    num_nodes : int, optional
        N: the state graph builder keeps a dense key table of :math:`N^M` entries when
        :math:`N^M \\le 2^{25}` (at most 256 MiB).

    Returns
    -------
    dict
        ``base`` (interpreter, imports and the builder's key table), ``graph`` (the joint
        state graph: positions, CSR pointers, next positions, K costs per action, the position
        index) and ``result`` (values, bounds and strategies of the solution), which stay
        resident; and each phase's own transient arrays: ``build`` (the graph, the
        builder's per-position pieces and the last block of actions moved into the graph's
        arrays), ``solve`` (value iteration: red's
        dense and blue's sparse strategies per (ammo, graph) block, each block's kept-column
        mask over all actions, the value and bound arrays, the stage payoffs of one chunk of
        at most :data:`CHUNK_ACTIONS` actions), ``polish`` (the larger of both best responses,
        solved one (ammo, graph) block of P positions at a time, and the stage games of one
        block over all its A actions, plus the candidate strategies), ``check`` (the larger of
        both best responses and the Markov chain of the equilibrium pair with its linear
        solves) and ``check_known`` (the check when the polish left its best responses: the
        Markov chain only). :func:`estimate_phases` scales and sums them.
    """
    P, A, K, M, A1 = num_positions, num_actions, num_graphs, num_robots, num_ammo
    m = K if max_red_moves is None else max_red_moves
    f = 8  # bytes of a float64 / int64
    S = A1 * K * P
    keys = num_nodes**M if num_nodes is not None else 0
    table = keys * f if keys <= 2**25 else 0
    graph = P * (M * f + f + 160) + A * (f + K * f)  # 160: dict entry of the position index
    chunk = min(A, CHUNK_ACTIONS)
    solve = (S * m * 3 * f + A1 * K * A  # strategies per block, kept-column masks (bool)
             + 6 * A * f + 12 * S * f + S * K * f  # the active block, values and bounds
             + 8 * m * chunk * f)  # stage payoffs of one chunk with their temporaries
    E = S * m  # entries of blue's strategies (a basic stage solution has at most m)
    # both best responses, one (ammo, graph) block of P positions at a time: blue's block MDP
    # over the A actions with its policy-iteration temporaries, red's over the block's
    # strategy entries and P m choices; full-size values, policies and the strategies
    br = BR_PER_ACTION * A + BR_PER_ENTRY * E + BR_PER_STATE * S
    # the Markov chain of the equilibrium pair (up to K entries per strategy entry), its
    # linear systems and their sparse LU factors
    chain = CHAIN_PER_ENTRY * E * K + CHAIN_PER_STATE * S
    # the polish's stage games at the midpoint over all columns, one block at a time: the
    # (m, A) payoffs and the exact solver's temporaries (a few per action and red move)
    stage = STAGE_PER_ACTION_MOVE * m * A + 4 * chunk * m * f
    return {"base": OVERHEAD_BYTES + table, "graph": graph, "result": 10 * S * f + 2 * S * m * f,
            # the builder's pieces: a few arrays per position (1024), the block of actions
            # being moved into the graph's arrays (the whole store in a small game) and the
            # candidate moves of one batch of positions
            "build": graph + min(A * (f + K * f), STORE_BLOCK_BYTES) + 1024 * P
            + _batch_bytes(M, K, num_nodes),
            "solve": solve,
            "polish": max(br, stage) + 2 * E * 3 * f, "check": max(br, chain),
            "check_known": chain}


def estimate_phases(num_positions: int, num_actions: int, *, num_graphs: int, num_robots: int,
                    num_ammo: int, max_red_moves: int | None = None,
                    num_nodes: int | None = None,
                    scales: dict[str, float] | None = None) -> dict[str, int]:
    """Estimated resident peak (bytes) of each phase of ``adgt solve``, in the order it runs.

    Each is the process's peak while the phase runs: what stays resident from the earlier
    phases plus the phase's own arrays (:func:`phase_terms`) times their calibration
    (:data:`SCALES`, measured by ``benchmarks/bench_memory.py --calibrate``).

    Returns
    -------
    dict
        ``build`` (:meth:`~adgt.state_space.JointStateGraph.from_model`), ``solve`` (value
        iteration and the final verification, the game resident), ``polish`` (the bracket
        polish, game and solution resident), ``check`` (``adgt solve``'s equilibrium check
        computing both best responses) and ``check_known`` (the check when the polish
        provided them).

    Examples
    --------
    >>> est = estimate_phases(3, 5, num_graphs=2, num_robots=1, num_ammo=2)
    >>> list(est)
    ['build', 'solve', 'polish', 'check', 'check_known']
    """
    t = phase_terms(num_positions, num_actions, num_graphs=num_graphs, num_robots=num_robots,
                    num_ammo=num_ammo, max_red_moves=max_red_moves, num_nodes=num_nodes)
    sc = SCALES if scales is None else {**SCALES, **scales}
    base, solved = t["base"], t["base"] + SOLVE_OVERHEAD_BYTES + t["graph"]
    done = solved + t["result"]

    def scaled(phase: str, term: str) -> int:  # integers: absurd games do not fit a float
        return t[term] * round(sc[phase] * 100) // 100

    return {"build": base + scaled("build", "build"), "solve": solved + scaled("solve", "solve"),
            "polish": done + scaled("polish", "polish"), "check": done + scaled("check", "check"),
            "check_known": done + scaled("check", "check_known")}


def estimate_memory(num_positions: int, num_actions: int, *, num_graphs: int, num_robots: int,
                    num_ammo: int, max_red_moves: int | None = None,
                    num_nodes: int | None = None) -> int:
    """Estimated peak bytes of building the game and value iteration (what
    :func:`check_resources` compares with the budget): the larger of the ``build`` and
    ``solve`` phases of :func:`estimate_phases`.

    Examples
    --------
    >>> estimate_memory(3, 5, num_graphs=2, num_robots=1, num_ammo=2) > 0
    True
    """
    est = estimate_phases(num_positions, num_actions, num_graphs=num_graphs,
                          num_robots=num_robots, num_ammo=num_ammo,
                          max_red_moves=max_red_moves, num_nodes=num_nodes)
    return max(est["build"], est["solve"])


#: :func:`check_resources` counts exactly (one pass over the joint positions, no game built,
#: :func:`count_memory`) before refusing a game whose upper bounds do not fit, when the bound
#: on the joint actions is at most this (the bounds overcount several robots several times:
#: 540 M for the 64.6 M actions of the 20-node, 4-robot game of ``docs/performance.md``). The
#: count stops as soon as the positions and actions found so far no longer fit, so it takes at
#: most about as long as building the largest game that fits; above this bound a game is
#: refused at once (``adgt info --exact`` still counts it).
EXACT_COUNT_MAX_ACTIONS = 600_000_000
#: Joint actions counted per second by :func:`~adgt.state_space.count_joint_game` (measured
#: 0.65 M/s on the 64.6 M-action game of ``docs/performance.md``; a round lower figure).
COUNT_ACTIONS_PER_SECOND = 500_000
#: Bytes of the best responses (:mod:`adgt.best_response`, solved one (ammo, graph) block at a
#: time): per joint action (blue's block MDP: rewards, transitions, Q values and
#: policy-iteration temporaries over the A choices of a block), per blue strategy entry (red's
#: block MDP) and per state (values, policies, the strategies' full-size arrays). Counted
#: from the arrays :mod:`adgt.best_response` allocates and checked by
#: ``benchmarks/bench_memory.py --calibrate --check``; see ``docs/performance.md``.
BR_PER_ACTION = 120
BR_PER_ENTRY = 100
BR_PER_STATE = 400
#: Bytes of :func:`~adgt.evaluation.evaluate`'s Markov chain per (strategy entry, next graph)
#: (COO and CSR copies, the linear system and its LU factors) and per state.
CHAIN_PER_ENTRY = 200
CHAIN_PER_STATE = 400
#: Bytes of the polish's stage games per (joint action, red move) of one block: the (m, A)
#: payoffs and the exact solver's temporaries.
STAGE_PER_ACTION_MOVE = 32
#: Measured resident peak of a phase over the bytes of its own arrays (:func:`phase_terms`):
#: allocator slack, transient copies and arrays not counted. Fitted by
#: ``python benchmarks/bench_memory.py --calibrate`` (the smallest scales that keep every
#: measured peak below its estimate, times 1.1, was build 0.97 and solve 1.15 on 15 to 26 M
#: joint actions; the margin above it covers the growth of both with the size; polish and
#: check of the block-wise best responses 0.95 at 2.7 M joint actions, the largest polished
#: and checked, so 1.4 leaves the same room for growth as the solve's); see
#: ``docs/performance.md``.
SCALES: dict[str, float] = {"build": 1.2, "solve": 1.4, "polish": 1.4, "check": 1.4}
#: The interpreter with NumPy, SciPy, networkx and adgt imported (77-85 MiB measured).
OVERHEAD_BYTES = 96 * 2**20
#: What the solve adds whatever the size: the modules it imports and its compiled kernels
#: (100-150 MiB measured on games of 15 to 40,000 joint actions).
SOLVE_OVERHEAD_BYTES = 160 * 2**20


def game_size(model: Model, *, reduce: bool = True, exact: bool = False,
              budget: int | str | None = None) -> GameSize:
    """Count joint positions, states and actions of a model, and estimate its memory.

    Parameters
    ----------
    model : Model
        The scenario.
    reduce : bool
        Indistinguishable robots (multisets, the solver's default).
    exact : bool
        Count exactly with one pass over the joint positions
        (:func:`~adgt.state_space.count_joint_game`: no game is built, memory
        :math:`O(P M)`; time about that of building, :func:`count_seconds`). Otherwise the
        counts are the combinatorial upper bounds of the module docstring, computed in
        O(N + E) time.
    budget : int or str, optional
        With ``exact``: the budget the count's own memory (:func:`count_memory`) must fit
        (default :func:`get_memory_budget`).

    Raises
    ------
    ResourceError
        With ``exact``, when even the count would not fit the budget.

    Returns
    -------
    GameSize

    Examples
    --------
    >>> import adgt
    >>> m = adgt.Model.from_dict({"name": "e", "goal": 2, "graphs": ["a"],
    ...     "edges": [{"from": 1, "to": 2, "weights": [3]}], "red": {"ammo": 0},
    ...     "start": {"positions": [1]}})
    >>> game_size(m).num_positions
    2
    """
    M = model.robots
    reach = _reachable(model)
    deg = _degrees(model)
    union = set().union(*reach)
    R = len(union)
    D = sum(deg[v] for v in union)
    Rm = [len(r) for r in reach]
    Dm = [sum(deg[v] for v in r) for r in reach]
    if reduce:
        P = min(math.comb(R + M - 1, M), math.prod(Rm))
        A = min(math.comb(D + M - 1, M), math.prod(Dm))
    else:
        P = math.prod(Rm)
        A = math.prod(Dm)
    is_exact = False
    if exact:
        why = count_fits(model, P, budget=budget)
        if why is not None:  # the count itself would not fit (its memory is O(P M))
            raise ResourceError(why)
        P, A = count_joint_game(model, reduce=reduce)
        is_exact = True
    return _size(model, P, A, reachable=R, reduced=reduce, exact=is_exact)


def count_memory(model: Model, num_positions: int) -> int:
    """Upper bound of the resident peak of the exact count
    (:func:`~adgt.state_space.count_joint_game`) of a game of at most ``num_positions`` joint
    positions: the interpreter, the key table or position index and the queue of positions
    (:math:`O(P M)`), and the candidate moves of one batch; no action array is kept.

    Examples
    --------
    >>> import adgt
    >>> count_memory(adgt.random_model(8, seed=0), 8) < 200 * 2**20
    True
    """
    M, n = model.robots, model.num_nodes
    table = 4 * n**M if n**M <= 2**25 else 0  # the builder's dense int32 key table
    return OVERHEAD_BYTES + table + num_positions * (4 * M * 8 + 200) \
        + _batch_bytes(M, model.num_graphs, n)


def _batch_bytes(M: int, K: int, num_nodes: int | None = None) -> int:
    """The state graph builder's candidate moves of one batch (:data:`BATCH_CANDIDATES`):
    next positions, keys and K costs each, with a few temporaries; and the table through
    which it merges a position's candidates (int32 over the :math:`N^M` keys, up to
    :data:`~adgt.state_space.MERGE_TABLE_MAX`)."""
    keys = num_nodes**M if num_nodes is not None else MERGE_TABLE_MAX + 1
    return BATCH_CANDIDATES * (M + K + 8) * 8 * 4 + (4 * keys if keys <= MERGE_TABLE_MAX else 0)


def count_fits(model: Model, num_positions: int, budget: int | str | None = None) -> str | None:
    """Whether the exact count of a game of at most ``num_positions`` joint positions fits the
    budget (:func:`count_memory`): ``None``, else a one-line reason."""
    limit = get_memory_budget() if budget is None else (parse_bytes(budget) or None)
    need = count_memory(model, num_positions)
    if limit is None or need <= limit:
        return None
    return (f"resources: counting the joint actions of model '{model.name}' needs about "
            f"{format_bytes(need)} (up to {format_count(num_positions)} joint positions), more "
            f"than the memory budget of {format_bytes(limit)}; raise {BUDGET_ENV} to count")


def count_seconds(num_actions: int) -> float:
    """Rough upper bound of the seconds of the exact count of a game of at most
    ``num_actions`` joint actions (:data:`COUNT_ACTIONS_PER_SECOND`)."""
    return num_actions / COUNT_ACTIONS_PER_SECOND


def _size(model: Model, P: int, A: int, *, reachable: int, reduced: bool,
          exact: bool) -> GameSize:
    K, A1 = model.num_graphs, model.ammo + 1
    m = max(len(r) for r in model.red_moves) if A1 > 1 else 1
    phases = estimate_phases(P, A, num_graphs=K, num_robots=model.robots, num_ammo=A1,
                             max_red_moves=m, num_nodes=model.num_nodes)
    polished = A1 * K * A <= POLISH_MAX_CHOICES
    return GameSize(num_nodes=model.num_nodes, num_graphs=K, num_robots=model.robots,
                    num_ammo=A1, reachable_nodes=reachable, num_positions=P,
                    num_states=A1 * K * P, num_actions=A,
                    memory_bytes=max(phases["build"], phases["solve"]),
                    reduced=reduced, exact=exact,
                    polish_bytes=phases["polish"] if polished else 0,
                    check_bytes=phases["check_known" if polished else "check"],
                    phases=phases)


# ---------------------------------------------------------------------- budget
def parse_bytes(text: str | int | float) -> int:
    """Parse a memory size such as ``"8G"``, ``"512M"``, ``"1.5GiB"`` or ``4096`` into bytes.

    Raises
    ------
    OptionError
        If the text is not a non-negative size.

    Examples
    --------
    >>> parse_bytes("2K"), parse_bytes("1.5G"), parse_bytes(10)
    (2048, 1610612736, 10)
    """
    if isinstance(text, bool):
        raise OptionError(f"memory budget: expected a size such as 8G, got {text!r}")
    if isinstance(text, int | float):
        if not math.isfinite(text) or text < 0:
            raise OptionError(f"memory budget: must be a size >= 0, got {text!r}")
        return int(text)
    mt = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([KMGTkmgt]?)(?:i?[bB])?\s*",
                      str(text))
    if not mt:
        raise OptionError(f"memory budget: expected a size such as 8G, 512M or a number of "
                          f"bytes, got {text!r}")
    return int(float(mt.group(1)) * _UNITS[mt.group(2).upper()])


def format_count(n: int) -> str:
    """A count with thousands separators, or ``"over 10^k"`` beyond 10^15.

    Huge Python integers cannot even be printed in full (``sys.int_max_str_digits``).

    Examples
    --------
    >>> format_count(12341), format_count(10**400)
    ('12,341', 'over 10^399')
    """
    if n < 10**15:
        return f"{n:,}"
    return f"over 10^{int((n.bit_length() - 1) * math.log10(2))}"


def format_bytes(n: int | float) -> str:
    """Human-readable size: ``format_bytes(3 * 2**30) == '3.0 GiB'``."""
    if n >= 2**60:  # beyond what a float shows usefully (and beyond 1e308 for absurd games)
        return f"over 2^{int(n).bit_length() - 1} B"
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # pragma: no cover - unreachable


def machine_memory() -> int:
    """Memory available to this process: physical memory, or a smaller cgroup limit (bytes)."""
    total = 0
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        total = 0
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path, encoding="ascii") as fh:
                raw = fh.read().strip()
        except OSError:
            continue
        if raw.isdigit() and 0 < int(raw) < (total or 2**62):
            total = int(raw)
    return total or 8 * 2**30


def available_memory() -> int | None:
    """Memory this process could use now: ``MemAvailable`` of ``/proc/meminfo`` plus its own
    resident set (the phase estimates count what the process already holds); None where the
    system does not say (non-Linux)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            free = next((int(line.split()[1]) * 1024 for line in fh
                         if line.startswith("MemAvailable:")), None)
        with open("/proc/self/statm", encoding="ascii") as fh:
            own = int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return None
    return None if free is None else free + own


def default_budget() -> int:
    """Three quarters of :func:`machine_memory` (the estimates are upper bounds of the peaks),
    or less when other processes leave less: at most :func:`available_memory`."""
    budget = machine_memory() * 3 // 4
    avail = available_memory()
    return budget if avail is None else min(budget, avail)


def get_memory_budget() -> int | None:
    """The budget in force: :func:`memory_budget`, else ``ADGT_MEMORY_BUDGET``, else the default.

    Returns ``None`` when checks are disabled (a budget of 0).

    Raises
    ------
    OptionError
        If ``ADGT_MEMORY_BUDGET`` is not a size.
    """
    if _override:
        return _override[-1]
    raw = os.environ.get(BUDGET_ENV)
    if raw is not None and raw.strip():
        try:
            value = parse_bytes(raw)
        except OptionError:
            raise OptionError(f"{BUDGET_ENV}: expected a size such as 8G, 512M or a number of "
                              f"bytes (0 disables the check), got {raw!r}") from None
        return value or None
    return default_budget()


@contextlib.contextmanager
def memory_budget(size: str | int | None) -> Iterator[None]:
    """Set the memory budget within a ``with`` block (``None`` or 0 disables the check).

    Examples
    --------
    >>> with memory_budget("64M"):
    ...     get_memory_budget()
    67108864
    """
    value = None if size is None else (parse_bytes(size) or None)
    _override.append(value)
    try:
        yield
    finally:
        _override.pop()


def check_resources(model: Model, *, reduce: bool = True, game=None,
                    budget: int | str | None = None, workers: int = 1) -> GameSize:
    """Refuse a game whose estimated memory exceeds the budget, before building it.

    Parameters
    ----------
    model : Model
    reduce : bool
        Indistinguishable robots.
    game : JointStateGraph, optional
        An already built game: its exact counts are used.
    budget : int or str, optional
        Overrides :func:`get_memory_budget` for this call.
    workers : int
        Threads of the exact count where one is needed (:func:`count_joint_game`: the same
        counts; a refused game's message may quote other partial counts).

    Returns
    -------
    GameSize
        The size that was checked.

    Raises
    ------
    ResourceError
        With the counts, the estimate, the budget and what to change.
    """
    return _check(model, reduce, game, budget, workers, build=False)[0]


def check_and_build(model: Model, *, reduce: bool = True, budget: int | str | None = None,
                    workers: int = 1) -> tuple[GameSize, JointStateGraph | None]:
    """:func:`check_resources` before building the game, with the build where the check
    counts.

    Where the upper bounds fit the budget, or the game is refused on them, nothing is built.
    Where :func:`check_resources` would count the game exactly, it is built instead
    (:meth:`~adgt.state_space.JointStateGraph.build_until`): the same breadth-first search,
    stopped after the same batch as the count, keeping the actions, so the positions are
    expanded once instead of once by the count and once by the build. The build never holds
    more than the partial counts' estimate, which is within the budget while it goes on.

    Returns
    -------
    size : GameSize
        The size that was checked, as :func:`check_resources` returns it.
    game : JointStateGraph or None
        The game, bit for bit that of :meth:`~adgt.state_space.JointStateGraph.from_model`,
        when the check built it; None when the caller is to build it.

    Raises
    ------
    ResourceError
        As :func:`check_resources`, with the same message.
    """
    return _check(model, reduce, None, budget, workers, build=True)


def _check(model: Model, reduce: bool, game, budget: int | str | None, workers: int,
           build: bool) -> tuple[GameSize, JointStateGraph | None]:
    """The body of :func:`check_resources` and :func:`check_and_build`: ``(size, built)``,
    ``built`` the game when ``build`` and the check counted by building it."""
    limit = get_memory_budget() if budget is None else (parse_bytes(budget) or None)
    stopped, built = "", None
    if game is not None:
        size = _size(model, game.num_positions, game.num_actions,
                     reachable=len(set(game.positions.ravel().tolist())),
                     reduced=game.reduced, exact=True)
    else:
        size = game_size(model, reduce=reduce)
        if limit is not None and size.memory_bytes > limit \
                and size.num_actions <= EXACT_COUNT_MAX_ACTIONS \
                and count_fits(model, size.num_positions, limit) is None:
            # the bounds may overcount several times: count exactly (no game is built), and
            # stop as soon as more actions are counted than any game could have in the budget
            def over(P: int, A: int) -> bool:  # lower bounds of the final counts
                return _size(model, P, A, reachable=size.reachable_nodes, reduced=reduce,
                             exact=True).memory_bytes > limit

            if build:
                built, P, A = JointStateGraph.build_until(model, over, reduce=reduce,
                                                          workers=workers)
            else:
                P, A = count_joint_game(model, reduce=reduce, stop=over, workers=workers)
            if built is not None or not over(P, A):
                size = _size(model, P, A, reachable=size.reachable_nodes, reduced=reduce,
                             exact=True)
            else:
                stopped = (f" (counting stopped at {format_count(P)} positions and "
                           f"{format_count(A)} actions, already too many)")
    if limit is not None and size.memory_bytes > limit:
        hints = []
        if not size.reduced and model.robots > 1:
            hints.append("keep robots indistinguishable (drop --distinguishable)")
        if model.robots > 1:
            hints.append("use fewer robots")
        if model.ammo > 0:
            hints.append("use less ammo")
        if size.memory_bytes < 2**50:
            hints.append(f"or raise the budget with {BUDGET_ENV} (e.g. "
                         f"{BUDGET_ENV}={_suggest(size.memory_bytes)})")
        else:
            hints[-1] = "or " + hints[-1]
        bound = "" if size.exact else "up to "

        def fc(n: int) -> str:
            text = format_count(n)
            return text if text.startswith("over") else bound + text

        need = format_bytes(size.memory_bytes)
        need = need if need.startswith("over") else "about " + need
        raise ResourceError(
            f"resources: model '{model.name}' has {fc(size.num_positions)} joint "
            f"positions, {fc(size.num_states)} states and {fc(size.num_actions)} "
            f"joint actions{stopped} "
            f"and needs {need}, more than the memory budget of "
            f"{format_bytes(limit)}; " + ", ".join(hints))
    return size, built


_PHASE_NAMES = {"build": "building the game", "solve": "value iteration",
                "polish": "the bracket polish (exact best responses)",
                "check": "the equilibrium check (best responses without the bracket polish)",
                "check_known": "the equilibrium check"}


def phase_fits(size: GameSize, phase: str, budget: int | str | None = None) -> str | None:
    """Whether one phase of ``adgt solve`` (a key of :func:`estimate_phases`) fits the budget.

    Returns ``None`` when it fits, else a one-line reason saying that it is skipped (the
    caller skips it instead of running out of memory).
    """
    limit = get_memory_budget() if budget is None else (parse_bytes(budget) or None)
    need = size.phases[phase]
    if limit is None or need <= limit:
        return None
    return (f"resources: {_PHASE_NAMES[phase]} needs about {format_bytes(need)}, more than "
            f"the memory budget of {format_bytes(limit)}; skipped (raise {BUDGET_ENV} to run "
            "it)")


def equilibrium_check_fits(size: GameSize, budget: int | str | None = None, *,
                           known: bool = False) -> str | None:
    """Whether the default equilibrium check of ``adgt solve`` fits the budget.

    ``known``: the solve's bracket polish left the best-response values, so the check only
    evaluates the equilibrium pair. Returns ``None`` when it fits, else a one-line reason (the
    CLI prints it and skips the check instead of running out of memory).
    """
    return phase_fits(size, "check_known" if known else "check", budget)


def polish_fits(model: Model, game, budget: int | str | None = None) -> str | None:
    """Whether the bracket polish of a built game fits the budget (``None``), else why not.

    Called by :func:`adgt.solve` before polishing: the polish is skipped (the result says
    ``polished=False``) instead of allocating its best-response MDPs.
    """
    return phase_fits(check_resources(model, game=game, budget=0), "polish", budget)


def _suggest(n: int) -> str:
    g = n / 2**30
    return f"{math.ceil(g)}G" if g >= 1 else f"{math.ceil(n / 2**20)}M"
