"""How the phases outside the solve scale with the number of nodes N.

For road grids of N = rows * cols nodes (``adgt.generators.grid_spec``, K = 3 weight classes)
and M robots, one fresh subprocess per (N, M) times each phase in order: generating the
specification, validating it into a model (``Model.from_dict``), the dense weights
``Model.W``, the discount condition, the joint state graph (``JointStateGraph.from_model``),
its count-only twin (``count_joint_game``), the memory guard's build that counts as it
goes (``JointStateGraph.build_until``, what ``adgt.solve`` runs instead of a count and a build
when the bounds do not fit), the bounds (blue's, red's, the ammo-0 values),
``position_indices`` on every position, ``adgt.from_networkx`` and the paper's random
generator on N nodes at a sparse edge probability (6 / N). Each phase reports wall and CPU
seconds and how much it raised the process's peak resident memory (``ru_maxrss``).

Run from the repository root (``PYTHONPATH`` picks the code measured)::

    python benchmarks/bench_build.py                         # N ~ 200, 1000, 2000, 5000; M = 1, 2
    python benchmarks/bench_build.py --grids 14x14 32x32 --robots 1 --timeout 300
    python benchmarks/bench_build.py --grids 32x32 --robots 2 --workers 2  # threaded build

``--workers N`` builds and counts with N threads (``workers=N`` of
``JointStateGraph.from_model`` and ``count_joint_game``); compare wall and CPU seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import warnings


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_one(rows: int, cols: int, robots: int, ammo: int, workers: int = 1) -> None:
    """Time every phase on one grid in this process, one JSON line per phase."""
    import networkx as nx
    import numpy as np

    from adgt import bounds, generators
    from adgt.convert import from_networkx
    from adgt.model import Model
    from adgt.state_space import JointStateGraph, count_joint_game

    state: dict = {}

    def phase(name, fn):
        rss0, w0, c0 = _rss_mb(), time.perf_counter(), time.process_time()
        out = fn()
        row = {"rows": rows, "cols": cols, "robots": robots, "phase": name,
               "wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
               "rss_up_mb": _rss_mb() - rss0, "peak_mb": _rss_mb()}
        print(json.dumps(row), flush=True)
        return out

    warnings.simplefilter("ignore")
    spec = phase("gen", lambda: generators.grid_spec(rows, cols, seed=0, num_graphs=3,
                                                       ammo=ammo, robots=robots))
    model = phase("load", lambda: Model.from_dict(spec))
    if robots == 1:
        phase("W", lambda: model.W)
        phase("discount", lambda: bounds.discount_condition(model))
        G = nx.DiGraph()
        G.add_nodes_from(model.nodes)
        for (a, b), w in zip(model.edges.tolist(), model.weights.tolist(), strict=True):
            if a != b:
                G.add_edge(model.nodes[a], model.nodes[b], **{f"w{k}": x for k, x in enumerate(w)})
        phase("from_networkx", lambda: from_networkx(
            G, weights=["w0", "w1", "w2"], goal=model.nodes[model.goal],
            start=model.nodes[model.start_positions[0]], wait_cost=1, ammo=ammo))
        n = rows * cols
        phase("random_spec", lambda: generators.random_spec(n, seed=0,
                                                            edge_probability=min(1, 6 / n)))
    game = state["game"] = phase("build", lambda: JointStateGraph.from_model(
        model, workers=workers))
    phase("count", lambda: count_joint_game(model, workers=workers))
    phase("build_until", lambda: JointStateGraph.build_until(model, lambda p, a: False,
                                                             workers=workers))
    phase("upper", lambda: bounds.upper_bound(game))
    phase("lower", lambda: bounds.lower_bound(game))
    phase("ammo0", lambda: bounds.ammo_zero_values(game))
    phase("position_indices", lambda: game.position_indices(np.asarray(game.positions)))
    print(json.dumps({"rows": rows, "cols": cols, "robots": robots, "phase": "sizes",
                      "positions": game.num_positions, "joint_actions": game.num_actions}),
          flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run every (grid, robots) pair in a fresh subprocess and print the JSON lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", nargs="+", default=["14x14", "32x32", "45x45", "71x71"])
    ap.add_argument("--robots", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--ammo", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per (grid, M)")
    ap.add_argument("--workers", type=int, default=1,
                    help="threads of the build and the count (default 1: serial)")
    ap.add_argument("--one", nargs=3, type=int, metavar=("ROWS", "COLS", "M"))
    ap.add_argument("--max-positions", type=float, default=3e6,
                    help="skip an (N, M) pair with more joint positions than this")
    args = ap.parse_args(argv)
    if args.one:
        run_one(*args.one, args.ammo, args.workers)
        return 0
    from math import comb

    for grid in args.grids:
        rows, cols = map(int, grid.split("x"))
        for m in args.robots:
            if comb(rows * cols + m - 1, m) > args.max_positions:
                print(json.dumps({"rows": rows, "cols": cols, "robots": m,
                                  "status": "skipped (too many positions)"}), flush=True)
                continue
            cmd = [sys.executable, __file__, "--one", str(rows), str(cols), str(m),
                   "--ammo", str(args.ammo), "--workers", str(args.workers)]
            try:
                out = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout,
                                     env=os.environ)
                text, status = out.stdout, ("ok" if out.returncode == 0 else
                                            f"failed: {out.stderr.strip()[-200:]}")
            except subprocess.TimeoutExpired as exc:
                text = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
                status = f"timeout ({args.timeout:.0f} s)"
            sys.stdout.write(text)
            print(json.dumps({"rows": rows, "cols": cols, "robots": m, "status": status}),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
