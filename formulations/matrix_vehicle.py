"""The 3-DOF matrix vehicle: ``M nu' + C(nu) nu + D(nu) nu = B f`` in the horizontal plane.

Conventions: ``nu = [u, v, r]`` (m/s, m/s, rad/s) in the body frame, ``f`` the vehicle's own
``k`` inputs (1 <= k <= 3; their names and units are the vehicle's: forces in N, moments in
N m, or fractions of them).

- ``M`` (3x3, symmetric positive definite): rigid body plus added mass (kg, kg m, kg m^2).
- ``C(nu) nu = [-b r, a r, b u - a v]`` with ``[a, b, _] = M nu``: the Coriolis and
  centripetal terms of the kinetic energy ``nu^T M nu / 2`` of a symmetric ``M`` in the
  horizontal plane (rigid body and added mass together; the Falcon's terms for a diagonal
  ``M``).
- ``D(nu) nu = D_linear nu + D_quadratic (|nu| * nu) + D_cubic (nu * nu * nu)`` (elementwise
  products): entry (i, j) of ``D_quadratic`` multiplies ``|nu_j| nu_j``, of ``D_cubic``
  ``nu_j^3``; damping coefficients positive (the Falcon's ``X_u``, ``D_u``, ... on the
  diagonals).
- ``B`` (3 x k, full column rank): the actuator matrix, ``tau = B f`` (N, N, N m). With
  k = 3 it is invertible; with k < 3 (an underactuated vehicle: no sway input) the
  generalised forces it reaches are its column space.

The model's graphs use precomputed matrices (:class:`MatrixTerms`): ``nu' = (M^-1 B) f -
M^-1 (C(nu) nu + D(nu) nu)``, and the inverse dynamics ``f = B^+ (M nu' + C(nu) nu + D(nu)
nu)`` with ``B^+`` the pseudo-inverse (``B^-1`` when square): the least-squares input whose
``B f`` is nearest the generalised force, so no symbolic inverse is formed per stage.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from formulations.errors import ConfigError, finite_number

FloatArray = NDArray[np.float64]
Matrix = tuple[tuple[float, float, float], tuple[float, float, float],
               tuple[float, float, float]]  # fmt: skip
Rows = tuple[tuple[float, ...], ...]
"""A 3 x k matrix (the actuator matrix ``B``), row by row."""

ZERO: Matrix = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
IDENTITY: Matrix = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

MATRIX_FIELDS = ("M", "D_linear", "D_quadratic", "D_cubic", "B")
"""The matrix vehicle's coefficient matrices (3x3; ``B`` 3 x k), in the order of its fields."""
TERMS = ("M", "M_inv", "M_inv_B", "B_pinv", "D_linear", "D_quadratic", "D_cubic")
"""The matrices the model's graphs use (:class:`MatrixTerms`), in ``theta``'s order: 3x3
each but ``M_inv_B`` (3 x k) and ``B_pinv`` (k x 3)."""
MAX_INPUTS = 3
"""The most force inputs a vehicle has (one per degree of freedom of the plane)."""
_SYMMETRY_RTOL = 1e-9
_SINGULAR_RCOND = 1e-12


def as_matrix(where: str, value: Any) -> Matrix:
    """``value`` as a 3x3 tuple of finite floats, else a ConfigError naming ``where``."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(f"{where}: expected a 3x3 matrix (a list of 3 rows of 3 numbers), "
                          f"got {value!r}")  # fmt: skip
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, (list, tuple)) or len(row) != 3:
            raise ConfigError(f"{where}[{i}]: expected a row of 3 numbers, got {row!r}")
        out = [finite_number(f"{where}[{i}][{j}]", item) for j, item in enumerate(row)]
        rows.append((out[0], out[1], out[2]))
    return (rows[0], rows[1], rows[2])


def as_actuator_matrix(where: str, value: Any) -> Rows:
    """``value`` as a 3 x k tuple of finite floats (1 <= k <= 3, every row k long), else a
    ConfigError naming ``where``."""
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or not isinstance(value[0], (list, tuple))
            or not 1 <= len(value[0]) <= MAX_INPUTS):  # fmt: skip
        raise ConfigError(f"{where}: expected a 3 x k matrix (3 rows of k numbers, "
                          f"1 <= k <= {MAX_INPUTS}), got {value!r}")  # fmt: skip
    k = len(value[0])
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, (list, tuple)) or len(row) != k:
            raise ConfigError(f"{where}[{i}]: expected a row of {k} numbers (as row 0), "
                              f"got {row!r}")  # fmt: skip
        rows.append(tuple(finite_number(f"{where}[{i}][{j}]", item) for j, item in enumerate(row)))
    return tuple(rows)


def _names(where: str, value: Any, k: int) -> tuple[str, ...]:
    if (not isinstance(value, (list, tuple)) or len(value) != k
            or not all(isinstance(v, str) and v.strip() for v in value)):  # fmt: skip
        raise ConfigError(f"{where}: expected {k} non-empty strings (one per column of B), "
                          f"got {value!r}")  # fmt: skip
    return tuple(value)


@dataclass(frozen=True)
class MatrixVehicle:
    """A 3-DOF vehicle in matrix form (module docstring), validated on construction.

    Attributes
    ----------
    M : 3x3
        Inertia matrix, rigid body plus added mass: symmetric positive definite.
    D_linear, D_quadratic, D_cubic : 3x3
        Damping (N s/m, N s^2/m^2, N s^3/m^3 and the yaw analogues); the symmetric part of
        ``D_linear`` positive semidefinite, the diagonals of the others >= 0.
    B : 3 x k
        Actuator matrix of full column rank: ``tau = B f`` (k = 3: invertible).
    inputs, units : k strings
        The names and units of the inputs ``f``.
    model : "matrix"
        The model kind, as in scenario files.
    """

    M: Matrix
    D_linear: Matrix
    B: Rows
    inputs: tuple[str, ...]
    units: tuple[str, ...]
    D_quadratic: Matrix = ZERO
    D_cubic: Matrix = ZERO
    model: str = "matrix"

    def __post_init__(self) -> None:
        check_matrix_vehicle(self, "vehicle")

    @property
    def n_inputs(self) -> int:
        """``k``, the number of inputs ``f`` (the columns of ``B``)."""
        return len(self.B[0])

    def terms(self) -> MatrixTerms:
        """The numeric matrices of the model's graphs (inverses computed here, once):
        ``B_pinv`` is ``B^-1`` for a square ``B``, else the pseudo-inverse
        ``(B^T B)^-1 B^T``."""
        M, B = np.array(self.M), np.array(self.B)
        M_inv = np.linalg.inv(M)
        B_pinv = np.linalg.inv(B) if B.shape[1] == B.shape[0] else np.linalg.pinv(B)
        values = {"M": M, "M_inv": M_inv, "M_inv_B": M_inv @ B, "B_pinv": B_pinv,
                  "D_linear": np.array(self.D_linear), "D_quadratic": np.array(self.D_quadratic),
                  "D_cubic": np.array(self.D_cubic)}  # fmt: skip
        return MatrixTerms(**{k: ca.DM(values[k]) for k in TERMS})

    def term_values(self) -> FloatArray:
        """:meth:`terms` flattened row by row in :data:`TERMS` order (``theta``'s entries)."""
        t = self.terms()
        return np.concatenate([np.array(getattr(t, k)).ravel() for k in TERMS])


def term_shape(term: str, k: int) -> tuple[int, int]:
    """Rows and columns of ``term`` (:data:`TERMS`) for a vehicle of ``k`` inputs."""
    return {"M_inv_B": (3, k), "B_pinv": (k, 3)}.get(term, (3, 3))


def term_names(k: int = MAX_INPUTS) -> tuple[str, ...]:
    """Names of :meth:`MatrixVehicle.term_values`' entries for ``k`` inputs:
    ``<term>.<i><j>``."""
    return tuple(f"{t}.{i}{j}" for t in TERMS for i in range(term_shape(t, k)[0])
                 for j in range(term_shape(t, k)[1]))  # fmt: skip


def check_matrix_vehicle(vehicle: MatrixVehicle, where: str) -> None:
    """A ConfigError naming ``where.<field>`` for the first field of ``vehicle`` that is not
    a valid matrix vehicle's; normalises the fields to tuples of floats."""
    if vehicle.model != "matrix":
        raise ConfigError(f'{where}.model: expected "matrix", got {vehicle.model!r}')
    for name in MATRIX_FIELDS:
        check = as_actuator_matrix if name == "B" else as_matrix
        object.__setattr__(vehicle, name, check(f"{where}.{name}", getattr(vehicle, name)))
    for name in ("inputs", "units"):
        object.__setattr__(vehicle, name, _names(f"{where}.{name}", getattr(vehicle, name),
                                                 vehicle.n_inputs))  # fmt: skip
    M = np.array(vehicle.M)
    if not np.allclose(M, M.T, rtol=0.0, atol=_SYMMETRY_RTOL * np.abs(M).max()):
        raise ConfigError(f"{where}.M: must be symmetric (M[i][j] = M[j][i]), got {vehicle.M!r}")
    low = float(np.linalg.eigvalsh(M).min())
    if not low > 0.0:
        raise ConfigError(f"{where}.M: must be positive definite (smallest eigenvalue {low:g})")
    D = np.array(vehicle.D_linear)
    low = float(np.linalg.eigvalsh((D + D.T) / 2).min())
    if low < -_SYMMETRY_RTOL * max(np.abs(D).max(), 1.0):
        raise ConfigError(f"{where}.D_linear: adds energy: the symmetric part (D + D^T)/2 must "
                          f"be positive semidefinite (smallest eigenvalue {low:g})")  # fmt: skip
    for name in ("D_quadratic", "D_cubic"):
        diag = np.diag(np.array(getattr(vehicle, name)))
        if np.any(diag < 0.0):
            i = int(np.argmin(diag))
            raise ConfigError(f"{where}.{name}[{i}][{i}]: adds energy: a diagonal entry must "
                              f"be >= 0, got {float(diag[i])!r}")  # fmt: skip
    sv = np.linalg.svd(np.array(vehicle.B), compute_uv=False)
    if not sv[-1] > _SINGULAR_RCOND * sv[0]:
        raise ConfigError(f"{where}.B: must be of full column rank (singular values "
                          f"{', '.join(f'{s:g}' for s in sv)})")  # fmt: skip


@dataclass(frozen=True)
class MatrixTerms:
    """The matrices of the model's graphs (numeric or entries of ``theta``; shapes in
    :func:`term_shape`)."""

    M: Any
    M_inv: Any
    M_inv_B: Any
    B_pinv: Any
    D_linear: Any
    D_quadratic: Any
    D_cubic: Any

    @property
    def n_inputs(self) -> int:
        """``k``, the number of inputs (the rows of ``B_pinv``)."""
        return int(self.B_pinv.shape[0])

    @staticmethod
    def of_entries(entries: ca.SX, k: int = MAX_INPUTS) -> MatrixTerms:
        """The terms as matrices of ``entries`` (:func:`term_names` order, ``k`` inputs)."""
        mats, at = [], 0
        for term in TERMS:
            rows, cols = term_shape(term, k)
            mats.append(ca.reshape(entries[at : at + rows * cols], cols, rows).T)
            at += rows * cols
        return MatrixTerms(*mats)


def _mv(A: Any, x: Any) -> Any:
    """``A x`` for an (m, n) ``A`` and an (n,) ``x``, written out (no matrix op per stage;
    the sum in column order, so a 3x3 ``A`` gives ``A[i,0] x0 + A[i,1] x1 + A[i,2] x2``)."""
    rows, cols = A.shape
    out = []
    for i in range(rows):
        acc = A[i, 0] * x[0]
        for j in range(1, cols):
            acc = acc + A[i, j] * x[j]
        out.append(acc)
    return ca.vertcat(*out)


def matrix_load(t: MatrixTerms, nu: Any) -> Any:
    """``C(nu) nu + D(nu) nu`` (3,), N and N m, for ``nu = [u, v, r]``."""
    u, v, r = nu[0], nu[1], nu[2]
    momentum = _mv(t.M, nu)
    a, b = momentum[0], momentum[1]
    coriolis = ca.vertcat(-b * r, a * r, b * u - a * v)
    quad = ca.vertcat(*(nu[j] * ca.fabs(nu[j]) for j in range(3)))
    cube = ca.vertcat(*(nu[j] ** 3 for j in range(3)))
    return coriolis + _mv(t.D_linear, nu) + _mv(t.D_quadratic, quad) + _mv(t.D_cubic, cube)


def matrix_acceleration(t: MatrixTerms, nu: Any, f: Any) -> Any:
    """``nu'`` (3,) under the inputs ``f`` (k,): ``(M^-1 B) f - M^-1 (C(nu) nu + D(nu) nu)``."""
    return _mv(t.M_inv_B, f) - _mv(t.M_inv, matrix_load(t, nu))


def matrix_inverse_dynamics(t: MatrixTerms, nu: Any, nu_dot: Any) -> Any:
    """The inputs ``f`` (k,) for ``nu_dot`` at ``nu``: ``B^+ (M nu' + C nu + D nu)``, exact
    for k = 3, else the least-squares input (``B f`` the generalised force's projection on
    what ``B`` reaches)."""
    return _mv(t.B_pinv, _mv(t.M, nu_dot) + matrix_load(t, nu))


def matrix_vehicle_from_mapping(table: Mapping[str, Any], where: str,
                                base: MatrixVehicle | None = None) -> MatrixVehicle:  # fmt: skip
    """A :class:`MatrixVehicle` from a scenario file's table (``model`` dropped), the fields
    of ``base`` where the table leaves them out; a ConfigError names a missing field."""
    known = (*MATRIX_FIELDS, "inputs", "units", "model")
    values: dict[str, Any] = {} if base is None else {k: getattr(base, k) for k in known}
    values.update(table)
    values["model"] = table.get("model", "matrix")
    for name in ("M", "D_linear", "B", "inputs", "units"):
        if name not in values:
            raise ConfigError(f'{where}.{name}: required for model = "matrix"')
    try:
        return MatrixVehicle(**values)
    except ConfigError as exc:  # name the scenario table, not the default "vehicle"
        message = str(exc)
        if message.startswith("vehicle.") and where != "vehicle":
            raise ConfigError(where + message[len("vehicle") :]) from None
        raise


def diagonal_matrix(values: Iterable[float]) -> Matrix:
    """``diag(values)`` (3 values) as a :data:`Matrix`."""
    a, b, c = (float(v) for v in values)
    return ((a, 0.0, 0.0), (0.0, b, 0.0), (0.0, 0.0, c))
