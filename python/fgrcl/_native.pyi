"""Type stubs of the native module (the docstrings are the Rust doc comments)."""

from os import PathLike
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, TypeAlias, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "Associator",
    "Config",
    "ConfigError",
    "CustomFactor",
    "CustomFactors",
    "Factor",
    "FactorGraph",
    "FgrclError",
    "InputError",
    "Marginals",
    "Pose2",
    "Pose3",
    "Result",
    "Rot3",
    "Smoother",
    "SolveError",
    "Solver",
    "Values",
    "ablate",
    "associators",
    "check_jacobians",
    "check_registered_jacobians",
    "factor_kinds",
    "plugins",
    "read_g2o",
    "run",
    "solvers",
    "write_g2o_file",
    "write_toro",
]

_KeyLike: TypeAlias = Union[str, int]
_Variable: TypeAlias = Union["Pose2", "Pose3", "Rot3", np.ndarray]

class FgrclError(Exception):
    """Every error of the fgrcl package (the message is the command line's)."""
class ConfigError(FgrclError):
    """A configuration, a setting or an argument was refused (the message names its path)."""
class InputError(FgrclError):
    """A file or a measurement was refused (the message names the file and line or the field)."""
class SolveError(FgrclError):
    """A solve, smoother update or marginal covariance failed."""

@final
class Pose2:
    """A planar pose `(x, y, θ)`: rotation by θ then translation."""
    def __new__(cls, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> Pose2: ...
    @staticmethod
    def exp(xi: npt.ArrayLike) -> Pose2:
        """`Exp(ξ)`."""
    @staticmethod
    def from_matrix(m: npt.ArrayLike) -> Pose2:
        """From a 3×3 homogeneous matrix."""
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def theta(self) -> float: ...
    def translation(self) -> np.ndarray: ...
    def vector(self) -> np.ndarray:
        """`[x, y, θ]`."""
    def matrix(self) -> np.ndarray:
        """The 3×3 homogeneous matrix."""
    def compose(self, other: Pose2) -> Pose2:
        """`self · other`."""
    def __mul__(self, other: Pose2, /) -> Pose2: ...
    def __rmul__(self, other: object, /) -> Any: ...
    def inverse(self) -> Pose2: ...
    def between(self, other: Pose2) -> Pose2:
        """`self⁻¹ · other`."""
    def log(self) -> np.ndarray:
        """`Log(self)`."""
    def retract(self, delta: npt.ArrayLike) -> Pose2:
        """`self · Exp(δ)`."""
    def local(self, other: Pose2) -> np.ndarray:
        """`Log(self⁻¹ · other)`, so that `self.retract(self.local(other)) == other`."""
    def transform_from(self, p: npt.ArrayLike) -> np.ndarray:
        """`R p + t`."""
    def transform_to(self, p: npt.ArrayLike) -> np.ndarray:
        """`Rᵀ (p − t)`."""

@final
class Rot3:
    """A 3-D rotation (a unit quaternion inside)."""
    def __new__(cls, matrix: Optional[npt.ArrayLike] = None) -> Rot3: ...
    @staticmethod
    def from_quaternion(w: float, x: float, y: float, z: float) -> Rot3:
        """From a unit quaternion `w, x, y, z` (normalised; zero refused)."""
    @staticmethod
    def rpy(roll: float, pitch: float, yaw: float) -> Rot3:
        """`Rz(yaw) Ry(pitch) Rx(roll)`."""
    @staticmethod
    def exp(xi: npt.ArrayLike) -> Rot3:
        """`Exp(ξ)`."""
    def quaternion(self) -> np.ndarray:
        """`[w, x, y, z]`."""
    def matrix(self) -> np.ndarray: ...
    def compose(self, other: Rot3) -> Rot3:
        """`self · other`."""
    def __mul__(self, other: Rot3, /) -> Rot3: ...
    def __rmul__(self, other: object, /) -> Any: ...
    def inverse(self) -> Rot3: ...
    def between(self, other: Rot3) -> Rot3:
        """`self⁻¹ · other`."""
    def log(self) -> np.ndarray:
        """`Log(self)`."""
    def retract(self, delta: npt.ArrayLike) -> Rot3:
        """`self · Exp(δ)`."""
    def local(self, other: Rot3) -> np.ndarray:
        """`Log(self⁻¹ · other)`, so that `self.retract(self.local(other)) == other`."""
    def rotate(self, v: npt.ArrayLike) -> np.ndarray:
        """`R v`."""
    def unrotate(self, v: npt.ArrayLike) -> np.ndarray:
        """`Rᵀ v`."""

@final
class Pose3:
    """A 3-D pose `(R, t)`: `x ↦ R x + t`."""
    def __new__(cls, rotation: Optional[Union[Rot3, npt.ArrayLike]] = None, translation: Optional[npt.ArrayLike] = None) -> Pose3: ...
    @staticmethod
    def from_matrix(m: npt.ArrayLike) -> Pose3:
        """From a 4×4 homogeneous matrix."""
    @staticmethod
    def exp(xi: npt.ArrayLike) -> Pose3:
        """`Exp(ξ)`."""
    def rotation(self) -> Rot3: ...
    def translation(self) -> np.ndarray: ...
    def matrix(self) -> np.ndarray:
        """The 4×4 homogeneous matrix."""
    def compose(self, other: Pose3) -> Pose3:
        """`self · other`."""
    def __mul__(self, other: Pose3, /) -> Pose3: ...
    def __rmul__(self, other: object, /) -> Any: ...
    def inverse(self) -> Pose3: ...
    def between(self, other: Pose3) -> Pose3:
        """`self⁻¹ · other`."""
    def log(self) -> np.ndarray:
        """`Log(self)`."""
    def retract(self, delta: npt.ArrayLike) -> Pose3:
        """`self · Exp(δ)`."""
    def local(self, other: Pose3) -> np.ndarray:
        """`Log(self⁻¹ · other)`, so that `self.retract(self.local(other)) == other`."""
    def transform_from(self, p: npt.ArrayLike) -> np.ndarray:
        """`R p + t`."""
    def transform_to(self, p: npt.ArrayLike) -> np.ndarray:
        """`Rᵀ (p − t)`."""

@final
class Values:
    """The estimate of every variable."""
    def __new__(cls, items: Optional[Mapping[_KeyLike, Any]] = None) -> Values: ...
    def insert(self, key: _KeyLike, value: Any, kind: Optional[str] = None) -> None:
        """Adds a variable; a key that already has one is refused."""
    def update(self, key: _KeyLike, value: Any, kind: Optional[str] = None) -> None:
        """Sets (adds or replaces) a variable."""
    def __setitem__(self, key: _KeyLike, value: Any, /) -> None: ...
    def __getitem__(self, key: _KeyLike, /) -> _Variable: ...
    def __delitem__(self, key: _KeyLike, /) -> None: ...
    def __contains__(self, key: _KeyLike, /) -> bool: ...
    def __len__(self) -> int: ...
    def keys(self) -> List[str]:
        """The keys, sorted, as strings."""
    def items(self) -> List[Tuple[str, _Variable]]:
        """`(key, value)` pairs in key order."""
    def dim(self, key: _KeyLike) -> int:
        """The tangent dimension of a key's variable."""
    def kind(self, key: _KeyLike) -> str:
        """The variable's kind: `pose2`, `pose3`, `rot3`, `point2`, `point3` or `vector`."""
    def retract(self, key: _KeyLike, delta: npt.ArrayLike) -> Values:
        """A copy with `key ⊕ delta` (the canonical retraction)."""
    def positions(self, kind: Optional[str] = None) -> np.ndarray:
        """The positions of the poses and points (2-D or 3-D) in key order, an `N × 2` or `N × 3`
        array; `kind` picks the variables (`pose2`, `pose3`, `point2`, `point3`; default: the
        kind of the first key).
        """
    def copy(self) -> Values: ...

@final
class Factor:
    """One factor of a registered kind (or a custom Python factor)."""
    def __new__(cls, kind: str, keys: Sequence[_KeyLike], config: Optional[Mapping[str, Any]] = None, **measurement: Any) -> Factor: ...
    @property
    def kind(self) -> str: ...
    @property
    def keys(self) -> List[str]: ...
    @property
    def dim(self) -> int:
        """Residual dimension."""
    @property
    def weight(self) -> float: ...
    def error(self, values: Values) -> float:
        """The cost `w ρ(‖W r‖)` at `values`."""
    def residual(self, values: Values) -> np.ndarray:
        """The unwhitened residual `r(x)`."""
    def jacobians(self, values: Values) -> Tuple[np.ndarray, List[np.ndarray]]:
        """`(r, [J_1, ..., J_k])`: the unwhitened residual and the Jacobian block of each key
        with respect to its canonical retraction.
        """
    def linearize(self, values: Values) -> Tuple[np.ndarray, List[np.ndarray], float]:
        """`(b, [A_1, ..., A_k], cost)`: the whitened, weighted residual and Jacobian blocks
        (what the solvers assemble) and the cost.
        """
    def to_dict(self) -> Dict[str, Any]:
        """The factor's JSON form (as in a saved graph)."""

@final
class CustomFactors:
    """`N` custom factors sharing one vectorised Python function (see the module doc)."""
    def __new__(cls, keys: Sequence[Sequence[_KeyLike]], dim: int, func: Callable[..., Any], noise: Optional[Mapping[str, Any]] = None, data: Optional[npt.ArrayLike] = None, jacobians: bool = False, robust: Optional[Mapping[str, Any]] = None, name: str = "custom") -> CustomFactors: ...
    def __len__(self) -> int: ...
    def __getitem__(self, i: int, /) -> Factor: ...
    @property
    def calls(self) -> int:
        """Python calls made so far."""

def CustomFactor(keys: Sequence[_KeyLike], dim: int, func: Callable[..., Any], noise: Optional[Mapping[str, Any]] = None, data: Optional[npt.ArrayLike] = None, jacobians: bool = False, robust: Optional[Mapping[str, Any]] = None, name: str = "custom") -> Factor:
    """One custom factor: `func(x, data)` gets one array per key (no leading axis) and returns
    the residual `(dim,)`, or `(r, [J_1, ..., J_k])` with `jacobians=True`.
    """

@final
class FactorGraph:
    """A factor graph."""
    def __new__(cls) -> FactorGraph: ...
    def add(self, factor: Union[Factor, CustomFactors, Sequence[Union[Factor, CustomFactors]]]) -> Union[int, List[int]]:
        """Adds a `Factor`, a `CustomFactors` batch or a list of them; returns the new factor ids
        (one int for a single `Factor`).
        """
    def remove(self, id: int) -> Optional[Factor]:
        """Removes a factor by id; returns it, or `None` when there is none."""
    def __len__(self) -> int: ...
    def __getitem__(self, id: int, /) -> Factor: ...
    def ids(self) -> List[int]:
        """The factors' ids in insertion order."""
    def error(self, values: Values) -> float:
        """`Σ w ρ(‖W r‖)` at `values`."""
    def linearize(self, values: Values) -> Dict[str, Any]:
        """Linearises every factor at `values` (what a solver does once per iteration):
        `{"cost", "b", "rows", "cols", "data", "keys", "offsets", "shape"}`, the whitened
        Jacobian `A` in coordinate form (`scipy.sparse.coo_matrix((data, (rows, cols)),
        shape)`), columns ordered by key (`offsets[i]` the first column of `keys[i]`), and `b`
        the whitened residual, so that the Gauss-Newton step solves `min ‖A δ + b‖`.
        """
    def to_json(self, values: Values) -> str:
        """The graph and `values` as versioned JSON text (`fgrcl graph` and the solvers read it)."""
    @staticmethod
    def from_json(text: str) -> Tuple[FactorGraph, Values]:
        """`(graph, values)` from the versioned JSON text."""
    def add_gauge_prior(self, values: Values, chart: str = "se3") -> Optional[str]:
        """Adds the gauge prior `fgrcl solve` adds to a graph without priors (on the smallest key:
        σ 1e-3 rad / 1e-2 m in 3-D, (1e-3 m, 1e-3 m, 1e-4 rad) in 2-D); returns the key.
        """

def check_jacobians(factor: Factor, values: Values, tolerance: float = 1e-6, step: Optional[float] = None) -> Dict[str, Any]:
    """Compares a factor's Jacobians with central differences on its manifold at `values`;
    returns `{"kind", "residual_dim", "blocks": [...], "max_rel_error", "tolerance", "passed"}`.
    """
def check_registered_jacobians(cases: int = 64, seed: int = 0, kind: Optional[str] = None) -> List[Dict[str, Any]]:
    """Checks every registered factor kind's Jacobians on `cases` random cases each (as `fgrcl
    check-jacobians --json`): `[{"kind", "cases", "max_rel_error"}, ...]`.
    """

@final
class Result:
    """A solver's result: the optimised values and the report."""
    @property
    def values(self) -> Values: ...
    @property
    def report(self) -> Dict[str, Any]:
        """The report as a dict: `solver`, `size`, `initial_cost`, `final_cost`, `iterations`,
        `history`, `times`, `solve_seconds`, `termination`, `symbolic_reused`, `warnings`.
        """
    @property
    def initial_cost(self) -> float: ...
    @property
    def final_cost(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def termination(self) -> str: ...

@final
class Solver:
    """A registered solver (`fgrcl.solvers()`), configured once and reused: the symbolic
    factorisation is kept between calls on graphs of one pattern.
    """
    def __new__(cls, name: str = "levenberg-marquardt", settings: Optional[Mapping[str, Any]] = None, **kwargs: Any) -> Solver: ...
    @property
    def name(self) -> str: ...
    def optimize(self, graph: FactorGraph, values: Values) -> Result:
        """Optimises a copy of `values`; returns `Result(values, report)`."""

@final
class Marginals:
    """Marginal covariances at `values`, in the framework's tangent coordinates."""
    def __new__(cls, graph: FactorGraph, values: Values) -> Marginals: ...
    def covariance(self, key: _KeyLike) -> np.ndarray:
        """The `d × d` covariance of one key."""
    def joint_covariance(self, keys: Sequence[_KeyLike]) -> np.ndarray:
        """The joint covariance of several keys, blocks in the given order."""

@final
class Smoother:
    """A fixed-lag smoother behind the framework's one smoother interface: `"batch"` (re-solved
    window with Schur-complement marginalisation) or `"incremental"` (kept factorised).
    """
    def __new__(cls, kind: str = "incremental", lag: int = 10, solver: str = "levenberg-marquardt", settings: Optional[Mapping[str, Any]] = None, marginalize: bool = True) -> Smoother: ...
    @property
    def kind(self) -> str: ...
    @property
    def lag(self) -> int: ...
    @property
    def newest(self) -> Optional[int]:
        """The newest step, or `None` before the first."""
    def values(self) -> Values:
        """A copy of the window's estimate."""
    def update(self, values: Union[Values, Mapping[_KeyLike, Any]], factors: Union[Factor, CustomFactors, Sequence[Union[Factor, CustomFactors]]]) -> Dict[str, Any]:
        """Adds one step after the newest (its new variables with initial values, as `Values` or
        a dict, and its new factors), moves the window and solves; returns the step's summary
        (`seconds`, `iterations`, `relinearized`, `refactored`, `marginalized` steps, `rejected`).
        """
    def insert(self, step: int, values: Union[Values, Mapping[_KeyLike, Any]], factors: Union[Factor, CustomFactors, Sequence[Union[Factor, CustomFactors]]]) -> None:
        """Adds variables of `step` (possibly older than the newest) and factors, without solving."""
    def advance(self, newest: int) -> None:
        """Marginalises every step older than `newest + 1 − lag`."""
    def solve(self) -> None:
        """Solves the window in place."""
    def joint_covariance(self, keys: Sequence[_KeyLike]) -> np.ndarray:
        """The joint marginal covariance of keys of the window."""

@final
class Config:
    """A validated FG-RCL configuration (`fgrcl config --default` prints every field)."""
    @staticmethod
    def default(sets: Optional[Sequence[str]] = None) -> Config:
        """The built-in default (the simulation of the paper's experiment), with `sets`
        (`"association.method=gnn"`, as `--set`).
        """
    @staticmethod
    def from_toml(text: str, sets: Optional[Sequence[str]] = None) -> Config:
        """From TOML text."""
    @staticmethod
    def from_file(path: Union[str, PathLike], sets: Optional[Sequence[str]] = None) -> Config:
        """From a TOML file (relative dataset paths resolved against its folder)."""
    @staticmethod
    def from_dict(d: Mapping[str, Any], sets: Optional[Sequence[str]] = None) -> Config:
        """From a dict of the TOML's tables (`{"association": {"method": "gnn"}, ...}`); what it
        leaves out keeps the default.
        """
    def with_sets(self, sets: Sequence[str]) -> Config:
        """A copy with `path=value` overrides."""
    def to_toml(self) -> str: ...
    def to_dict(self) -> Dict[str, Any]: ...
    @property
    def seed(self) -> int: ...
    @property
    def robots(self) -> int: ...

@final
class Associator:
    """A configured association method (`fgrcl.associators()`)."""
    def __new__(cls, method: str = "jpda", settings: Optional[Mapping[str, Any]] = None) -> Associator: ...
    def associate(self, scan: Mapping[str, Any]) -> Dict[str, Any]:
        """One scan (a dict as `fgrcl assoc` reads: `targets` with `zhat` and `S`, `detections`,
        `p_d`, `p_g`, `clutter_density`, ...) in; `{"beta", "beta0", "targets", ...}` out, with
        `beta` a numpy array (detections × targets).
        """

def run(config: Optional[Config] = None, out: Optional[Union[str, PathLike]] = None, robot_threads: int = 2, runs: bool = True) -> Dict[str, Any]:
    """One configuration, one seed, as `fgrcl run`."""
def ablate(config: Optional[Config] = None, cases: Optional[Union[Mapping[str, Union[str, Sequence[str]]], Sequence[str]]] = None, vary: Optional[Sequence[str]] = None, seeds: int = 2, threads: int = 2, robot_threads: int = 1, out: Optional[Union[str, PathLike]] = None, paper_cases: bool = False, table1: bool = False, runs: bool = False) -> Dict[str, Any]:
    """Runs cases over seeds, as `fgrcl ablate` (the same case syntax, checks and outputs)."""
def read_g2o(path: Union[str, PathLike], chart: str = "se3", toro3_info: str = "pose") -> Tuple[FactorGraph, Values, Dict[str, Any]]:
    """Reads a g2o or TORO pose graph: `(graph, values, summary)`."""
def write_g2o_file(path: Union[str, PathLike], graph: FactorGraph, values: Values) -> None:
    """Writes a pose graph as g2o."""
def write_toro(path: Union[str, PathLike], graph: FactorGraph, values: Values, toro3_info: str = "pose") -> None:
    """Writes a pose graph as TORO (`VERTEX2`/`EDGE2`, `VERTEX3`/`EDGE3` with the information in
    the order `toro3_info` names: `pose`, TORO's, or `gtsam`, rotation first).
    """
def plugins() -> Dict[str, Any]:
    """The registry listing of `fgrcl plugins --json`: factors, associators, solvers,
    constraints and sources with their descriptions, defaults and documented fields.
    """
def factor_kinds() -> List[Dict[str, Any]]:
    """Every registered factor kind: name, description, default config, config and measurement
    fields (as `fgrcl plugins --json`).
    """
def solvers() -> List[Dict[str, Any]]:
    """Every registered solver with its settings."""
def associators() -> List[Dict[str, Any]]:
    """Every registered association method with its settings."""
