"""The game in which blue does not know red's type: red's ammo (and moves) are private.

:func:`solve_typed` (what :func:`adgt.solve` calls for a model with ``red.types``) returns a
:class:`BayesResult` with a proved bracket of the value at the prior.
"""

from .result import BayesResult
from .solver import solve_typed

__all__ = ["BayesResult", "solve_typed"]
