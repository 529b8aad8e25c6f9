"""Measured peak memory of each phase of ``adgt solve`` against ``adgt.resources``' estimate.

Each instance runs in a fresh subprocess. A sampling thread reads the resident set size
(``/proc/self/statm``) every 20 ms and records the peak *above the baseline* of each phase:
building the joint state graph, ``adgt.solve`` (build, value iteration and bracket polish)
and ``check_equilibrium`` (the default check of ``adgt solve``). The process also runs under
an address-space limit (``--limit``) so that a phase that does not fit ends in a
``MemoryError`` instead of the kernel's OOM killer.

Run from the repository root::

    python benchmarks/bench_memory.py                     # the default ladder (small)
    python benchmarks/bench_memory.py --big               # up to tens of millions of actions
    python benchmarks/bench_memory.py --one grid 6 6 3 4  # one instance, one JSON line
    python benchmarks/bench_memory.py --no-polish         # the check's own best responses

Instances: ``er N_MAX ROBOTS AMMO SEED`` (the paper's generator, ``adgt.generators``) and
``grid ROWS COLS ROBOTS AMMO`` (``adgt.generators.grid_model``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import adgt  # noqa: E402
from adgt import resources  # noqa: E402
from adgt.evaluation import check_equilibrium  # noqa: E402
from adgt.state_space import JointStateGraph  # noqa: E402

# the ladder of docs/performance.md (44 k to 790 k actions, 0.5 M to 16.5 M MDP choices)
SMALL = [("er", 12, 3, 6, 1), ("grid", 4, 4, 3, 3), ("er", 15, 3, 6, 0), ("er", 10, 4, 5, 0),
         ("er", 12, 4, 6, 2), ("er", 20, 3, 6, 0)]
# for a machine with tens of GiB: 2.7 M, 4.6 M and 26 M joint actions
BIG = [("er", 15, 4, 6, 0), ("grid", 5, 5, 4, 4), ("er", 20, 4, 6, 0)]
_PAGE = os.sysconf("SC_PAGE_SIZE")


def _rss() -> int:
    with open("/proc/self/statm", encoding="ascii") as fh:
        return int(fh.read().split()[1]) * _PAGE


class _Peak:
    """Peak RSS while a phase runs, sampled by a thread."""

    def __init__(self) -> None:
        self.peak = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, _rss())
            time.sleep(0.02)

    def __enter__(self) -> _Peak:
        self.base = _rss()
        self.peak = self.base
        self._t.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, _rss())


def _model(kind: str, a: int, b: int, c: int, d: int) -> adgt.Model:
    if kind == "er":
        return adgt.random_model(a, seed=d, robots=b, ammo=c)
    from adgt.generators import grid_model

    return grid_model(a, b, seed=0, robots=c, ammo=d)


def run_one(kind: str, a: int, b: int, c: int, d: int, *, polish: bool = True) -> dict:
    if not polish:  # as for a game too large to polish: the check computes best responses
        from adgt import shapley

        shapley.POLISH_MAX_CHOICES = 0
    model = _model(kind, a, b, c, d)
    out: dict = {"instance": [kind, a, b, c, d], "polish_allowed": polish}
    with warnings.catch_warnings(), resources.memory_budget(None):
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        with _Peak() as ph:
            game = JointStateGraph.from_model(model)
        out.update(P=game.num_positions, A=game.num_actions, K=model.num_graphs,
                   ammo_levels=model.ammo + 1, build_s=time.perf_counter() - t0,
                   build_peak=ph.peak - ph.base)
        phases = resources.estimate_phases(game.num_positions, game.num_actions,
                                           num_graphs=model.num_graphs,
                                           num_robots=model.robots, num_ammo=model.ammo + 1,
                                           max_red_moves=model.num_graphs,
                                           num_nodes=model.num_nodes)
        out["estimate"] = phases
        del game
        t0 = time.perf_counter()
        with _Peak() as ph:
            sol = adgt.solve(model)
        out.update(solve_s=time.perf_counter() - t0, solve_peak=ph.peak - ph.base,
                   polished=sol.polished, base=ph.base)
        t0 = time.perf_counter()
        try:
            with _Peak() as ph:
                check_equilibrium(sol)
            out.update(check_s=time.perf_counter() - t0, check_peak=ph.peak - ph.base)
        except MemoryError:
            out.update(check_s=time.perf_counter() - t0, check_peak="MemoryError")
    out["maxrss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--big", action="store_true", help="the ladder up to 26 M actions")
    ap.add_argument("--one", nargs=5, metavar="X", help="one instance (see the docstring)")
    ap.add_argument("--limit", default="100G", help="address-space limit per instance")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per instance")
    ap.add_argument("--no-polish", action="store_true",
                    help="skip the bracket polish, so that the check computes both best "
                         "responses (the path of games above POLISH_MAX_CHOICES)")
    args = ap.parse_args()
    if args.one:
        lim = resources.parse_bytes(args.limit)
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
        kind, *nums = args.one
        print(json.dumps(run_one(kind, *map(int, nums), polish=not args.no_polish)),
              flush=True)
        return
    for inst in BIG if args.big else SMALL:
        cmd = [sys.executable, __file__, "--one", *map(str, inst), "--limit", args.limit,
               *(["--no-polish"] if args.no_polish else [])]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
            line = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else \
                json.dumps({"instance": list(inst), "error": proc.stderr.strip()[-300:]})
        except subprocess.TimeoutExpired:
            line = json.dumps({"instance": list(inst), "error": "timeout"})
        print(line, flush=True)


if __name__ == "__main__":
    main()
