// One level of the cascade as a QP (hqp/solvers/levels.py, whose docstring has the math): its objective,
// equalities, box and rows, its ProxSuite arrays, and what its solve reports.
#pragma once

#include <algorithm>
#include <optional>
#include <utility>

#include <hqp/polish.hpp>
#include <hqp/types.hpp>

namespace hqp {

//! "No bound" in a QP's rows and box (hqp.solvers.levels.INFINITY).
inline constexpr double kInfinity = 1e30;

//! hqp.core.contract.LevelStatus, in the order Python maps them.
enum class LevelStatus : int { solved = 0, saturated = 1, not_converged = 2, invalid_input = 3, skipped = 4 };

//! What the Python side writes into a level's message (hqp.solvers.cascade's notes); value: the number
//! the note quotes.
enum class Note : int {
  none = 0,
  invalid_term = 1,      // non-finite J, F, acceleration or bound
  not_converged = 2,     // value: ProxSuite's status (QPSolverOutput)
  saturated = 3,         // value: how far the limits moved the torque [N m]
  missed_bound = 4,      // value: the largest slack
  widened = 5,           // value: how far the joint rows widened [rad/s^2]
  invalid_dynamics = 6,  // non-finite M^-1, its factor or h
  infeasible = 7,        // value: the active-set steps that proved the rows infeasible
};

struct LevelResult {
  std::optional<Vec> delta;  // nullopt: not solved
  LevelStatus status = LevelStatus::solved;
  int iterations = 0;
  double primal_residual = 0.0, dual_residual = 0.0;
  Note note = Note::none;
  double note_value = 0.0;
  std::optional<Vec> slack;
  bool infeasible = false;  // not solved: the active-set method proved the rows infeasible
};

//! One level's QP (hqp.solvers.levels.LevelProblem).
struct LevelProblem {
  Mat H;  // M^-1, symmetrised
  Vec g;  // J^T F (0 for an inequality level)
  Mat A;  // (n_eq, n): rank rows B M^-1 / sigma, then zeros
  int rank = 0, dropped = 0;
  Vec free;  // the projector's N g
  bool box = false;
  Vec lb, ub;
  double scale = 1.0;
  bool rows = false;  // C, l, u
  Mat C;
  Vec l, u;
  bool objective = false;  // P, centre (else P = H, centre = g)
  Mat P;
  Vec centre;
  bool slack = false;  // K delta + s >= b, s >= 0 costing 1/2 s^T W s
  Mat K, W;
  Vec b;

  Eigen::Index n() const { return H.rows(); }
  Eigen::Index n_var() const { return n() + (slack ? b.size() : 0); }
  Eigen::Index n_in() const { return (rows ? C.rows() : 0) + (slack ? b.size() : 0); }

  bool feasible(const Vec& delta) const {
    if (box && !((delta.array() >= lb.array()) && (delta.array() <= ub.array())).all()) return false;
    if (rows) {
      const Vec a = C * delta;
      if (!((a.array() >= l.array()) && (a.array() <= u.array())).all()) return false;
    }
    return !slack || ((K * delta).array() >= b.array()).all();
  }
  bool free_is_feasible() const { return feasible(free); }

  //! The rows C widened to contain C delta, into ``out``.
  void widened_to(const Vec& delta, LevelProblem& out) const {
    out = *this;
    if (!rows) return;
    const Vec a = C * delta;
    out.l = l.cwiseMin(a);
    out.u = u.cwiseMax(a);
  }

  //! An inequality level's rows as hard rows K delta >= b and no slack, into ``out``.
  void hard(LevelProblem& out, double infinity = kInfinity) const {
    out = *this;
    if (!slack) return;
    const Eigen::Index k = rows ? C.rows() : 0, m = b.size();
    out.C.resize(k + m, n());
    out.l.resize(k + m);
    out.u.resize(k + m);
    if (k) {
      out.C.topRows(k) = C;
      out.l.head(k) = l;
      out.u.head(k) = u;
    }
    out.C.bottomRows(m) = K;
    out.l.tail(m) = b;
    out.u.tail(m).setConstant(infinity);
    out.rows = true;
    out.objective = true;
    out.P = H;
    out.slack = false;
  }

  //! (P, c, A, b, C, l, u[, lb, ub]) over all the QP's variables (delta, then the slack).
  void arrays(QpArrays& qp, double infinity = kInfinity) const {
    const Eigen::Index N = n_var(), nn = n(), m = slack ? b.size() : 0, k = rows ? C.rows() : 0;
    qp.P.setZero(N, N);
    qp.c.setZero(N);
    if (objective) {
      qp.P.topLeftCorner(nn, nn) = P;
      qp.c.head(nn) = -(P * centre);
    } else {
      qp.P.topLeftCorner(nn, nn) = H;
      qp.c.head(nn) = -(H * g);
    }
    qp.A.setZero(A.rows(), N);
    qp.A.leftCols(nn) = A;
    qp.b.setZero(A.rows());
    qp.C.setZero(k + m, N);
    qp.l.resize(k + m);
    qp.u.resize(k + m);
    if (k) {
      qp.C.topLeftCorner(k, nn) = C;
      qp.l.head(k) = l;
      qp.u.head(k) = u;
    }
    if (m) {
      qp.P.bottomRightCorner(m, m) = W;
      qp.C.bottomLeftCorner(m, nn) = K;
      qp.C.bottomRightCorner(m, m).setIdentity();
      qp.l.tail(m) = b;
      qp.u.tail(m).setConstant(infinity);
    }
    qp.box = box;
    if (box) {
      qp.lb.resize(N);
      qp.ub.resize(N);
      qp.lb.head(nn) = lb;
      qp.ub.head(nn) = ub;
      if (m) {
        qp.lb.tail(m).setZero();
        qp.ub.tail(m).setConstant(infinity);
      }
    }
  }

  //! delta clipped into the box, and the slack (>= 0), of a QP solution x.
  std::pair<Vec, Vec> split(const Vec& x) const {
    Vec delta = x.head(n());
    if (box) delta = delta.cwiseMax(lb).cwiseMin(ub);
    Vec s = slack ? Vec(x.tail(b.size()).cwiseMax(0.0)) : Vec(0);
    return {delta, s};
  }
};

}  // namespace hqp
