"""Regenerate the pictures under docs/images/ (run from the repository root).

    python docs/make_figures.py

Every picture is drawn by :mod:`adgt.plots` from a model in ``models/``; layouts are
deterministic, and sampled plays use fixed seeds, so rerunning gives the same pictures
(up to the solver's choice among equal-value equilibria).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

import adgt  # noqa: E402
from adgt.plots import draw_model, draw_policy, draw_trajectory, save_figure  # noqa: E402
from adgt.policy import equilibrium_policies  # noqa: E402
from adgt.simulation import simulate  # noqa: E402

OUT = Path("docs/images")
DPI = 80


def _play(sol: adgt.SolveResult, seed: int):
    blue, red = equilibrium_policies(sol)
    return simulate(sol.game, blue, red, seed=seed)


def main() -> None:
    """Draw every picture the docs show."""
    OUT.mkdir(parents=True, exist_ok=True)
    for name in ("two-branches", "mixing-with-waiting", "coordination", "bridge-and-road",
                 "ten-nodes"):
        model = adgt.load_model(f"models/{name}.yaml")
        save_figure(draw_model(model), str(OUT / f"{name}-model.png"), dpi=DPI)
        sol = adgt.solve(model)
        save_figure(draw_policy(sol), str(OUT / f"{name}-policy.png"), dpi=DPI)
        if name in ("coordination", "bridge-and-road", "ten-nodes"):
            seed = {"coordination": 0, "bridge-and-road": 0, "ten-nodes": 1}[name]
            save_figure(draw_trajectory(model, _play(sol, seed)),
                        str(OUT / f"{name}-trajectory.png"), dpi=DPI)
    mixing = adgt.solve(adgt.load_model("models/mixing-with-waiting.yaml"))
    save_figure(draw_policy(mixing, ([1], "g2", 1)), str(OUT / "mixing-with-waiting-policy-g2.png"),
                dpi=DPI)

    # the tutorial's sensitivity study
    base = adgt.load_model("models/coordination.yaml")
    fig, ax = plt.subplots(figsize=(5, 3.2), layout="constrained")
    for robots in (1, 2):
        per_robot = [adgt.solve(base.with_(robots=robots, ammo=a)).value() / robots
                     for a in range(4)]
        ax.plot(range(4), per_robot, marker="o", label=f"{robots} robot(s)")
    ax.set_xlabel("red's ammo")
    ax.set_ylabel("value per robot")
    ax.set_xticks(range(4))
    ax.legend()
    save_figure(fig, str(OUT / "coordination-sensitivity.png"), dpi=DPI)


if __name__ == "__main__":
    main()
