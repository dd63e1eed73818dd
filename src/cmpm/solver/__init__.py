"""Linear solvers and the quasi-static step."""

from .linear import LINEAR_SOLVERS, available_solvers, solve_linear

__all__ = ["LINEAR_SOLVERS", "available_solvers", "solve_linear"]
