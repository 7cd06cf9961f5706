"""Keeping a collision's torque out of the higher levels.

The projectors make lower levels invisible to higher ones, but an external torque τ_ext (a
person leaning on the elbow) accelerates every task. A torque-controlled arm measures its joint
torques, so τ_ext can be estimated (KUKA's iiwa and DLR's LWR do it with a momentum observer,
whose estimate is τ_ext low-passed at the observer gain K_O: τ̂' = K_O (τ_ext − τ̂)). Adding

    τ_comp = −J_Aᵀ Λ_A J_A M⁻¹ τ̂_ext,    J_A = [J_1; …; J_k]   (the top k levels)

cancels the acceleration τ̂_ext gives those levels, J_A M⁻¹ (τ̂_ext + τ_comp) = 0, while the
part of τ_ext in their null space, (I − J_Aᵀ Λ_A J_A M⁻¹) τ_ext = N_{k+1} τ_ext, still acts on
the lower levels: the joint compliance yields to the collision and the tool does not.
"""

from __future__ import annotations

import math

import numpy as np

from hqp.core.errors import ConfigError
from hqp.core.linalg import AugmentedJacobians


class ExternalTorqueCompensation:
    """Estimate of τ_ext and its compensation torque for the top ``levels`` levels.

    Two estimates:

    - ``observer`` (what a robot has): the generalized-momentum observer (De Luca et al.),
      from q̇, the controller's model and the commanded torque only,

          r = K_O (p − p(0) − ∫ (τ_c − ĥ + Ṁq̇ + r) dt),   p = M q̇,

      so that ṙ = K_O (τ_ext − r). Whatever the model does not explain ends up in r: the
      contact's torque, and the model's own errors (a wrong mass, unmodelled friction).
      Discretised with Ṁq̇ dt ≈ (M_k − M_{k−1}) q̇ and the torque held over the period.
    - ``sensor``: the simulator's contact torque, low-passed at K_O: an ideal torque sensor.

    The torque the observer integrates (``observer_torque``) is, by default, the controller's
    own last command (``commanded``). Over a fieldbus that command acts a few periods late, or
    not at all when its packet is lost (the drives hold the last one), and the observer then
    reads the difference between what was commanded and what was applied as an external
    torque, which the compensation feeds back: with 3 ms of latency and K_O = 200 1/s,
    paper_improved.yaml's RCM error grows from 0.3 to 7.7 mm. ``reported`` integrates instead
    the torque the drives report having applied over the period (KUKA's FRI and Franka's
    libfranka send the commanded torque the robot used back with each measurement): the
    observer's model then holds whatever the link did.

    Args:
        levels: how many levels (from the top) the external torque is kept out of.
        observer_gain: K_O [1/s], the bandwidth of the estimate.
        period: the control period [s].
        estimator: ``observer`` or ``sensor``.
        observer_torque: ``commanded`` or ``reported`` (the observer's torque, above).
    """

    def __init__(
        self,
        levels: int,
        observer_gain: float,
        period: float,
        estimator: str = "observer",
        observer_torque: str = "commanded",
    ) -> None:
        if estimator not in ("observer", "sensor"):
            message = f"unknown estimator {estimator!r}: 'observer' or 'sensor'"
            raise ConfigError("<controller>", [("controller.external_torque.estimator", message)])
        if observer_torque not in ("commanded", "reported"):
            key = "controller.external_torque.observer_torque"
            message = f"unknown observer torque {observer_torque!r}: 'commanded' or 'reported'"
            raise ConfigError("<controller>", [(key, message)])
        self.observer_torque = observer_torque
        self.levels = levels
        self.gain = observer_gain
        self.period = period
        self.alpha = 1.0 - math.exp(-observer_gain * period)  # exact discretisation
        self.estimator = estimator
        self.estimate: np.ndarray | None = None
        self._previous: tuple[np.ndarray, ...] | None = None

    @property
    def needs_measurement(self) -> bool:
        """Whether a tick needs the measured external torque (the sensor estimate)."""
        return self.estimator == "sensor"

    @property
    def needs_reported_torque(self) -> bool:
        """Whether a tick needs the torque the drives report having applied (``tau_applied``):
        the momentum observer integrates it."""
        return self.estimator == "observer" and self.observer_torque == "reported"

    def reset(self) -> None:
        self.estimate = None
        self._previous = None

    def observe_momentum(
        self, M: np.ndarray, qdot: np.ndarray, h: np.ndarray, tau_c_previous: np.ndarray | None
    ) -> np.ndarray:
        """One step of the momentum observer; ``h`` is the model's ĥ (friction included) and
        ``tau_c_previous`` the torque that acted over the last period: the command of the
        previous tick, or the torque the drives report (``observer_torque``); None at the
        first tick."""
        p = M @ qdot
        if self._previous is None or tau_c_previous is None:
            self.estimate = np.zeros_like(qdot)
            self._integral = np.zeros_like(qdot)
            self._p0 = p
        else:
            M_prev, qdot_prev, h_prev = self._previous
            self._integral += self.period * (tau_c_previous - h_prev + self.estimate)
            self._integral += (M - M_prev) @ qdot_prev
            self.estimate = self.gain * (p - self._p0 - self._integral)
        self._previous = (M.copy(), qdot.copy(), h.copy())
        return self.estimate

    def observe(self, tau_ext: np.ndarray) -> np.ndarray:
        """Feed the measured external torque [N m]; returns the estimate τ̂_ext."""
        if self.estimate is None:
            self.estimate = np.zeros_like(tau_ext)
        self.estimate += self.alpha * (tau_ext - self.estimate)
        return self.estimate

    def torque(self, rows: AugmentedJacobians, M_inv: np.ndarray) -> np.ndarray:
        """τ_comp [N m] for the current estimate; ``rows``: the tick's augmented Jacobians (the
        row basis of the top ``levels`` levels is the one the solver uses below them)."""
        if self.estimate is None:
            return np.zeros(M_inv.shape[0])
        basis = rows.basis(self.levels)
        if basis is None or basis.rank == 0:
            return np.zeros_like(self.estimate)
        y = basis.B @ (M_inv @ self.estimate)
        return -basis.B.T @ (y / basis.sigma**2)
