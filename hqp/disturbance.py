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

from .errors import ConfigError
from .linalg import AugmentedJacobians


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

    Args:
        levels: how many levels (from the top) the external torque is kept out of.
        observer_gain: K_O [1/s], the bandwidth of the estimate.
        period: the control period [s].
        estimator: ``observer`` or ``sensor``.
    """

    def __init__(
        self,
        levels: int,
        observer_gain: float,
        period: float,
        estimator: str = "observer",
    ) -> None:
        if estimator not in ("observer", "sensor"):
            message = f"unknown estimator {estimator!r}: 'observer' or 'sensor'"
            raise ConfigError("<controller>", [("controller.external_torque.estimator", message)])
        self.levels = levels
        self.gain = observer_gain
        self.period = period
        self.alpha = 1.0 - math.exp(-observer_gain * period)  # exact discretisation
        self.estimator = estimator
        self.estimate: np.ndarray | None = None
        self._previous: tuple[np.ndarray, ...] | None = None

    @property
    def needs_measurement(self) -> bool:
        return self.estimator == "sensor"

    def reset(self) -> None:
        self.estimate = None
        self._previous = None

    def observe_momentum(
        self, M: np.ndarray, qdot: np.ndarray, h: np.ndarray, tau_c_previous: np.ndarray | None
    ) -> np.ndarray:
        """One step of the momentum observer; ``h`` is the model's ĥ (friction included) and
        ``tau_c_previous`` the torque commanded at the previous tick (None at the first)."""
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
