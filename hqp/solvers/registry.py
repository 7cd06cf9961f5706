"""The one registry of solvers: YAML ``controller.solver`` name → the class that solves.

Everything that names a solver (the YAML schema, the CLI, ``compare``, ``bench``, ``sweep``)
reads ``SOLVERS``; every solver is built by ``build_solver``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

from hqp.core.contract import Solver, SolverOptions
from hqp.core.errors import SolverError

#: YAML ``controller.solver`` name → "module:Class", imported on first use (a run with the
#: projector does not import ProxSuite).
SOLVERS: dict[str, str] = {
    "projector": "hqp.solvers.projector:ProjectorSolver",
    "cascade_qp": "hqp.solvers.cascade:CascadeQPSolver",
}


def solver_class(name: str) -> Any:
    """The class registered as ``name`` in ``SOLVERS``."""
    if name not in SOLVERS:
        raise SolverError(f"unknown solver {name!r}; available: {', '.join(SOLVERS)}")
    module, cls = SOLVERS[name].split(":")
    return getattr(importlib.import_module(module), cls)


def build_solver(name: str, dims: Sequence[int], options: SolverOptions) -> Solver:
    """The solver ``name`` for levels of dimensions ``dims``, with its own options (its
    module's options dataclass: ``ProjectorOptions``, ``CascadeOptions``; from a scenario,
    ``hqp.config.build.solver_options``)."""
    solver: Solver = solver_class(name).from_config(dims, options)
    return solver
