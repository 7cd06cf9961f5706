"""The momentum observer on the torque the drives report (``observer_torque: reported``).

Over a fieldbus the command acts a few periods late, or is held when its packet is lost; an
observer that integrates the controller's own last command reads the difference as an external
torque. With the torque the drives report (``tau_applied``) it integrates what acted. Checked:
without a link the two are the same computation, bit for bit; with 3 ms of latency the reported
torque keeps the RCM where the commanded one does not; the input is required and checked as the
tick's other inputs; and the two backends agree on it.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS, compiled_core

import hqp
from hqp.config.build import build_controller, initial_state
from hqp.core.errors import MeasurementError, StateError
from hqp.runtime.compiled import load_core
from hqp.sim.run import simulate

IMPROVED = CONFIGS / "paper_improved.yaml"
BACKENDS = ["python", "compiled"] if load_core() is not None else ["python"]


def _scenario(observer_torque: str, backend: str = "compiled", **simulation) -> hqp.Scenario:
    data = hqp.load_scenario(IMPROVED).model_dump()
    data["controller"]["external_torque"]["observer_torque"] = observer_torque
    data["controller"]["backend"] = backend
    data["simulation"].update(simulation)
    return hqp.parse_scenario(data, "paper_improved, observer torque")


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_a_link_the_reported_torque_is_the_commanded_one(backend):
    """Without latency or loss the drives report the last command: the same run, every column
    of the log bit for bit (through the collision, where the observer's estimate matters)."""
    runs = [simulate(_scenario(kind, backend), duration=3.5) for kind in ("commanded", "reported")]
    assert all(r.stable for r in runs)
    for key, column in runs[0].log.items():
        np.testing.assert_array_equal(runs[1].log[key], column, err_msg=key)
    assert runs[0].summary["collision_external_torque_peak_nm"] > 5.0  # (the contact happened)


def test_with_3_ms_of_latency_the_reported_torque_keeps_the_rcm():
    """paper_improved.yaml with its command 3 periods late: the observer on its own command
    feeds the link's delay back: at the file's K_O = 1/dt the loop is unstable (the arm stops
    within 0.1 s, the RCM error over 2 mm by then; with the earlier K_O = 200 and the paper's
    RCM gains it ran, to 7.7 mm). On the reported torque the RCM error stays within the
    retuning's 0.5 mm, through the collision."""
    link = {"command_latency": 3}
    commanded, reported = (
        simulate(_scenario(kind, link=link)) for kind in ("commanded", "reported")
    )
    assert not commanded.stable and commanded.summary["simulated_s"] < 0.1
    assert commanded.summary["rcm_distance_max_m"] > 2e-3
    assert reported.stable
    assert reported.summary["rcm_distance_max_m"] < 0.5e-3
    assert reported.summary["rcm_distance_max_collision_m"] < 0.5e-3


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_reported_torque_is_required_and_checked_as_a_measurement(backend):
    scenario = _scenario("reported", backend)
    controller = build_controller(scenario)
    q, qdot = initial_state(scenario)
    with pytest.raises(StateError, match="tau_applied"):
        controller.compute(0.0, q, qdot)
    with pytest.raises(StateError, match="tau_applied must be 7 finite values"):
        controller.compute(0.0, q, qdot, None, np.full(7, np.nan))
    with pytest.raises(StateError, match="tau_applied"):
        controller.compute(0.0, q, qdot, None, np.zeros(3))
    with pytest.raises(MeasurementError, match="tau_applied of joint A1"):
        controller.compute(0.0, q, qdot, None, np.array([1e4, 0, 0, 0, 0, 0, 0.0]))
    out = controller.compute(
        0.0, q, qdot, None, [0, 0, 0, 0, 0, 0, 0]
    )  # (a list of ints: converted)
    assert np.all(np.isfinite(out.tau_c))


def test_the_backends_integrate_the_same_reported_torque():
    """Both backends over 200 ticks of random states and random reported torques (a latency and
    losses make them anything within the torque box): the torque and the estimate within 1e-9
    relative."""
    compiled_core()
    controllers = [build_controller(_scenario("reported", b)) for b in ("python", "compiled")]
    q0, _ = initial_state(_scenario("reported"))
    rng = np.random.default_rng(4)
    limits = controllers[0].limits.upper
    q, qdot = q0.copy(), np.zeros(7)
    for k in range(200):
        q = q + 1e-3 * rng.normal(size=7)
        qdot = 0.2 * rng.normal(size=7)
        applied = rng.uniform(-0.3, 0.3, 7) * limits
        a, b = (c.compute(1e-3 * k, q, qdot, None, applied) for c in controllers)
        scale = np.linalg.norm(a.tau_c)
        assert np.linalg.norm(a.tau_c - b.tau_c) <= 1e-9 * scale, k
        ea, eb = controllers[0].external.estimate, controllers[1].compiled.estimate
        assert np.linalg.norm(ea - eb) <= 1e-9 * max(np.linalg.norm(ea), 1.0), k
    assert np.linalg.norm(ea) > 1.0  # (the reported torques are not the commands: r is not 0)
