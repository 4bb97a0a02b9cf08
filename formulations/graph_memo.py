"""Symbolic graphs built once per process: the same builder on the same problem returns the
objects it built before.

A suite sets the same solver up on the same scenario once per weighting and seed, and a
solver's set-up spends most of its time building CasADi graphs from the problem and then
serialising them to find their compiled library (docs/solvers.md, "Compiled code"). The
graphs depend on the problem's functions and on the builder's options only, never on the
initial state or the run, and CasADi functions are immutable: a builder decorated with
:func:`per_process` builds them once per process and returns the very same objects
afterwards. Solvers still create their own state (buffers,
QP solvers, warm starts) at every set-up.

A :class:`~formulations.problem.Problem` argument is keyed by its ``graph_key`` (the scenario
without what only the plant and the run read, see :func:`formulations.problem.graph_key_of`;
a problem without one is keyed by itself, which its arrays make unhashable);
every other argument by itself (CasADi functions hash by identity, frozen dataclasses of
them by their fields). A call with an argument that cannot be hashed is not memoised.
"""

from __future__ import annotations

import functools
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

T = TypeVar("T")

MAX_ENTRIES = 256
"""Graphs kept per process (oldest dropped first): a suite worker sees a few dozen
solver and scenario pairs."""

_MEMO: OrderedDict[Hashable, Any] = OrderedDict()


def _key_of(value: Any) -> Hashable:
    """``value``'s part of a memo key: a problem's ``graph_key``, else the value itself."""
    graph_key = getattr(value, "graph_key", None)
    return ("problem", graph_key) if graph_key else value


def per_process(builder: Callable[..., T]) -> Callable[..., T]:
    """``builder`` memoised in this process on its arguments (see the module docstring)."""

    @functools.wraps(builder)
    def memoised(*args: Any, **kwargs: Any) -> T:
        key = (builder.__module__, builder.__qualname__, tuple(_key_of(a) for a in args),
               tuple(sorted((k, _key_of(v)) for k, v in kwargs.items())))  # fmt: skip
        try:
            hash(key)
        except TypeError:  # an unhashable argument: build, do not keep
            return builder(*args, **kwargs)
        if key in _MEMO:
            _MEMO.move_to_end(key)
            return _MEMO[key]  # type: ignore[no-any-return]
        value = builder(*args, **kwargs)
        _MEMO[key] = value
        while len(_MEMO) > MAX_ENTRIES:
            _MEMO.popitem(last=False)
        return value

    return memoised


def clear() -> None:
    """Forget every memoised graph of this process (tests)."""
    _MEMO.clear()
