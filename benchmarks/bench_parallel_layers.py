"""Would solving the K sub-games of an ammo layer in parallel pay?

Measures, on the paper-size instance, the time spent in each (alpha, k) sub-game of the layered
method (by timing adgt.shapley._step per block), the best makespan of each layer on W workers
(longest-processing-time schedule, an optimistic bound: perfect load balance within a layer,
no transfer cost), and the fixed costs a process pool adds: starting it and shipping the game
and the layer's values to the workers (pickled size and round-trip time).

Run: python benchmarks/bench_parallel_layers.py [--n-max 10 --robots 4 --ammo 5 --workers 2]
"""

from __future__ import annotations

import argparse
import collections
import pickle
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from instances import paper_model  # noqa: E402

import adgt  # noqa: E402
from adgt import shapley  # noqa: E402


def _echo(x):
    return len(x)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-max", type=int, default=10)
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--ammo", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    model = paper_model(args.n_max, args.robots, args.ammo)
    per_block: dict[tuple[int, int], float] = collections.defaultdict(float)
    original = shapley._step

    def timed(game, block, *a, **kw):
        t = time.perf_counter()
        try:
            return original(game, block, *a, **kw)
        finally:
            per_block[(block.alpha, block.k)] += time.perf_counter() - t

    shapley._step = timed
    t0 = time.perf_counter()
    sol = adgt.solve(model, tol=1e-6, polish=False)
    total = time.perf_counter() - t0
    shapley._step = original
    serial = sum(per_block.values())
    makespan = 0.0
    for a in range(1, sol.game.num_ammo):
        loads = [0.0] * args.workers
        for t in sorted((per_block[(a, k)] for k in range(sol.game.num_graphs)), reverse=True):
            loads[loads.index(min(loads))] += t
        makespan += max(loads)
    t = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        started = time.perf_counter() - t
        payload = pickle.dumps((sol.game, sol.v_lower, sol.v_upper))
        t = time.perf_counter()
        list(pool.map(_echo, [payload] * args.workers))
        ship = time.perf_counter() - t
    print(f"instance: N_max={args.n_max} M={args.robots} ammo={args.ammo}: "
          f"{sol.game.num_states} states, {sol.game.num_actions} joint actions")
    print(f"solve (polish off): {total:.2f} s, of which sub-game sweeps {serial:.2f} s")
    print(f"ideal layer makespan on {args.workers} workers: {makespan:.2f} s "
          f"(saves at most {serial - makespan:.2f} s)")
    print(f"pool start {started:.2f} s; shipping the game ({len(payload) / 2**20:.1f} MiB) to "
          f"each worker {ship:.2f} s (once per layer: x{sol.game.num_ammo - 1})")


if __name__ == "__main__":
    main()
