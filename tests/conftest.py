"""Shared fixtures: the hand-solved reference model and a tiny random-model factory; the
Hypothesis profiles.

Profiles: ``ci`` runs every property test with its full example count, ``dev`` with a tenth
of it, for a quick local run. ``HYPOTHESIS_PROFILE`` names the profile; without it, ``ci``
when ``CI`` is set (to anything but ``false``/``0``), ``dev`` otherwise.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings
from scipy.optimize import linprog

import adgt

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"

#: Examples per property test under ``ci``: Hypothesis's default (tests that set their own
#: count pass it through :func:`examples`).
CI_EXAMPLES = 100
settings.register_profile("ci", max_examples=CI_EXAMPLES)
settings.register_profile("dev", max_examples=CI_EXAMPLES // 10)
_ci = os.environ.get("CI", "").strip().lower() not in ("", "false", "0")
PROFILE = os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if _ci else "dev")
if PROFILE not in ("ci", "dev"):
    raise pytest.UsageError(f"HYPOTHESIS_PROFILE: expected 'ci' or 'dev', got {PROFILE!r}")
settings.load_profile(PROFILE)


def examples(n: int) -> int:
    """A property test's example count under the loaded profile: ``n`` under ``ci``, a tenth
    of it (at least 2) under ``dev``."""
    return n if PROFILE == "ci" else max(2, n * settings.default.max_examples // CI_EXAMPLES)


@pytest.fixture
def two_branches() -> adgt.Model:
    return adgt.load_model(MODELS / "two-branches.yaml")


def tiny_random_model(n: int, seed: int, *, K: int = 2, ammo: int = 1, robots: int = 1,
                      discount: float | str = 1.0, p_edge: float = 0.5) -> adgt.Model:
    """A small random model: a chain 0->1->...->n-1 (goal n-1) plus random extra edges.

    Weights on each edge are a random permutation of (2, 4, 8)[:K]-like values; waiting costs 1.
    """
    rng = np.random.default_rng(seed)
    base = np.array([2.0, 4.0, 8.0, 3.0][:K]) if K <= 4 else rng.integers(1, 9, K)
    edges = []
    for i in range(n):
        for j in range(n):
            if i == j or i == n - 1:
                continue
            if j == i + 1 or rng.random() < p_edge:
                edges.append({"from": i, "to": j, "weights": rng.permutation(base).tolist()})
    return adgt.Model.from_dict({
        "name": f"tiny-{n}-{seed}", "goal": n - 1, "graphs": [f"g{k + 1}" for k in range(K)],
        "edges": edges, "wait_cost": 1, "red": {"ammo": ammo}, "robots": robots,
        "start": {"positions": [0]}, "discount": discount,
    })


@pytest.fixture
def random_model():
    return tiny_random_model


def lp_value(Q: np.ndarray) -> float:
    """Value of the matrix game (red rows max, blue columns min) by scipy's HiGHS on blue's LP.

    Independent of adgt: min v s.t. Q y <= v, sum y = 1, y >= 0, variables (y, v).
    """
    m, n = Q.shape
    c = np.r_[np.zeros(n), 1.0]
    res = linprog(c, A_ub=np.c_[Q, -np.ones(m)], b_ub=np.zeros(m),
                  A_eq=np.r_[np.ones(n), 0.0][None, :], b_eq=[1.0],
                  bounds=[(0, None)] * n + [(None, None)], method="highs")
    assert res.status == 0
    return float(res.x[-1])
