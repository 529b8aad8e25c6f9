"""Exceptions and warnings raised by adgt.

Every error a user can trigger with bad input is a ``ValueError`` and an :class:`AdgtError`,
one class per kind of mistake:

* :class:`ModelError`: the scenario model is invalid; one line per problem, each naming the
  offending field, e.g. ``edges[2].weights: expected 2 weights (one per graph), got 3``;
* :class:`OptionError`: an option of a solver, analysis or command is impossible;
* :class:`StateError`: a state label ``(positions, graph, ammo)`` names no state of the game;
* :class:`PolicyError`: strategy data (a policy's arrays, table, callable or kernel) is not a
  strategy of the game.

The command line exits with status 2 for each of them.
"""

from __future__ import annotations

__all__ = [
    "AdgtError",
    "ModelError",
    "OptionError",
    "PolicyError",
    "StateError",
    "SolverError",
    "ResourceError",
    "ConvergenceWarning",
    "ModelWarning",
]


class AdgtError(Exception):
    """Base class of every exception raised on purpose by adgt."""


class ModelError(AdgtError, ValueError):
    """A scenario model is invalid.

    Attributes
    ----------
    problems : list of str
        One line per problem, each starting with the field it concerns.
    """

    def __init__(self, problems: list[str] | str, source: str | None = None) -> None:
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__("\n".join(prefix + p for p in self.problems))


class OptionError(AdgtError, ValueError):
    """An option passed to a solver or command is impossible (names the option)."""


class StateError(AdgtError, ValueError):
    """A state given by labels ``(positions, graph, ammo)`` is not a state of the game.

    Raised by :meth:`adgt.state_space.JointStateGraph.state_index` for an unknown node or
    graph, a wrong number of robots, a joint position not reachable from the start, or an
    ammo level outside ``[0, ammo]``.
    """


class PolicyError(AdgtError, ValueError):
    """Strategy data is not a stationary strategy of the game.

    Raised by :class:`~adgt.policy.BluePolicy`, :class:`~adgt.policy.RedPolicy` and their
    builders: wrong shapes, negative probabilities, probabilities that do not sum to 1, moves
    that are not edges or actions, states missing from a table.
    """


class SolverError(AdgtError, RuntimeError):
    """A matrix-game solver failed on a state and no fallback succeeded."""


class ResourceError(AdgtError, MemoryError):
    """A game would need more memory than the configured budget."""


class ConvergenceWarning(UserWarning):
    """Value iteration stopped at ``max_iter`` before the certified bracket closed."""


class ModelWarning(UserWarning):
    """A model is valid but loses a guarantee (e.g. the paper's discount condition fails)."""
