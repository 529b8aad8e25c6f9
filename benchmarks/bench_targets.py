"""The speed targets of the solver, measured against each target on this machine.

Run ``python benchmarks/bench_targets.py`` (a few minutes on 2 cores): one line per row,
``row | measured | target | met``, each timing the median of ``--repeat`` runs (fresh
processes for the start-up rows), then the machine (platform, CPU count, load average).
``--large`` adds the 64.6 M-action game (``random_model(20, seed=0, robots=4, ammo=6,
edge_probability=0.9)``, minutes and several GB), run by ``adgt solve --tol 1e-6`` in a fresh
process (the equilibrium check included), with its wall time and peak memory.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
MODELS = ROOT / "models"
TWO = str(MODELS / "two-branches.yaml")
BRIDGE = str(MODELS / "bridge-and-road.yaml")  # 336 states


def _fresh(code: str) -> float:
    """Seconds a fresh interpreter running ``code`` prints on its last line."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    return float(out.stdout.strip().splitlines()[-1])


def _wall(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "adgt.cli", *argv], capture_output=True, check=False,
                   cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    return time.perf_counter() - t0


def _large_row() -> tuple[float, float]:
    """Wall seconds and peak resident MiB of ``adgt solve`` on the 64.6 M-action game."""
    import resource
    import tempfile

    import yaml

    from adgt.generators import random_spec

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "large.yaml"
        spec = random_spec(20, seed=0, robots=4, ammo=6, edge_probability=0.9)
        path.write_text(yaml.safe_dump(spec, sort_keys=False))
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "adgt.cli", "solve", str(path), "--tol", "1e-6"],
                       check=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                       stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
    return wall, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024


def _weight_ratio_family() -> tuple[int, int]:
    """How many of 15 small games with weights spanning 1e-9 to 2e9 close by default."""
    import adgt
    from adgt.generators import random_model

    closed = 0
    for seed in range(15):
        model = random_model(5, seed=seed, weights=(1e-9, 1, 1e9, 3e-9, 2e9), num_graphs=3,
                             ammo=2)
        closed += adgt.solve(model).converged
    return closed, 15


def _median(f: Callable[[], float], n: int) -> float:
    return statistics.median(f() for _ in range(n))


FIRST_SOLVE = f"""
import time, adgt
m = adgt.load_model({TWO!r})
t0 = time.perf_counter(); adgt.solve(m); t1 = time.perf_counter(); adgt.solve(m)
t2 = time.perf_counter(); print((t1 - t0) - (t2 - t1))
"""

CLI_SECONDS = f"""
import json, io, contextlib, adgt.cli
buf = io.StringIO()
with contextlib.redirect_stdout(buf):
    adgt.cli.main(['solve', {BRIDGE!r}, '--json'])
print(json.loads(buf.getvalue())['solver']['seconds'])
"""


def _in_process(model, n: int, **kw) -> float:
    import adgt

    for _ in range(2):  # warm: the kernels' first calls, the caches
        adgt.solve(model, **kw)
    return _median(lambda: _timed(lambda: adgt.solve(model, **kw)), n)


def _timed(f: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per row (default 3)")
    ap.add_argument("--large", action="store_true",
                    help="also the 64.6 M-action game (minutes, several GB)")
    args = ap.parse_args()
    n = args.repeat

    from instances import paper_model

    import adgt

    rows = []
    rows.append(("fresh `adgt solve models/two-branches.yaml`, wall",
                 _median(lambda: _wall(["solve", TWO]), n), 0.4))
    rows.append(("first adgt.solve in a process minus a warm one (two-branches)",
                 _median(lambda: _fresh(FIRST_SOLVE), n), 0.15))
    rows.append(("336-state game, solver.seconds from a fresh CLI",
                 _median(lambda: _fresh(CLI_SECONDS), n), 0.05))
    bridge = adgt.load_model(BRIDGE)
    rows.append(("336-state game, in-process, kernels as Python (a fresh process's first "
                 "0.8 s)", _in_process(bridge, n), None))
    import numba  # noqa: F401  (a warm process: the compiled kernels, as after the switch)

    rows.append(("336-state game, in-process, warm, compiled", _in_process(bridge, n), 0.02))
    paper = paper_model(10, 4, 5)
    rows.append(("paper (10, 4, 5), in-process, warm, default tol", _in_process(paper, n), 0.3))
    rows.append(("paper (10, 4, 5), in-process, warm, polish='full' (no target: the cost "
                 "of --tight)", _in_process(paper, n, polish="full"), None))
    sweeps = adgt.solve(paper).num_iter
    rows.append(("paper (10, 4, 5), value-iteration sweeps (no target)", float(sweeps), None))
    from adgt.generators import grid_model

    grid = grid_model(10, 10, seed=0, robots=2, ammo=3)
    rows.append(("10x10 road grid, M = 2, alpha = 3, in-process, warm (no target)",
                 _in_process(grid, 1), None))
    rows.append(("10x10 road grid, value-iteration sweeps (no target)",
                 float(adgt.solve(grid).num_iter), None))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        free = adgt.load_model(TWO).with_(wait_cost=0, discount=1 - 1e-12)
        sol = adgt.solve(free)
        rows.append((f"wait_cost 0, discount 1 - 1e-12: converged {sol.converged}, "
                     f"bracket {list(sol.interval())}, sweeps", float(sol.num_iter), None))
        near = adgt.solve(adgt.load_model(TWO).with_(wait_cost=1e-9, discount=1))
        rows.append((f"gamma = 1, wait 1e-9: converged {near.converged}, relative gap",
                     near.gap, None))
        closed, total = _weight_ratio_family()
        rows.append((f"weights 1e-9..2e9 (15 games, 5 nodes): closed of {total}",
                     float(closed), None))
    if args.large:
        wall, peak = _large_row()
        rows.append(("64.6 M-action game, `adgt solve` wall", wall, 150.0))
        rows.append(("64.6 M-action game, peak resident MiB (target 3 GB)", peak, None))

    width = max(len(r[0]) for r in rows)
    for name, got, target in rows:
        if target is None:
            print(f"{name:<{width}} | {got:8.3g}   |")
        else:
            print(f"{name:<{width}} | {got:8.3f} s | <= {target} s | "
                  f"{'met' if got <= target else 'NOT met'}")
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("n/a",)
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, Python {platform.python_version()}, load average "
          f"{', '.join(f'{x:.1f}' for x in load)} (medians of {n})")


if __name__ == "__main__":
    main()
