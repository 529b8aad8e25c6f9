"""Scaling table: states, joint actions, sweeps, seconds and peak memory of ``adgt.solve``.

Each instance (the paper's generator, see ``instances.py``) runs in a fresh subprocess so that
its peak resident memory (``ru_maxrss``) is its own; a per-instance time limit marks slow
instances as ``timeout`` instead of stalling the table.

Run from the repository root::

    python benchmarks/bench_scaling.py                       # N_max in {6,8,10,15,20} x M in 1..4
    python benchmarks/bench_scaling.py --n-max 6 8 --robots 1 2 --ammo 3
    python benchmarks/bench_scaling.py --extra               # also (20, 4, 6) and (10, 6, 5)
    python benchmarks/bench_scaling.py --one 10 4 5          # one instance, one JSON line
    python benchmarks/bench_scaling.py --large               # road grids: 10x10 and 14x14 with
                                                             # M = 2, 32x32 with M = 1, ammo 3
    python benchmarks/bench_scaling.py --grid 14 14 2 3      # one road grid (ROWS COLS M ALPHA)
    python benchmarks/bench_scaling.py --one 20 4 6 --workers 2   # 2 threads: build, sub-games

Road grids are ``adgt.generators.grid_model`` (K = 3 weight classes, seed ``--seed``): large
graphs with few robots, where the joint state space stays small but N is large.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from instances import paper_model  # noqa: E402

import adgt  # noqa: E402
from adgt.generators import grid_model  # noqa: E402
from adgt.state_space import JointStateGraph  # noqa: E402

#: The rows of ``--large``: (rows, cols, robots, ammo) road grids.
LARGE = [(10, 10, 2, 3), (14, 14, 2, 3), (32, 32, 1, 3)]


def run_one(n_max: int | str, robots: int, ammo: int, seed: int, tol: float,
            solver: str, workers: int = 1) -> dict:
    """Build and solve one instance in this process; returns the measurements.

    ``n_max`` is the paper generator's N_max, or ``"ROWSxCOLS"`` for a road grid;
    ``workers``: threads for the build and the sub-games (``adgt.solve(workers=...)``).
    """
    t_model = time.perf_counter()
    if isinstance(n_max, str):
        rows, cols = map(int, n_max.split("x"))
        model = grid_model(rows, cols, seed=seed, num_graphs=3, ammo=ammo, robots=robots)
    else:
        model = paper_model(n_max, robots, ammo, seed=seed)
    t0 = time.perf_counter()
    t_model = t0 - t_model
    c0 = time.process_time()
    game = JointStateGraph.from_model(model, workers=workers)
    t_build = time.perf_counter() - t0
    c_build = time.process_time() - c0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = adgt.solve(model, tol=tol, solver=solver, game=game, workers=workers)
    t_total = time.perf_counter() - t0
    c_total = time.process_time() - c0
    lo, up = sol.interval()
    sizes = game.act_ptr[1:] - game.act_ptr[:-1]
    return {
        "n_max": n_max, "robots": robots, "ammo": ammo, "seed": seed, "solver": solver,
        "workers": workers, "nodes": model.num_nodes, "positions": game.num_positions,
        "states": game.num_states,
        "joint_actions": game.num_actions, "max_actions": int(sizes.max()),
        "sweeps": sol.num_iter, "model_s": t_model, "build_s": t_build, "total_s": t_total,
        "solve_s": t_total - t_build, "build_cpu_s": c_build, "solve_cpu_s": c_total - c_build,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "converged": sol.converged, "gap": sol.gap, "value": 0.5 * (lo + up),
        "stage_games": sol.stage_stats.get("games"), "pivots": sol.stage_stats.get("pivots"),
    }


def run_subprocess(n_max, robots, ammo, seed, tol, solver, timeout, workers=1) -> dict:
    """Run :func:`run_one` in a fresh interpreter (own peak memory), with a time limit."""
    where = (["--grid", *n_max.split("x"), str(robots), str(ammo)] if isinstance(n_max, str)
             else ["--one", str(n_max), str(robots), str(ammo)])
    cmd = [sys.executable, __file__, *where, "--seed", str(seed), "--tol", str(tol),
           "--solver", solver, "--workers", str(workers)]
    base = {"n_max": n_max, "robots": robots, "ammo": ammo, "seed": seed, "solver": solver}
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                             env={**os.environ, "PYTHONWARNINGS": "ignore"})
    except subprocess.TimeoutExpired:
        return {**base, "status": f"timeout ({timeout:.0f} s)"}
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["?"])[-1]
        return {**base, "status": f"failed: {last[:120]}"}
    return {**json.loads(out.stdout.strip().splitlines()[-1]), "status": "ok"}


def table(rows: list[dict]) -> str:
    """A markdown table of the measurements."""
    head = ("| N_max | M | alpha | positions | states | joint actions | max/pos | sweeps | "
            "build s | solve s | total s | peak MB | status |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        if r.get("status") != "ok":
            lines.append(f"| {r['n_max']} | {r['robots']} | {r['ammo']} | | | | | | | | | | "
                         f"{r['status']} |")
            continue
        lines.append(
            f"| {r['n_max']} | {r['robots']} | {r['ammo']} | {r['positions']:,} | "
            f"{r['states']:,} | {r['joint_actions']:,} | {r['max_actions']:,} | {r['sweeps']} | "
            f"{r['build_s']:.2f} | {r['total_s'] - r['build_s']:.2f} | {r['total_s']:.2f} | "
            f"{r['peak_mb']:.0f} | "
            f"{'ok' if r['converged'] else 'not converged'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the grid (or one instance with ``--one``) and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one", nargs=3, type=int, metavar=("N_MAX", "M", "ALPHA"))
    ap.add_argument("--grid", nargs=4, type=int, metavar=("ROWS", "COLS", "M", "ALPHA"),
                    help="one road grid (adgt.generators.grid_model), one JSON line")
    ap.add_argument("--large", action="store_true",
                    help="only the road grids: 10x10 and 14x14 with M = 2, 32x32 with M = 1")
    ap.add_argument("--n-max", nargs="+", type=int, default=[6, 8, 10, 15, 20])
    ap.add_argument("--robots", nargs="+", type=int, default=[1, 2, 3, 4])
    ap.add_argument("--ammo", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--solver", default="exact")
    ap.add_argument("--workers", type=int, default=1,
                    help="threads for the build and the sub-games (adgt.solve(workers=N))")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per instance")
    ap.add_argument("--extra", action="store_true", help="add (20, 4, 6) and (10, 6, 5)")
    ap.add_argument("--json", help="write all rows to this file")
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(*args.one, args.seed, args.tol, args.solver, args.workers)))
        return 0
    if args.grid:
        r, c, m, a = args.grid
        print(json.dumps(run_one(f"{r}x{c}", m, a, args.seed, args.tol, args.solver,
                                 args.workers)))
        return 0
    grid = [(n, m, args.ammo) for m in args.robots for n in args.n_max]
    if args.large:
        grid = [(f"{r}x{c}", m, a) for r, c, m, a in LARGE]
    if args.extra:
        grid += [(20, 4, 6), (10, 6, 5)]
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, python "
          f"{platform.python_version()}; tol {args.tol}, solver {args.solver}", flush=True)
    rows = []
    for n, m, a in grid:
        r = run_subprocess(n, m, a, args.seed, args.tol, args.solver, args.timeout,
                           args.workers)
        rows.append(r)
        print(json.dumps(r), flush=True)
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
