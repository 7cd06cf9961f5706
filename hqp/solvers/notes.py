"""The solvers' notes for people (``Solution.message``), one function each: the compiled cascade
(``hqp.runtime.compiled``) writes its notes with these too."""

from __future__ import annotations

import numpy as np

#: A level is "saturated" when the limits move δ_i from its unlimited value N_i g_i by more than
#: this fraction of max(‖N_i g_i‖∞, 1 N m); an inequality level, when its slack is above this
#: fraction of max(‖b‖∞, 1). The cascade's test, and the projector's where it saturates joints.
SATURATION_TOL = 1e-6

INVALID_DYNAMICS_NOTE = "level 1 not solved: non-finite dynamics (M⁻¹, its factor or ĥ)"


def invalid_note(i: int) -> str:
    return f"level {i + 1} not solved: non-finite J, F, acceleration or bound"


def not_converged_note(i: int, status: str, iterations: int) -> str:
    return f"level {i + 1} not solved: ProxSuite {status} after {iterations} it"


def infeasible_note(i: int, steps: int) -> str:
    return f"level {i + 1} not solved: its rows cannot all hold (active set, {steps} steps)"


def missed_bound_note(i: int, slack: float) -> str:
    return f"level {i + 1} saturated: its bound is missed by up to {slack:.3g}"


def widened_note(excess: float) -> str:
    return (
        "level 1: the torque limits and the joint limits are incompatible: the joint-"
        f"acceleration bounds widened by up to {excess:.3g} rad/s²"
    )


def saturation_note(i: int, change: float, lo, hi) -> str:
    """How much (``change`` [N m]) the limits moved level i's torque; at level 1, also where ĥ
    alone is outside (``lo``, ``hi``: the box on τ, τ_min − ĥ and τ_max − ĥ)."""
    note = f"level {i + 1} saturated: the limits move its torque by {change:.3g} N m"
    if lo is None or hi is None:
        return note
    outside = np.maximum(lo, -hi)  # (n,) [N m], > 0 where ĥ alone is outside a limit
    if i == 0 and np.any(outside > 0.0):
        joints = [int(j) + 1 for j in np.flatnonzero(outside > 0.0)]
        note += f"; ĥ alone is outside the limits at joints {joints}, by {outside.max():.3g} N m"
    return note


def level_note(name: str, i: int, value: float, iterations: int, box: tuple) -> str:
    """Level i's message from a note of the compiled tick (``name``: its C++ ``Note``, of
    level_problem.hpp, by name; ``value``: the number it quotes; ``box``: (lo, hi), the box on
    τ), in the Python solvers' words."""
    if name == "INVALID_TERM":
        return invalid_note(i)
    if name == "NOT_CONVERGED":
        from proxsuite import proxqp

        statuses = list(proxqp.QPSolverOutput.__members__)  # (in the C++ enum's order)
        return not_converged_note(i, statuses[int(value)], iterations)
    if name == "SATURATED":
        return saturation_note(i, value, *box)
    if name == "MISSED_BOUND":
        return missed_bound_note(i, value)
    if name == "WIDENED":
        return widened_note(value)
    if name == "INFEASIBLE":
        return infeasible_note(i, int(value))
    return INVALID_DYNAMICS_NOTE
