"""The compiled cascade (hqp._core) against the Python cascade at random states: each level the
KKT point of its QP in either backend, so the two agree within 1e-9 (tests/test_compiled.py
has the tick's other checks and the variants these build on)."""

from __future__ import annotations

import numpy as np
import pytest
import test_compiled
from conftest import reported_torque
from test_compiled import (
    STATES,
    TOLERANCE,
    VARIANTS,
    _panda,
    _paper,
    _relative,
    both_backends,
    dropped,
)

from hqp.core.contract import LevelStatus

pytestmark = test_compiled.pytestmark

#: the Panda's cascade as shipped (joint limits, observer; the limits bind on most random states)
PANDA_CASCADE_VARIANTS = {"panda_rcm": {}}
#: random states of the Panda's cascade (~60 ms each in Python at such states: the iiwa's
#: variants cover the cascade's features at 1,000)
PANDA_CASCADE_STATES = 150


JOINT_LIMITS = {"position_margin_deg": 2.0, "velocity_margin": 0.1, "deceleration_deg_s2": 500.0}
#: the cascade's variants: the projector's, and with joint limits and the task objective
CASCADE_VARIANTS = {
    **{name: {**changes, "controller.solver": "cascade_qp"} for name, changes in VARIANTS.items()},
    "joint_limits": {"controller.solver": "cascade_qp", "controller.joint_limits": JOINT_LIMITS},
    "joint_limits_task_objective_fixtures": {
        **VARIANTS["fixtures"], "controller.solver": "cascade_qp",
        "controller.joint_limits": JOINT_LIMITS, "controller.qp": {"objective": "task"},
    },
    "joint_limits_binding_torque_observer": {
        **VARIANTS["observer"], "controller.solver": "cascade_qp",
        # (on the reported torque, which both backends are given alike: below)
        "controller.external_torque": {**VARIANTS["observer"]["controller.external_torque"],
                                       "observer_torque": "reported"},
        "controller.joint_limits": JOINT_LIMITS,
        "robot.torque_limits": {"scale": 0.3, "below_gravity_ok": True},
    },
}  # fmt: skip


@pytest.mark.parametrize("name", list(CASCADE_VARIANTS) + list(PANDA_CASCADE_VARIANTS))
def test_the_compiled_cascade_equals_the_python_cascade_at_random_states(name):
    """Each level is the KKT point of its QP in either backend (ProxSuite, each
    attempt polished to the KKT point), so they agree within 1e-9 wherever both
    solve every level (but at ill-conditioned vertices, at most 0.2 % of the states, within
    1e-7: below). At these states (random q, |q̇| up
    to the velocity limits: far harsher than a run's) a few levels stay unsolved (0-4 of 1,000
    states measured), in the one backend or the other: those states are counted, not compared.
    At an inequality level whose rows bind, only the split of τ between it and the levels below
    is loosely determined (see below): τ_c, τ and ĥ are compared, and each level's torque down
    to the first inequality level."""
    if name in PANDA_CASCADE_VARIANTS:
        scenario, states = _panda(**PANDA_CASCADE_VARIANTS[name]), PANDA_CASCADE_STATES
    else:
        scenario, states = _paper(**CASCADE_VARIANTS[name]), STATES
    robot, python, compiled = both_backends(scenario)
    assert python.solver.name == "cascade_qp"
    rng = np.random.default_rng(sum(map(ord, name)))
    worst, compared, differing, saturated, beyond = 0.0, 0, 0, 0, 0
    for t in np.sort(rng.uniform(0.0, 6.0, states)):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        qdot = rng.uniform(-1.0, 1.0, robot.nq) * robot.velocity_limits
        tau_ext = rng.normal(scale=5.0, size=robot.nq)
        # both backends' observers integrate the same torque (the Python tick's last command),
        # so that each state's inputs are the same: with each its own, a difference at one
        # degenerate vertex (4.6e-8) carried through the observer's state to the next states
        # and grew to 1.7e-5 over 35 of them (measured on an AVX-512 machine, where ProxSuite's
        # Python module is its AVX-512 build and the compiled tick's is not)
        reported = reported_torque(python)
        a = python.compute(float(t), q, qdot, tau_ext, reported)
        b = compiled.compute(float(t), q, qdot, tau_ext, reported)
        if not (a.solution.solved and b.solution.solved):
            differing += a.solution.statuses != b.solution.statuses
            continue
        compared += 1
        saturated += any(s is not LevelStatus.SOLVED for s in a.solution.statuses)
        pairs = [(a.tau_c, b.tau_c), (a.tau, b.tau), (a.h, b.h)]
        # each level's torque relative to the tick's, where no inequality level is above it:
        # an inequality level's QP is flat in δ (its regularisation is 1e-6), so where its rows
        # bind, the split of τ between it and the levels below is determined to ~1e-6 N m only
        # (measured), while τ is exact
        whole = max(1.0, float(np.max(np.abs(a.tau))))
        for term, x, y in zip(a.terms, a.solution.deltas, b.solution.deltas, strict=True):
            if term.bound is not None:
                break
            pairs.append((x / whole, y / whole))
        for ta, tb in zip(a.terms, b.terms, strict=True):
            assert (ta.bound is None) == (tb.bound is None)
            if ta.bound is not None:
                pairs += [(ta.bound.J, tb.bound.J), (ta.bound.lower, tb.bound.lower)]
        here = max(_relative(x, y) for x, y in pairs)
        worst, beyond = max(worst, here), beyond + (here > TOLERANCE)
        assert a.solution.statuses == b.solution.statuses
        assert dropped(a.solution) == dropped(b.solution)
        assert a.solution.message.split(" after ")[0] == b.solution.message.split(" after ")[0]
    # (at a degenerate vertex below binding limits a level's exact solution can be 1e4 times as
    # sensitive to the levels above as their rounding: one state of joint_limits_binding_torque_
    # observer's 1,000, 1.3e-11 N m at level 1 -> 8e-8 N m at level 2, 1.5e-9 relative in τ_c;
    # one state of binding_torque_limits' 1,000 on an AVX-512 machine, 2.4e-8 in τ_c, where
    # numpy's kernels round otherwise than Eigen's)
    assert beyond <= 0.002 * compared and worst <= 100 * TOLERANCE, (beyond, worst)
    # nearly every state is compared, and the limits bind on most of those (the QPs are needed)
    assert compared >= 0.99 * states, (compared, differing)
    assert saturated >= 0.5 * compared, saturated
