// The dual active-set solve of one level QP (hqp/solvers/active_set.py, whose docstring has the method:
// Goldfarb and Idnani 1983), step by step the Python one's, in storage allocated once.
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

#include <hqp/polish.hpp>

namespace hqp {

namespace active_set {

enum class Status : int { solved = 0, infeasible = 1, failed = 2 };

constexpr double kViolationTol = 1e-12;     // hqp.solvers.active_set.VIOLATION_TOL
constexpr double kDependenceTol = 1e-14;    // hqp.solvers.active_set.DEPENDENCE_TOL
constexpr double kInfeasibilityTol = 1e-9;  // hqp.solvers.active_set.INFEASIBILITY_TOL
constexpr double kHeldTol = 1e-6;           // hqp.solvers.active_set.HELD_TOL
constexpr int kMaxRestarts = 3;             // hqp.solvers.active_set.MAX_RESTARTS
constexpr double kFar = 0.5e30;             // hqp.solvers.active_set.FAR

//! One inequality row n^T x >= f: row ``index`` of C (``box`` false) or of the identity, with
//! ``sign`` +1 (its lower bound) or -1 (its upper bound, negated).
struct Row {
  Eigen::Index index = 0;
  bool box = false;
  double sign = 1.0;
};

//! The solver's storage, kept from tick to tick.
class DualActiveSet {
 public:
  //! After a solve: the active rows, as rows of [C; I], and their sides (+1 the upper bound, -1
  //! the lower one), in the order they became active (hqp.solvers.active_set.Result).
  void active_rows(const QpArrays& a, polish_detail::Indices& rows, polish_detail::Sides& sides) const {
    rows.clear();
    sides.clear();
    for (size_t k = 0; k < active_.size(); ++k) {
      const Row& r = rows_[static_cast<size_t>(active_[k])];
      rows.push_back(r.box ? a.C.rows() + r.index : r.index);
      sides.push_back(r.sign > 0 ? -1 : 1);
    }
  }

  //! (status, steps); ``x`` the optimum where solved (hqp.solvers.active_set.dual_active_set).
  //! ``feasible``: the rows are known to have a point (never infeasible).
  std::pair<Status, int> solve(const QpArrays& a, int rank, Vec& x, bool feasible) {
    const Eigen::Index N = a.n_var();
    rows(a);
    llt_.compute(a.P);
    if (llt_.info() != Eigen::Success) return {Status::failed, 0};
    held_.clear();
    int total = 0;
    for (int attempt = 0; attempt <= kMaxRestarts; ++attempt) {
      J_.setIdentity(N, N);
      llt_.matrixU().solveInPlace(J_);  // L^-T
      bool restart = false;
      const auto [status, steps] = pass(a, rank, x, feasible, restart);
      total += steps;
      if (restart) continue;
      if (status == Status::solved)
        for (size_t k = 0; k < held_.size(); ++k)
          if ((bound(a, held_[k]) - value(a, held_[k], x)) / scale(a, held_[k], x) > kHeldTol)
            return {Status::failed, total};
      return {status, total};
    }
    return {Status::failed, total};
  }

 private:
  //! One pass of the method, the held rows left out (hqp.solvers.active_set._solve); ``restart``: a row
  //! was held after partial steps towards it.
  std::pair<Status, int> pass(const QpArrays& a, int rank, Vec& x, bool feasible, bool& restart) {
    const Eigen::Index N = a.n_var();
    R_.setZero(N, N);
    mult_.setZero(N);
    active_.clear();
    d_ = J_.transpose() * a.c;
    x = -(J_ * d_);
    Eigen::Index q = 0;
    for (int k = 0; k < rank; ++k) {  // the equalities, each with a full step; never dropped
      d_.noalias() = J_.transpose() * a.A.row(k).transpose();
      z_.noalias() = J_.rightCols(N - q) * d_.tail(N - q);
      back_substitute(q);
      const double nz = z_.dot(a.A.row(k));
      if (!(nz > kDependenceTol * d_.squaredNorm())) return {Status::failed, 0};
      const double t = (a.b(k) - a.A.row(k).dot(x)) / nz;
      x += t * z_;
      mult_.head(q) -= t * r_.head(q);
      q = add(q);
      mult_(q - 1) = t;
    }
    int steps = 0;
    const int budget = 4 * (static_cast<int>(rows_.size()) + static_cast<int>(N)) + 10;
    while (true) {
      // the most violated row not active nor held, relative to its size (the first of equals)
      Eigen::Index p = -1;
      double worst = std::numeric_limits<double>::infinity();
      for (Eigen::Index j = 0; j < static_cast<Eigen::Index>(rows_.size()); ++j) {
        if (listed(active_, j) || listed(held_, j)) continue;
        const double v = (value(a, j, x) - bound(a, j)) / scale(a, j, x);
        if (v < worst) {
          worst = v;
          p = j;
        }
      }
      if (p < 0 || worst >= -kViolationTol) return {Status::solved, steps};
      double added = 0.0;
      normal(a, p, n_);
      while (true) {  // add row p, dropping the rows whose multipliers would change sign
        if (++steps > budget) return {Status::failed, steps};
        d_.noalias() = J_.transpose() * n_;
        z_.noalias() = J_.rightCols(N - q) * d_.tail(N - q);
        back_substitute(q);
        double t1 = std::numeric_limits<double>::infinity();
        Eigen::Index drop = -1;  // the partial step: the first active inequality to leave
        for (Eigen::Index j = rank; j < q; ++j) {
          if (r_(j) > 0.0 && mult_(j) / r_(j) < t1) {
            t1 = mult_(j) / r_(j);
            drop = j;
          }
        }
        const double nz = z_.dot(n_);
        const bool full = nz > kDependenceTol * d_.squaredNorm();
        if (!full && drop < 0) {
          const double missed = (bound(a, p) - n_.dot(x)) / scale(a, p, x);
          if (missed > kInfeasibilityTol && !feasible) return {Status::infeasible, steps};
          held_.push_back(p);  // met to that tolerance already: left out
          if (added > 0.0) {   // (partial steps towards it moved x: start again without it)
            restart = true;
            return {Status::failed, steps};
          }
          break;
        }
        const double t2 = full ? (bound(a, p) - n_.dot(x)) / nz : std::numeric_limits<double>::infinity();
        const double t = std::min(t1, t2);
        if (full) x += t * z_;
        mult_.head(q) -= t * r_.head(q);
        added += t;
        if (full && t2 <= t1) {
          q = add(q);
          mult_(q - 1) = added;
          active_.push_back(p);
          break;
        }
        q = drop_row(drop - rank, rank, q);
      }
    }
  }

  //! Every finite bound as a row, in hqp.solvers.active_set.inequality_rows's order.
  void rows(const QpArrays& a) {
    rows_.clear();
    const Eigen::Index k = a.C.rows();
    for (Eigen::Index j = 0; j < k; ++j)
      if (a.l(j) > -kFar) rows_.push_back({j, false, 1.0});
    for (Eigen::Index j = 0; j < k; ++j)
      if (a.u(j) < kFar) rows_.push_back({j, false, -1.0});
    if (!a.box) return;
    for (Eigen::Index j = 0; j < a.n_var(); ++j)
      if (a.lb(j) > -kFar) rows_.push_back({j, true, 1.0});
    for (Eigen::Index j = 0; j < a.n_var(); ++j)
      if (a.ub(j) < kFar) rows_.push_back({j, true, -1.0});
  }
  double value(const QpArrays& a, Eigen::Index j, const Vec& x) const {
    const Row& r = rows_[j];
    return r.sign * (r.box ? x(r.index) : a.C.row(r.index).dot(x));
  }
  double bound(const QpArrays& a, Eigen::Index j) const {
    const Row& r = rows_[j];
    if (r.box) return r.sign > 0 ? a.lb(r.index) : -a.ub(r.index);
    return r.sign > 0 ? a.l(r.index) : -a.u(r.index);
  }
  //! 1 + |f| + |n|^T |x|: the size of the row's terms
  double scale(const QpArrays& a, Eigen::Index j, const Vec& x) const {
    const Row& r = rows_[j];
    const double terms = r.box ? std::abs(x(r.index)) : a.C.row(r.index).cwiseAbs().dot(x.cwiseAbs());
    return 1.0 + std::abs(bound(a, j)) + terms;
  }
  void normal(const QpArrays& a, Eigen::Index j, Vec& n) const {
    const Row& r = rows_[j];
    if (r.box) {
      n.setZero(a.n_var());
      n(r.index) = r.sign;
    } else {
      n = r.sign * a.C.row(r.index).transpose();
    }
  }
  template <class List>
  static bool listed(const List& list, Eigen::Index j) {
    for (size_t k = 0; k < list.size(); ++k)
      if (list[k] == j) return true;
    return false;
  }
  //! r = R[:q, :q]^-1 d[:q]
  void back_substitute(Eigen::Index q) {
    r_.setZero(q);
    for (Eigen::Index j = q - 1; j >= 0; --j)
      r_(j) = (d_(j) - R_.row(j).segment(j + 1, q - j - 1).dot(r_.segment(j + 1, q - j - 1))) / R_(j, j);
  }
  //! (h, c, s) with [c s; -s c] (a, b) = (h, 0)
  static void rotation(double a, double b, double& h, double& c, double& s) {
    h = std::hypot(a, b);
    if (h == 0.0) {
      c = 1.0;
      s = 0.0;
    } else {
      c = a / h;
      s = b / h;
    }
  }
  void rotate_columns(Eigen::Index j, Eigen::Index k, double c, double s) {
    for (Eigen::Index i = 0; i < J_.rows(); ++i) {
      const double first = J_(i, j);
      J_(i, j) = c * first + s * J_(i, k);
      J_(i, k) = c * J_(i, k) - s * first;
    }
  }
  //! The row with d = J^T n made active (hqp.solvers.active_set._add); returns the new q.
  Eigen::Index add(Eigen::Index q) {
    for (Eigen::Index j = d_.size() - 1; j > q; --j) {
      double h, c, s;
      rotation(d_(j - 1), d_(j), h, c, s);
      d_(j - 1) = h;
      d_(j) = 0.0;
      rotate_columns(j - 1, j, c, s);
    }
    R_.col(q).head(q + 1) = d_.head(q + 1);
    return q + 1;
  }
  //! The k-th active inequality made inactive (hqp.solvers.active_set._drop); returns the new q.
  Eigen::Index drop_row(Eigen::Index k, int rank, Eigen::Index q) {
    const Eigen::Index j0 = rank + k;
    for (Eigen::Index j = j0; j < q - 1; ++j) {
      R_.col(j) = R_.col(j + 1);
      mult_(j) = mult_(j + 1);
    }
    R_.col(q - 1).setZero();
    mult_(q - 1) = 0.0;
    for (size_t m = static_cast<size_t>(k); m + 1 < active_.size(); ++m) active_[m] = active_[m + 1];
    active_.pop_back();
    for (Eigen::Index j = j0; j < q - 1; ++j) {
      double h, c, s;
      rotation(R_(j, j), R_(j + 1, j), h, c, s);
      for (Eigen::Index m = j; m < q; ++m) {
        const double top = R_(j, m);
        R_(j, m) = c * top + s * R_(j + 1, m);
        R_(j + 1, m) = c * R_(j + 1, m) - s * top;
      }
      R_(j + 1, j) = 0.0;
      R_(j, j) = h;
      rotate_columns(j, j + 1, c, s);
    }
    return q - 1;
  }

  Eigen::LLT<Mat> llt_;
  Mat J_, R_;
  Vec mult_, d_, z_, r_, n_;
  FixedVector<Row, 4 * kMaxSize> rows_;
  FixedVector<Eigen::Index> active_;
  FixedVector<Eigen::Index, 4 * kMaxSize> held_;  // rows met to kInfeasibilityTol that cannot be added
};

}  // namespace active_set

}  // namespace hqp
