"""fgrcl: factor graphs and FG-RCL cooperative localization, from Python.

The native module (Rust, PyO3) does the work; every call that runs in Rust releases the GIL.
Keys are strings such as ``"x2:15"`` (kind, robot, step), ``"l7"`` or plain integers.
Retractions are the framework's: right perturbations ``x * Exp(delta)`` for poses and
rotations (``Pose3`` tangent ``[omega; v]``, rotation first), addition for points and vectors.
"""

from typing import Any, Dict, Mapping, Sequence

from ._native import (
    Associator,
    Config,
    ConfigError,
    CustomFactor,
    CustomFactors,
    Factor,
    FactorGraph,
    FgrclError,
    InputError,
    Marginals,
    Pose2,
    Result,
    Pose3,
    Rot3,
    Smoother,
    SolveError,
    Solver,
    Values,
    ablate,
    associators,
    check_jacobians,
    check_registered_jacobians,
    factor_kinds,
    plugins,
    read_g2o,
    run,
    solvers,
    write_toro,
)
from ._native import write_g2o_file as write_g2o

__all__ = [
    "Associator", "Config", "ConfigError", "CustomFactor", "CustomFactors", "Factor",
    "FactorGraph", "FgrclError", "InputError", "Marginals", "Pose2", "Pose3", "Result", "Rot3",
    "Smoother", "SolveError", "Solver", "Values", "ablate", "associate", "associators",
    "check_jacobians", "check_registered_jacobians", "covariance", "diagonal", "factor_kinds",
    "huber", "information", "isotropic", "optimize", "plugins", "read_g2o", "run", "solvers",
    "write_g2o", "write_toro",
]

__version__: str = "0.1.0"


def isotropic(dim: int, sigma: float) -> Dict[str, Any]:
    """Noise model: the same sigma (residual units) for every component."""
    return {"type": "isotropic", "dim": int(dim), "sigma": float(sigma)}


def diagonal(sigmas: Sequence[float]) -> Dict[str, Any]:
    """Noise model: one sigma per residual component."""
    return {"type": "diagonal", "sigmas": [float(s) for s in sigmas]}


def covariance(matrix: Sequence[Sequence[float]]) -> Dict[str, Any]:
    """Noise model from the covariance matrix (rows)."""
    return {"type": "covariance", "matrix": [[float(x) for x in row] for row in matrix]}


def information(matrix: Sequence[Sequence[float]]) -> Dict[str, Any]:
    """Noise model from the information matrix (rows)."""
    return {"type": "information", "matrix": [[float(x) for x in row] for row in matrix]}


def huber(k: float) -> Dict[str, Any]:
    """Huber kernel with threshold k (whitened units)."""
    return {"type": "huber", "k": float(k)}


def optimize(
    graph: FactorGraph, values: Values, solver: str = "levenberg-marquardt", **settings: Any
) -> Result:
    """Optimises a copy of ``values`` with a registered solver; returns ``Result``."""
    return Solver(solver, settings).optimize(graph, values)


def associate(scan: Mapping[str, Any], method: str = "jpda", **settings: Any) -> Dict[str, Any]:
    """Associates one scan with a registered method (see ``Associator.associate``)."""
    return Associator(method, settings).associate(scan)
