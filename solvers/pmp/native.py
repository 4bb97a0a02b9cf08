"""The PMP controller in C (``pmp_controller.c`` beside this file), built per problem into a
shared library in the compile cache and called through ctypes once per solve.

The library is the controller of the standalone export (:mod:`solvers.exportable`) with
the solver's generated functions, a ``mompc_config.h`` of the problem's structure and the
solver's settings (the runtime parameters ``theta`` are set at run time, so problems that
differ only in ``theta`` share it), and the monotonic clock of ``clock.c`` for the time
budget. The boundary is three structs of ``pmp_controller.h`` (``mompc_start``,
``mompc_result``, ``mompc_options``), mirrored here as :class:`ctypes.Structure` from one
table of fields (:data:`START_FIELDS` ...) that a test reads back from the header.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formulations.problem import Problem
from solvers.base import FloatArray
from solvers.exportable import NativeController
from solvers.gcc_compile import compile_c_source
from solvers.generated_c import Value, c_header, generate, largest

HERE = Path(__file__).resolve().parent
CONTROLLER_SOURCE = HERE / "pmp_controller.c"
"""The controller's step logic; its API is the header of the same name with ``.h``."""
CLOCK_SOURCE = HERE / "clock.c"
DENSE_SOURCE = HERE / "pmp_dense.c"
"""The dense Newton step, compiled in where the linear algebra is dense."""
FLAGS = ("-std=c99", "-ffp-contract=off", "-DMOMPC_CLOCK=mompc_monotonic_s", "-lm")
DENSE_FLAGS = ("-Og",)
"""Appended for the dense linear algebra: its flat Jacobian graph compiles at -Og rather
than -O2, as fast a step for less gcc time (:data:`solvers.pmp.graphs.DENSE_OPTIMISATION`)."""
"""gcc's flags beside compile_c_source's ``-O2``: the export's C standard and contraction
rule (a*b+c rounded twice, as the generated functions' own library computes it)."""

Field = tuple[str, str, str]
"""A struct member: name, C type (``double`` or ``int``), array length as a C expression
of ``MOMPC_N``, ``MOMPC_NX``, ``MOMPC_NU`` ("" for a scalar)."""
START_FIELDS: tuple[Field, ...] = (
    ("u", "double", "MOMPC_N * MOMPC_NU"),
    ("states", "double", "(MOMPC_N + 1) * MOMPC_NX"),
    ("K", "double", "MOMPC_N * MOMPC_NU * MOMPC_NX"),
    ("costates", "double", "MOMPC_N * MOMPC_NX"),
    ("warm", "int", ""),
    ("carried", "int", ""),
    ("grid", "int", ""),
)
RESULT_FIELDS: tuple[Field, ...] = (
    ("status", "int", ""),
    ("reason", "int", ""),
    ("iterations", "int", ""),
    ("gauss_newton_steps", "int", ""),
    ("objective", "double", ""),
    ("residual", "double", ""),
    ("newton_step", "double", ""),
    ("seconds", "double", ""),
)
OPTIONS_FIELDS: tuple[Field, ...] = (("budget_s", "double", ""), ("shift", "int", ""))
STRUCTS = {"mompc_start": START_FIELDS, "mompc_result": RESULT_FIELDS,
           "mompc_options": OPTIONS_FIELDS}  # fmt: skip
"""The header's structs by their C names."""

_CTYPES: dict[str, Any] = {"double": ctypes.c_double, "int": ctypes.c_int}


def field_length(expression: str, N: int, nx: int, nu: int) -> int:
    """The value of a field's length expression (1 for a scalar)."""
    if not expression:
        return 1
    names = {"MOMPC_N": N, "MOMPC_NX": nx, "MOMPC_NU": nu}
    return int(eval(expression, {"__builtins__": {}}, names))


def structure(
    name: str, fields: tuple[Field, ...], N: int, nx: int, nu: int
) -> type[ctypes.Structure]:
    """The ctypes.Structure of ``fields`` at horizon ``N`` and sizes ``nx``, ``nu``."""
    members = []
    for member, ctype, length in fields:
        base = _CTYPES[ctype]
        members.append((member, base * field_length(length, N, nx, nu) if length else base))
    return type(name, (ctypes.Structure,), {"_fields_": members})


def _write_sources(out: Path, native: NativeController, problem: Problem) -> list[Path]:
    """The library's C in ``out``: the controller, its header, the generated functions,
    the config, the clock (and the dense step); returns the files (the cache key's companions)."""
    sizes = [generate(out, f"mompc_fn_{role}", f"mompc_{role}", f)
             for role, f in native.functions.items()]  # fmt: skip
    shutil.copyfile(native.source, out / "mompc_controller.c")
    shutil.copyfile(native.source.with_suffix(".h"), out / "mompc_controller.h")
    shutil.copyfile(CLOCK_SOURCE, out / "mompc_clock.c")
    if native.constants.get("DENSE"):
        shutil.copyfile(DENSE_SOURCE, out / "mompc_dense.c")
    defines: dict[str, Value] = {
        "MOMPC_NX": problem.nx, "MOMPC_NU": problem.nu, "MOMPC_N": problem.N,
        "MOMPC_LB": tuple(problem.lb), "MOMPC_UB": tuple(problem.ub),
        **{f"MOMPC_{k}": v for k, v in native.constants.items() if k != "THETA"},
        **largest(sizes, "MOMPC"),
    }  # fmt: skip
    doc = "the problem's structure and the solver's settings (theta set at run time)"
    (out / "mompc_config.h").write_text(c_header("mompc_config.h", doc, defines))
    return sorted(p for p in out.iterdir() if p.suffix in (".c", ".h"))


_BUILT: dict[tuple[object, ...], tuple[list[Any], Path]] = {}
"""Libraries this process built, by tag, constants and the ids of the functions (kept
alive here with the key): a solver set up again on the same graphs skips the codegen."""


def build_controller(tag: str, native: NativeController, problem: Problem) -> Path:
    """The controller's shared library for ``problem`` (cached by its sources and flags,
    built atomically by :func:`solvers.gcc_compile.compile_c_source`, announced when long).
    Raises RuntimeError without a C compiler or when gcc fails."""
    constants = tuple(sorted((k, v) for k, v in native.constants.items() if k != "THETA"))
    key = (tag, problem.N, problem.nx, problem.nu, tuple(problem.lb), tuple(problem.ub),
           constants, *(id(f) for f in native.functions.values()))  # fmt: skip
    known = _BUILT.get(key)
    if known is not None and known[1].is_file():
        return known[1]
    with tempfile.TemporaryDirectory(prefix="mompc-pmp-") as tmp:
        files = _write_sources(Path(tmp), native, problem)
        source = Path(tmp, "mompc_controller.c")
        companions = tuple(f for f in files if f != source)
        flags = FLAGS + (DENSE_FLAGS if native.constants.get("DENSE") else ())
        library = compile_c_source(tag, source, flags, companions, (Path(tmp),),
                                   what=f"the PMP controller {tag}")  # fmt: skip
    _BUILT[key] = (list(native.functions.values()), library)
    return library


@dataclass(frozen=True)
class Outcome:
    """One solve of the C controller: ``status`` and ``reason`` (the header's enums), the
    inputs (N, nu) and predicted states (N+1, nx) at return (copies), the carried gains,
    costates and shift exponent (None where the controller carries none), and the
    result's figures (``seconds``: the C's own wall time of the solve)."""

    status: int
    reason: int
    inputs: FloatArray
    states: FloatArray
    carried: tuple[FloatArray, FloatArray, int] | None
    iterations: int
    gauss_newton_steps: int
    objective: float
    residual: float
    newton_step: float
    seconds: float


def _capsule_address(module: Any, name: str) -> int:
    """The address of the C function ``name`` that a Cython module exports."""
    capsule = module.__pyx_capi__[name]
    api = ctypes.pythonapi
    api.PyCapsule_GetName.restype = ctypes.c_char_p
    api.PyCapsule_GetName.argtypes = [ctypes.py_object]
    api.PyCapsule_GetPointer.restype = ctypes.c_void_p
    api.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    return int(api.PyCapsule_GetPointer(capsule, api.PyCapsule_GetName(capsule)))


def lapack_routines() -> tuple[int, int, int]:
    """The addresses of ``dpotrf``, ``dpotrs`` (scipy's LAPACK, which ``scipy.linalg.lapack``
    calls) and ``ddot`` (scipy's BLAS) for the dense Newton step."""
    from scipy.linalg import cython_blas, cython_lapack

    return (_capsule_address(cython_lapack, "dpotrf"), _capsule_address(cython_lapack, "dpotrs"),
            _capsule_address(cython_blas, "ddot"))  # fmt: skip


class NativePmp:
    """One controller of the library: its struct, the runtime parameters set once (with
    ``dense``, the LAPACK routines of its Newton step)."""

    def __init__(self, library: Path, problem: Problem, dense: bool = False) -> None:
        N, nx, nu = problem.N, problem.nx, problem.nu
        self._sizes = (N, nx, nu)
        self._lib = lib = ctypes.CDLL(str(library))
        start_t = structure("mompc_start", START_FIELDS, N, nx, nu)
        result_t = structure("mompc_result", RESULT_FIELDS, N, nx, nu)
        self._options_t = structure("mompc_options", OPTIONS_FIELDS, N, nx, nu)
        double_p = ctypes.POINTER(ctypes.c_double)
        lib.mompc_sizeof.restype = ctypes.c_long
        lib.mompc_start_of.restype = ctypes.c_void_p
        lib.mompc_result_of.restype = ctypes.c_void_p
        lib.mompc_start_of.argtypes = lib.mompc_result_of.argtypes = [ctypes.c_void_p]
        lib.mompc_init.argtypes = [ctypes.c_void_p]
        lib.mompc_set_theta.argtypes = [ctypes.c_void_p, double_p]
        lib.mompc_solve.argtypes = [ctypes.c_void_p, double_p, ctypes.c_double,
                                    ctypes.POINTER(self._options_t)]  # fmt: skip
        lib.mompc_solve.restype = ctypes.c_int
        words = (int(lib.mompc_sizeof()) + 7) // 8
        self._memory = (ctypes.c_double * words)()  # 8-byte aligned, zeroed
        self._c = ctypes.cast(self._memory, ctypes.c_void_p)
        lib.mompc_init(self._c)
        if dense:
            lib.mompc_set_lapack.argtypes = [ctypes.c_void_p] * 4
            lib.mompc_set_lapack(self._c, *(ctypes.c_void_p(a) for a in lapack_routines()))
        theta = np.ascontiguousarray(problem.theta, dtype=float)
        lib.mompc_set_theta(self._c, theta.ctypes.data_as(double_p))
        self.start = start_t.from_address(lib.mompc_start_of(self._c))
        self.result = result_t.from_address(lib.mompc_result_of(self._c))
        self._u = np.ctypeslib.as_array(self.start.u)
        self._states = np.ctypeslib.as_array(self.start.states)
        self._K = np.ctypeslib.as_array(self.start.K)
        self._costates = np.ctypeslib.as_array(self.start.costates)
        self._xi = np.zeros(nx)
        self._xi_p = self._xi.ctypes.data_as(double_p)
        self._options = self._options_t()

    def solve(self, xi0: FloatArray, alpha: float, warm: tuple[FloatArray, FloatArray] | None,
              carried: tuple[FloatArray, FloatArray, int] | None, shift: bool,
              budget: float | None) -> Outcome:  # fmt: skip
        """One ``mompc_solve`` from ``xi0`` with weight ``alpha``: cold where ``warm`` is
        None, else from its inputs (N, nu) and states (N+1, nx), with ``carried`` the
        previous solve's gains, costates and shift exponent; ``budget`` s or None."""
        s = self.start
        s.warm, s.carried = warm is not None, carried is not None
        if warm is not None:
            self._u[:] = np.ravel(warm[0])
            self._states[:] = np.ravel(warm[1])
        if carried is not None:
            self._K[:] = carried[0]
            self._costates[: carried[1].size] = carried[1]
            s.grid = carried[2]
        self._options.budget_s = 0.0 if budget is None else budget
        self._options.shift = int(shift)
        self._xi[:] = xi0
        self._lib.mompc_solve(self._c, self._xi_p, float(alpha), ctypes.byref(self._options))
        return self._outcome()

    def _outcome(self) -> Outcome:
        """The controller's result after a solve, its arrays copied."""
        N, nx, nu = self._sizes
        s, r = self.start, self.result
        carried = None
        if s.carried:
            carried = (self._K.copy(), self._costates[: (N - 1) * nx].copy(), int(s.grid))
        return Outcome(int(r.status), int(r.reason), self._u.reshape(N, nu).copy(),
                       self._states.reshape(N + 1, nx).copy(), carried, int(r.iterations),
                       int(r.gauss_newton_steps), float(r.objective), float(r.residual),
                       float(r.newton_step), float(r.seconds))  # fmt: skip
