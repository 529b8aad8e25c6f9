"""adgt: Nash equilibria of the adversarial graph-traversal game, with certified brackets.

Typical use::

    import adgt
    model = adgt.load_model("models/two-branches.yaml")
    sol = adgt.solve(model)
    sol.value(), sol.interval(), sol.strategies()
"""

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
from .evaluation import (
    BestResponse,
    EquilibriumCheck,
    Evaluation,
    blue_best_response,
    check_equilibrium,
    evaluate,
    exploitability,
    red_best_response,
)
from .generators import random_model
from .matrix_games import SOLVERS, MatrixGameSolution, solve_matrix_game
from .model import AUTO_DISCOUNT, Model
from .policy import (
    BluePolicy,
    RedPolicy,
    blue_from_callable,
    blue_from_robot_table,
    blue_from_table,
    equilibrium_policies,
    naive_policy,
    red_from_callable,
    red_from_table,
    red_security_policy,
    security_policy,
    stay_policy,
)
from .result import SolveResult
from .scenario import dump_model, dumps_model, load_model, loads_model
from .sensitivity import Sensitivity, sensitivity
from .shapley import METHODS, solve
from .simulate import MonteCarloSummary, Trajectory, monte_carlo, simulate
from .state_space import JointStateGraph
from .studies import Study, StudyResult, load_study, run_study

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
