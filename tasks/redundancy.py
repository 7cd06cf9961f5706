"""Redundancy resolution for the lowest level: a joint torque along the gradient of two measures
of the posture, so that the self-motion the levels above leave free moves the arm away from
singularities and joint limits while those levels hold.

    t = q,   J = I (n × n),
    F = sat(k_w ∇ log w(q) + F_lim(q)) − d_j M(q) q̇

- w(q) = √det(S Sᵀ), the manipulability of Yoshikawa ("Manipulability of robotic mechanisms",
  IJRR 4(2), 1985) of the arm's 6 × n spatial Jacobian S (Pinocchio's WORLD joint Jacobians,
  column k the twist of joint k). A shift of the reference point multiplies S by a matrix of
  determinant 1 and a change of length unit by a constant, so ∇ log w is the same for the tool
  tip's Jacobian in any frame and any unit. For a serial chain of revolute joints
  ∂S_j/∂q_k = S_k × S_j (the motion cross product) for k < j, 0 otherwise, so

      ∂ log w / ∂q_k = tr((S Sᵀ + ε² I)⁻¹ S (∂S/∂q_k)ᵀ) = Σ_{j>k} G_j · (S_k × S_j),
      G = (S Sᵀ + ε² I)⁻¹ S,

  with ε = EPSILON keeping it finite at a singularity. w → 0 at the elbow's (A4 = 0 on the
  iiwa), so ∇ log w pushes away from it; k_w [N m] is the torque per unit of the gradient [1/rad].
- F_lim: the gradient of a joint-limit potential in the spirit of Liégeois's joint-range
  availability ("Automatic supervisory control of the configuration and behavior of
  multibody mechanisms", IEEE SMC 7(12), 1977), zero in the middle of each range so that it does
  not pull joints towards a centre the task does not need (the iiwa's A2 = 0 or A6 = 0 are
  singular): F_lim,j = −k_l s_j, s_j = (q_j − u_j)/zone above u_j = q_max,j − margin − zone,
  (q_j − l_j)/zone below l_j, 0 between; k_l [N m] is its torque at the margin. Its rows are
  every joint's, always (J = I), unlike ``joint_limit_avoidance``'s, which switch on and off.
- sat clips each joint's torque to ±``max_torque``; the damping d_j M q̇ (Khatib's null-space
  damping, as ``joint_compliance``'s) makes the self-motion settle where the gradients balance.
- The gradient torque is scaled by clip((t − t_start)/ramp, 0, 1): off until ``t_start`` [s],
  on over ``ramp`` [s] (0: at once). While the tool tip is at the trocar the RCM's rows lie in
  the span of the tip's and protect nothing of its own; a task that starts after the insertion,
  as ``joint_compliance``'s latch does, leaves the insertion as it was (lateral_redundancy.yaml).

The task has no reference: its error and reference in the log are zero and q.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hqp.core.schema import NonNegative, Positive
from hqp.model.state import RobotState

from .base import CompiledTwin, Target, Task, TaskConfig, TaskTerm

#: ε of ``∇ log w``'s regularisation (the squared singular values below ε² are lifted)
EPSILON = 1e-6


class RedundancyConfig(TaskConfig):
    type: Literal["redundancy"]
    manipulability_gain: NonNegative = 1.0  # k_w [N m]: torque per unit of ∇ log w [1/rad]
    limit_gain: NonNegative = 10.0  # k_l [N m]: the joint-limit torque at the margin
    margin_deg: NonNegative = 2.0  # [deg] the range is shrunk by this at each end
    zone_deg: Positive = 20.0  # [deg] the joint-limit torque grows over this before the margin
    max_torque: Positive = 10.0  # [N m] each joint's gradient torque is clipped to this
    damping_ratio: NonNegative = 30.0  # d_j [1/s]: D = d_j M(q)
    t_start: NonNegative = 0.0  # [s] the gradient torque is off before
    ramp: NonNegative = 0.0  # [s] and grows to its full value over this (0: at once)


def log_manipulability_gradient(S: np.ndarray, eps: float = EPSILON) -> np.ndarray:
    """∇ log w (n,) [1/rad] of the spatial Jacobian S (6, n) of a serial chain of revolute
    joints, [linear; angular] rows (module docstring)."""
    G = np.linalg.solve(S @ S.T + eps**2 * np.eye(6), S)  # (6, n)
    v, w = S[:3], S[3:]
    n = S.shape[1]
    grad = np.zeros(n)
    for k in range(n - 1):
        # S_k × S_j for j > k: (ω_k × v_j + v_k × ω_j, ω_k × ω_j)
        wk, vk = w[:, k : k + 1], v[:, k : k + 1]
        linear = np.cross(wk, v[:, k + 1 :], axis=0) + np.cross(vk, w[:, k + 1 :], axis=0)
        angular = np.cross(wk, w[:, k + 1 :], axis=0)
        grad[k] = np.sum(G[:3, k + 1 :] * linear) + np.sum(G[3:, k + 1 :] * angular)
    return grad


def limit_torque(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, zone: float, gain: float):
    """F_lim (n,) [N m] for the zone edges ``lower``/``upper`` (module docstring)."""
    s = np.maximum(q - upper, 0.0) / zone - np.maximum(lower - q, 0.0) / zone
    return -gain * s


class Redundancy(Task):
    Config = RedundancyConfig
    quantity = "q.redundancy"

    def __init__(self, config: RedundancyConfig, initial: RobotState) -> None:
        super().__init__(config, initial)
        model = initial.model
        if any(model.parents[i] != i - 1 for i in range(1, model.njoints)) or model.nq != model.nv:
            raise ValueError(f"task {config.name!r}: needs a serial chain of revolute joints")
        margin, self.zone = np.deg2rad(config.margin_deg), np.deg2rad(config.zone_deg)
        self.zone_lower = np.asarray(model.lowerPositionLimit) + margin + self.zone  # (n,) [rad]
        self.zone_upper = np.asarray(model.upperPositionLimit) - margin - self.zone
        self.k_w, self.k_l = config.manipulability_gain, config.limit_gain
        self.max_torque, self.d = config.max_torque, config.damping_ratio
        self.t_start, self.ramp = config.t_start, config.ramp
        self._n = initial.n
        self._J = np.eye(self._n)
        self._J.flags.writeable = False
        self._zeros = np.zeros(self._n)
        self._zeros.flags.writeable = False

    @property
    def dim(self) -> int:
        return self._n

    def compiled_twin(self) -> CompiledTwin:
        arguments = (self.name, self.zone_lower, self.zone_upper, self.zone, self.k_w, self.k_l)
        timing = (self.max_torque, self.d, self.t_start, self.ramp)
        return CompiledTwin("add_redundancy", (*arguments, *timing))

    def kinematics(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        return state.q, self._J

    def target(self, state: RobotState, t: float) -> Target:
        return Target(state.q)

    def gradient_torque(self, state: RobotState) -> np.ndarray:
        """sat(k_w ∇ log w + F_lim) (n,) [N m] at the updated state."""
        torque = limit_torque(state.q, self.zone_lower, self.zone_upper, self.zone, self.k_l)
        if self.k_w:
            torque = torque + self.k_w * log_manipulability_gradient(state.data.J)
        return np.clip(torque, -self.max_torque, self.max_torque)

    def scale(self, t: float) -> float:
        """The gradient torque's share at time t [s]: 0 before t_start, 1 after the ramp."""
        if t < self.t_start:
            return 0.0
        return 1.0 if t >= self.t_start + self.ramp else (t - self.t_start) / self.ramp

    def compute(self, state: RobotState, t: float) -> TaskTerm:
        share = self.scale(t)
        F = -self.d * (state.M @ state.v)
        if share > 0.0:
            F = share * self.gradient_torque(state) + F
        return TaskTerm(self._J, F, self._zeros, state.q, state.q)
