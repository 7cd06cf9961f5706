// The cascade of torque QPs in C++ (hqp/cascade.py and hqp/levels.py, whose docstrings have
// the math): one ProxSuite dense QP per level and shape, allocated once, warm-started from the
// previous tick, polished to the KKT point (polish.hpp). Equality levels with the torque or the
// task objective, the joint-acceleration rows, inequality levels (hard, then with a slack),
// widening, pinning, the fallbacks and the statuses are those of the Python cascade.
#pragma once

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <optional>
#include <proxsuite/proxqp/dense/dense.hpp>
#include <tuple>
#include <vector>

#include "active_set.hpp"
#include "joint_limits.hpp"
#include "polish.hpp"
#include "projector.hpp"

namespace hqp {

//! hqp.solver.LevelStatus, in the order Python maps them.
enum class LevelStatus : int { solved = 0, saturated = 1, not_converged = 2, invalid_input = 3, skipped = 4 };

//! What the Python side writes into a level's message (hqp.cascade's notes); value: the number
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

//! One level's QP (hqp.levels.LevelProblem).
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
  void hard(double infinity, LevelProblem& out) const {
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
  void arrays(QpArrays& qp, double infinity) const {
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

struct CascadeSettings {
  double rank_tol = 1e-9;
  int max_iter = 100;
  double eps_abs = 1e-10;
  std::optional<double> task_weight;  // mu of the task objective; nullopt: the torque objective
  bool active_set = true;  // a cold level by the dual active-set method first (hqp.active_set)
};

struct CascadeResult {
  Vec tau;
  std::vector<Vec> levels;
  std::vector<LevelResult> results;
  std::vector<int> dropped;
};

class Cascade {
 public:
  static constexpr double kInfinity = 1e30;               // hqp.levels.INFINITY
  static constexpr double kInequalityRegularisation = 1e-6;  // hqp.levels.INEQUALITY_REGULARISATION
  static constexpr double kPinFactor = 1e3;                // hqp.cascade.PIN_FACTOR
  static constexpr int kWarmMaxIter = 20;                  // hqp.cascade.WARM_MAX_ITER
  static constexpr int kMaxIterIn = 20;                    // hqp.cascade.MAX_ITER_IN
  static constexpr int kColdChunk = 10;                    // hqp.cascade.COLD_CHUNK
  static constexpr double kSaturationTol = 1e-6;           // hqp.cascade.SATURATION_TOL
  static constexpr int kFirstChunks = 1;                   // hqp.cascade.FIRST_CHUNKS
  static constexpr double kInfeasibilityTol = 1e-9;        // hqp.cascade.INFEASIBILITY_TOL

  //! ``inequality``: per level, whether it is an inequality level (its term carries a bound).
  Cascade(std::vector<int> dims, std::vector<bool> inequality, Vec lower, Vec upper, CascadeSettings settings)
      : dims_(std::move(dims)), inequality_(std::move(inequality)), lower_(std::move(lower)), upper_(std::move(upper)),
        settings_(settings), slots_(dims_.size()), problems_(dims_.size()) {
    if (dims_.empty() || *std::min_element(dims_.begin(), dims_.end()) < 1)
      throw std::invalid_argument("dims must be a non-empty list of positive sizes");
    if (inequality_.size() != dims_.size()) throw std::invalid_argument("inequality needs one flag per level");
    if (settings_.max_iter < 1 || !(settings_.eps_abs > 0.0))
      throw std::invalid_argument("need max_iter >= 1 and eps_abs > 0");
    if (settings_.task_weight && !(*settings_.task_weight > 0.0))
      throw std::invalid_argument("task_weight must be > 0");
  }

  //! Forget the warm starts: the next tick solves every level cold.
  void reset() {
    for (auto& slot : slots_) slot.warm = false;
  }

  int n_eq(size_t i, Eigen::Index n) const {
    int above = 0;
    for (size_t j = 0; j < i; ++j) above += dims_[j];
    return static_cast<int>(std::min<Eigen::Index>(above, n));
  }

  //! The hierarchy's tau within the box (hqp.cascade.CascadeQPSolver.solve).
  void solve(const std::vector<Term>& terms, const Mat& L, const Mat& M_inv, const Vec& h,
             const AccelerationBounds* bounds, AugmentedJacobians& rows, CascadeResult& out) {
    const Eigen::Index n = M_inv.rows();
    if (terms.size() != dims_.size()) throw std::invalid_argument("the cascade got the wrong number of terms");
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
    prepare(n, bounds != nullptr);
    lo_ = lower_ - h;
    hi_ = upper_ - h;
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
      if (problem) tol_above = std::max(tol_above, settings_.eps_abs * problem->scale);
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
  struct Slot {
    std::map<std::tuple<Eigen::Index, Eigen::Index, Eigen::Index>, std::unique_ptr<proxsuite::proxqp::dense::QP<double>>>
        qps, phase_qps;  // one QP per shape (prepare), and rows_infeasible's
    std::tuple<Eigen::Index, Eigen::Index, Eigen::Index> shape{-1, -1, -1};
    bool warm = false;  // the last result converged: warm-start
    QpArrays arrays, phase;
  };

  using Shape = std::tuple<Eigen::Index, Eigen::Index, Eigen::Index>;  // (variables, equalities, rows)

  //! Every QP the levels can need, allocated before the first solve, so that no tick allocates
  //! one: level i has n_eq(i) equalities and, with joint limits, the n joint rows, plus the rows
  //! of each inequality level above; an inequality level has its m rows too, as hard rows
  //! (n variables) or with its slack (n + m).
  void prepare(Eigen::Index n, bool bounds) {
    if (prepared_ && *prepared_ == std::make_pair(n, bounds)) return;
    Eigen::Index above = bounds ? n : 0;
    for (size_t i = 0; i < dims_.size(); ++i) {
      const Eigen::Index m = dims_[i], eq = n_eq(i, n);
      if (inequality_[i]) {
        qp(i, {n, eq, above + m});
        qp(i, {n + m, eq, above + m});
        phase_qp(i, {n + above + m, eq, above + m});  // (its hard rows' least violation)
        if (i == 0 && above) phase_qp(0, {n + m + above + m, eq, above + m});  // (with its slack)
        above += m;
      } else {
        qp(i, {n, eq, above});
        if (i == 0 && above) phase_qp(0, {n + above, eq, above});  // (level 1's joint rows')
      }
    }
    prepared_ = std::make_pair(n, bounds);
  }

  //! Level i's QP of one shape, allocated on first use; ``phase``: rows_infeasible's.
  proxsuite::proxqp::dense::QP<double>& qp(size_t i, const Shape& shape, bool phase = false) {
    using namespace proxsuite::proxqp;
    auto& qp_ptr = (phase ? slots_[i].phase_qps : slots_[i].qps)[shape];
    if (!qp_ptr) {
      const auto [n_var, n_eq, n_in] = shape;
      // (hqp.cascade.DENSE_BACKEND: the default row-updated factorisation stalls and read out of
      // bounds here on one level sequence)
      qp_ptr = std::make_unique<dense::QP<double>>(n_var, n_eq, n_in, true, HessianType::Dense, DenseBackend::PrimalLDLT);
      auto& s = qp_ptr->settings;
      s.eps_rel = 0.0;
      s.max_iter_in = kMaxIterIn;
      s.verbose = false;
      // each level QP is feasible and strictly convex: an infeasibility certificate is false
      s.eps_primal_inf = -1.0;
      s.eps_dual_inf = -1.0;
    }
    return *qp_ptr;
  }
  proxsuite::proxqp::dense::QP<double>& phase_qp(size_t i, const Shape& shape) { return qp(i, shape, true); }

  //! Level i's rows (C, l, u): the joint-acceleration box less what the drift and the levels
  //! above accelerate, and each inequality level above (hqp.levels.stacked_rows).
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
  bool make_problem(size_t i, const Term& term, AugmentedJacobians& rows, const Mat& L, const Vec& lb,
                    const Vec& ub, const AccelerationBounds* bounds, const Vec& drift, const Vec& tau,
                    LevelProblem& p) const {
    const Eigen::Index n = H_.rows();
    const RowBasis* basis = rows.basis(i);
    const int n_eq = this->n_eq(i, n);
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
    if (!settings_.task_weight || p.free_is_feasible()) return true;
    const Mat Lambda = nullspace_task_inertia(term.J, L, basis);
    const Mat K = term.J * H_;
    const Mat P = K.transpose() * Lambda * K + *settings_.task_weight * H_;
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
    const double eps = settings_.eps_abs * p.scale;
    if (p.free_is_feasible()) {
      // the unlimited optimum meets every constraint: the QP's exact solution; the next solve
      // starts cold (the QP's previous result is stale)
      slots_[i].warm = false;
      result.delta = p.free;
      if (p.slack) result.slack = Vec::Zero(p.b.size());
      return result;
    }
    if (p.slack) {  // an inequality: its rows hard first, slack if it must
      p.hard(kInfinity, scratch_);
      LevelResult hard = solve_maybe_infeasible(i, scratch_, eps);
      if (hard.delta) {
        hard.slack = Vec::Zero(p.b.size());
        return hard;
      }
    }
    if (i == 0 && p.rows) {
      result = solve_maybe_infeasible(0, p, eps);
      if (!result.delta) result = widened(p, result, eps);
    } else {
      result = solve_qp(i, p, eps);
    }
    if (result.delta && result.status == LevelStatus::solved) saturation(p, result);
    return result;
  }

  //! Level i's QP where its rows may be infeasible: kFirstChunks of the cold solve, then, if
  //! that failed, the rest only where the rows' least violation says they can hold
  //! (hqp.cascade._solve_maybe_infeasible).
  LevelResult solve_maybe_infeasible(size_t i, const LevelProblem& p, double eps) {
    LevelResult first = solve_qp(i, p, eps, kFirstChunks);
    if (first.infeasible) return first;  // (proved by the active-set method)
    const int chunks = (settings_.max_iter + kColdChunk - 1) / kColdChunk;
    if (first.delta || chunks <= kFirstChunks) return first;  // (solved, or nothing to resume)
    const auto [infeasible, steps] = rows_infeasible(i, p, eps);
    first.iterations += steps;
    if (infeasible) return first;
    LevelResult rest = solve_qp(i, p, eps, std::nullopt, true);
    rest.iterations += first.iterations;
    return rest;
  }

  //! (whether the rows l <= C delta <= u of ``p``, which has no slack, cannot hold within its
  //! box and equalities; the Newton steps spent): the least violation min 1/2 |s|^2 s.t.
  //! A delta = 0, l <= C delta + s <= u, lb <= delta <= ub, solved cold and polished
  //! (hqp.cascade._rows_infeasible); undecided (false) where it is not solved either.
  std::pair<bool, int> rows_infeasible(size_t i, const LevelProblem& p, double eps) {
    using namespace proxsuite::proxqp;
    const QpArrays& a = slots_[i].arrays;  // (p's, as solve_qp just wrote them)
    QpArrays& f = slots_[i].phase;
    const Eigen::Index N = a.n_var(), k = a.C.rows(), e = a.A.rows();
    f.P.setZero(N + k, N + k);
    f.P.bottomRightCorner(k, k).setIdentity();
    f.c.setZero(N + k);
    f.A.setZero(e, N + k);
    f.A.leftCols(N) = a.A;
    f.b = a.b;
    f.C.setZero(k, N + k);
    f.C.leftCols(N) = a.C;
    f.C.rightCols(k).setIdentity();
    f.l = a.l;
    f.u = a.u;
    f.box = true;
    f.lb.resize(N + k);
    f.ub.resize(N + k);
    f.lb.head(N) = a.lb;
    f.ub.head(N) = a.ub;
    f.lb.tail(k).setConstant(-kInfinity);
    f.ub.tail(k).setConstant(kInfinity);
    dense::QP<double>& qp = phase_qp(i, {N + k, e, k});
    qp.settings.eps_abs = eps;
    qp.settings.max_iter = settings_.max_iter;
    qp.settings.initial_guess = InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS;
    qp.cleanup();  // (cold: nothing of an earlier solve carries over)
    qp.init(f.P, f.c, f.A, f.b, f.C, f.l, f.u, f.lb, f.ub);
    qp.solve();
    const int steps = static_cast<int>(qp.results.info.iter);
    if (!qp.results.x.allFinite()) return {false, steps};
    const std::optional<Vec> exact = polish(f, p.rank, qp.results.x);
    if (!exact && qp.results.info.status != QPSolverOutput::PROXQP_SOLVED) return {false, steps};
    const Vec z = exact ? *exact : Vec(qp.results.x);
    const Vec size = (a.C.cwiseAbs() * z.head(N).cwiseAbs()).array() + 1.0;
    return {(z.tail(k).cwiseAbs().array() > kInfeasibilityTol * size.array()).any(), steps};
  }

  //! Level 1 after a failed solve with rows: the box holds, the rows widen to the box point
  //! nearest 0.
  LevelResult widened(const LevelProblem& p, const LevelResult& failed, double eps) {
    const Vec near = Vec::Zero(p.n()).cwiseMax(p.lb).cwiseMin(p.ub);
    p.widened_to(near, scratch_);
    LevelResult retry = solve_qp(0, scratch_, eps);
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
      if (result.slack && result.slack->size() &&
          slack > kSaturationTol * std::max(p.b.cwiseAbs().maxCoeff(), 1.0)) {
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

  //! Level i's QP with ProxSuite: warm-started from the previous result for kWarmMaxIter
  //! outer iterations where that converged, then cold after cleanup (hqp.cascade._solve_level).
  //! ``budget``: at most that many chunks of the cold solve; ``resume``: the chunks after
  //! kFirstChunks only, from where the budgeted call stopped (solve_maybe_infeasible).
  LevelResult solve_qp(size_t i, const LevelProblem& p, double eps, std::optional<int> budget = std::nullopt,
                       bool resume = false) {
    using namespace proxsuite::proxqp;
    Slot& slot = slots_[i];
    const Shape shape{p.n_var(), p.A.rows(), p.n_in()};
    dense::QP<double>& qp = this->qp(i, shape);
    if (slot.shape != shape) {  // (Python reallocates the QP here: it starts cold)
      slot.shape = shape;
      slot.warm = false;
    }
    QpArrays& a = slot.arrays;
    if (!resume) p.arrays(a, kInfinity);
    qp.settings.eps_abs = eps;
    LevelResult result;
    int its = 0;
    QPSolverOutput status = QPSolverOutput::PROXQP_NOT_RUN;
    // the attempts (hqp.cascade._solve_level): warm where the last result converged, then cold
    // in chunks of kColdChunk outer iterations up to max_iter, each resuming from the last
    const int chunks = (settings_.max_iter + kColdChunk - 1) / kColdChunk;
    // attempt 0 warm, 1 cold, 2... the chunks resumed
    // (with the active-set method the cold solve comes first: cheaper than ProxSuite's warm start)
    int first = slot.warm && !settings_.active_set ? 0 : 1, end = 1 + chunks;
    if (resume) first = 1 + kFirstChunks;
    else if (budget) end = std::min(end, 1 + *budget);
    bool tried_zero = resume;
    std::optional<dense::MatRef<double>> C;
    std::optional<dense::VecRef<double>> l, u;
    if (a.C.rows()) {
      C.emplace(a.C);
      l.emplace(a.l);
      u.emplace(a.u);
    }
    for (int attempt = first; attempt < end; ++attempt) {
      if (attempt == 0) {  // warm: the preconditioner of the previous tick is kept
        // (the vectors go into the model here, the matrices through update: ProxSuite's update
        // copies a vector through a heap temporary, the same assignment otherwise)
        qp.model.g = a.c;
        qp.model.b = a.b;
        if (a.C.rows()) {
          qp.model.l = a.l;
          qp.model.u = a.u;
        }
        qp.update(a.P, std::nullopt, a.A, std::nullopt, C, std::nullopt, std::nullopt, a.lb, a.ub, false);
        qp.settings.initial_guess = InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
        qp.settings.max_iter = kWarmMaxIter;
      } else if (attempt == 1) {  // cold
        if (settings_.active_set) {
          std::optional<LevelResult> found = by_active_set(slot, p, budget.has_value());
          if (found) {
            found->iterations += its;
            return *found;
          }
        }
        qp.cleanup();
        qp.init(a.P, a.c, a.A, a.b, C, l, u, a.lb, a.ub);
        qp.settings.initial_guess = InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS;
        qp.settings.max_iter = std::min(kColdChunk, settings_.max_iter);
      } else {  // the cold solve goes on from where its last chunk stopped
        qp.settings.initial_guess = InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
        qp.settings.max_iter = kColdChunk;
      }
      qp.solve();
      const auto& info = qp.results.info;
      its += static_cast<int>(info.iter);
      status = info.status;
      slot.warm = info.status == QPSolverOutput::PROXQP_SOLVED && qp.results.x.allFinite();
      result.primal_residual = info.pri_res;
      result.dual_residual = info.dua_res;
      if (!qp.results.x.allFinite()) continue;
      // the KKT point, where the active set settles: from a converged answer a refinement; from
      // a stalled one still the exact optimum, certified by the KKT conditions
      std::optional<Vec> exact = polish(a, p.rank, qp.results.x);
      if (slot.warm || exact) {
        auto [delta, slack] = p.split(exact ? *exact : Vec(qp.results.x));
        result.delta = std::move(delta);
        if (p.slack) result.slack = std::move(slack);
        result.iterations = its;
        result.status = LevelStatus::solved;
        return result;
      }
      if (i > 0 && !p.slack && !tried_zero) {
        // delta = 0 is feasible below level 1 and can be the only feasible point (joints pinned
        // at zero), the vertex ProxSuite stalls at: the polish from there, once
        tried_zero = true;
        exact = polish(a, p.rank, Vec::Zero(p.n_var()));
        if (exact) {
          auto [delta, slack] = p.split(*exact);
          result.delta = std::move(delta);
          result.iterations = its;
          result.status = LevelStatus::solved;
          return result;
        }
      }
    }
    result.iterations = its;
    result.status = LevelStatus::not_converged;
    result.note = Note::not_converged;
    result.note_value = static_cast<double>(static_cast<int>(status));
    return result;
  }

  //! The level's QP (slot.arrays) by the dual active-set method (exact); nullopt where
  //! ProxSuite's cold solve is to go on (hqp.cascade._active_set).
  std::optional<LevelResult> by_active_set(Slot& slot, const LevelProblem& p, bool may_be_infeasible) {
    const auto [status, steps] = active_set_.solve(slot.arrays, p.rank, x_, !may_be_infeasible);
    slot.warm = false;  // (ProxSuite's last result is stale)
    LevelResult result;
    result.iterations = steps;
    if (status == active_set::Status::infeasible && may_be_infeasible) {
      result.status = LevelStatus::not_converged;
      result.note = Note::infeasible;
      result.note_value = static_cast<double>(steps);
      result.infeasible = true;
      return result;
    }
    if (status != active_set::Status::solved) return std::nullopt;
    // one KKT solve on the method's active set (hqp.cascade._active_set)
    active_set_.active_rows(slot.arrays, active_, sides_);
    if (refine(slot.arrays, p.rank, active_, sides_, refined_)) x_ = refined_;
    auto [delta, slack] = p.split(x_);
    result.delta = std::move(delta);
    if (p.slack) result.slack = std::move(slack);
    result.status = LevelStatus::solved;
    return result;
  }

  std::vector<int> dims_;
  std::vector<bool> inequality_;
  std::optional<std::pair<Eigen::Index, bool>> prepared_;  // (n, joint limits) prepare allocated for
  Vec lower_, upper_;
  CascadeSettings settings_;
  std::vector<Slot> slots_;
  std::vector<std::pair<Mat, Vec>> inequalities_;  // (K, required) of the inequality levels above
  std::vector<LevelProblem> problems_;  // each level's QP, rebuilt in place every tick
  LevelProblem scratch_;                // a level's hard or widened form
  active_set::DualActiveSet active_set_;
  Vec x_, refined_;  // the active-set method's answer, and after refine
  polish_detail::Indices active_;  // its active rows, and their sides
  polish_detail::Sides sides_;
  Mat H_;
  Vec lo_, hi_;
};

}  // namespace hqp
