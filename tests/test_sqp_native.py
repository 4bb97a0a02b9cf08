"""The SQP's C parts: the Riccati active-set QP solver, OSQP through its C API, and the C
engine (``solvers.sqp.engine``) against the Python loop (its oracle) and against IPOPT."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.harness.closed_loop import run_closed_loop
from formulations.problem import Problem
from formulations.weights import FixedWeight, LogisticWeight
from solvers.base import Solver, Status
from solvers.registry import make_solver
from solvers.sqp.backends.osqp_backend import OsqpBackend
from solvers.sqp.backends.osqp_native import osqp_library
from solvers.sqp.backends.riccati_backend import RiccatiBackend
from solvers.sqp.solver import SqpSolver
from solvers.sqp.transcription import QpData, QpTranscription
from tests.conftest import experiment_of, initial_state, seeded_states
from tests.osqp_oracle import PythonOsqp
from tests.sqp_oracle import python_loop
from tests.test_sqp import _perturbed_qp
from tests.tolerances import (
    C_SWEEP_REL,
    CLOSED_LOOP_VS_IPOPT_M,
    FUSED_VS_PYTHON_M,
    QP_KKT_REL,
    SAME_SOLVER_REL,
    SQP_COST_REL,
    SQP_FIRST_INPUT_FRAC,
)

STATES = seeded_states(20)


def _width(qp: QpTranscription) -> np.ndarray:
    width = np.ones(qp.n)
    width[qp.w_index] = np.tile(qp.problem.ub - qp.problem.lb, qp.N)
    return width


def _kkt(qp: QpTranscription, data: QpData, d: np.ndarray, y: np.ndarray) -> tuple[float, ...]:
    """(stationarity of P d + q + A^T y, equality rows, box violation, wrong-signed box
    multipliers) of a QP solution; states in m, inputs as a fraction of their range."""
    P_upper, A_sparse = qp.matrices(data)
    full = (P_upper + P_upper.T).toarray() - np.diag(P_upper.diagonal())
    A = A_sparse.toarray()
    width = _width(qp)
    stat = (full @ d + data.q + A.T @ y) * width
    rows = A @ d
    eq = np.max(np.abs(rows[: qp.n_eq] - data.lower[: qp.n_eq]))
    lower, upper = data.lower[qp.n_eq :], data.upper[qp.n_eq :]
    box = np.maximum(lower - rows[qp.n_eq :], rows[qp.n_eq :] - upper)
    y_box = y[qp.n_eq :]
    at_upper = np.isclose(rows[qp.n_eq :], data.upper[qp.n_eq :], rtol=0, atol=1e-9)
    at_lower = np.isclose(rows[qp.n_eq :], data.lower[qp.n_eq :], rtol=0, atol=1e-9)
    wrong = np.where(at_upper, np.minimum(y_box, 0), np.where(at_lower, np.maximum(y_box, 0),
                                                               y_box))  # fmt: skip
    scale = max(1.0, float(np.max(np.abs(data.q * width))))
    return (
        float(np.max(np.abs(stat))) / scale,
        float(eq),
        float(np.max(box)),
        float(np.max(np.abs(wrong * np.tile(qp.problem.ub - qp.problem.lb, qp.N)))) / scale,
    )


@pytest.mark.parametrize("hessian", ["gauss-newton", "exact"])
@pytest.mark.parametrize("seed", range(4))
def test_riccati_solution_is_a_kkt_point(paper: Problem, ipopt: Solver, seed: int,
                                         hessian: str) -> None:  # fmt: skip
    """At perturbed optima (inputs pushed onto and off their bounds) the active-set solution
    meets the QP's KKT conditions to round-off: stationarity, rows, boxes, signs."""
    qp, data = _perturbed_qp(paper, ipopt, seed, hessian, 1e-3)
    backend = RiccatiBackend()
    backend.setup(qp, data)
    result = backend.solve(data)
    assert result.ok, result.status
    stat, eq, box, wrong = _kkt(qp, data, result.d, result.y)
    assert max(stat, eq, box, wrong) < QP_KKT_REL


@pytest.mark.parametrize("hessian", ["gauss-newton", "exact"])
def test_riccati_over_the_dynamics_patterns_equals_the_dense_sweep(
    paper: Problem, ipopt: Solver, hessian: str
) -> None:
    """The backward sweep over A's and B's structural patterns (a third and a seventh of
    their entries on the paper) gives the dense sweep's step and multipliers to the bit."""
    from solvers.sqp.linearisation import dynamics_patterns

    A, B = dynamics_patterns(paper)
    assert A.nnz() < paper.nx**2 / 2 and B.nnz() < paper.nx * paper.nu / 2
    for seed in range(3):
        qp, data = _perturbed_qp(paper, ipopt, seed, hessian, 1e-3)
        sparse, dense = RiccatiBackend(), RiccatiBackend()
        sparse.setup(qp, data)
        dense.setup(qp, data)
        dense._lib.rqp_set_pattern(dense._handle, None, None, None, None)
        a, b = sparse.solve(data), dense.solve(data)
        assert a.ok and b.ok and a.iterations == b.iterations
        assert np.array_equal(a.d, b.d) and np.array_equal(a.y, b.y)
    # the patterns are what the sweep reads: A's diagonal alone gives another step
    eye = [np.arange(paper.nx + 1, dtype=np.intc), np.arange(paper.nx, dtype=np.intc)]
    dense_b = [np.arange(0, paper.nx * paper.nu + 1, paper.nx, dtype=np.intc),
               np.tile(np.arange(paper.nx, dtype=np.intc), paper.nu)]  # fmt: skip
    as_c = [np.ctypeslib.as_ctypes(x) for x in (*eye, *dense_b)]
    dense._lib.rqp_set_pattern(dense._handle, *as_c)
    assert not np.array_equal(dense.solve(data).d, a.d)


def test_riccati_adds_and_releases_bounds_from_a_wrong_warm_start(
    paper: Problem, ipopt: Solver
) -> None:
    """Every input starting on its upper bound (the warm start then holds them all there)
    and the cold QP of the paper's start (none held, several active): both solved to the
    KKT conditions, with as many subproblems as bounds added or released."""
    qp = QpTranscription(paper, hessian="gauss-newton")
    xi0 = STATES[1]
    ref = ipopt.solve(xi0, 0.5)
    inputs = np.tile(paper.ub, (paper.N, 1))
    data = qp.linearise(qp.pack(ref.states, inputs), xi0, 0.5)
    backend = RiccatiBackend()
    backend.setup(qp, data)
    result = backend.solve(data)
    assert result.ok and result.iterations > 1
    assert max(_kkt(qp, data, result.d, result.y)) < QP_KKT_REL
    xi0 = initial_state(paper)
    from solvers.warmstart import cold_start

    data = qp.linearise(qp.pack(*cold_start(paper, xi0)), xi0, 0.5)
    result = backend.solve(data)
    assert result.ok and max(_kkt(qp, data, result.d, result.y)) < QP_KKT_REL


def test_riccati_reports_an_indefinite_reduced_hessian(paper: Problem) -> None:
    """A QP whose input block is negative definite is not solved: the status says why."""
    qp = QpTranscription(paper, hessian="gauss-newton")
    xi0 = initial_state(paper)
    from solvers.warmstart import cold_start

    data = qp.linearise(qp.pack(*cold_start(paper, xi0)), xi0, 0.5)
    H, HT, A, B = data.blocks  # type: ignore[misc]
    bad = -np.abs(H)
    import dataclasses

    data = dataclasses.replace(data, blocks=(bad, HT, A, B))
    backend = RiccatiBackend()
    backend.setup(qp, data)
    result = backend.solve(data)
    assert not result.ok and "not positive definite" in result.status


@pytest.mark.parametrize("hessian", ["gauss-newton", "exact"])
@pytest.mark.parametrize("seed", range(3))
def test_osqp_c_api_equals_its_python_interface(paper: Problem, ipopt: Solver, seed: int,
                                               hessian: str) -> None:  # fmt: skip
    """The same OSQP, settings and scaling through the C API and through the Python
    interface (the oracle): the same ADMM iterations, the same step and multipliers to
    1e-12."""
    qp, data = _perturbed_qp(paper, ipopt, seed, hessian, 1e-3)
    native = OsqpBackend()
    native.setup(qp, data)
    python = PythonOsqp(native, qp, data)
    assert native.native_solver() is not None
    for _ in range(2):  # the second QP warm-starts from the first's multipliers
        a, b = native.solve(data), python.solve(data)
        assert a.ok and b.ok and a.iterations == b.iterations
        assert np.max(np.abs(a.d - b.d) / _width(qp)) < SAME_SOLVER_REL
        assert np.max(np.abs(a.y - b.y)) < SAME_SOLVER_REL * np.max(np.abs(b.y))


def test_the_osqp_backend_refuses_without_a_c_compiler(
    paper: Problem, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without gcc the OSQP backend, and the SQP on it, cannot be set up: a RuntimeError
    that says why (the C API is the backend's only way to OSQP)."""
    monkeypatch.setenv("CC", "no-such-compiler-mompc")
    osqp_library.cache_clear()
    try:
        with pytest.raises(RuntimeError, match="no C compiler"):
            SqpSolver(qp_solver="osqp").setup(paper)
    finally:
        osqp_library.cache_clear()


@pytest.mark.parametrize("seed", range(4))
def test_riccati_on_the_unconvexified_qp_takes_the_convexified_step(
    paper: Problem, ipopt: Solver, seed: int
) -> None:
    """The exact Hessian's blocks as they are (``convexified=False``, indefinite stage
    blocks) and convexified give the Riccati active set the same step, and its multipliers
    are the convexified QP's mapped back (``nlp_multipliers``); a stage whose reduced input
    Hessian is not definite comes back ``not_definite``, not as a step."""
    import dataclasses

    qp, first = _perturbed_qp(paper, ipopt, seed, "exact", 1e-3)
    convexified, as_is = RiccatiBackend(), RiccatiBackend()
    convexified.setup(qp, first)
    step = convexified.solve(first)  # multipliers, for the dynamics' curvature
    assert step.ok and first.z is not None and first.xi0 is not None
    y_first = qp.nlp_multipliers(first, step.d, step.y)
    z = first.z  # x_0 off xi0 (perturbed): the initial rows' mapping counts too
    assert np.max(np.abs(z[: paper.nx] - first.xi0)) > 1e-4
    data = qp.linearise(z, first.xi0, 0.5, y_first)
    raw_qp = QpTranscription(paper, hessian="exact", convexified=False)
    raw = raw_qp.linearise(z, first.xi0, 0.5, y_first)
    assert raw.correction is None and data.correction is not None and raw.blocks is not None
    stages = raw.blocks[0].reshape(paper.N, 11, 11)
    assert min(np.min(np.linalg.eigvalsh(h)) for h in stages) < 0.0  # indefinite blocks
    as_is.setup(raw_qp, raw)
    a, b = convexified.solve(data), as_is.solve(raw)
    assert a.ok and b.ok and not b.not_definite
    assert np.max(np.abs(a.d - b.d) / _width(qp)) < 1e3 * SAME_SOLVER_REL
    y = qp.nlp_multipliers(data, a.d, a.y)
    assert np.max(np.abs(y - b.y)) < 1e3 * SAME_SOLVER_REL * np.max(np.abs(y))
    assert max(_kkt(raw_qp, raw, b.d, b.y)) < QP_KKT_REL
    H = raw.blocks[0].copy()
    H.reshape(paper.N, 11, 11)[0, 7:, 7:] -= 1e9 * np.eye(4)  # stage 0's input block
    bad = as_is.solve(dataclasses.replace(raw, blocks=(H, *raw.blocks[1:])))
    assert not bad.ok and bad.not_definite


@pytest.mark.parametrize("hessian", ["gauss-newton", "exact"])
@pytest.mark.parametrize("seed", range(3))
def test_osqp_riccati_polish_is_the_qps_kkt_point(paper: Problem, ipopt: Solver, seed: int,
                                                  hessian: str) -> None:  # fmt: skip
    """OSQP's ADMM to eps 0.1 and the Riccati polish on its active set (the iterating SQP's
    OSQP): the QP's KKT point to round-off, as the Riccati active set's solution, on every
    QP by the Riccati polish; OSQP's own polish reaches the same step to its accuracy (up
    to 3e-7 of the range or m here: its reduced system is regularised and refined 3
    times)."""
    qp, data = _perturbed_qp(paper, ipopt, seed, hessian, 1e-3)
    ours, own, exact = OsqpBackend(polish="riccati", eps=0.1), OsqpBackend(), RiccatiBackend()
    for backend in (ours, own, exact):
        backend.setup(qp, data)
    assert "riccati" in ours.settings()["polish"] and own.settings()["polish"] == "osqp"
    for _ in range(2):  # the second QP warm-starts from the first's multipliers
        a, b, c = ours.solve(data), own.solve(data), exact.solve(data)
        assert a.ok and b.ok and c.ok
        assert max(_kkt(qp, data, a.d, a.y)) < QP_KKT_REL
        assert np.max(np.abs(a.d - c.d) / _width(qp)) < 1e3 * SAME_SOLVER_REL
        assert np.max(np.abs(a.d - b.d) / _width(qp)) < 1e-5
    assert ours._native.polish_counts() == (2, 0, 0)


def test_the_active_set_goes_on_where_the_riccati_polish_fails_its_test(
        paper: Problem, ipopt: Solver) -> None:  # fmt: skip
    """ADMM stopped at its first check (eps 1e3: 5 iterations), warm-started with the
    multipliers of a QP whose boxes held every input, leaves an active set that the Riccati
    polish's optimality test refuses; the Riccati active-set iterations from that set then
    solve the QP (or, where they do not, OSQP's own polish or its retry at eps_retry): a
    KKT point, the Riccati active set's own solution from its own warm start."""
    import dataclasses

    refused = continued = 0
    for seed in range(4):
        qp, data = _perturbed_qp(paper, ipopt, seed, "exact", 1e-3)
        lower, upper = data.lower.copy(), data.upper.copy()
        box = slice(qp.n_eq, None)
        upper[box] = lower[box] + 1e-3 * (upper[box] - lower[box])  # every input held
        tight = dataclasses.replace(data, lower=lower, upper=upper)
        backend = OsqpBackend(polish="riccati", eps=1e3)
        backend.setup(qp, data)
        assert backend.solve(tight).ok
        before = backend._native.polish_counts()
        result = backend.solve(data)
        assert result.ok, result.status
        assert max(_kkt(qp, data, result.d, result.y)) < 1e-7
        by_recursion, by_osqp, by_iterations = np.subtract(backend._native.polish_counts(),
                                                           before)  # fmt: skip
        assert by_recursion + by_osqp + by_iterations == 1
        refused += 1 - by_recursion
        if by_iterations:
            exact = RiccatiBackend()
            exact.setup(qp, data)
            reference = exact.solve(data)
            assert np.max(np.abs(result.d - reference.d) / _width(qp)) < 1e3 * SAME_SOLVER_REL
            continued += 1
    assert refused >= 2 and continued == refused  # 3 of the 4 with osqp 1.1.3


def test_riccati_sqp_reaches_ipopt_optimum_from_seeded_states(paper: Problem,
                                                              ipopt: Solver) -> None:  # fmt: skip
    """Open loop from the 20 seeded states: IPOPT's cost to 1e-6 relative and its first
    input to 1e-4 of the range, wherever both find the same local minimum."""
    solver = make_solver("sqp", paper, qp_solver="riccati")
    width = paper.ub - paper.lb
    distinct = []
    for i, xi0 in enumerate(STATES):
        ours, ref = solver.solve(xi0, 0.5), ipopt.solve(xi0, 0.5)
        assert ours.status is Status.SUCCESS, (i, ours.message)
        j_ours, j_ref = paper.evaluate(xi0, ours.x, 0.5)[0], paper.evaluate(xi0, ref.x, 0.5)[0]
        if abs(j_ours - j_ref) > 1e-3 * j_ref:
            distinct.append(i)
            continue
        assert abs(j_ours - j_ref) <= SQP_COST_REL * j_ref, i
        assert np.max(np.abs(ours.x[0] - ref.x[0]) / width) < SQP_FIRST_INPUT_FRAC, i
    assert len(distinct) <= 2, distinct


@pytest.fixture(scope="module")
def ipopt_loop(paper: Problem) -> np.ndarray:
    log = run_closed_loop(
        paper, experiment_of(paper), make_solver("ipopt", paper), LogisticWeight(1.0)
    )
    return np.asarray(log.states)


@pytest.mark.parametrize("backend", ["riccati", "osqp"])
def test_fused_sqp_closed_loop_equals_ipopt(paper: Problem, ipopt_loop: np.ndarray,
                                            backend: str) -> None:  # fmt: skip
    """Paper, logistic beta = 1: the C iterations' plant trajectory is IPOPT's to 1e-6 m,
    every solve in C."""
    solver = make_solver("sqp", paper, qp_solver=backend)
    assert isinstance(solver, SqpSolver) and solver.settings()["iterations_in"].startswith("C")
    log = run_closed_loop(paper, experiment_of(paper), solver, LogisticWeight(1.0))
    assert log.failures == 0
    gap = np.max(np.abs(np.asarray(log.states)[:, :2] - ipopt_loop[:, :2]))
    assert gap < CLOSED_LOOP_VS_IPOPT_M


@pytest.mark.parametrize("backend", ["riccati", "osqp"])
@pytest.mark.parametrize("name", ["sqp", "sqp-rti"])
@pytest.mark.parametrize(("scenario", "alpha"), [("paper-ff", 0.99), ("circle-centre", None)])
def test_fused_iterations_equal_the_python_loop(name: str, backend: str, scenario: str,
                                                alpha: float | None) -> None:  # fmt: skip
    """The C iterations and the Python loop take the same branches on the same numbers:
    closed-loop plant trajectories equal to 1e-9 m, the same failures, also where drifted
    warm starts are re-initialised (circle-centre starts 3 m off the path), where the
    convexification shifts a G_ww (and, shifting a free input, takes the exact QP by the
    Riccati active set) and where line searches backtrack."""
    from formulations.problem import build_problem
    from formulations.scenario import load_scenario

    problem = build_problem(load_scenario(scenario))
    policy = FixedWeight(alpha) if alpha is not None else LogisticWeight(1.0)
    solvers = (make_solver(name, problem, qp_solver=backend),
               python_loop(name, problem, qp_solver=backend))  # fmt: skip
    fused, python = (run_closed_loop(problem, experiment_of(problem), s, policy, steps=60)
                     for s in solvers)  # fmt: skip
    assert fused.failures == python.failures
    gap = np.max(np.abs(np.asarray(fused.states)[:, :2] - np.asarray(python.states)[:, :2]))
    assert gap < FUSED_VS_PYTHON_M
    assert list(fused.iterations) == list(python.iterations)
    for key in ("reinitialised", "gauss_newton_qps", "exact_riccati_qps"):
        assert [i[key] for i in fused.info] == [i[key] for i in python.info], key
    if scenario == "circle-centre" and name == "sqp-rti":
        assert any(i["reinitialised"] for i in fused.info)
    elif scenario == "circle-centre" and backend == "osqp":  # free inputs shifted
        assert any(i["exact_riccati_qps"] for i in fused.info)
    elif scenario == "circle-centre":  # the exact blocks unconvexified: no shift to hand back
        # warm-started solves where the Riccati recursion found a reduced Hessian not
        # definite and took the Gauss-Newton QP in C (and in Python: the same iterations)
        assert any(i["gauss_newton_qps"] for i in fused.info[2:])


def test_c_warm_start_and_unpacking_equal_the_python_ones(paper: Problem) -> None:
    """The C shift of a warm start equals initial_trajectory + pack exactly (with and
    without the stage shift, and across a heading re-wrap of 2 pi), and the C unpacking
    equals unpack + within_bounds (round-off outside a bound clipped, a real violation
    left for the scorer to see)."""
    from solvers.warmstart import BOX_TOL, initial_trajectory, within_bounds

    solver = make_solver("sqp-rti", paper, qp_solver="riccati")
    assert isinstance(solver, SqpSolver) and solver._engine is not None
    qp, fused = solver._qp, solver._engine
    assert qp is not None
    xi0 = STATES[2]
    warm = solver.solve(xi0, 0.5)
    for shift in (True, False):
        for turn in (0.0, 2.0 * np.pi):
            measured = xi0 + np.eye(paper.nx)[2] * turn
            ref = qp.pack(*initial_trajectory(paper, measured, warm, shift))
            assert np.array_equal(fused.warm_start(warm.states, warm.x, measured, shift), ref)
    z = qp.pack(warm.states, warm.x)
    width = paper.ub - paper.lb
    for excess in (0.5 * BOX_TOL, 10.0 * BOX_TOL):
        z_out = z.copy()
        z_out[qp.w_index[0]] = paper.ub[0] + excess * width[0]
        states, inputs = fused.unpack(z_out, BOX_TOL)
        ref_states, ref_inputs = qp.unpack(z_out)
        assert np.array_equal(states, ref_states)
        assert np.array_equal(inputs, within_bounds(paper, ref_inputs))


C_SIZES = {"int": 4, "double": 8, "double *": 8, "char": 1}
"""Size and alignment (bytes) of the header's C types on x86-64 Linux."""


def _header_structures() -> dict[str, list[tuple[str, str, int]]]:
    """Each ``typedef struct { ... } name;`` of sqp_engine.h: its fields as (C type, name,
    array length or 0), parsed from the header's text."""
    import re

    from solvers.sqp.engine import HEADER

    text = re.sub(r"/\*.*?\*/", "", HEADER.read_text(), flags=re.S)
    found = {}
    for body, name in re.findall(r"typedef struct \{(.*?)\}\s*(\w+);", text, flags=re.S):
        fields = []
        for declaration in filter(None, (d.strip() for d in body.split(";"))):
            match = re.fullmatch(r"(int|double|char)\s*(\*?)\s*(\w+)(?:\[(\d+)\])?", declaration)
            assert match, declaration
            kind = match[1] + (" *" if match[2] else "")
            fields.append((kind, match[3], int(match[4] or 0)))
        found[name] = fields
    return found


def _c_offsets(fields: list[tuple[str, str, int]]) -> tuple[list[int], int]:
    """The fields' offsets and the structure's size by the C ABI's natural alignment."""
    offsets, end, widest = [], 0, 1
    for kind, _, length in fields:
        size = C_SIZES[kind]
        end = -(-end // size) * size
        offsets.append(end)
        end += size * max(length, 1)
        widest = max(widest, size)
    return offsets, -(-end // widest) * widest


def test_the_python_structures_mirror_the_engine_header() -> None:
    """Every structure of sqp_engine.h has its ctypes mirror with the same field names in
    the same order, each at the offset and of the size the header's declaration gives it,
    and the compiled engine's sizeof of each equals the mirror's."""
    import ctypes

    from solvers.sqp.engine import STRUCTURES, layout_sizes

    header = _header_structures()
    assert set(header) == set(STRUCTURES)
    for name, mirror in STRUCTURES.items():
        fields = header[name]
        assert [f[0] for f in mirror._fields_] == [f[1] for f in fields], name
        offsets, size = _c_offsets(fields)
        assert [getattr(mirror, f[1]).offset for f in fields] == offsets, name
        assert [getattr(mirror, f[1]).size for f in fields] == [
            C_SIZES[kind] * max(length, 1) for kind, _, length in fields], name  # fmt: skip
        assert ctypes.sizeof(mirror) == size, name
    assert layout_sizes() == {name: ctypes.sizeof(m) for name, m in STRUCTURES.items()}


def _c_sweep(H: np.ndarray, T: np.ndarray, A: np.ndarray, B: np.ndarray, c: np.ndarray,
             scale: np.ndarray, held: np.ndarray) -> tuple[int, list[np.ndarray]]:  # fmt: skip
    """sqp_sweep.c on :func:`convexify`'s arguments: (its code, [blocks, terminal block,
    linear terms, P_{k+1}, T_xw, P_0] in convexify's shapes)."""
    import ctypes

    from solvers.sqp.engine import _engine_library

    N, nx, nu = B.shape[0], B.shape[1], B.shape[2]
    nb = nx + nu
    inputs = [np.ascontiguousarray(a, dtype=float).ravel() for a in
              (H, T, A.transpose(0, 2, 1), B.transpose(0, 2, 1), c, scale)]  # fmt: skip
    flags = np.ascontiguousarray(held, dtype=np.intc).ravel()
    outputs = [np.zeros(size) for size in (N * nb * nb, N * nb, N * nx * nx, nx * nu, nx * nx,
                                           6 * nb * nb + 3 * nx * nx + 4 * nu * nu
                                           + 2 * nu * nx + 4 * nu)]  # fmt: skip
    double_p = ctypes.POINTER(ctypes.c_double)
    lib = _engine_library()
    lib.sqp_sweep.restype = ctypes.c_int
    code = lib.sqp_sweep(ctypes.c_int(N), ctypes.c_int(nx), ctypes.c_int(nu),
                         *(a.ctypes.data_as(double_p) for a in inputs),
                         flags.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                         *(a.ctypes.data_as(double_p) for a in outputs))  # fmt: skip
    blocks, lin, P_next, Txw, P0 = outputs[:5]
    return int(code), [
        blocks.reshape(N, nb, nb),
        np.zeros((nb, nb)),
        lin.reshape(N, nb),
        P_next.reshape(N, nx, nx),
        Txw.reshape(nu, nx).T,
        P0.reshape(nx, nx),
    ]


@pytest.mark.parametrize("seed", range(6))
def test_the_c_sweep_with_shifts_is_the_numpy_convexification(seed: int) -> None:
    """sqp_sweep.c gives convexify's blocks, linear terms, P_{k+1}, T_xw and P_0 (to
    round-off: the numpy sweep's products go through BLAS) and the same verdict on whether
    a free input had to be shifted, on random stages with negative curvature in their input
    blocks, some inputs held on a bound."""
    from solvers.sqp.convexify import convexify

    rng = np.random.default_rng(seed)
    N, nx, nu = 4, 3, 2
    nb = nx + nu
    H = np.stack([(lambda m: m @ m.T)(rng.normal(size=(nb, nb))) for _ in range(N)])
    H[:, nx:, nx:] -= np.diag(rng.uniform(0.0, 8.0, nu))  # indefinite input blocks
    T = (lambda m: m @ m.T)(rng.normal(size=(nb, nb)))
    A, B = rng.normal(size=(N, nx, nx)) * 0.5, rng.normal(size=(N, nx, nu))
    c, scale = rng.normal(size=(N, nx)), rng.uniform(0.5, 3.0, nu)
    held = rng.random((N, nu)) < 0.5
    *ours, shifted = convexify(H, T, A, B, c, nx, scale, held)
    code, theirs = _c_sweep(H, T, A, B, c, scale, held)
    assert code == int(shifted)
    for mine, c_out in zip(ours, theirs, strict=True):
        size = max(1.0, float(np.max(np.abs(mine))))
        assert np.allclose(mine, c_out, rtol=C_SWEEP_REL, atol=C_SWEEP_REL * size)
