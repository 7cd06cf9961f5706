"""(a) of the latency study (``latency.py``): the task-space inertias along a run, each level's
Λ_{i|N} = (J_i M⁻¹ N_i J_iᵀ)⁻¹ in the null space of the equality levels above it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from common import apply, commanded_observer
from latency_conditions import BLOCKED, PAYLOAD, PAYLOAD_ERROR, PERIOD, SAMPLE, payload_mass
from latency_measure import scenario, simulate

import hqp
from hqp.core.contract import augmented_jacobians
from hqp.core.linalg import whiten
from hqp.sim.run import RunResult


def python_tick(data: dict, base: Path) -> hqp.Controller:
    """The Python tick of ``data`` (which the samples read: its ``RobotState``), its observer
    integrating the commanded torque (a tick here is not part of a run)."""
    return hqp.build_controller(scenario(commanded_observer(data), base), backend="python")


def level_samples(data: dict, base: Path, result: RunResult, masses) -> dict:
    """Per payload mass and level: the samples of Λ⁻¹ = J M⁻¹ N Jᵀ over ``result``'s run (m×m,
    blocked directions zeroed) and of M, with their times."""
    log = result.log
    step = max(1, round(SAMPLE / PERIOD))
    ticks = range(0, len(log["t"]), step)
    out: dict = {}
    for mass in masses:
        payload = PAYLOAD | {"mass": mass} if mass > 0.0 else None
        controller = python_tick(apply(data, {"robot.payload": payload}), base)
        per_level: dict[str, dict] = {}
        for k in ticks:
            t = float(log["t"][k])
            o = controller.compute(t, log["q"][k], log["qdot"][k])
            st = controller.state
            rows = augmented_jacobians(controller.solver, o.terms, st.M_chol)
            for i, (task, term) in enumerate(zip(controller.tasks, o.terms, strict=True)):
                J = term.bound.J if term.bound is not None else term.J
                Linv = _nullspace_mobility(J, rows.basis(i), st.M_chol)
                entry = per_level.setdefault(task.name, {"t": [], "Linv": [], "M": []})
                entry["t"].append(t)
                entry["Linv"].append(Linv)
                entry["M"].append(st.M.copy())
        out[mass] = per_level
    return out


def _nullspace_mobility(J, basis, M_chol) -> np.ndarray:
    """J M⁻¹ N Jᵀ (m × m) with the blocked directions' eigenvalues set to 0."""
    Jw = whiten(J, M_chol)
    P = Jw
    if basis is not None and basis.rank:
        W = whiten(basis.B, M_chol) / basis.sigma[:, None]
        P = P - (P @ W.T) @ W
    A = P @ P.T
    scale = float(np.linalg.eigvalsh(Jw @ Jw.T).max()) if Jw.size else 0.0
    w, V = np.linalg.eigh(A)
    w = np.where(w > BLOCKED * scale, w, 0.0) if scale > 0.0 else np.zeros_like(w)
    return (V * w) @ V.T


def directions(Linv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The free directions' inertias Λ_i (ascending) and their unit directions (columns)."""
    w, V = np.linalg.eigh(Linv)
    free = w > 1e-9 * max(float(w.max()), 0.0)  # (the zeroed ones come back as rounding)
    if not w.max() > 0.0:
        free[:] = False
    lam, V = 1.0 / w[free], V[:, free]
    order = np.argsort(lam)
    return lam[order], V[:, order]


def inertia_ranges(level: dict) -> list[dict]:
    """Each sorted eigenvalue's smallest and largest value over the samples (and when), over
    the samples with the usual number of free directions (at the start, with the tip at the
    trocar, the rows above can be dependent and leave a level more)."""
    per_sample = [directions(Linv)[0] for Linv in level["Linv"]]
    counts = [len(lam) for lam in per_sample]
    usual = max(set(counts), key=counts.count)
    ranges: list[dict] = [{"min": math.inf, "max": 0.0} for _ in range(usual)]
    for t, lam in zip(level["t"], per_sample, strict=True):
        if len(lam) != usual:
            continue
        for r, x in zip(ranges, lam, strict=True):
            if x < r["min"]:
                r["min"], r["t_min"] = float(x), t
            if x > r["max"]:
                r["max"], r["t_max"] = float(x), t
    if usual < max(counts):
        ranges[0]["samples_left_out"] = sum(c != usual for c in counts)
    return ranges


def lightest(level: dict) -> float:
    """The smallest free-direction inertia over every sample."""
    return min(float(directions(Linv)[0].min()) for Linv in level["Linv"] if Linv.any())


def heaviest(level: dict) -> float:
    """The largest free-direction inertia over every sample."""
    return max(float(directions(Linv)[0].max()) for Linv in level["Linv"] if Linv.any())


def along_nominal_run(data: dict, today: dict, base: Path) -> tuple[RunResult, dict, tuple]:
    """(a): today's nominal run, and the samples of its inertias for the payload as known and
    20 % off (``level_samples``), per payload mass [kg] (ascending), printed per level."""
    nominal_today = simulate(today, base)
    m0 = payload_mass(data)
    masses = tuple(sorted({max(m0 - PAYLOAD_ERROR, 0.0), m0, m0 + PAYLOAD_ERROR}))
    samples = level_samples(today, base, nominal_today, masses)
    print(
        f"(a) task-space inertias along today's nominal run (every {SAMPLE * 1e3:g} ms), "
        f"per direction (ascending), min-max; plant payload "
        f"{' / '.join(f'{m:g}' for m in masses)} kg"
    )
    for lvl in samples[m0]:
        per_mass = [inertia_ranges(samples[m][lvl]) for m in masses]
        text = "; ".join(
            " / ".join(f"{r[j]['min']:.4g}-{r[j]['max']:.4g}" for r in per_mass)
            for j in range(min(len(r) for r in per_mass))
        )
        print(f"    {lvl:12s} {text}")
    return nominal_today, samples, masses
