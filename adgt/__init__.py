"""adgt: Nash equilibria of the adversarial graph-traversal game, with certified brackets.

Typical use::

    import adgt
    model = adgt.load_model("models/two-branches.yaml")
    sol = adgt.solve(model)
    sol.value(), sol.interval(), sol.strategies()
"""

import importlib
from typing import Any

from .errors import (
    AdgtError,
    ConvergenceWarning,
    ModelError,
    ModelWarning,
    OptionError,
    PolicyError,
    ResourceError,
    SolverError,
    StateError,
)

#: Where each re-exported name lives: ``adgt.<name>`` imports its module on first use
#: (:func:`__getattr__`), so that ``import adgt`` (and the command line, which imports only
#: what its command needs) does not load scipy, networkx, numba and every module up front.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "best_response": ("BestResponse", "blue_best_response", "red_best_response"),
    "evaluation": ("EquilibriumCheck", "Evaluation", "check_equilibrium", "evaluate",
                   "exploitability"),
    "convert": ("from_arrays", "from_networkx"),
    "generators": ("random_model",),
    "matrix_games": ("SOLVERS", "MatrixGameSolution", "solve_matrix_game"),
    "model": ("AUTO_DISCOUNT", "Model"),
    "policy": ("BluePolicy", "RedPolicy", "blue_from_callable", "blue_from_robot_table",
               "blue_from_table", "equilibrium_policies", "naive_policy", "red_from_callable",
               "red_from_table", "red_security_policy", "security_policy", "stay_policy"),
    "result": ("SolveResult",),
    "scenario": ("dump_model", "dumps_model", "load_model", "loads_model"),
    "sensitivities": ("Sensitivity", "sensitivity"),
    "shapley": ("METHODS", "solve"),
    "simulation": ("MonteCarloSummary", "Trajectory", "monte_carlo", "simulate"),
    "state_space": ("JointStateGraph",),
    "studies": ("Study", "StudyResult", "load_study", "run_study"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str) -> Any:
    """``adgt.solve`` & co.: import the defining module on first access (PEP 562)."""
    module = _MODULE_OF.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
        globals()[name] = value
        return value
    if not name.startswith("__"):  # a submodule (adgt.bounds), as when __init__ imported all
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF))


__version__ = "0.1.0"

__all__ = [
    "AUTO_DISCOUNT",
    "AdgtError",
    "BestResponse",
    "BluePolicy",
    "ConvergenceWarning",
    "EquilibriumCheck",
    "Evaluation",
    "JointStateGraph",
    "METHODS",
    "MatrixGameSolution",
    "Model",
    "ModelError",
    "ModelWarning",
    "MonteCarloSummary",
    "OptionError",
    "PolicyError",
    "RedPolicy",
    "ResourceError",
    "SOLVERS",
    "Sensitivity",
    "SolveResult",
    "SolverError",
    "StateError",
    "Study",
    "StudyResult",
    "Trajectory",
    "blue_best_response",
    "blue_from_callable",
    "blue_from_robot_table",
    "blue_from_table",
    "check_equilibrium",
    "dump_model",
    "dumps_model",
    "equilibrium_policies",
    "evaluate",
    "exploitability",
    "from_arrays",
    "from_networkx",
    "load_model",
    "load_study",
    "loads_model",
    "monte_carlo",
    "naive_policy",
    "random_model",
    "red_best_response",
    "red_from_callable",
    "red_from_table",
    "red_security_policy",
    "run_study",
    "security_policy",
    "sensitivity",
    "simulate",
    "solve",
    "solve_matrix_game",
    "stay_policy",
]
