"""Size and build time of the equilibrium explorer page (``adgt report``).

    python benchmarks/bench_report.py

For models/ten-nodes.yaml and the paper-size game (``paper_model(10, 4, 5)``, solved to
``tol=1e-6``): the page with the states reachable under the equilibrium (the default) and
with every state (``all_states=True``). Prints one line per page: embedded states, bytes,
seconds to build the page (the solve excluded; the strategy comparison included).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from instances import paper_model  # noqa: E402

import adgt  # noqa: E402
from adgt.explorer import page_data, page_html  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Measure and print."""
    games = [("ten-nodes", adgt.load_model(ROOT / "models" / "ten-nodes.yaml"), 1e-7),
             ("paper-size (10, 4, 5)", paper_model(10, 4, 5), 1e-6)]
    with tempfile.TemporaryDirectory() as tmp:
        for name, model, tol in games:
            sol = adgt.solve(model, tol=tol)
            for all_states in (False, True):
                t0 = time.perf_counter()
                data = page_data(sol, all_states=all_states)
                text = page_html(data)
                out = Path(tmp) / "page.html"
                out.write_text(text, encoding="utf-8")
                dt = time.perf_counter() - t0
                c = data["counts"]
                print(f"{name:22s} {'all states' if all_states else 'reachable':10s} "
                      f"{c['embedded']:6d} of {c['total']:6d} states  "
                      f"{out.stat().st_size:9d} bytes  {dt:5.2f} s")


if __name__ == "__main__":
    main()
