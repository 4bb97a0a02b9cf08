"""Low-overhead numeric evaluation of CasADi functions on preallocated numpy buffers.

A plain ``Function.__call__`` from Python converts its arguments and results at every
call, which costs far more than a small function's own evaluation; ``Function.buffer()``
evaluates on fixed buffers instead (docs/solvers.md, "Compiled code"). Solvers that call
small functions many times per sampling instant use this wrapper.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class BufferedFunction:
    """Evaluate ``f`` in place. Inputs and outputs are dense, column-major flat arrays.

    ``outputs`` are reused between calls: copy what must outlive the next call.
    """

    def __init__(self, f: ca.Function) -> None:
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense():
                raise ValueError(f"{f.name()}: input {i} is sparse")
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise ValueError(f"{f.name()}: output {i} is sparse; densify it when building")
        self.function = f
        self.inputs = [np.zeros(f.sparsity_in(i).numel()) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.sparsity_out(i).numel()) for i in range(f.n_out())]
        pair: Any = f.buffer()
        # The binding takes (i, memoryview) and derives the size; its stub says otherwise.
        self._buffer, self._eval = pair[0], pair[1]
        views: Any = [memoryview(a) for a in (*self.inputs, *self.outputs)]  # type: ignore[arg-type]
        for i in range(len(self.inputs)):
            self._buffer.set_arg(i, views[i])
        for i in range(len(self.outputs)):
            self._buffer.set_res(i, views[len(self.inputs) + i])

    def __call__(self, *args: FloatArray | float) -> list[FloatArray]:
        for buf, arg in zip(self.inputs, args, strict=True):
            # arrays and floats without np.ndim's dispatch (a real-time step calls this)
            if isinstance(arg, np.ndarray):
                ndim = arg.ndim
            else:
                ndim = 0 if type(arg) is float else np.ndim(arg)
            buf[:] = np.ravel(arg, order="F") if ndim > 1 else arg
        self._eval()
        return self.outputs


def called(f: ca.Function) -> ca.Function:
    """``f`` (an SX function) as a call node of the graphs it is called in, not inlined: the
    instructions of ``f`` itself, where inlining would let CasADi simplify them into others
    (not always to the same bits)."""
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(f.name(), args, f.call(args), f.name_in(), f.name_out(),
                       {"never_inline": True})  # fmt: skip
