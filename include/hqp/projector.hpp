// The paper's solver in C++: dynamically consistent null-space projectors (eqs. 3-5) with the
// truncated inverse of row_basis.hpp. The reference is hqp/solvers/projector.py.
#pragma once

#include <vector>

#include <hqp/row_basis.hpp>

namespace hqp {

struct ProjectorResult {
  Vec tau;
  std::vector<Vec> levels;
  std::vector<int> dropped;
};

//! tau = J_1^T F_1 + sum_i N_i J_i^T F_i (hqp.solvers.projector.ProjectorSolver.solve).
inline void projector_solve(const std::vector<Term>& terms, const Mat& L, const Mat& M_inv, AugmentedJacobians& rows,
                            ProjectorResult& out) {
  out.tau = Vec::Zero(M_inv.rows());
  out.levels.clear();
  out.dropped.clear();
  for (size_t i = 0; i < terms.size(); ++i) {
    const Term& term = terms[i];
    const RowBasis* basis = rows.basis(i);
    Vec F = term.F;
    if (term.acceleration) F += nullspace_task_inertia(term.J, L, basis) * *term.acceleration;
    Vec g = term.J.transpose() * F;
    if (basis && basis->rank()) {
      const Vec y = basis->B * (M_inv * g);
      g -= basis->B.transpose() * (y.array() / basis->sigma.array().square()).matrix();
    }
    out.dropped.push_back(basis ? basis->dropped : 0);
    out.tau += g;
    out.levels.push_back(g);
  }
}

}  // namespace hqp
