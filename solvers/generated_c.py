"""C written from Python: literals, ``#define`` headers and CasADi functions generated under
a chosen C name (the standalone export and the PMP's controller library share them)."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import casadi as ca

Value = float | int | bool | str | tuple[float, ...]
"""What a ``#define`` of :func:`c_header` can hold."""


def c_value(value: Value) -> str:
    """``value`` as a C literal: doubles in their shortest round-trip form."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return f"({value})" if value < 0 else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple):
        return "{" + ", ".join(repr(float(v)) for v in value) + "}"
    if not math.isfinite(value):
        raise ValueError(f"{value!r} has no C literal here")
    text = repr(float(value))
    return f"({text})" if text.startswith("-") else text


def c_header(name: str, doc: str, defines: dict[str, Value]) -> str:
    """A C header of ``#define`` lines with an include guard."""
    guard = name.upper().replace(".", "_")
    lines = [f"/* {name}: {doc} */", f"#ifndef {guard}", f"#define {guard}", ""]
    lines += [f"#define {key} {c_value(value)}" for key, value in defines.items()]
    return "\n".join([*lines, "", f"#endif /* {guard} */", ""])


def renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` under ``name`` with the same instructions: an SX graph is copied as it is, an
    MX graph (horizons beyond the flat-SX limit) is called from a wrapper."""
    if f.is_a("SXFunction"):
        return f.expand(name, {})
    args = f.mx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


def generate(out: Path, stem: str, name: str, f: ca.Function) -> dict[str, int]:
    """``stem``.c and ``stem``.h holding ``f`` as the C function ``name``; returns its work
    sizes (arg, res, iw, w) as the generated header declares them."""
    gen = ca.CodeGenerator(f"{stem}.c", {"with_header": True})
    gen.add(renamed(f, name))
    gen.generate(str(out) + os.sep)
    header = (out / f"{stem}.h").read_text(encoding="utf-8")
    sizes = {}
    for key in ("ARG", "RES", "IW", "W"):
        found = re.search(rf"#define {name}_SZ_{key} (\d+)", header)
        if found is None:
            raise RuntimeError(f"generated C: {stem}.h declares no {name}_SZ_{key}")
        sizes[key] = int(found.group(1))
    return sizes


def largest(sizes: list[dict[str, int]], prefix: str) -> dict[str, Value]:
    """``PREFIX_SZ_*``: the work memory that serves every function (at least one entry)."""
    return {f"{prefix}_SZ_{k}": max(1, *(s[k] for s in sizes)) for k in ("ARG", "RES", "IW", "W")}
