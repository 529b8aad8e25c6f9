"""Time of ``adgt.sensitivity`` next to the solve it differentiates, and of the CLI command.

For each model: the solve (defaults), the sensitivity analysis without re-solving
(``directional=False``: the occupation measure, the gradients at every closure state and the
differentiability test), and ``adgt sensitivity MODEL --json`` end to end in a fresh
interpreter (start-up, solve and JSON included). Best of ``--repeat`` runs.

Run from the repository root::

    python benchmarks/bench_sensitivity.py                       # ten-nodes, bridge-and-road
    python benchmarks/bench_sensitivity.py --model models/x.yaml --repeat 5
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import adgt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append",
                    help="model file (repeatable; default ten-nodes and bridge-and-road)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    for path in args.model or ["models/ten-nodes.yaml", "models/bridge-and-road.yaml"]:
        model = adgt.load_model(path)
        solve_s, sens_s, cli_s = [], [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            sol = adgt.solve(model)
            solve_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            sens = adgt.sensitivity(sol, directional=False)
            sens_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "adgt.cli", "sensitivity", path, "--json"],
                           check=True, capture_output=True)
            cli_s.append(time.perf_counter() - t)
        print(json.dumps({"model": model.name, "states": sol.game.num_states,
                          "weights": int(sens.gradient.size), "unique": sens.unique,
                          "solve_s": round(min(solve_s), 3),
                          "sensitivity_s": round(min(sens_s), 3),
                          "cli_s": round(min(cli_s), 3)}))


if __name__ == "__main__":
    main()
