"""The projector solver, eqs. (3)–(5): null-space properties, reduction to JᵀF, rank deficiency."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_configuration

import hqp
from hqp.core.contract import Dynamics
from hqp.core.linalg import DEFAULT_RANK_TOL, row_basis
from hqp.solvers.projector import ProjectorSolver


def nullspace_projector(
    J_A: np.ndarray, M: np.ndarray, rank_tol: float = DEFAULT_RANK_TOL
) -> np.ndarray:
    """Dynamically consistent null-space projector of eq. (4), ``N = I − J_Aᵀ Λ_A J_A M⁻¹``.

    ``Λ_A = (J_A M⁻¹ J_Aᵀ)⁻¹`` is replaced by the truncated inverse of ``hqp.core.linalg``,
    so N is defined for rank-deficient ``J_A`` too. N maps joint torques to torques that
    produce no acceleration of the tasks in ``J_A``: ``J_A M⁻¹ N = 0``.
    """
    n = M.shape[0]
    L = np.linalg.cholesky(M)
    basis = row_basis(J_A, L, rank_tol)
    if basis.rank == 0:
        return np.eye(n)
    M_inv_Bt = np.linalg.solve(M, basis.B.T)  # (n, k)
    return np.eye(n) - basis.B.T @ ((M_inv_Bt / basis.sigma**2).T)


def random_paper_ticks(scenario, count: int, seed: int):
    """(controller, output) at random states: q within limits, random q̇ and t."""
    rng = np.random.default_rng(seed)
    controller = hqp.build_controller(scenario, backend="python")
    robot = hqp.build_robot(scenario.robot)
    for _ in range(count):
        q = random_configuration(robot, rng)
        yield controller, controller.compute(rng.uniform(0, 6), q, rng.normal(scale=0.5, size=7))


def test_eq4_projector_annihilates_higher_task_accelerations(paper_scenario):
    for controller, out in random_paper_ticks(paper_scenario, 50, seed=10):
        st = controller.state
        rows = []
        for term in out.terms:
            if rows:
                J_A = np.vstack(rows)
                N = nullspace_projector(J_A, st.M)
                scale = np.linalg.norm(J_A @ st.M_inv)
                assert np.linalg.norm(J_A @ st.M_inv @ N) <= 1e-9 * scale
                np.testing.assert_allclose(N @ N, N, atol=1e-8 * np.linalg.norm(N))  # a projector
            rows.append(term.J)


def test_lower_levels_cause_no_acceleration_of_higher_tasks(paper_scenario):
    for controller, out in random_paper_ticks(paper_scenario, 50, seed=11):
        M_inv = controller.state.M_inv
        for i, delta in enumerate(out.solution.deltas):
            for higher in out.terms[:i]:
                accel = higher.J @ M_inv @ delta
                assert np.linalg.norm(accel) <= 1e-9 * (
                    1 + np.linalg.norm(higher.J @ M_inv) * np.linalg.norm(delta)
                )


def test_projector_matches_the_formula_with_an_explicit_inverse(paper_scenario):
    """Where Λ_A is well conditioned, eq. (4) with np.linalg.inv gives the same τ (eq. 3)."""
    checked = 0
    for controller, out in random_paper_ticks(paper_scenario, 50, seed=12):
        st = controller.state
        M_inv = st.M_inv
        tau = np.zeros(7)
        rows = []
        well_conditioned = True
        for term in out.terms:
            g = term.J.T @ term.F
            if rows:
                J_A = np.vstack(rows)
                Omega = J_A @ M_inv @ J_A.T
                if np.linalg.cond(Omega) > 1e8:
                    well_conditioned = False
                    break
                J_pinv = M_inv @ J_A.T @ np.linalg.inv(Omega)  # inertia-weighted pseudo-inverse
                np.testing.assert_allclose(J_A @ J_pinv, np.eye(J_A.shape[0]), atol=1e-9)
                g = (np.eye(7) - J_A.T @ J_pinv.T) @ g
            tau += g
            rows.append(term.J)
        if well_conditioned:
            checked += 1
            np.testing.assert_allclose(out.tau, tau, rtol=1e-9, atol=1e-9)
    assert checked >= 40


def test_one_level_is_the_transpose_jacobian_law():
    rng = np.random.default_rng(13)
    A = rng.normal(size=(7, 7))
    M = A @ A.T + np.eye(7)
    L = np.linalg.cholesky(M)
    J = rng.normal(size=(3, 7))
    F = rng.normal(size=3)

    class Term:  # the least a solver reads (``hqp.core.contract.Term``)
        acceleration = bound = None

    term = Term()
    term.J, term.F = J, F
    sol = ProjectorSolver([3]).solve([term], Dynamics(M, L, np.linalg.inv(M), np.zeros(7)))
    np.testing.assert_allclose(sol.tau, J.T @ F, rtol=1e-14)


class _T:
    def __init__(self, J, F):
        self.J, self.F, self.acceleration, self.bound = J, F, None, None


@pytest.mark.parametrize(
    "q_deg",
    [
        [0, 0, 0, 0, 0, 0, 0],  # stretched: shoulder, elbow and wrist singular
        [15.2, 31.9, 50.5, 115.9, -127.3, 0.0, 0],  # wrist singularity (A6 = 0)
        [0, 45, 0, 0, 0, 0, 0],  # elbow singular (A4 = 0)
    ],
)
def test_finite_torques_at_singular_configurations(paper_scenario, q_deg):
    controller = hqp.build_controller(paper_scenario, backend="python")
    out = controller.compute(1.0, np.deg2rad(q_deg), np.full(7, 0.2))
    assert np.all(np.isfinite(out.tau_c))
    st = controller.state
    tip = out.terms[0].J
    for delta in out.solution.deltas[1:]:  # still strict at the singularity
        assert np.linalg.norm(tip @ st.M_inv @ delta) <= 1e-8 * (1 + np.linalg.norm(delta))
    if not any(q_deg):  # stretched arm, all axes in one plane: the tip moves along x only
        assert np.linalg.matrix_rank(tip, tol=1e-9) == 1
        assert out.solution.levels[1].rank_dropped == 2


def test_rank_deficient_stacks_stay_finite_and_strict():
    """A repeated task, a row in the span of higher rows, a zero row."""
    rng = np.random.default_rng(14)
    A = rng.normal(size=(7, 7))
    M = A @ A.T + np.diag(np.r_[np.ones(6), 3e-4])
    L = np.linalg.cholesky(M)
    dyn = Dynamics(M, L, np.linalg.inv(M), np.zeros(7))
    J1 = rng.normal(size=(3, 7))
    terms = [
        _T(J1, rng.normal(size=3)),
        _T(J1.copy(), rng.normal(size=3)),  # the same task again: no freedom left for it
        _T((rng.normal(size=3) @ J1)[None, :], np.ones(1)),  # in the span of the first rows
        _T(np.zeros((1, 7)), np.ones(1)),
        _T(np.eye(7), rng.normal(size=7)),
    ]
    sol = ProjectorSolver([3, 3, 1, 1, 7]).solve(terms, dyn)
    assert np.all(np.isfinite(sol.tau))
    np.testing.assert_allclose(
        sol.deltas[1], 0.0, atol=1e-9
    )  # fully dependent: contributes nothing
    np.testing.assert_allclose(sol.deltas[2], 0.0, atol=1e-9)
    np.testing.assert_allclose(sol.deltas[3], 0.0, atol=1e-12)  # zero row: J^T F = 0
    # 8 rows above, rank 3
    assert sol.levels[2].rank_dropped == 3 and sol.levels[4].rank_dropped == 5
    np.testing.assert_allclose(J1 @ dyn.M_inv @ sol.deltas[4], 0.0, atol=1e-9)


def test_row_basis_is_whitened_orthogonal():
    rng = np.random.default_rng(15)
    A = rng.normal(size=(7, 7))
    M = A @ A.T + np.eye(7)
    J = np.vstack([rng.normal(size=(4, 7)), np.zeros((1, 7))])
    J[3] = J[0] + 2 * J[1]
    basis = row_basis(J, np.linalg.cholesky(M))
    assert basis.rank == 3 and basis.dropped == 2
    np.testing.assert_allclose(
        basis.B @ np.linalg.inv(M) @ basis.B.T, np.diag(basis.sigma**2), atol=1e-10
    )
    # the kept rows span the rows of J
    P = basis.B.T @ np.linalg.pinv(basis.B.T)
    np.testing.assert_allclose(P @ J.T, J.T, atol=1e-10)


def test_nullspace_task_inertia_is_the_inverse_of_the_projected_mobility():
    """Λ_{i|N} = (J_i M⁻¹ N_i J_iᵀ)⁻¹ against an explicit inverse; bounded where blocked."""
    from hqp.core.linalg import nullspace_task_inertia

    rng = np.random.default_rng(16)
    for _ in range(50):
        A = rng.normal(size=(7, 7))
        M = A @ A.T + np.diag(rng.uniform(3e-4, 2.0, size=7))
        L = np.linalg.cholesky(M)
        J_above, J = rng.normal(size=(2, 7)), rng.normal(size=(3, 7))
        N = nullspace_projector(J_above, M)
        explicit = np.linalg.inv(J @ np.linalg.inv(M) @ N @ J.T)
        np.testing.assert_allclose(
            nullspace_task_inertia(J, J_above, L, damping=0.0), explicit, rtol=1e-6
        )
    # a direction the level above blocks entirely: finite, and bounded by the damping
    J_above = J[:1].copy()
    Lambda = nullspace_task_inertia(J, J_above, L, damping=1e-5)
    assert np.all(np.isfinite(Lambda))
    scale = np.linalg.eigvalsh(J @ np.linalg.inv(M) @ J.T).max()
    assert np.linalg.eigvalsh(Lambda).max() <= 1.0 / (2e-5 * scale) * (1 + 1e-9)
