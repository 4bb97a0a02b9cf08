"""acados's code generation in two steps, so that a solver built before skips its templates.

``AcadosOcpSolver.generate`` writes the CasADi functions' C code and the OCP's JSON
description, then renders acados's C templates from the JSON with its ``t_renderer``
binary, one process per template. The rendered code follows
from the JSON, the templates and nothing else, so :func:`generate_unrendered` runs
acados's generation with the rendering held back and returns the digest of what the code
follows from (the *recipe*: the JSON with the temporary folder's name taken out, the
CasADi-generated files, the templates) and the held-back rendering, to be run only when no
library of that recipe is cached (:func:`solvers.compile_cache.recipe_library`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any


def _folder_digest(folder: Path) -> bytes:
    """The digest of the files under ``folder``, by their names relative to it."""
    digest = hashlib.sha256()
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            digest.update(str(f.relative_to(folder)).encode() + b"\0" + f.read_bytes())
    return digest.digest()


_templates_digest = cache(_folder_digest)
"""The digest of acados's template folder (read once per process)."""


def generate_unrendered(ocp: Any, json_file: Path) -> tuple[str, Callable[[], None]]:
    """Run acados's code generation for ``ocp`` (an ``AcadosOcp`` whose
    ``code_export_directory`` is set) with its description in ``json_file``, all but the
    rendering of its templates; returns the recipe's digest (hex) and the rendering."""
    import acados_template.acados_ocp_solver as generator

    held: list[tuple[tuple[Any, ...], dict[str, Any]]] = []
    render_templates = generator.ocp_render_templates

    def hold(*args: Any, **kwargs: Any) -> None:
        held.append((args, kwargs))

    generator.ocp_render_templates = hold
    try:
        generator.AcadosOcpSolver.generate(ocp, json_file=str(json_file))
    finally:
        generator.ocp_render_templates = render_templates
    if len(held) != 1:
        raise RuntimeError(f"acados's generate rendered its templates {len(held)} times, not once")
    export = Path(ocp.code_export_directory)
    description = json_file.read_text(encoding="utf-8")
    description = description.replace(str(export), "<export>").replace(
        str(json_file.parent), "<folder>"
    )
    templates = Path(generator.__file__).parent / "c_templates_tera"
    digest = hashlib.sha256(description.encode())
    digest.update(_folder_digest(export))
    digest.update(_templates_digest(templates))

    def render() -> None:
        args, kwargs = held[0]
        render_templates(*args, **kwargs)

    return digest.hexdigest()[:16], render
