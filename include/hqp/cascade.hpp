// The cascade of torque QPs in C++ (hqp/solvers/cascade.py and hqp/solvers/levels.py, whose docstrings have
// the math): each level's QP built from its term (level_problem.hpp) and solved by
// level_solver.hpp's engines, the levels in order, each keeping what the levels above achieved.
// Equality levels with the torque or the task objective, the joint-acceleration rows,
// inequality levels (hard, then with a slack), widening, pinning, the fallbacks and the
// statuses are those of the Python cascade.
#pragma once

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <utility>
#include <vector>

#include <hqp/joint_limits.hpp>
#include <hqp/level_problem.hpp>
#include <hqp/level_solver.hpp>
#include <hqp/row_basis.hpp>
#include <hqp/term.hpp>

namespace hqp {

struct CascadeResult {
  Vec tau;
  std::vector<Vec> levels;
  std::vector<LevelResult> results;
  std::vector<int> dropped;
};

//! The cascade: its constant model (CascadeModel) and its workspace, kept from tick to tick.
class Cascade {
 public:
  static constexpr double kInequalityRegularisation = 1e-6;  // hqp.solvers.levels.INEQUALITY_REGULARISATION
  static constexpr double kPinFactor = 1e3;                  // hqp.solvers.cascade.PIN_FACTOR
  static constexpr double kSaturationTol = 1e-6;             // hqp.solvers.cascade.SATURATION_TOL

  //! ``inequality``: per level, whether it is an inequality level (its term carries a bound).
  Cascade(std::vector<int> dims, std::vector<bool> inequality, Vec lower, Vec upper, CascadeSettings settings)
      : model_(std::move(dims), std::move(inequality), std::move(lower), std::move(upper), settings),
        solver_(model_.dims.size()),
        problems_(model_.dims.size()) {}

  const CascadeModel& model() const { return model_; }

  //! Forget the warm starts: the next tick solves every level cold.
  void reset() { solver_.reset(); }

  //! The hierarchy's tau within the box (hqp.solvers.cascade.CascadeQPSolver.solve).
  void solve(const std::vector<Term>& terms, const Mat& L, const Mat& M_inv, const Vec& h,
             const AccelerationBounds* bounds, AugmentedJacobians& rows, CascadeResult& out) {
    const Eigen::Index n = M_inv.rows();
    if (terms.size() != model_.dims.size()) throw std::invalid_argument("the cascade got the wrong number of terms");
    H_ = 0.5 * (M_inv + M_inv.transpose());
    out.results.assign(terms.size(), LevelResult{});
    out.levels.assign(terms.size(), Vec::Zero(n));
    out.dropped.assign(terms.size(), 0);
    out.tau = Vec::Zero(n);
    if (!H_.allFinite() || !L.allFinite() || !h.allFinite()) {
      out.results[0].status = LevelStatus::invalid_input;
      out.results[0].note = Note::invalid_dynamics;
      for (size_t i = 1; i < terms.size(); ++i) out.results[i].status = LevelStatus::skipped;
      return;
    }
    solver_.prepare(model_, n, bounds != nullptr);
    lo_ = model_.lower - h;
    hi_ = model_.upper - h;
    const Vec drift = bounds ? bounds->drift : Vec::Zero(n);
    inequalities_.clear();
    Vec& tau = out.tau;
    double tol_above = 0.0;
    bool failed = false;
    for (size_t i = 0; i < terms.size(); ++i) {
      // the box on delta, with bounds within the pin of zero set to zero
      Vec lb = lo_ - tau, ub = hi_ - tau;
      const double pin = kPinFactor * tol_above;
      if (pin > 0.0) {
        for (Eigen::Index j = 0; j < n; ++j) {
          if (std::abs(lb(j)) < pin) lb(j) = 0.0;
          if (std::abs(ub(j)) < pin) ub(j) = 0.0;
        }
      }
      LevelResult& result = out.results[i];
      const LevelProblem* problem = nullptr;  // (nullptr: skipped, or its term is not finite)
      if (failed) {
        result.status = LevelStatus::skipped;
      } else {
        if (make_problem(i, terms[i], rows, L, lb, ub, bounds, drift, tau, problems_[i])) problem = &problems_[i];
        result = solve_level(i, problem);
      }
      if (problem) tol_above = std::max(tol_above, model_.settings.eps_abs * problem->scale);
      if (!result.delta) {  // the fallback: keeps the levels above, meets the box
        failed = true;
        result.delta = Vec::Zero(n).cwiseMax(lb).cwiseMin(ub);
      }
      if (problem && problem->slack && result.slack)
        inequalities_.emplace_back(problem->K, Vec(problem->b - *result.slack + problem->K * tau));
      out.dropped[i] = problem ? problem->dropped : 0;
      tau += *result.delta;
      out.levels[i] = *result.delta;
    }
  }

 private:
  //! Level i's rows (C, l, u): the joint-acceleration box less what the drift and the levels
  //! above accelerate, and each inequality level above (hqp.solvers.levels.stacked_rows).
  bool stacked_rows(const AccelerationBounds* bounds, const Vec& tau, size_t i, Mat& C, Vec& l, Vec& u) const {
    const Eigen::Index n = H_.rows();
    Eigen::Index k = bounds ? n : 0;
    for (const auto& [K, required] : inequalities_) k += K.rows();
    if (k == 0) return false;
    C.resize(k, n);
    l.resize(k);
    u.resize(k);
    Eigen::Index r = 0;
    if (bounds) {
      const Vec commanded = bounds->drift + H_ * tau;
      C.topRows(n) = H_;
      l.head(n) = bounds->lower - commanded;
      u.head(n) = bounds->upper - commanded;
      r = n;
    }
    for (const auto& [K, required] : inequalities_) {
      C.middleRows(r, K.rows()) = K;
      l.segment(r, K.rows()) = required - K * tau;
      u.segment(r, K.rows()).setConstant(kInfinity);
      r += K.rows();
    }
    if (i > 0) {
      l = l.cwiseMin(0.0);
      u = u.cwiseMax(0.0);
    }
    return true;
  }

  //! A level's torque scale [N m]: its own torque g, or how far its box is from delta = 0.
  static double torque_scale(const Vec& g, const Vec& lb, const Vec& ub) {
    const double box = Vec::Zero(g.size()).cwiseMax(lb).cwiseMin(ub).cwiseAbs().maxCoeff();
    return std::max({1.0, g.cwiseAbs().maxCoeff(), box});
  }

  //! A, the unlimited optimum N g, rank and dropped rows below ``basis``.
  void equality_rows(const RowBasis* basis, int n_eq, const Vec& g, LevelProblem& p) const {
    p.A = Mat::Zero(n_eq, H_.rows());
    p.free = g;
    if (basis) {
      p.rank = basis->rank();
      p.dropped = basis->dropped;
      if (p.rank) {
        p.A.topRows(p.rank) = (basis->B * H_).array().colwise() / basis->sigma.array();
        p.free = g - basis->B.transpose() * ((basis->B * (H_ * g)).array() / basis->sigma.array().square()).matrix();
      }
    }
  }

  //! Level i's QP into ``p`` (kept from tick to tick: its matrices are not rebuilt as new
  //! objects); false where its term is not finite.
  bool make_problem(size_t i, const Term& term, AugmentedJacobians& rows, const Mat& L, const Vec& lb, const Vec& ub,
                    const AccelerationBounds* bounds, const Vec& drift, const Vec& tau, LevelProblem& p) const {
    const Eigen::Index n = H_.rows();
    const RowBasis* basis = rows.basis(i);
    const int n_eq = model_.n_eq(i, n);
    p.rank = p.dropped = 0;
    p.rows = p.objective = p.slack = false;
    p.scale = 1.0;
    p.H = H_;
    p.box = true;
    p.lb = lb;
    p.ub = ub;
    p.rows = stacked_rows(bounds, tau, i, p.C, p.l, p.u);
    if (term.has_bound) {
      if (!std::isfinite(term.bound_J.sum() + term.bound_lower.sum())) return false;
      // J qddot >= lower, qddot = M^-1 (tau + delta) + drift
      p.b = term.bound_lower - term.bound_J * (drift + H_ * tau);
      const Vec zero = Vec::Zero(n);
      equality_rows(basis, n_eq, zero, p);
      p.g = zero;
      p.free = zero;
      const Mat W = nullspace_task_inertia(term.bound_J, L, basis);
      p.slack = true;
      p.K = term.bound_J * H_;
      p.W = 0.5 * (W + W.transpose());
      p.scale = torque_scale(zero, lb, ub);
      p.objective = true;
      p.P = kInequalityRegularisation * H_;
      p.centre = zero;
      return true;
    }
    double total = term.J.sum() + term.F.sum() + (term.acceleration ? term.acceleration->sum() : 0.0);
    if (!std::isfinite(total)) return false;
    Vec F = term.F;
    if (term.acceleration) F += nullspace_task_inertia(term.J, L, basis) * *term.acceleration;
    p.g = term.J.transpose() * F;
    equality_rows(basis, n_eq, p.g, p);
    p.scale = torque_scale(p.g, lb, ub);
    if (!model_.settings.task_weight || p.free_is_feasible()) return true;
    const Mat Lambda = nullspace_task_inertia(term.J, L, basis);
    const Mat K = term.J * H_;
    const Mat P = K.transpose() * Lambda * K + *model_.settings.task_weight * H_;
    p.objective = true;
    p.P = 0.5 * (P + P.transpose());
    p.centre = p.free;
    return true;
  }

  LevelResult solve_level(size_t i, const LevelProblem* problem) {
    LevelResult result;
    if (!problem) {
      result.status = LevelStatus::invalid_input;
      result.note = Note::invalid_term;
      return result;
    }
    const LevelProblem& p = *problem;
    const double eps = model_.settings.eps_abs * p.scale;
    if (p.free_is_feasible()) {
      // the unlimited optimum meets every constraint: the QP's exact solution; the next solve
      // starts cold (the QP's previous result is stale)
      solver_.make_cold(i);
      result.delta = p.free;
      if (p.slack) result.slack = Vec::Zero(p.b.size());
      return result;
    }
    if (p.slack) {  // an inequality: its rows hard first, slack if it must
      p.hard(scratch_);
      LevelResult hard = solver_.solve_maybe_infeasible(model_, i, scratch_, eps);
      if (hard.delta) {
        hard.slack = Vec::Zero(p.b.size());
        return hard;
      }
    }
    if (i == 0 && p.rows) {
      result = solver_.solve_maybe_infeasible(model_, 0, p, eps);
      if (!result.delta) result = widened(p, result, eps);
    } else {
      result = solver_.solve(model_, i, p, eps);
    }
    if (result.delta && result.status == LevelStatus::solved) saturation(p, result);
    return result;
  }

  //! Level 1 after a failed solve with rows: the box holds, the rows widen to the box point
  //! nearest 0.
  LevelResult widened(const LevelProblem& p, const LevelResult& failed, double eps) {
    const Vec near = Vec::Zero(p.n()).cwiseMax(p.lb).cwiseMin(p.ub);
    p.widened_to(near, scratch_);
    LevelResult retry = solver_.solve(model_, 0, scratch_, eps);
    // (the next tick's warm start would start from the widened rows' answer, another QP's:
    // hqp.solvers.infeasibility.widened)
    solver_.make_cold(0);
    if (!retry.delta) return failed;
    const Vec a = p.C * near;
    const double excess = std::max({(p.l - a).maxCoeff(), (a - p.u).maxCoeff(), 0.0});
    retry.iterations += failed.iterations;
    retry.status = LevelStatus::saturated;
    retry.note = Note::widened;
    retry.note_value = excess;
    return retry;
  }

  static void saturation(const LevelProblem& p, LevelResult& result) {
    if (p.slack) {
      const double slack = result.slack && result.slack->size() ? result.slack->maxCoeff() : 0.0;
      if (result.slack && result.slack->size() && slack > kSaturationTol * std::max(p.b.cwiseAbs().maxCoeff(), 1.0)) {
        result.status = LevelStatus::saturated;
        result.note = Note::missed_bound;
        result.note_value = slack;
      }
      return;
    }
    const double change = (*result.delta - p.free).cwiseAbs().maxCoeff();
    if (change > kSaturationTol * std::max(p.free.cwiseAbs().maxCoeff(), 1.0)) {
      result.status = LevelStatus::saturated;
      result.note = Note::saturated;
      result.note_value = change;
    }
  }

  CascadeModel model_;
  LevelSolver solver_;
  std::vector<std::pair<Mat, Vec>> inequalities_;  // (K, required) of the inequality levels above
  std::vector<LevelProblem> problems_;             // each level's QP, rebuilt in place every tick
  LevelProblem scratch_;                           // a level's hard or widened form
  Mat H_;
  Vec lo_, hi_;
};

}  // namespace hqp
