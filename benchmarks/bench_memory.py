"""Measured resident peak of each phase of ``adgt solve`` against ``adgt.resources``' estimate.

Each instance runs in a fresh subprocess under an address-space limit (``--limit``, the
``RLIMIT_AS`` of ``prlimit --as``), so that a phase that does not fit ends in a ``MemoryError``
instead of the kernel's OOM killer. The phases are those ``adgt solve`` runs by default, one
after the other in that process, each keeping what the next one needs:

``build``
    :meth:`JointStateGraph.from_model`.
``solve``
    value iteration and the final verification (``adgt.solve(model, game=game, polish=False)``).
``polish``
    the bracket polish (:func:`adgt.polish.polish_bracket`), only when ``adgt.solve`` would
    run it (at most ``POLISH_MAX_CHOICES`` choices, or any with ``--polish-all``) and not
    with ``--no-polish``.
``check``
    :func:`adgt.evaluation.check_equilibrium`, only when ``--check`` is given (``check`` when
    it computes both best responses, ``check_known`` when the polish left their values).

The peak of a phase is the process's exact resident high-water mark (``VmHWM`` of
``/proc/self/status``, reset at the start of the phase through ``/proc/self/clear_refs``), so
it includes the interpreter and everything resident from the earlier phases, which is what
:func:`adgt.resources.estimate_phases` bounds. A thread sampling the resident set every 20 ms
is the fallback where the reset is not allowed.

Run from the repository root::

    python benchmarks/bench_memory.py                      # the default ladder (small)
    python benchmarks/bench_memory.py --big                # up to 26 M joint actions
    python benchmarks/bench_memory.py --one paper 20 4 6 0 # one instance, one JSON line
    python benchmarks/bench_memory.py --calibrate          # table and suggested coefficients
    python benchmarks/bench_memory.py --fit results.jsonl  # the same from saved JSON lines

``--calibrate`` runs the ladder (``--big`` for the big one), prints a markdown table (phase,
measured peak, estimate, ratio, seconds) and, for each phase, the smallest per-unit bytes of
``adgt.resources`` that keep every measured peak below its estimate (with ``--margin``), to
paste into ``resources.py`` after a change of the solver's arrays.

    python benchmarks/bench_memory.py --cli er-p 20 4 6 0 0.9 -- --tol 1e-6
                                          # `adgt solve` itself, one JSON line per phase

Instances: ``paper N_MAX ROBOTS AMMO SEED`` (``benchmarks/instances.paper_model``), ``er
N ROBOTS AMMO SEED`` (``adgt.random_model``), ``dense N ROBOTS AMMO SEED`` (the same with
edge probability 0.65), ``er-p N ROBOTS AMMO SEED PROB`` (any edge probability: ``er-p 20 4 6
0 0.9`` has 64,556,308 joint actions, a stand-in for a 64.7 M-action game) and
``grid ROWS COLS ROBOTS AMMO`` (``adgt.generators.grid_model``).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import adgt  # noqa: E402
from adgt import resources  # noqa: E402
from adgt.state_space import JointStateGraph  # noqa: E402

# 20 to 790 k joint actions, all polished
SMALL = [("er", 6, 1, 1, 0), ("er", 12, 3, 6, 1), ("grid", 4, 4, 3, 3), ("er", 15, 3, 6, 0),
         ("er", 10, 4, 5, 0), ("er", 12, 4, 6, 2), ("er", 20, 3, 6, 0)]
# 2.4 M to 26 M joint actions (the 26 M one above POLISH_MAX_CHOICES: no polish), one at a time
BIG = [("paper", 10, 6, 3, 0), ("paper", 15, 4, 6, 0), ("paper", 20, 4, 6, 0)]
MiB = 2**20


def _hwm() -> int:
    """Resident high-water mark of this process (bytes)."""
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise OSError("no VmHWM")  # pragma: no cover - not Linux


def _rss() -> int:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise OSError("no VmRSS")  # pragma: no cover


class _Phase:
    """Resident peak and times of one phase (high-water mark reset, else a sampling thread)."""

    def __init__(self) -> None:
        try:
            with open("/proc/self/clear_refs", "w", encoding="ascii") as fh:
                fh.write("5")  # resets VmHWM to the current resident size
            self.exact = True
        except OSError:
            self.exact = False
        self.peak = _rss()
        self._stop = threading.Event()
        self._t = None if self.exact else threading.Thread(target=self._sample, daemon=True)

    def _sample(self) -> None:
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, _rss())

    def __enter__(self) -> _Phase:
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        if self._t is not None:
            self._t.start()
        return self

    def __exit__(self, *exc) -> None:
        self.wall, self.cpu = time.perf_counter() - self.t0, time.process_time() - self.c0
        if self._t is not None:
            self._stop.set()
            self._t.join()
        self.peak = _hwm() if self.exact else max(self.peak, _rss())


def _model(kind: str, a: int, b: int, c: int, d: int, prob: float | None = None) -> adgt.Model:
    if kind == "paper":
        from instances import paper_model

        return paper_model(a, b, c, d)
    if kind in ("er", "dense", "er-p"):  # dense: edge probability 0.65; er-p: the sixth field
        p = {"er": 0.5, "dense": 0.65}.get(kind, prob)
        if p is None:
            raise SystemExit("er-p N ROBOTS AMMO SEED PROB: the edge probability is missing")
        return adgt.random_model(a, seed=d, robots=b, ammo=c, edge_probability=p)
    from adgt.generators import grid_model

    return grid_model(a, b, seed=0, robots=c, ammo=d)


def _parse_instance(fields: list[str]) -> tuple:
    kind, *nums = fields
    return (kind, *(float(x) if "." in x else int(x) for x in nums))


def run_cli(inst: tuple, argv: list[str]) -> int:
    """Run ``adgt solve`` (the command line, in this process) on one instance, phase by phase.

    The functions ``adgt solve`` calls for each phase are wrapped so that each prints one JSON
    line to standard error when it ends (``{"phase": ..., "peak": ..., "wall_s": ...}``: the
    exact resident high-water mark while it ran, including everything resident before),
    so a long run shows how far it got. Phases: ``count`` (the exact count of
    :func:`adgt.resources.check_resources`), ``build``, ``count+build`` (the memory guard's
    build where it must count, :func:`adgt.resources.check_and_build`), ``solve`` (value
    iteration), ``polish``,
    ``verify`` (the final verification) and ``check`` (the equilibrium check). The budget is
    the default one unless ``ADGT_MEMORY_BUDGET`` is set.
    """
    import tempfile

    from adgt import cli, evaluation, shapley
    from adgt.scenario import dumps_model

    def wrap(owner, name: str, phase: str, *, static: bool = False) -> None:
        fn = getattr(owner, name)
        fn = fn.__func__ if static else fn

        def wrapped(*a, **kw):
            with _Phase() as ph:
                out = fn(*a, **kw)
            print(json.dumps({"phase": phase, "peak": ph.peak, "peak_MiB": ph.peak // MiB,
                              "wall_s": round(ph.wall, 2), "cpu_s": round(ph.cpu, 2),
                              "exact_peak": ph.exact}), file=sys.stderr, flush=True)
            return out

        setattr(owner, name, classmethod(wrapped) if static else wrapped)

    wrap(resources, "count_joint_game", "count")
    wrap(JointStateGraph, "from_model", "build", static=True)
    wrap(JointStateGraph, "build_until", "count+build", static=True)
    wrap(shapley, "_layered", "solve")
    wrap(shapley, "_full", "solve")
    wrap(shapley, "polish_bracket", "polish")
    wrap(shapley, "_final_verification", "verify")
    wrap(evaluation, "check_equilibrium", "check")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.yaml"
        path.write_text(dumps_model(_model(*inst)), encoding="utf-8")
        t0 = time.perf_counter()
        try:
            rc = cli.main(["solve", str(path), *argv])
        finally:
            print(json.dumps({"phase": "total", "wall_s": round(time.perf_counter() - t0, 2),
                              "cpu_s": round(time.process_time(), 2),
                              "maxrss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                              * 1024}), file=sys.stderr, flush=True)
    return rc


def run_one(inst: tuple, *, polish: bool = True, check: bool = False,
            polish_all: bool = False) -> dict:
    """Measure the phases of one instance in this process (see the module docstring)."""
    from adgt.evaluation import check_equilibrium
    from adgt.polish import polish_bracket

    model = _model(*inst)
    base = _rss()  # the interpreter with everything imported
    out: dict = {"instance": list(inst), "phases": {}}
    with warnings.catch_warnings(), resources.memory_budget(None):
        warnings.simplefilter("ignore")
        with _Phase() as ph:
            game = JointStateGraph.from_model(model)
        size = resources.check_resources(model, game=game, budget=0)
        est = size.phases
        out.update(P=game.num_positions, A=game.num_actions, K=model.num_graphs,
                   M=model.robots, ammo_levels=model.ammo + 1, N=model.num_nodes,
                   m=max(len(r) for r in model.red_moves) if model.ammo else 1,
                   choices=size.num_choices, base=base, exact_peak=ph.exact)
        out["phases"]["build"] = _record(ph, est["build"])
        with _Phase() as ph:
            sol = adgt.solve(model, game=game, polish=False)
        out["phases"]["solve"] = _record(ph, est["solve"])
        if polish and (polish_all or size.num_choices <= resources.POLISH_MAX_CHOICES):
            try:
                with _Phase() as ph:
                    sol = polish_bracket(sol, rounds=3)
                out["phases"]["polish"] = _record(ph, est["polish"])
            except MemoryError:
                out["phases"]["polish"] = {"error": "MemoryError", "estimate": est["polish"]}
        if check:  # with the polish's best responses, or computing them
            name = "check" if sol.best_response_values is None else "check_known"
            try:
                with _Phase() as ph:
                    check_equilibrium(sol)
                out["phases"][name] = _record(ph, est[name])
            except MemoryError:
                out["phases"][name] = {"error": "MemoryError", "estimate": est[name]}
    out["maxrss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return out


def _record(ph: _Phase, estimate: int) -> dict:
    return {"peak": ph.peak, "estimate": estimate, "ratio": estimate / ph.peak,
            "wall_s": round(ph.wall, 2), "cpu_s": round(ph.cpu, 2)}


def _estimates(r: dict) -> dict[str, int]:
    """The estimates of a measured row with the calibration now in ``adgt.resources``."""
    return resources.estimate_phases(r["P"], r["A"], num_graphs=r["K"], num_robots=r["M"],
                                     num_ammo=r["ammo_levels"], max_red_moves=r["m"],
                                     num_nodes=r["N"])


def table(rows: list[dict]) -> str:
    """Markdown table of measured rows (estimates with the current calibration)."""
    lines = ["| instance | P | joint actions A | phase | peak MiB | estimate MiB | ratio | "
             "wall s | CPU s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| `{' '.join(map(str, r['instance']))}` | | | {r['error'][:80]} "
                         "| | | | | |")
            continue
        est = _estimates(r)
        for name, p in r["phases"].items():
            p = {**p, "estimate": est[name]}
            if "peak" in p:
                p["ratio"] = est[name] / p["peak"]
            if "error" in p:
                lines.append(f"| `{' '.join(map(str, r['instance']))}` | {r['P']:,} | "
                             f"{r['A']:,} | {name} | {p['error']} | {p['estimate'] / MiB:,.0f} "
                             "| | | |")
                continue
            lines.append(f"| `{' '.join(map(str, r['instance']))}` | {r['P']:,} | {r['A']:,} "
                         f"| {name} | {p['peak'] / MiB:,.0f} | {p['estimate'] / MiB:,.0f} | "
                         f"{p['ratio']:.2f} | {p['wall_s']:.1f} | {p['cpu_s']:.1f} |")
    return "\n".join(lines)


def fit(rows: list[dict], margin: float = 1.1) -> dict[str, float]:
    """Smallest scale of each phase's own arrays that bounds every measured peak.

    Each phase estimate is ``what stays resident from the earlier phases + scale x the phase's
    own arrays`` (:func:`adgt.resources.estimate_phases`); the suggested scale is the largest
    ``(peak - resident) / own arrays`` over the rows, times ``margin``, and the suggested
    ``OVERHEAD_BYTES`` the largest resident size before building, times ``margin``.
    """
    need: dict[str, float] = {}
    for r in rows:
        if "error" in r:
            continue
        kw = dict(num_graphs=r["K"], num_robots=r["M"], num_ammo=r["ammo_levels"],
                  max_red_moves=r["m"], num_nodes=r["N"])
        terms = resources.phase_terms(r["P"], r["A"], **kw)
        resident = resources.estimate_phases(r["P"], r["A"], **kw,
                                             scales=dict.fromkeys(resources.SCALES, 0.0))
        need["OVERHEAD_BYTES"] = max(need.get("OVERHEAD_BYTES", 0), r["base"])
        for name, p in r["phases"].items():
            if "peak" in p:
                need[name] = max(need.get(name, 0.0), (p["peak"] - resident[name]) / terms[name])
    return {k: int(v * margin) if k == "OVERHEAD_BYTES" else round(v * margin, 2)
            for k, v in need.items()}


def _run_child(inst, args) -> dict:
    cmd = ["prlimit", f"--as={resources.parse_bytes(args.limit)}", sys.executable, __file__,
           "--one", *map(str, inst), *(["--no-polish"] if args.no_polish else []),
           *(["--check"] if args.check else []),
           *(["--polish-all"] if args.polish_all else [])]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
        if proc.stdout.strip():
            return json.loads(proc.stdout.strip().splitlines()[-1])
        return {"instance": list(inst), "error": proc.stderr.strip()[-300:]}
    except subprocess.TimeoutExpired:
        return {"instance": list(inst), "error": "timeout"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--big", action="store_true", help="the ladder up to 26 M joint actions")
    ap.add_argument("--one", nargs="+", metavar="X", help="one instance (see the docstring)")
    ap.add_argument("--cli", nargs="+", metavar="X",
                    help="run `adgt solve` on one instance in this process, one JSON line per "
                    "phase on standard error (see run_cli); options after `--` go to adgt")
    ap.add_argument("--calibrate", action="store_true",
                    help="print the markdown table and the suggested per-phase scales")
    ap.add_argument("--fit", metavar="JSONL", help="table and scales from saved JSON lines")
    ap.add_argument("--margin", type=float, default=1.1, help="safety factor of the fit")
    ap.add_argument("--limit", default="12G", help="address-space limit per instance")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per instance")
    ap.add_argument("--no-polish", action="store_true", help="skip the bracket polish")
    ap.add_argument("--check", action="store_true", help="also run the equilibrium check")
    ap.add_argument("--polish-all", action="store_true",
                    help="polish also above POLISH_MAX_CHOICES (to measure its cost there)")
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    args = ap.parse_args(argv[:argv.index("--")] if "--" in argv else argv)
    if args.cli:
        raise SystemExit(run_cli(_parse_instance(args.cli), extra))
    if args.one:
        print(json.dumps(run_one(_parse_instance(args.one), polish=not args.no_polish,
                                 check=args.check, polish_all=args.polish_all)), flush=True)
        return
    if args.fit:
        rows = [json.loads(line) for line in Path(args.fit).read_text().splitlines()
                if line.startswith("{")]
    else:
        rows = []
        for inst in BIG if args.big else SMALL:  # one at a time: the big ones take GBs
            rows.append(_run_child(inst, args))
            print(json.dumps(rows[-1]), flush=True)
    if args.calibrate or args.fit:
        print(table(rows))
        print("suggested SCALES (resources.py):", fit(rows, args.margin))


if __name__ == "__main__":
    main()
