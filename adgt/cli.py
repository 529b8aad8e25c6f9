"""The ``adgt`` command line: a thin layer over the library.

Exit status: 0 success, 1 the computation finished without its guarantee (e.g. the value
bracket did not close), 2 bad input or options (one line per problem on stderr, no traceback).

Each command is a pair ``_add_<name>(subparsers)`` / ``_cmd_<name>(args)``; add new commands
the same way and register them in :data:`_COMMANDS`.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from . import __version__
from .errors import AdgtError, ConvergenceWarning, OptionError

__all__ = ["build_parser", "library_default", "main"]

EXIT_OK, EXIT_UNCERTIFIED, EXIT_USAGE = 0, 1, 2
#: Cap on the length of the play that ``adgt draw --what trajectory`` samples.
DRAW_MAX_STEPS = 200


# adgt.summary imports numpy: loaded when a command prints, not before main() handles Ctrl-C
def to_json(obj: Any) -> str:
    """:func:`adgt.summary.to_json`."""
    from .summary import to_json

    return to_json(obj)


def evaluation_text(d: dict, cost: float, robots: int) -> str:
    """:func:`adgt.summary.evaluation_text`."""
    from .summary import evaluation_text

    return evaluation_text(d, cost, robots)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's usage errors: one line, exit 2
        self.exit(EXIT_USAGE, f"adgt: error: {message}\n")


def _uncertified(sol: Any, max_iter: int | None) -> str:
    """Why a solve is not certified, with its bracket at the start state (full precision):
    the bracket could not be proved, or it did not close (within ``--max-iter max_iter``
    when this command ran the solve)."""
    lo, up = sol.interval()
    stats = getattr(sol, "stage_stats", {})  # a typed model's result has none: always proved
    if not stats.get("verified", True):
        why = "the bracket could not be proved"
    elif stats.get("open_reason"):
        why = stats["open_reason"]
    else:
        why = "the value bracket did not close"
        if max_iter is not None:
            why += f" within --max-iter {max_iter}"
            if sol.model.is_typed:
                why += " search trials"
    return f"{why}: value in [{lo!r}, {up!r}]"


@contextlib.contextmanager
def _as_flag(parameter: str, flag: str):
    """Name a library error about ``parameter`` after the command's ``flag`` (the library
    names its parameters, the command line its options)."""
    try:
        yield
    except OptionError as exc:
        text = str(exc)
        if not text.startswith(f"{parameter}: "):
            raise
        raise OptionError(f"{flag}: {text[len(parameter) + 2:]}") from None


def _discount(text: str) -> Any:
    if text == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or a number in (0, 1], "
                                         f"got {text!r}") from None


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


def _add_model_options(p: argparse.ArgumentParser, what: str = "path of a YAML model file"
                       ) -> None:
    p.add_argument("model", help=what)
    p.add_argument("--ammo", type=_nonneg_int, help="override red.ammo")
    p.add_argument("--robots", type=_nonneg_int, help="override robots")
    p.add_argument("--discount", type=_discount, help="override discount ('auto' or (0, 1])")


def library_default(func: Callable[..., Any], name: str) -> Any:
    """The default of keyword ``name`` of a library function: the CLI never restates one."""
    import inspect

    return inspect.signature(func).parameters[name].default


def _add_solver_options(p: argparse.ArgumentParser) -> None:
    from .matrix_games import SOLVERS
    from .shapley import METHODS, solve

    method, solver = library_default(solve, "method"), library_default(solve, "solver")
    tol, max_iter = library_default(solve, "tol"), library_default(solve, "max_iter")
    p.add_argument("--method", choices=METHODS, default=method,
                   help=f"layered (ammo sub-games) or full value iteration (default {method})")
    p.add_argument("--solver", choices=SOLVERS, default=solver,
                   help="stage-game backend: exact (vectorised simplex), clarabel or highs "
                        f"(cvxpy) (default {solver})")
    p.add_argument("--tol", type=float, default=tol,
                   help="relative width of the certified bracket (default "
                        f"{tol:g})".replace("e-0", "e-"))
    p.add_argument("--max-iter", type=int, default=max_iter,
                   help=f"maximum sweeps (default {max_iter})")
    p.add_argument("--distinguishable", action="store_true",
                   help="do not merge states that differ only by a permutation of robots")
    p.add_argument("--workers", type=_nonneg_int, default=1,
                   help="parallel workers: threads build the joint state graph, and the K "
                        "sub-games of each ammo layer run on threads with the exact backend, "
                        "on processes with the cvxpy ones (default 1: serial; same result)")
    polish = p.add_mutually_exclusive_group()
    polish.add_argument("--no-polish", action="store_true",
                        help="skip the best-response polish and strategy iteration (value "
                             "iteration only)")
    polish.add_argument("--tight", action="store_true",
                        help="polish the bracket to about 1e-12 relative (solve's "
                             "polish='full'; about twice the value iteration's time) instead "
                             "of stopping at --tol")


def load_with_overrides(args: argparse.Namespace):
    """Load ``args.model`` and apply ``--ammo/--robots/--discount``."""
    from .scenario import load_model

    model = load_model(args.model)
    over = {k: getattr(args, k) for k in ("ammo", "robots", "discount")
            if getattr(args, k, None) is not None}
    return model.with_(**over) if over else model


def _refuse_typed(model, command: str, instead: str) -> None:
    """A command of the full-information game on a model with red.types: one clear line."""
    if model.is_typed:
        raise OptionError(f"{command}: the model has red.types (blue does not know red's "
                          f"ammo), which this command does not handle; {instead}")


def solve_from_args(args: argparse.Namespace, *, full_information: str | None = None):
    """Load, override and solve as ``adgt solve`` does; returns the SolveResult (or, for a
    model with red.types, the BayesResult). ``full_information``: the command's name, which
    refuses a typed model."""
    from .shapley import solve

    model = load_with_overrides(args)
    if full_information is not None:
        _refuse_typed(model, full_information, "solve a type's model, or run adgt solve")
    workers = getattr(args, "workers", 1) or 1
    with warnings.catch_warnings(), contextlib.ExitStack() as stack:
        warnings.simplefilter("ignore", ConvergenceWarning)
        executor = None
        if workers > 1 and args.solver != "exact":
            # the exact backend's kernels release the GIL and its sub-games run on solve's
            # own threads (workers=); the cvxpy backends hold the GIL, so they get processes
            from concurrent.futures import ProcessPoolExecutor

            executor = stack.enter_context(ProcessPoolExecutor(workers))
        return solve(model, method=args.method, solver=args.solver, tol=args.tol,
                     max_iter=args.max_iter, reduce=not args.distinguishable, executor=executor,
                     workers=workers,
                     polish=(False if getattr(args, "no_polish", False)
                             else "full" if getattr(args, "tight", False) else None))


# ---------------------------------------------------------------------- validate
def _add_validate(sub) -> None:
    p = sub.add_parser("validate", help="check a model without solving it")
    _add_model_options(p)


def _cmd_validate(args: argparse.Namespace) -> int:
    from .bounds import check_discount

    model = load_with_overrides(args)
    check_discount(model)
    red = (f"ammo {model.ammo}" if not model.is_typed else "red's types " + ", ".join(
        f"{t.name} (ammo {t.ammo}, p {t.probability:g})" for t in model.red_types))
    print(f"{args.model}: valid model '{model.name}': {model.num_nodes} nodes, "
          f"{len(model.edges)} edges (loops included), {model.num_graphs} graphs, "
          f"{model.robots} robot(s), {red}, discount {model.discount!r}")
    for note in model.load_notes():
        print(f"  {note}")
    return EXIT_OK


# ---------------------------------------------------------------------- solve
def _add_solve(sub) -> None:
    p = sub.add_parser("solve", help="solve a model: certified value and equilibrium strategies")
    _add_model_options(p)
    _add_solver_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-check", action="store_true",
                   help="skip the exact check of the equilibrium (best responses, "
                        "exploitability, goal probability)")
    p.add_argument("--states", metavar="FILE",
                   help="also write one row per state (bracket, bounds, strategies, "
                        "probability of visiting it): .csv, or .parquet (needs pandas)")


def _cmd_solve(args: argparse.Namespace) -> int:
    states = getattr(args, "states", None)
    if states is not None:  # refuse a bad file name before solving
        from pathlib import Path

        from .tables import STATE_FORMATS

        if Path(states).suffix.lower() not in STATE_FORMATS:
            raise OptionError(f"--states: expected a file name ending in .csv or .parquet, "
                              f"got {states!r}")
    sol = solve_from_args(args)
    if sol.model.is_typed:
        return _report_typed(sol, args)
    if states is not None:
        from .tables import write_states

        with _as_flag("path", "--states"):
            write_states(sol, states)
        print(f"wrote {states}: {sol.game.num_states} states", file=sys.stderr)
    check = None
    if sol.converged and not getattr(args, "no_check", False):
        from .evaluation import check_equilibrium
        from .resources import check_resources, equilibrium_check_fits

        skip = equilibrium_check_fits(check_resources(sol.model, game=sol.game, budget=0),
                                      known=sol.best_response_values is not None)
        if skip is not None:  # it would run out of memory: say so and skip it
            print(f"adgt: warning: {skip}", file=sys.stderr)
        else:  # (a small game's check runs its kernels as Python, as its solve does)
            check = check_equilibrium(sol)
    if args.json:
        d = sol.to_dict()
        if check is not None:
            d["exploitability"] = check.exploitability
            d["goal_probability"] = check.goal_probability
        print(to_json(d))
    else:
        print(sol.summary())
        if check is not None:
            print(f"exploitability:  {check.exploitability:.3g} (best responses: red "
                  f"{check.red_best_response:.10g}, blue {check.blue_best_response:.10g})")
            print(f"goal reached:    probability {check.goal_probability:.12g}")
    if not sol.converged:
        print(f"adgt: error: {_uncertified(sol, args.max_iter)}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    return EXIT_OK


def _report_typed(sol, args: argparse.Namespace) -> int:
    """Print the result of a model with red.types (blue does not know red's ammo)."""
    if getattr(args, "states", None) is not None:
        raise OptionError("--states: a model with red.types has a value per state and belief; "
                          "the state table is for full-information models")
    check = None if not sol.converged or getattr(args, "no_check", False) else sol.check()
    if args.json:
        d = sol.to_dict()
        if check is not None:
            d["red_best_reply"] = check
        print(to_json(d))
    else:
        print(sol.summary())
        if check is not None:
            rows = ", ".join(f"{t} {v!r}" for t, v in check["per_type"].items())
            print(f"red's best replies to blue's strategy: {rows}; over the prior "
                  f"{check['expected']!r} ({check['meaning']})")
    if not sol.converged:
        print(f"adgt: error: {_uncertified(sol, args.max_iter)}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    return EXIT_OK


# ---------------------------------------------------------------------- info
def _add_info(sub) -> None:
    p = sub.add_parser("info", help="count joint states and actions and estimate memory, "
                       "without solving")
    _add_model_options(p)
    p.add_argument("--distinguishable", action="store_true",
                   help="count the game of distinguishable robots")
    p.add_argument("--exact", action="store_true",
                   help="count exactly by one pass over the joint positions, without building "
                   "the game (default: only when it is small)")
    p.add_argument("--memory-budget", metavar="SIZE",
                   help="budget to compare with, e.g. 8G (default: $ADGT_MEMORY_BUDGET or three "
                   "quarters of the machine's memory)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _cmd_info(args: argparse.Namespace) -> int:
    from . import resources

    model = load_with_overrides(args)
    reduce = not args.distinguishable
    budget = (resources.parse_bytes(args.memory_budget) or None
              if args.memory_budget is not None else resources.get_memory_budget())
    size = resources.game_size(model, reduce=reduce)
    if args.exact or size.num_actions <= 2_000_000:  # one pass over the joint positions
        secs = resources.count_seconds(size.num_actions)
        if secs > 10 and resources.count_fits(model, size.num_positions, budget or 0) is None:
            print(f"adgt: counting up to {resources.format_count(size.num_actions)} joint "
                  f"actions exactly may take up to {_duration(secs)} (one pass over the joint "
                  "positions, no game built)", file=sys.stderr, flush=True)
        size = resources.game_size(model, reduce=reduce, exact=True, budget=budget or 0)
    fits = budget is None or size.memory_bytes <= budget
    if args.json:
        print(to_json({"model": model.name, **size.to_dict(), "memory_budget": budget,
                          "fits": fits, "dropped_goal_edges": len(model.dropped_goal_edges),
                          "pruned_nodes": list(model.pruned_nodes)}))
        return EXIT_OK
    kind = "exact (one pass over the joint positions)" if size.exact else \
        "upper bounds from reachable nodes and out-degrees (--exact to count)"
    fb = resources.format_bytes
    print("\n".join([
        f"model:            {model.name} ({args.model})",
        f"nodes:            {size.num_nodes} ({size.reachable_nodes} reachable from the start)",
        f"graphs:           {size.num_graphs}",
        f"robots:           {size.num_robots} "
        f"({'indistinguishable' if reduce else 'distinguishable'})",
        f"ammo levels:      {size.num_ammo}",
        f"joint positions:  {resources.format_count(size.num_positions)}",
        f"states:           {resources.format_count(size.num_states)}",
        f"joint actions:    {resources.format_count(size.num_actions)}",
        f"counts:           {kind}",
        f"memory estimate:  {fb(size.memory_bytes)} "
        f"(budget {'none' if budget is None else fb(budget)}"
        f"{'' if fits else '; adgt solve would refuse this game'})",
        "bracket polish:   " + ("none (over POLISH_MAX_CHOICES choices)" if not
                                 size.polish_bytes else _phase_line(size.polish_bytes, budget)),
        f"equilibrium check: {_phase_line(size.check_bytes, budget)}",
        *[f"note:             {note}" for note in model.load_notes()],
    ]))
    return EXIT_OK


def _duration(seconds: float) -> str:
    """``'about 40 s'``, ``'about 12 min'``, ``'about 3.5 h'`` or ``'over 10^k years'``."""
    if seconds < 120:
        return f"about {seconds:.0f} s"
    if seconds < 7200:
        return f"about {seconds / 60:.0f} min"
    if seconds < 1e6 * 3600:
        return f"about {seconds / 3600:.1f} h"
    from .resources import format_count

    return format_count(int(seconds / (3600 * 24 * 365))) + " years"


def _phase_line(need: int, budget: int | None) -> str:
    from .resources import format_bytes

    over = budget is not None and need > budget
    return f"about {format_bytes(need)}" + (", over the budget: adgt solve would skip it"
                                            if over else "")


# ---------------------------------------------------------------------- export
def _add_export(sub) -> None:
    from .export import FORMATS

    p = sub.add_parser("export", help="write the game for PRISM-games, or the full solution "
                       "as JSON")
    _add_model_options(p)
    _add_solver_options(p)
    p.add_argument("--format", choices=FORMATS, required=True,
                   help="prism: concurrent stochastic game + properties; json: value bracket "
                   "and both strategies at every state (solves the game)")
    p.add_argument("--out", metavar="FILE", help="output file (default: standard output)")
    p.add_argument("--props", metavar="FILE",
                   help="prism: properties file (default: --out with suffix .props; with no "
                   "--out the properties follow the model on standard output as comments)")


def _write_text(path: str, text: str) -> None:
    from pathlib import Path

    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise OptionError(f"--out: cannot write {path!r} ({exc.strerror})") from None


def _cmd_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .export import solution_to_json, to_prism

    if args.format == "prism":
        model = load_with_overrides(args)
        _refuse_typed(model, "export", "PRISM-games gets a full-information model (a type's "
                      "ammo and moves in red.ammo, red.moves)")
        text, props = to_prism(model, reduce=not args.distinguishable)
        if args.out is None:
            if args.props is not None:
                _write_text(args.props, props)
                sys.stdout.write(text)
            else:
                sys.stdout.write(text + "\n" + "\n".join(
                    "// " + line if line and not line.startswith("//") else line
                    for line in props.splitlines()) + "\n")
        else:
            props_path = args.props or str(Path(args.out).with_suffix(".props"))
            _write_text(args.out, text)
            _write_text(props_path, props)
            print(f"wrote {args.out} and {props_path}", file=sys.stderr)
        return EXIT_OK
    sol = solve_from_args(args, full_information="export")
    text = solution_to_json(sol, indent=None if args.out is None else 1)
    if args.out is None:
        print(text)
    else:
        _write_text(args.out, text + "\n")
        print(f"wrote {args.out}: {sol.game.num_states} states", file=sys.stderr)
    if not sol.converged:
        print(f"adgt: error: {_uncertified(sol, args.max_iter)}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    return EXIT_OK


# ---------------------------------------------------------------------- evaluate / simulate
def _add_policy_options(p: argparse.ArgumentParser, blue: str, red: str) -> None:
    from .evaluation import BLUE_POLICIES, RED_POLICIES

    p.add_argument("--blue", choices=BLUE_POLICIES, default=blue,
                   help=f"blue strategy (default {blue})")
    p.add_argument("--red", choices=RED_POLICIES, default=red,
                   help=f"red strategy (default {red}; best-response: red's exact best "
                        "response to the blue strategy)")


def _policies_from_args(args: argparse.Namespace):
    """Build the game and the named strategies; solves only when 'equilibrium' is asked."""
    from .evaluation import named_policies
    from .state_space import JointStateGraph

    sol = None
    if "equilibrium" in (args.blue, args.red):
        sol = solve_from_args(args, full_information="evaluate")
        if not sol.converged:
            raise _Uncertified(_uncertified(sol, args.max_iter))
        game = sol.game
    else:
        model = load_with_overrides(args)
        _refuse_typed(model, "evaluate", "--assume-ammo evaluates planning for each type")
        game = JointStateGraph.from_model(model, reduce=not args.distinguishable)
    blue, red = named_policies(game, args.blue, args.red, solution=sol)
    return game, blue, red


class _Uncertified(Exception):
    pass


def _add_evaluate(sub) -> None:
    p = sub.add_parser("evaluate", help="exact expected cost of a pair of strategies "
                       "(e.g. a blue strategy against red's best response)")
    _add_model_options(p)
    _add_solver_options(p)
    _add_policy_options(p, "security", "best-response")
    p.add_argument("--assume-ammo", metavar="LIST", default=None,
                   help="instead: the mis-specification table. Blue plays the equilibrium for "
                   "each assumed ammo in LIST (comma-separated, or 'all'), red of every true "
                   "ammo (a typed model: every type) replies best; exact costs at the start")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _parse_ammo_list(text: str) -> list[int] | None:
    """``--assume-ammo``: 'all' (None) or comma-separated integers >= 0."""
    if text.strip() == "all":
        return None
    try:
        out = [int(x) for x in text.split(",")]
    except ValueError:
        out = [-1]
    if any(a < 0 for a in out):
        raise OptionError(f"--assume-ammo: expected 'all' or integers >= 0 separated by "
                          f"commas, got {text!r}")
    return out


def _cmd_misspecification(args: argparse.Namespace) -> int:
    """``adgt evaluate --assume-ammo``: blue plans for an assumed ammo, red replies best."""
    from .bayes.misspecification import best_assumption, misspecification_table

    model = load_with_overrides(args)
    assumed = _parse_ammo_list(args.assume_ammo)
    if not model.is_typed and assumed is not None:
        bad = [a for a in assumed if a > model.ammo]
        if bad:
            raise OptionError(f"--assume-ammo: {bad[0]} is above the model's ammo "
                              f"{model.ammo}")
    with _as_flag("assumed", "--assume-ammo"):
        table = misspecification_table(model, assumed=assumed, solver=args.solver,
                                       tol=args.tol)
    best = best_assumption(table)
    if args.json:
        print(to_json({"model": model.name, "table": table, "best_assumption": best}))
        return EXIT_OK
    print(f"model: {model.name}: blue plays the equilibrium for the assumed ammo, red of the "
          "true ammo replies best (exact cost at the start)")
    trues = list(dict.fromkeys(e["true"] for e in table))
    head = ["assumed \\ true", *map(str, trues)] + (["expected"] if best else [])
    rows = []
    for a in dict.fromkeys(e["assumed"] for e in table):
        es = [e for e in table if e["assumed"] == a]
        rows.append([str(a), *(f"{e['cost']:.10g}" for e in es)]
                    + ([f"{es[0]['expected']:.10g}"] if best else []))
    width = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    for r in [head, *rows]:
        print("  ".join(x.rjust(w) for x, w in zip(r, width, strict=False)))
    if best:
        print(f"best single assumption against the prior: {best['assumed']} "
              f"(expected cost {best['expected']:.10g})")
    return EXIT_OK


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .evaluation import evaluate

    if args.assume_ammo is not None:
        return _cmd_misspecification(args)
    try:
        game, blue, red = _policies_from_args(args)
    except _Uncertified as exc:
        print(f"adgt: error: {exc}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    ev = evaluate(game, blue, red)
    d = ev.to_dict()
    d["blue_strategy"] = blue.strategy()
    d["red_strategy"] = red.strategy()
    if args.json:
        print(to_json(d))
        return EXIT_OK
    print(evaluation_text(d, ev.value(), game.model.robots))
    return EXIT_OK


def _add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="sample a trajectory (or a Monte Carlo estimate with "
                       "--runs N > 1) under a pair of strategies")
    _add_model_options(p)
    _add_solver_options(p)
    _add_policy_options(p, "equilibrium", "equilibrium")
    p.add_argument("--seed", type=int, required=True, help="seed of the random generator")
    p.add_argument("--runs", type=int, default=1, help="number of runs (default 1: print "
                   "the trajectory; N > 1: Monte Carlo summary)")
    from .simulation import DEFAULT_MAX_STEPS

    p.add_argument("--max-steps", type=int, default=DEFAULT_MAX_STEPS,
                   help=f"cap on the steps of a run (default {DEFAULT_MAX_STEPS})")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .errors import OptionError
    from .simulation import monte_carlo, simulate

    if args.runs < 1:
        raise OptionError(f"--runs: must be an integer >= 1, got {args.runs}")
    if args.max_steps < 1:
        raise OptionError(f"--max-steps: must be an integer >= 1, got {args.max_steps}")
    if load_with_overrides(args).is_typed:
        return _simulate_typed(args)
    try:
        game, blue, red = _policies_from_args(args)
    except _Uncertified as exc:
        print(f"adgt: error: {exc}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    if args.runs == 1:
        run = simulate(game, blue, red, seed=args.seed, max_steps=args.max_steps)
        print(to_json(run.to_dict()) if args.json else run.table())
    else:
        mc = monte_carlo(game, blue, red, runs=args.runs, seed=args.seed,
                         max_steps=args.max_steps)
        d = mc.to_dict()
        d["expected_cost_per_robot"] = mc.mean / game.model.robots
        d["goal_probability"] = mc.goal_fraction
        print(to_json(d) if args.json else mc.summary())
    return EXIT_OK


def _simulate_typed(args: argparse.Namespace) -> int:
    """``adgt simulate`` on a model with red.types: one play with blue's belief."""
    from .bayes.play import simulate_typed

    if args.runs != 1:
        raise OptionError("--runs: a model with red.types is simulated one play at a time "
                          "(its trajectory shows blue's belief)")
    if args.blue != "equilibrium" or args.red != "equilibrium":
        raise OptionError("--blue/--red: a model with red.types plays its equilibrium "
                          "(blue's controller, red's type-dependent strategy)")
    sol = solve_from_args(args)
    if not sol.converged:
        print(f"adgt: error: {_uncertified(sol, args.max_iter)}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    run = simulate_typed(sol, seed=args.seed, max_steps=args.max_steps)
    print(to_json(run.to_dict()) if args.json else run.table())
    return EXIT_OK


# ---------------------------------------------------------------------- random / study
def _add_random(sub) -> None:
    p = sub.add_parser("random", help="write a random instance (the paper's modified "
                       "Erdos-Renyi generator, or a road grid) as a YAML model")
    p.add_argument("--kind", choices=("er", "grid"), default="er",
                   help="er: the paper's generator (default); grid: a road network of "
                   "--rows x --cols nodes with K weight classes")
    p.add_argument("--nodes", type=_nonneg_int, default=None,
                   help="er: N_max, the number of nodes before pruning (>= 2; required)")
    p.add_argument("--rows", type=_nonneg_int, default=None, help="grid: rows (required)")
    p.add_argument("--cols", type=_nonneg_int, default=None, help="grid: columns (required)")
    p.add_argument("--verbatim", action="store_true",
                   help="er: also write the edges leaving the goal and the nodes that cannot "
                   "reach it (with prune_unreachable: true); the model is the same")
    p.add_argument("--seed", type=_nonneg_int, default=None, help="random seed (integer)")
    from .generators import random_model

    edge_p = library_default(random_model, "edge_probability")
    weights = [int(w) if float(w).is_integer() else w
               for w in library_default(random_model, "weights")]
    p.add_argument("--edge-probability", type=float, default=edge_p,
                   help=f"probability of each ordered pair being an edge (default {edge_p:g})")
    p.add_argument("--weights", type=float, nargs="+", default=weights,
                   help="weights permuted over the graphs on each edge (default "
                        f"{' '.join(map(str, weights))})")
    p.add_argument("--graphs", type=_nonneg_int, default=None,
                   help="number of graphs K (default: one per weight)")
    p.add_argument("--ammo", type=_nonneg_int, default=None,
                   help="red's ammo (default 6 for er, 2 for grid)")
    p.add_argument("--robots", type=_nonneg_int, default=1, help="blue robots (default 1)")
    p.add_argument("--discount", type=_discount, default="auto", help="'auto' or (0, 1]")
    p.add_argument("--name", default=None, help="model name (default random-n<N>-seed<S> or "
                   "grid-<R>x<C>-seed<S>)")
    p.add_argument("--out", default=None, help="write the YAML here instead of stdout")


def _cmd_random(args: argparse.Namespace) -> int:
    from .generators import grid_model, random_model
    from .scenario import dumps_model

    weights = [int(w) if float(w).is_integer() else w for w in args.weights]
    common = dict(seed=args.seed, weights=weights, num_graphs=args.graphs or len(weights),
                  robots=args.robots, discount=args.discount, name=args.name)
    if args.kind == "grid":
        for opt in ("rows", "cols"):
            if getattr(args, opt) is None:
                raise OptionError(f"--{opt}: required with --kind grid")
        for opt in ("nodes", "verbatim"):
            if getattr(args, opt):
                raise OptionError(f"--{opt}: only for --kind er")
        model = grid_model(args.rows, args.cols, ammo=2 if args.ammo is None else args.ammo,
                           **common)
    else:
        if args.nodes is None:
            raise OptionError("--nodes: required with --kind er")
        model = random_model(args.nodes, edge_probability=args.edge_probability,
                             ammo=6 if args.ammo is None else args.ammo,
                             verbatim=args.verbatim, **common)
    text = dumps_model(model)
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(text, encoding="utf-8")
        print(f"{args.out}: {model.num_nodes} nodes, {len(model.edges)} edges (loops "
              f"included), {model.num_graphs} graphs", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _add_import(sub) -> None:
    from .convert import GRAPH_FORMATS

    p = sub.add_parser("import", help="convert a graph file (GraphML, GML, edge list) into a "
                       "YAML model, through networkx's readers")
    p.add_argument("file", help="the graph file")
    p.add_argument("--format", choices=GRAPH_FORMATS, required=True,
                   help="graphml, gml, or edgelist (lines 'FROM TO W1 .. WK')")
    p.add_argument("--weights", required=True, metavar="A,B,C",
                   help="edge attributes (edge-list columns), one per graph, comma-separated")
    p.add_argument("--goal", required=True, help="the goal node")
    p.add_argument("--start", required=True, metavar="NODE[,NODE...]",
                   help="start node of every robot, or one per robot, comma-separated")
    p.add_argument("--graphs", metavar="NAMES", help="graph names, comma-separated "
                   "(default: the attribute names)")
    p.add_argument("--ammo", type=_nonneg_int, default=0, help="red's ammo (default 0)")
    p.add_argument("--robots", type=_nonneg_int, default=1, help="blue robots (default 1)")
    p.add_argument("--wait-cost", type=float, default=None,
                   help="add waiting self-loops of this weight")
    p.add_argument("--discount", type=_discount, default="auto", help="'auto' or (0, 1]")
    p.add_argument("--name", default=None, help="model name (default: the file's stem)")
    p.add_argument("--undirected", action="store_true",
                   help="edgelist: each line is an edge in both directions")
    p.add_argument("--prune-unreachable", action="store_true",
                   help="remove the nodes that cannot reach the goal instead of refusing")
    p.add_argument("--out", default=None, help="write the YAML here instead of stdout")


def _cmd_import(args: argparse.Namespace) -> int:
    from .convert import import_spec
    from .model import Model
    from .scenario import dumps_model

    def names(text: str) -> list[str]:
        return [x.strip() for x in text.split(",") if x.strip()]

    start = names(args.start)
    spec = import_spec(args.file, args.format, weights=names(args.weights), goal=args.goal,
                       start=start if len(start) > 1 else args.start.strip(),
                       directed=not args.undirected, name=args.name,
                       graphs=names(args.graphs) if args.graphs else None, ammo=args.ammo,
                       robots=args.robots, wait_cost=args.wait_cost, discount=args.discount,
                       prune_unreachable=args.prune_unreachable)
    model = Model.from_dict(spec)
    text = dumps_model(model)
    if args.out:
        _write_text(args.out, text)
        print(f"{args.out}: {model.num_nodes} nodes, {len(model.edges)} edges (loops "
              f"included), {model.num_graphs} graphs", file=sys.stderr)
    else:
        sys.stdout.write(text)
    for note in model.load_notes():
        print(f"adgt: note: {note}", file=sys.stderr)
    return EXIT_OK


def _add_study(sub) -> None:
    p = sub.add_parser("study", help="run or resume a study (grid x seeds of games) in "
                       "parallel: tidy table, summary and figures")
    p.add_argument("study", help="a *.study.yaml file, or a study name in models/ "
                   "(e.g. paper)")
    p.add_argument("--out", required=True, help="output folder (rerun to resume)")
    p.add_argument("--quick", action="store_true", help="the study's reduced 'quick' version")
    p.add_argument("--workers", type=_nonneg_int, default=None,
                   help="processes of the local pool (default: CPUs; 0 = in this process)")
    p.add_argument("--scheduler", default=None,
                   help="run on a Dask cluster: scheduler address, e.g. tcp://host:8786")
    p.add_argument("--retry-failed", action="store_true", help="recompute failed cases")
    p.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no report")


def _cmd_study(args: argparse.Namespace) -> int:
    from .studies import load_study, run_study

    study = load_study(args.study, quick=args.quick)
    res = run_study(study, args.out, workers=args.workers, scheduler=args.scheduler,
                    progress=not args.quiet, retry_failed=args.retry_failed,
                    figures=not args.no_figures)
    if not args.quiet:
        print(res.report())
    if res.lost:
        print(f"adgt: error: {res.lost} case(s) lost with their worker; rerun the same "
              "command to compute them", file=sys.stderr)
        return EXIT_UNCERTIFIED
    return EXIT_OK


# ---------------------------------------------------------------------- sensitivity
def _add_sensitivity(sub) -> None:
    p = sub.add_parser("sensitivity", help="exact gradient of the value with respect to every "
                       "weight, the discount and the ammo")
    _add_model_options(p)
    _add_solver_options(p)
    p.add_argument("--top", type=_nonneg_int, default=None,
                   help="show the N largest |dV/dW| (table default 10; --json default all)")
    p.add_argument("--directional", action="store_true",
                   help="where the value may have a kink, re-solve the game at W +- h for "
                        "each such weight to report the one-sided derivatives")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _cmd_sensitivity(args: argparse.Namespace) -> int:
    from .sensitivities import sensitivity

    sol = solve_from_args(args, full_information="sensitivity")
    if not sol.converged:
        print(f"adgt: error: {_uncertified(sol, args.max_iter)}", file=sys.stderr)
        return EXIT_UNCERTIFIED
    sens = sensitivity(sol, directional=None if args.directional else False)
    if args.json:
        print(to_json(sens.to_dict(top=args.top)))
    else:
        print(sens.table(10 if args.top is None else args.top))
    return EXIT_OK


# ---------------------------------------------------------------------- draw
def _add_draw(sub) -> None:
    from .plots import LAYOUTS, WHATS

    p = sub.add_parser("draw", help="draw a model, its equilibrium at the start state, or a "
                       "sampled equilibrium trajectory (PNG, SVG or PDF)")
    _add_model_options(p)
    _add_solver_options(p)
    p.add_argument("--what", choices=WHATS, default="model",
                   help="model (default), policy (equilibrium at the start state), "
                        "trajectory (one sampled play of the equilibrium) or sensitivity "
                        "(tornado of the value's gradients, gradient as edge widths)")
    p.add_argument("--out", required=True, help="output file: .png, .svg or .pdf")
    p.add_argument("--layout", choices=LAYOUTS, default="layered", help="node layout")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the sampled trajectory and of the spring layout (default 0)")
    p.add_argument("--dpi", type=int, default=150, help="resolution of a PNG (default 150)")


def _cmd_draw(args: argparse.Namespace) -> int:
    from .plots import check_output_path, draw, save_figure

    with _as_flag("path", "--out"):
        check_output_path(args.out)  # refuse a bad file name before solving
    sol = None
    if args.what == "model":
        model = load_with_overrides(args)
    else:
        sol = solve_from_args(args, full_information="draw")
        model = sol.model
        if not sol.converged:
            print(f"adgt: error: {_uncertified(sol, args.max_iter)}; nothing drawn",
                  file=sys.stderr)
            return EXIT_UNCERTIFIED
    fig = draw(args.what, model, _draw_data(args.what, sol, args.seed), seed=args.seed,
               layout=args.layout)
    with _as_flag("path", "--out"):
        save_figure(fig, args.out, dpi=args.dpi)
    print(f"{args.out}: {args.what} of model '{model.name}'")
    return EXIT_OK


def _draw_data(what: str, sol: Any, seed: int) -> Any:
    """What ``adgt draw --what`` draws besides the model: the solution, a play of its
    equilibrium sampled with ``seed`` (at most 200 steps), or the value's derivatives."""
    if what == "trajectory":
        from .policy import equilibrium_policies
        from .simulation import simulate

        blue, red = equilibrium_policies(sol)
        return simulate(sol.game, blue, red, seed=seed, max_steps=DRAW_MAX_STEPS)
    if what == "sensitivity":
        from .sensitivities import sensitivity

        return sensitivity(sol, directional=False)
    return sol


# ---------------------------------------------------------------------- report
def _add_report(sub) -> None:
    from .explorer import MAX_STATES, page_data

    p = sub.add_parser("report", help="write the equilibrium explorer: one self-contained "
                       "HTML page (state picker, strategies, plays, value against ammo)")
    _add_model_options(p, "path of a YAML model file, or of a saved solution (.json, from "
                       "adgt export --format json)")
    _add_solver_options(p)
    p.add_argument("--out", required=True, metavar="FILE", help="output HTML file")
    seeds = list(library_default(page_data, "seeds"))
    max_steps = library_default(page_data, "max_steps")
    p.add_argument("--seeds", type=_nonneg_int, nargs="+", default=seeds,
                   help="seeds of the sampled equilibrium plays embedded (a model with "
                        "red.types: one play per type and seed; default "
                        f"{' '.join(map(str, seeds))})")
    p.add_argument("--max-steps", type=int, default=max_steps,
                   help=f"cap on the steps of each play (default {max_steps})")
    p.add_argument("--all-states", action="store_true",
                   help="embed every state, not only those reachable under the equilibrium")
    p.add_argument("--max-states", type=int, default=None,
                   help=f"cap on the states embedded (default {MAX_STATES}, about 6 MB): "
                   "the nearest to the start")
    p.add_argument("--no-compare", action="store_true",
                   help="skip the security / naive comparison (exact best responses)")


def _cmd_report(args: argparse.Namespace) -> int:
    from .explorer import page_data, page_html

    if args.model.lower().endswith(".json"):  # a saved solution of adgt export --format json
        from .export import read_solution_json

        for opt in ("ammo", "robots", "discount"):
            if getattr(args, opt) is not None:
                raise OptionError(f"--{opt}: cannot override a saved solution ({args.model}); "
                                  "pass the YAML model to solve it again")
        sol = read_solution_json(args.model)
    else:
        sol = solve_from_args(args)
    if args.max_steps < 1:
        raise OptionError(f"--max-steps: must be an integer >= 1, got {args.max_steps}")
    data = page_data(sol, seeds=args.seeds, max_steps=args.max_steps,
                     all_states=args.all_states, compare=not args.no_compare,
                     max_states=args.max_states)
    text = page_html(data)
    _write_text(args.out, text)
    size = f"{len(text.encode()) / 1024:.0f} KiB"
    if sol.model.is_typed:  # no state table: the bracket at the prior and the plays
        print(f"{args.out}: explorer of model '{sol.model.name}' (red's ammo private), "
              f"{len(data['plays'])} plays with blue's belief, {size}")
        if not sol.converged:
            print(f"adgt: error: {_uncertified(sol, args.max_iter)} (the page says so)",
                  file=sys.stderr)
            return EXIT_UNCERTIFIED
        return EXIT_OK
    c = data["counts"]
    print(f"{args.out}: explorer of model '{sol.model.name}', {c['embedded']} of {c['total']} "
          f"states embedded, {size}")
    if not sol.converged:
        print(f"adgt: error: {_uncertified(sol, None)} (the page says so)", file=sys.stderr)
        return EXIT_UNCERTIFIED
    return EXIT_OK


_COMMANDS: dict[str, tuple[Callable, Callable]] = {
    "validate": (_add_validate, _cmd_validate),
    "solve": (_add_solve, _cmd_solve),
    "evaluate": (_add_evaluate, _cmd_evaluate),
    "simulate": (_add_simulate, _cmd_simulate),
    "info": (_add_info, _cmd_info),
    "export": (_add_export, _cmd_export),
    "random": (_add_random, _cmd_random),
    "import": (_add_import, _cmd_import),
    "study": (_add_study, _cmd_study),
    "sensitivity": (_add_sensitivity, _cmd_sensitivity),
    "draw": (_add_draw, _cmd_draw),
    "report": (_add_report, _cmd_report),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``adgt`` (also used to document the CLI)."""
    return _build_parser(_COMMANDS)


def _build_parser(commands: dict[str, tuple[Callable, Callable]]) -> argparse.ArgumentParser:
    parser = _Parser(prog="adgt", description="Adversarial graph-traversal games: certified "
                     "Nash equilibria (Berneburg et al.)")
    parser.add_argument("--version", action="version", version=f"adgt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add, _ in commands.values():
        add(sub)
    return parser


def _showwarning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"adgt: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``adgt`` console script; returns the exit status."""
    old = warnings.showwarning
    try:  # first thing: Ctrl-C while the parser's imports load is an interruption as later
        argv = sys.argv[1:] if argv is None else list(argv)
        # `adgt COMMAND ...`: build only that command's parser (the others' options import the
        # modules of their defaults and choices: plots, export, explorer, ...); the same parse
        command = _COMMANDS.get(argv[0]) if argv else None
        parser = build_parser() if command is None else _build_parser({argv[0]: command})
        args = parser.parse_args(argv)
        warnings.showwarning = _showwarning
        return _COMMANDS[args.command][1](args)
    except AdgtError as exc:
        for line in str(exc).splitlines():
            print(f"adgt: error: {line}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("adgt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `adgt solve M | head`: the reader left; no traceback
        import os

        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # pragma: no cover - stdout without a file descriptor
            pass
        return EXIT_OK
    finally:
        warnings.showwarning = old


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
