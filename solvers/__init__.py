"""Neutral LP/QP problems and solver backends (installed as ``thrustalloc.solvers``)."""

from thrustalloc.solvers.problems import LP, QP, Solution, SolverStatus

__all__ = ["LP", "QP", "Solution", "SolverStatus"]
