"""Random instances for the benchmarks: the paper's generator, :func:`adgt.generators.random_model`.

``paper_model(n_max, robots, ammo, seed)`` is ``random_model`` in the benchmarks' argument
order (the paper's construction, Sec. V-B: see :mod:`adgt.generators`), named
``paper-n{n_max}-m{robots}-a{ammo}-s{seed}``.
"""

from __future__ import annotations

from adgt.generators import random_model
from adgt.model import Model

__all__ = ["paper_model"]


def paper_model(n_max: int, robots: int = 1, ammo: int = 3, seed: int = 0, *,
                num_graphs: int = 3, discount: float | str = "auto") -> Model:
    """The paper's random game with ``n_max`` candidate nodes.

    Parameters
    ----------
    n_max : int
        Number of candidate nodes before pruning.
    robots, ammo : int
        Number of blue robots M and red's ammo.
    seed : int
        Seed of the draws.
    num_graphs : int
        K; the weights of an edge are a random permutation of ``2, 4, ..., 2**num_graphs``.
    discount : float or "auto"
        Discount factor.

    Returns
    -------
    Model
    """
    return random_model(n_max, seed=seed, robots=robots, ammo=ammo, num_graphs=num_graphs,
                        weights=tuple(2 ** (i + 1) for i in range(num_graphs)),
                        discount=discount, name=f"paper-n{n_max}-m{robots}-a{ammo}-s{seed}")
