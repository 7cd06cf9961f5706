"""Robustness sweep: N randomized variants of a scenario, run in parallel, tabulated and plotted.

Each variant is a ``model_copy`` of the loaded scenario with (all ranges are ``Perturbations``):

- every collision event moved in time (start ± ``timing_s``, length × U(``length_scale``)),
  its magnitude changed (stiffness × log-uniform ``stiffness_scale``, depth × U(``depth_scale``))
  and its link drawn from ``links``;
- the controller's model wrong by up to ±10 % in link masses and inertias
  (``controller.model_error``; the plant keeps the true robot);
- Gaussian measurement noise on the q and q̇ the controller receives (``simulation.noise``,
  seeded per run);
- the trocar moved by up to ``trocar_offset_m`` (uniform in a ball), with the Cartesian
  references moved alike and q0 re-solved (inverse kinematics) so that the tool starts in the
  same pose relative to the trocar: only reachable positions (q0 inside the joint limits) are
  drawn;
- where asked (zero by default, ``REAL_ARM`` a real link's and drives' set): the command
  latency, the packet loss, each joint's Coulomb friction and the payload's mass error
  (``simulation.link``, ``simulation.plant``), drawn after everything else.

Every variant is validated like a file (``parse_scenario``), then run by ``hqp.sim.run.simulate`` in
local processes (``concurrent.futures.ProcessPoolExecutor``) or on a Dask cluster
(``dask.distributed.Client(address)``; ``pip install hqp[sweep]``). The parameters of run i come
from ``numpy.random.SeedSequence(seed).spawn(N)[i]``, so a sweep is reproducible and does not
depend on the number of workers or on the order in which runs finish.

Outputs: ``sweep.csv`` (one row per run: its parameters and its summary's numbers),
``sweep_summary.json`` and ``sweep.png`` (D max, tool-tip error and stability over the runs).

Modules: ``hqp.apps.sweep.perturbations`` (the ranges), ``hqp.apps.sweep.variants`` (the
draws), ``hqp.apps.sweep.limits`` (the runs and workers a machine takes), ``hqp.apps.sweep.runner``
(the runs and their back ends, ``Backend``, on which ``hqp.apps.margins`` runs its bisections'
rounds too), ``hqp.apps.sweep.report`` (the table, the summary and the plot). Set
``run_variant`` and ``DASK_CONNECT_TIMEOUT`` on this package, not on ``hqp.apps.sweep.runner``: the
runner reads them from here when a sweep runs.
"""

from __future__ import annotations

from hqp.apps.sweep.limits import MAX_RUNS, check_arguments, check_room
from hqp.apps.sweep.perturbations import REAL_ARM, Perturbations, SweepError, latency_periods
from hqp.apps.sweep.report import (
    RCM_THRESHOLD,
    format_sweep_summary,
    plot_sweep,
    summarize_sweep,
    sweep_figure,
    write_sweep,
)
from hqp.apps.sweep.runner import (
    DASK_CONNECT_TIMEOUT,
    Backend,
    SweepResult,
    run_sweep,
    run_variant,
)
from hqp.apps.sweep.variants import (
    IK_ATTEMPTS,
    IK_MARGIN,
    Variant,
    make_variant,
    make_variants,
    shifted_start,
)

__all__ = [
    "DASK_CONNECT_TIMEOUT",
    "IK_ATTEMPTS",
    "IK_MARGIN",
    "MAX_RUNS",
    "RCM_THRESHOLD",
    "REAL_ARM",
    "Backend",
    "Perturbations",
    "SweepError",
    "SweepResult",
    "Variant",
    "check_arguments",
    "check_room",
    "format_sweep_summary",
    "latency_periods",
    "make_variant",
    "make_variants",
    "plot_sweep",
    "run_sweep",
    "run_variant",
    "shifted_start",
    "summarize_sweep",
    "sweep_figure",
    "write_sweep",
]
