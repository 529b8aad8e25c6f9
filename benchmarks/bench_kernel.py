"""The compiled stage-game kernel against the numpy reference, per stage game and end to end.

Three measurements, both kernels in the same run (medians of ``--repeat`` interleaved runs):

1. **Blocks.** The stage-game blocks that ``adgt.solve`` hands to ``ExactBlockSolver.solve``
   on the paper-size instance (``benchmarks/instances.py``, N_max = 10, M = 4, alpha = 5, seed
   0) are recorded (payoffs, CSR pointer, warm bases; up to ``--max-mb`` of payoffs), then
   replayed with the NumPy reference (``tests/reference/numpy_simplex.py``) and the compiled
   kernel: cold (no basis) and warm-started
   (the bases the solver really passed). Reported in microseconds per stage game.
2. **adgt.solve** on ``bench_scaling.py --one 10 4 5`` (tol 1e-6), in-process, once per kernel
   per repeat (the NumPy reference is selected by replacing ``ExactBlockSolver`` in
   ``adgt.matrix_games.block`` for the run: it is not part of the package).
3. **First call** of the compiled kernels in a fresh interpreter (numba import, compile or
   cache load, one small solve, pruning and certificate call), with an empty
   ``NUMBA_CACHE_DIR`` (cold) and again with the cache that run wrote (warm).

Run from the repository root::

    python benchmarks/bench_kernel.py
    python benchmarks/bench_kernel.py --repeat 5 --max-mb 400
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the NumPy reference

from bench_scaling import run_one  # noqa: E402
from instances import paper_model  # noqa: E402
from reference.numpy_simplex import NumpyBlockSolver  # noqa: E402

import adgt  # noqa: E402
from adgt.matrix_games import block, exact  # noqa: E402
from adgt.matrix_games.exact import ExactBlockSolver  # noqa: E402

#: The block solver of each kernel, baseline first.
KERNELS = {"numpy": NumpyBlockSolver, "numba": ExactBlockSolver}
FIRST_CALL = """
import time
t0, c0 = time.perf_counter(), time.process_time()
import numpy as np
from adgt.matrix_games.exact import ExactBlockSolver, block_bounds, undominated_mask
Q = np.array([[9.0, 6.0, 1.0], [3.0, 12.0, 2.0]])
ptr = np.array([0, 3])
res = ExactBlockSolver().solve(Q, ptr)
undominated_mask(Q, Q, ptr)
block_bounds(Q, ptr, res.x, res.y)
print(time.perf_counter() - t0, time.process_time() - c0)
"""


def cpu_model() -> str:
    """The ``lscpu`` model name (or the platform's processor string)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return platform.processor() or platform.machine()


def record_blocks(n_max: int, robots: int, ammo: int, max_mb: float) -> list[tuple]:
    """The (Q, ptr, basis) of the ExactBlockSolver.solve calls of one adgt.solve."""
    calls: list[tuple] = []
    budget = [max_mb * 2**20]
    original = ExactBlockSolver.solve

    def spy(self, Q, ptr, basis=None):
        if budget[0] > 0:
            budget[0] -= Q.nbytes
            calls.append((np.array(Q, dtype=np.float64, order="C"),
                          np.array(ptr, dtype=np.int64),
                          None if basis is None else np.array(basis, dtype=np.int64)))
        return original(self, Q, ptr, basis)

    ExactBlockSolver.solve = spy
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            adgt.solve(paper_model(n_max, robots, ammo, seed=0), tol=1e-6)
    finally:
        ExactBlockSolver.solve = original
    return calls


def time_blocks(calls: list[tuple], kernel: str, warm: bool) -> tuple[float, float]:
    """Wall and CPU seconds to solve every recorded block with one kernel, cold or warm."""
    solver = KERNELS[kernel]()
    t0, c0 = time.perf_counter(), time.process_time()
    for Q, ptr, basis in calls:
        solver.solve(Q, ptr, basis if warm else None)
    return time.perf_counter() - t0, time.process_time() - c0


def time_solve(kernel: str) -> dict:
    """``run_one(10, 4, 5)`` of bench_scaling with one kernel."""
    original = block.ExactBlockSolver
    block.ExactBlockSolver = KERNELS[kernel]
    try:
        c0 = time.process_time()
        row = run_one(10, 4, 5, 0, 1e-6, "exact")
        row["cpu_s"] = time.process_time() - c0  # includes drawing the instance
        return row
    finally:
        block.ExactBlockSolver = original


def first_call(cache_dir: str) -> tuple[float, float]:
    """Wall and CPU seconds of the first compiled solve in a fresh interpreter."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", FIRST_CALL], capture_output=True, text=True,
                         env=env, check=True)
    wall, cpu = out.stdout.strip().splitlines()[-1].split()
    return float(wall), float(cpu)


def main(argv: list[str] | None = None) -> int:
    """Run the three measurements and print a markdown table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-mb", type=float, default=300.0, help="payoff bytes recorded")
    ap.add_argument("--skip-solve", action="store_true", help="only the block replay")
    args = ap.parse_args(argv)
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs, python {platform.python_version()}, "
          f"numpy {np.__version__}", flush=True)

    with tempfile.TemporaryDirectory() as cache:
        cold = [first_call(cache)]
        warm_c = [first_call(cache) for _ in range(args.repeat)]
    for _ in range(args.repeat - 1):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(first_call(cache))
    for name, runs in (("cold", cold), ("warm", warm_c)):
        print(f"first call, {name} cache: wall {statistics.median(w for w, _ in runs):.2f} s, "
              f"CPU {statistics.median(c for _, c in runs):.2f} s (wall of each run: "
              f"{', '.join(f'{w:.2f}' for w, _ in runs)})", flush=True)

    calls = record_blocks(10, 4, 5, args.max_mb)
    games = sum(ptr.size - 1 for _, ptr, _ in calls)
    warm_games = sum(ptr.size - 1 for _, ptr, b in calls if b is not None)
    cols = sum(Q.shape[1] for Q, _, _ in calls)
    rows = sorted({Q.shape[0] for Q, _, _ in calls})
    print(f"recorded {len(calls)} blocks, {games:,} stage games ({warm_games:,} with a warm "
          f"basis), {cols:,} columns, rows {rows}", flush=True)
    exact.ExactBlockSolver().solve(*calls[0][:2])  # compile/load outside the timing
    times: dict[tuple[str, bool], list[tuple[float, float]]] = {}
    for _ in range(args.repeat):
        for warm in (False, True):
            for kernel in KERNELS:
                times.setdefault((kernel, warm), []).append(time_blocks(calls, kernel, warm))
    print("\n| blocks of (10, 4, 5) | numpy µs/game | numba µs/game | speed-up "
          "| numpy CPU µs/game | numba CPU µs/game |")
    print("|---|---|---|---|---|---|")
    for warm in (False, True):
        t_np, t_nb = (statistics.median(w for w, _ in times[(k, warm)]) for k in KERNELS)
        c_np, c_nb = (statistics.median(c for _, c in times[(k, warm)]) for k in KERNELS)
        print(f"| {'warm-started' if warm else 'cold'} | {1e6 * t_np / games:.2f} | "
              f"{1e6 * t_nb / games:.2f} | {t_np / t_nb:.1f}x | {1e6 * c_np / games:.2f} | "
              f"{1e6 * c_nb / games:.2f} |", flush=True)
    if args.skip_solve:
        return 0
    solves: dict[str, list[dict]] = {"numpy": [], "numba": []}
    for _ in range(args.repeat):
        for kernel in ("numpy", "numba"):
            solves[kernel].append(time_solve(kernel))
    print("\n| adgt.solve (10, 4, 5), tol 1e-6 | total s (median) | runs | CPU s (median) "
          "| sweeps | stage games | µs/stage game | value |")
    print("|---|---|---|---|---|---|---|---|")
    for kernel, runs in solves.items():
        t = statistics.median(r["total_s"] for r in runs)
        r = runs[0]
        each = ", ".join(f"{x['total_s']:.2f}" for x in runs)
        cpu = statistics.median(x["cpu_s"] for x in runs)
        print(f"| {kernel} | {t:.2f} | {each} | {cpu:.2f} | "
              f"{r['sweeps']} | {r['stage_games']:,} | {1e6 * t / r['stage_games']:.1f} | "
              f"{r['value']:.9f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
