"""The latency study's design point and conditions (``latency.py``): the bandwidth rule's
numbers, the combined real-arm condition as changes of a configuration's data, and the gains of
each file before its retuning (``TODAY``)."""

from __future__ import annotations

import math

# -- the rule --------------------------------------------------------------------------------
PERIOD = 0.001  # [s] the control period (every configuration's)
LATENCY = 3  # [periods] the command latency the gains are designed for
T_BUDGET = (LATENCY + 0.5) * PERIOD  # [s] the latency + half the zero-order hold
PHI_M = math.radians(45.0)  # the phase margin kept at the crossover
OMEGA_MAX = PHI_M / T_BUDGET  # [rad/s] 224: the largest crossover
ZETA = 1.0  # the damping ratio kept where it is lowest
#: the tool tip's lateral damping ratio at the insertion's lateral error peak, where ζ = 1
#: misses the target under the condition: of ``LATERAL_ZETAS``, the one whose worst combined
#: run is furthest inside the criteria (``lateral_damping``)
LATERAL_ZETA = {"virtual_fixture": 1.25}
LATERAL_ZETAS = (1.0, 1.25, 1.5, 1.75)
K_O_MAX = 1.0 / PERIOD  # [1/s] the observer's pole 1 - K_O dt at 0
K_O = 500.0  # [1/s] the observer's gain: 2 OMEGA_MAX = 448, rounded up
#: the sweep's measurement noise (hqp.apps.sweep's defaults), for the observer-gain runs
NOISE = {"simulation.noise": {"q_std_deg": 0.01, "qdot_std_deg_s": 0.5, "seed": 0}}
#: a direction whose J M⁻¹ N Jᵀ eigenvalue is below this fraction of J M⁻¹ Jᵀ's largest is
#: blocked by the levels above (its Λ unbounded): left out
BLOCKED = 1e-6
SAMPLE = 0.02  # [s] between the samples of the inertias along a run

# -- the condition ---------------------------------------------------------------------------
PAYLOAD = {"mass": 1.0, "com": [0.0, 0.0, 0.05]}  # an instrument and its drive on the flange
PAYLOAD_ERROR = 0.2  # [kg]: 20 % of it, either way
SEEDS = [0, 1, 2]  # of the packet losses
D_TARGET, TIP_TARGET = 0.5e-3, 2.0e-3  # [m]


def payload_mass(data: dict) -> float:
    """The payload the controller knows [kg] (0 without one)."""
    return float((data["robot"].get("payload") or {}).get("mass", 0.0))


def conditions(data: dict) -> dict:
    """``CONDITIONS`` less those whose plant payload would be negative (no nominal payload)."""
    m0 = payload_mass(data)
    return {
        k: v
        for k, v in CONDITIONS.items()
        if not v or m0 + v["simulation.plant"]["payload_error"]["mass"] >= 0.0
    }


def combined(sign: float, seed: int) -> dict:
    """The dotted-path changes of the combined condition (the payload error's sign, the seed)."""
    return {
        "simulation.link": {
            "command_latency": LATENCY,
            "packet_loss": 0.01,
            "max_burst": 3,
            "seed": seed,
        },
        "simulation.plant": {
            "coulomb_friction": 1.0,
            "payload_error": {"mass": sign * PAYLOAD_ERROR, "com": [0.0, 0.0, 0.0]},
        },
    }


CONDITIONS = {"nominal": {}} | {
    f"combined{'+' if s > 0 else '-'}{PAYLOAD_ERROR:g}kg_seed{seed}": combined(s, seed)
    for s in (1.0, -1.0)
    for seed in SEEDS
}
LATENCY_30S = {"simulation.link": {"command_latency": LATENCY}, "simulation.duration": 30.0}

#: other changes of a retuned file, each run alone on top of it (name: changes)
VARIANTS = {
    "virtual_fixture": {"compensate_levels=2": {"controller.external_torque.compensate_levels": 2}},
}

#: today's gains (main's configs/*.yaml before this retuning), as changes of the retuned file;
#: "@name" picks the stack entry of that name
_IIWA = {
    "controller.external_torque.observer_gain": 200.0,
    "controller.stack.@rcm.stiffness": 500.0,
    "controller.stack.@rcm.damping": 50.0,
    "controller.stack.@tool_tip.stiffness": 5000.0,
    "controller.stack.@tool_tip.damping": 1500.0,
    "controller.stack.@posture.stiffness": 100.0,
    "controller.stack.@posture.damping_ratio": 30.0,
}
TODAY = {
    "paper_improved": _IIWA,
    "torque_limited": _IIWA,
    "lateral": _IIWA | {"controller.external_torque.observer_gain": 500.0},
    "virtual_fixture": _IIWA | {"controller.external_torque.compensate_levels": 2},
    "panda_rcm": {
        "controller.external_torque.observer_gain": 200.0,
        "controller.stack.@rcm.stiffness": 620.0,
        "controller.stack.@rcm.damping": 62.0,
        "controller.stack.@tool_tip.stiffness": 3900.0,
        "controller.stack.@tool_tip.damping": 1180.0,
        "controller.stack.@posture.stiffness": 60.0,
        "controller.stack.@posture.damping_ratio": 30.0,
    },
}
