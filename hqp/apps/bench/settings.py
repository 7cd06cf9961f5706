"""What ``hqp bench`` runs with: its constants (the solvers timed, the QP tolerance, the QP
solvers' settings, the extra levels of the scaling, the interleaving chunk, the packages whose
versions the record names), ``BenchOptions`` and ``BenchError``."""

from __future__ import annotations

import sys
from dataclasses import dataclass

from hqp.core.errors import HqpError
from hqp.solvers.registry import SOLVERS as _REGISTRY

#: every registered solver is timed
TIMED_SOLVERS = tuple(_REGISTRY)
#: [N m] a QP solution is correct when no entry of δ differs from the reference by more
QP_TOLERANCE = 1e-6
#: the qpsolvers backends of the shootout, with the settings used: tolerances asked near 1e-9,
#: like the cascade's eps_abs (defaults such as OSQP's 1e-3 would fail QP_TOLERANCE outright)
BACKEND_SETTINGS: dict[str, dict] = {
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "polishing": True, "max_iter": 100_000},
    "daqp": {},
    "quadprog": {},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-12},
    "highs": {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9},
}
#: ProxSuite through its own API: the cascade's settings (``hqp.solvers.cascade``)
PROXSUITE_SETTINGS = {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 200, "warm_max_iter": 20}
PROXSUITE_WARM = "proxsuite_api_warm"
#: as PROXSUITE_WARM, but ``update(..., update_preconditioner=False)``: the equilibration of the
#: first tick is kept (the cascade recomputes it every tick, most of its ``update``'s cost)
PROXSUITE_WARM_KEEP = "proxsuite_api_warm_keep_scaling"
PROXSUITE_COLD = "proxsuite_api_cold"
#: extra Cartesian levels of the level scaling (link, name), after the scenario's own tasks: the
#: link by its index in the robot's ``link_names``, base first (the iiwa's link_4, link_6, link_3)
EXTRA_FRAMES = ((4, "elbow"), (6, "wrist"), (3, "link3"))
#: ticks (or QPs) a timed replay runs before the next takes over (``interleave``)
CHUNK = 250
#: [N m] torque limits of the synthetic arms: wide, so that the cascade's boxes do not bind
SYNTHETIC_TORQUE_LIMIT = 1e3
#: packages whose versions the record names (distribution names)
PACKAGES = (
    "pin",
    "proxsuite",
    "mujoco",
    "coal",
    "qpsolvers",
    "numpy",
    "scipy",
    "osqp",
    "daqp",
    "quadprog",
    "clarabel",
    "piqp",
    "highspy",
)


class BenchError(HqpError, ValueError):
    """Options the benchmark cannot run with, or a recording run that did not complete."""


@dataclass
class BenchOptions:
    """What ``hqp bench`` measures; see ``hqp bench --help``."""

    config: str = "configs/paper.yaml"
    #: outside the tracked tree; ``--out bench/results`` updates the record the README quotes
    out: str = "runs/bench"
    ticks: int = 5000
    warmup: int = 500
    scaling_ticks: int = 1000
    levels: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
    joints: tuple[int, ...] = (7, 14, 28)
    backends: tuple[str, ...] | None = None  # None: every installed one of BACKEND_SETTINGS
    plots: bool = True
    seed: int = 0
    #: "compiled": also time the compiled tick (hqp.runtime.compiled) where it covers the stack
    backend: str = "compiled"
    #: what solves the cascade's level QPs (None: the scenario's ``controller.qp.engine``)
    qp_engine: str | None = None

    def check(self) -> None:
        problems = []
        if self.ticks < 1 or self.warmup < 0 or self.scaling_ticks < 1:
            problems.append("need --ticks >= 1, --warmup >= 0 and --scaling-ticks >= 1")
        if any(k < 1 or k > 1 + len(EXTRA_FRAMES) + 2 for k in self.levels):
            problems.append(f"--levels must lie in 1..{3 + len(EXTRA_FRAMES)}")
        if any(n < 2 for n in self.joints):
            problems.append("--joints must be >= 2")
        unknown = [b for b in self.backends or () if b not in BACKEND_SETTINGS]
        if unknown:
            problems.append(f"unknown backends {unknown}; known: {', '.join(BACKEND_SETTINGS)}")
        if problems:
            raise BenchError("; ".join(problems))


def progress(message: str) -> None:
    print(f"[hqp bench] {message}", file=sys.stderr, flush=True)
