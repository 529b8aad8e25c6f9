"""Benchmark of the typed game (blue does not know red's ammo) against its targets.

Rows (each a fresh solve in this process, after one warm-up solve of a small model so that
the compiled kernels are loaded; the time includes the full-information solves and the exact
cross-evaluations of every type):

* ``models/ten-nodes.yaml`` with two types, ammo 1 and ammo 5 with probability 1/2 each,
  closed to 1e-4 relative: target 60 s;
* the paper-size class, ``random_model(10, robots=4, ammo=5)`` (``--seeds`` of them, default
  seed 0), with three types (ammo 1, 3, 5; probabilities 0.3, 0.4, 0.3), closed to 1e-4:
  target 5 minutes each (the search stops there, and the row shows the bracket reached);
* the acyclic oracle family of ``tests/bayes_games.py`` at the default tolerance: target
  under a second each;
* the growth with the number of types: ten-nodes with 1..4 types.

Run: ``python benchmarks/bench_typed.py`` (``--quick`` for the ten-nodes row and the family).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import yaml

import adgt

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def typed(spec: dict, ammo: list[int], probs: list[float]) -> adgt.Model:
    spec = dict(spec)
    spec["red"] = {"moves": (spec.get("red") or {}).get("moves", "complete"),
                   "types": [{"name": f"ammo{a}", "probability": p, "ammo": a}
                             for a, p in zip(ammo, probs, strict=True)]}
    return adgt.Model.from_dict(spec)


def timed(model: adgt.Model, tol: float, limit: float | None = None) -> tuple[float, object]:
    from adgt.bayes import solve_typed

    t = time.perf_counter()
    r = solve_typed(model, tol=tol, time_limit=limit)
    return time.perf_counter() - t, r


def row(name: str, secs: float, r, target: float) -> None:
    lo, up = r.interval()
    print(f"| {name} | {secs:.2f} s | [{lo!r}, {up!r}] | {r.converged} | {r.num_iter} | "
          f"{r.stats['linear_programs']} | {target:g} s | {'yes' if secs <= target else 'no'} |",
          flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, default=1, help="paper-size games (default 1)")
    args = ap.parse_args()
    print(f"machine: {platform.platform()}, {os.cpu_count()} cores, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    adgt.solve(adgt.load_model(ROOT / "models" / "unknown-ammo.yaml"))  # warm-up
    print("| game | time | bracket | closed | trials | LPs | target | met |")
    print("|---|---|---|---|---|---|---|---|")
    ten = yaml.safe_load((ROOT / "models" / "ten-nodes.yaml").read_text())
    secs, r = timed(typed(ten, [1, 5], [0.5, 0.5]), 1e-4)
    row("ten-nodes, ammo 1 or 5 (1/2 each)", secs, r, 60)
    import bayes_games

    times = []
    for spec in bayes_games.family():
        t, _ = timed(adgt.Model.from_dict(spec), 1e-7)
        times.append(t)
    print(f"| oracle family (32 games) | max {max(times):.3f} s, median "
          f"{sorted(times)[len(times) // 2]:.3f} s | | | | | 1 s | "
          f"{'yes' if max(times) <= 1 else 'no'} |")
    if args.quick:
        return
    for ammo in ([5], [1, 5], [1, 3, 5], [0, 1, 3, 5]):
        probs = [1 / len(ammo)] * len(ammo)
        probs[-1] = 1 - sum(probs[:-1])
        secs, r = timed(typed(ten, ammo, probs), 1e-4, 300)
        row(f"ten-nodes, {len(ammo)} type(s) {ammo}", secs, r, 300)
    for seed in range(args.seeds):
        m = adgt.random_model(10, seed=seed, robots=4, ammo=5)
        secs, r = timed(typed(m.spec, [1, 3, 5], [0.3, 0.4, 0.3]), 1e-4, 300)
        row(f"(10, 4, 5) seed {seed}, ammo 1/3/5", secs, r, 300)


if __name__ == "__main__":
    main()
