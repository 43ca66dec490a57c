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
    Result,
    Pose2,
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

__version__: str

def isotropic(dim: int, sigma: float) -> Dict[str, Any]: ...
def diagonal(sigmas: Sequence[float]) -> Dict[str, Any]: ...
def covariance(matrix: Sequence[Sequence[float]]) -> Dict[str, Any]: ...
def information(matrix: Sequence[Sequence[float]]) -> Dict[str, Any]: ...
def huber(k: float) -> Dict[str, Any]: ...
def optimize(graph: FactorGraph, values: Values, solver: str = ..., **settings: Any) -> Result: ...
def associate(scan: Mapping[str, Any], method: str = ..., **settings: Any) -> Dict[str, Any]: ...
