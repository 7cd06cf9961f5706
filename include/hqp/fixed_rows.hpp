// Rows a level cannot move (hqp/runtime/fixed_rows.py): a task's rows less than its
// min_independence independent of the rows above it, in the M^-1 metric, are dropped.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include <hqp/row_basis.hpp>
#include <hqp/task.hpp>

namespace hqp {

//! Each task's rows that the levels above fix, zero in its term's J and F, the row bases made
//! anew where one was (``equalities_only``: AugmentedJacobians::reset's).
inline void drop_fixed_rows(const std::vector<std::unique_ptr<Task>>& tasks, std::vector<Term>& terms,
                            AugmentedJacobians& rows, const Mat& L, bool equalities_only) {
  for (size_t i = 1; i < tasks.size(); ++i) {
    const double tol = tasks[i]->min_independence();
    const RowBasis* basis = tol > 0.0 ? rows.basis(i) : nullptr;
    if (!basis || !basis->rank()) continue;
    Term& term = terms[i];
    const Mat J_white = whiten(term.J, L);
    const Mat W = whiten(basis->B, L).array().colwise() / basis->sigma.array();
    bool dropped = false;
    for (Eigen::Index r = 0; r < term.J.rows(); ++r) {
      const double total = J_white.row(r).squaredNorm();
      const double outside = std::max(total - (W * J_white.row(r).transpose()).squaredNorm(), 0.0);
      if (total > 0.0 && std::sqrt(outside / total) < tol) {
        term.J.row(r).setZero();
        term.F(r) = 0.0;
        dropped = true;
      }
    }
    if (dropped) rows.reset(terms, L, equalities_only);
  }
}

}  // namespace hqp
