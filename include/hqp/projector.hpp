// The paper's solver in C++: dynamically consistent null-space projectors (eqs. 3-5) with the
// truncated inverse of row_basis.hpp, and its saturation of the joint limits (SNS). The reference
// is hqp/solvers/projector.py.
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <vector>

#include <hqp/joint_limits.hpp>
#include <hqp/level_problem.hpp>
#include <hqp/row_basis.hpp>

namespace hqp {

//! [rad/s^2] a joint's qddot beyond its box by more than this is saturated
//! (hqp.solvers.projector.BOX_TOL).
inline constexpr double kBoxTol = 1e-8;
//! The cascade's test of a saturated level (hqp.solvers.notes.SATURATION_TOL).
inline constexpr double kSaturationTol = 1e-6;

struct ProjectorResult {
  explicit ProjectorResult(double rank_tol) : saturated_rows(rank_tol) {}
  Vec tau;
  std::vector<Vec> levels;
  std::vector<int> dropped;
  //! per level, its status and note: SATURATED where the saturation moved its torque, by how much
  //! (note_value [N m]); the rest as a closed form has them
  std::vector<LevelResult> results;
  bool saturated = false;  // some joint was saturated this tick
  // the saturation's workspace, kept from tick to tick (allocated once)
  std::vector<Vec> free;    // each level's torque before the saturation
  std::vector<Term> stack;  // the saturated joints' level, then the terms
  AugmentedJacobians saturated_rows;
  std::vector<Vec> stack_levels;
  std::vector<int> stack_dropped;
  FixedVector<bool> joint_saturated;
  Vec target, qdd;
};

//! Each level's projected torque N_i J_i^T F_i and the rows dropped above it.
inline void project_levels(const std::vector<Term>& terms, const Mat& L, const Mat& M_inv, AugmentedJacobians& rows,
                           std::vector<Vec>& levels, std::vector<int>& dropped) {
  levels.resize(terms.size());
  dropped.resize(terms.size());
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
    dropped[i] = basis ? basis->dropped : 0;
    levels[i] = g;
  }
}

//! The saturated joints' level S qddot = target (S: their rows of the identity) above the terms,
//! its force Lambda_S a exactly (hqp.solvers.projector._Saturation).
inline void saturation_stack(const std::vector<Term>& terms, const Mat& M_inv, const Vec& drift, ProjectorResult& out) {
  const int n = static_cast<int>(drift.size());
  FixedVector<int> joints;
  for (int j = 0; j < n; ++j)
    if (out.joint_saturated[j]) joints.push_back(j);
  const int k = static_cast<int>(joints.size());
  out.stack.resize(terms.size() + 1);
  Term& top = out.stack[0];
  top.J.setZero(k, n);
  Mat block(k, k);
  Vec a(k);
  for (int r = 0; r < k; ++r) {
    top.J(r, joints[r]) = 1.0, a(r) = out.target(joints[r]) - drift(joints[r]);
    for (int c = 0; c < k; ++c) block(r, c) = M_inv(joints[r], joints[c]);
  }
  top.F = block.llt().solve(a);
  top.acceleration.reset();
  for (size_t i = 0; i < terms.size(); ++i) out.stack[i + 1] = terms[i];
}

//! The levels' torques with every joint whose qddot leaves its box saturated at it, as a level
//! above all, its torque counted in the first level's (hqp.solvers.projector.saturate).
inline void saturate(const std::vector<Term>& terms, const Mat& L, const Mat& M_inv, const AccelerationBounds& bounds,
                     ProjectorResult& out) {
  const int n = static_cast<int>(M_inv.rows());
  out.joint_saturated.assign(n, false);
  out.target.setZero(n);
  for (int pass = 0; pass < n; ++pass) {
    out.tau.setZero(n);
    for (const Vec& delta : out.levels) out.tau += delta;
    out.qdd.noalias() = M_inv * out.tau;
    out.qdd += bounds.drift;
    bool left = false;
    for (int j = 0; j < n; ++j) {
      if (out.joint_saturated[j]) continue;
      const double a = out.qdd(j);
      if (a > bounds.upper(j) + kBoxTol || a < bounds.lower(j) - kBoxTol) {
        out.joint_saturated[j] = true, left = true;
        out.target(j) = std::clamp(a, bounds.lower(j), bounds.upper(j));
      }
    }
    if (!left) break;
    out.saturated = true;
    saturation_stack(terms, M_inv, bounds.drift, out);
    out.saturated_rows.reset(out.stack, L);
    project_levels(out.stack, L, M_inv, out.saturated_rows, out.stack_levels, out.stack_dropped);
    for (size_t i = 0; i < terms.size(); ++i)
      out.levels[i] = out.stack_levels[i + 1], out.dropped[i] = out.stack_dropped[i + 1];
    out.levels[0] += out.stack_levels[0];
  }
}

//! tau = J_1^T F_1 + sum_i N_i J_i^T F_i (hqp.solvers.projector.ProjectorSolver.solve); with
//! ``bounds``, the joint limits kept by saturation.
inline void projector_solve(const std::vector<Term>& terms, const Mat& L, const Mat& M_inv, AugmentedJacobians& rows,
                            ProjectorResult& out, const AccelerationBounds* bounds = nullptr) {
  project_levels(terms, L, M_inv, rows, out.levels, out.dropped);
  out.saturated = false;
  out.results.resize(terms.size());
  for (LevelResult& r : out.results) r.status = LevelStatus::solved, r.note = Note::none, r.note_value = 0.0;
  if (bounds && !terms.empty()) {
    out.free = out.levels;
    saturate(terms, L, M_inv, *bounds, out);
  }
  out.tau.setZero(M_inv.rows());
  for (size_t i = 0; i < terms.size(); ++i) {
    out.tau += out.levels[i];
    if (!out.saturated) continue;
    const double change = (out.levels[i] - out.free[i]).cwiseAbs().maxCoeff();
    const double scale = std::max(out.free[i].cwiseAbs().maxCoeff(), 1.0);
    if (change > kSaturationTol * scale)
      out.results[i].status = LevelStatus::saturated, out.results[i].note = Note::saturated,
      out.results[i].note_value = change;
  }
}

}  // namespace hqp
