// The engines of the cascade's level QPs (hqp/solvers/engine.py's level solve and its helpers):
// ProxSuite's dense QPs, one per level and shape, allocated before the first solve and
// warm-started from the previous tick; the dual active-set method for a cold level; the least
// violation that decides whether a level's rows can hold at all; the polish to the KKT point.
#pragma once

#include <algorithm>
#include <map>
#include <memory>
#include <optional>
#include <proxsuite/proxqp/dense/dense.hpp>
#include <stdexcept>
#include <tuple>
#include <utility>
#include <vector>

#include <hqp/active_set.hpp>
#include <hqp/level_problem.hpp>
#include <hqp/polish.hpp>

namespace hqp {

struct CascadeSettings {
  double rank_tol = 1e-9;
  int max_iter = 100;
  double eps_abs = 1e-10;
  std::optional<double> task_weight;  // mu of the task objective; nullopt: the torque objective
  // the QP engine (controller.qp.engine): false, ProxSuite alone (proxsuite, the default); true, a
  // cold level by the dual active-set method first (active_set; hqp.solvers.active_set)
  bool active_set = false;
};

//! The constant part of a cascade: its levels' sizes and kinds, the torque box, the settings.
struct CascadeModel {
  //! ``inequality``: per level, whether it is an inequality level (its term carries a bound).
  CascadeModel(std::vector<int> dims_, std::vector<bool> inequality_, Vec lower_, Vec upper_, CascadeSettings settings_)
      : dims(std::move(dims_)),
        inequality(std::move(inequality_)),
        lower(std::move(lower_)),
        upper(std::move(upper_)),
        settings(settings_) {
    if (dims.empty() || *std::min_element(dims.begin(), dims.end()) < 1)
      throw std::invalid_argument("dims must be a non-empty list of positive sizes");
    if (inequality.size() != dims.size()) throw std::invalid_argument("inequality needs one flag per level");
    if (settings.max_iter < 1 || !(settings.eps_abs > 0.0))
      throw std::invalid_argument("need max_iter >= 1 and eps_abs > 0");
    if (settings.task_weight && !(*settings.task_weight > 0.0)) throw std::invalid_argument("task_weight must be > 0");
  }

  std::vector<int> dims;         // each level's rows
  std::vector<bool> inequality;  // each level's kind
  Vec lower, upper;              // the torque box [N m]
  CascadeSettings settings;

  //! Level i's equality rows with n joints: those of the levels above, at most n.
  int n_eq(size_t i, Eigen::Index n) const {
    int above = 0;
    for (size_t j = 0; j < i; ++j) above += dims[j];
    return static_cast<int>(std::min<Eigen::Index>(above, n));
  }
  //! ProxSuite's cold solve in chunks of this many outer iterations (hqp.solvers.cascade.COLD_CHUNK).
  static constexpr int kColdChunk = 10;
  int chunks() const { return (settings.max_iter + kColdChunk - 1) / kColdChunk; }
};

//! The QPs of every level and their solvers' storage, kept from tick to tick.
class LevelSolver {
 public:
  static constexpr int kWarmMaxIter = 20;                // hqp.solvers.cascade.WARM_MAX_ITER
  static constexpr int kMaxIterIn = 20;                  // hqp.solvers.cascade.MAX_ITER_IN
  static constexpr int kFirstChunks = 1;                 // hqp.solvers.infeasibility.FIRST_CHUNKS
  static constexpr int kFirstChunksAfterInfeasible = 0;  // ... FIRST_CHUNKS_AFTER_INFEASIBLE
  static constexpr double kInfeasibilityTol = 1e-9;      // hqp.solvers.cascade.INFEASIBILITY_TOL
  using QP = proxsuite::proxqp::dense::QP<double>;
  using Shape = std::tuple<Eigen::Index, Eigen::Index, Eigen::Index>;  // (variables, equalities, rows)

  explicit LevelSolver(size_t levels) : slots_(levels) {}

  //! Forget the warm starts: the next tick solves every level cold.
  void reset() {
    for (auto& slot : slots_) slot.warm = false, slot.rows_held = true;
  }
  //! Level i's next solve starts cold (its QP's previous result is stale).
  void make_cold(size_t i) { slots_[i].warm = false; }

  //! Every QP the levels can need, allocated before the first solve, so that no tick allocates
  //! one: level i has n_eq(i) equalities and, with joint limits, the n joint rows, plus the rows
  //! of each inequality level above; an inequality level has its m rows too, as hard rows
  //! (n variables) or with its slack (n + m).
  void prepare(const CascadeModel& model, Eigen::Index n, bool bounds) {
    if (prepared_ && *prepared_ == std::make_pair(n, bounds)) return;
    Eigen::Index above = bounds ? n : 0;
    for (size_t i = 0; i < model.dims.size(); ++i) {
      const Eigen::Index m = model.dims[i], eq = model.n_eq(i, n);
      if (model.inequality[i]) {
        qp(i, {n, eq, above + m});
        qp(i, {n + m, eq, above + m});
        phase_qp(i, {n + above + m, eq, above + m});                           // (its hard rows' least violation)
        if (i == 0 && above) phase_qp(0, {n + m + above + m, eq, above + m});  // (with its slack)
        above += m;
      } else {
        qp(i, {n, eq, above});
        if (i == 0 && above) phase_qp(0, {n + above, eq, above});  // (level 1's joint rows')
      }
    }
    prepared_ = std::make_pair(n, bounds);
  }

  //! Level i's QP where its rows may be infeasible: the warm attempt or the active-set method
  //! and kFirstChunks of the cold solve (kFirstChunksAfterInfeasible where its rows did not hold
  //! at its last solve), then, if that failed, the rest only where the rows' least violation
  //! says they can hold (hqp.solvers.infeasibility.solve_maybe_infeasible).
  LevelResult solve_maybe_infeasible(const CascadeModel& model, size_t i, const LevelProblem& p, double eps) {
    Slot& slot = slots_[i];
    const int budget = slot.rows_held ? kFirstChunks : kFirstChunksAfterInfeasible;
    LevelResult first = solve(model, i, p, eps, budget);
    if (first.infeasible || first.delta) {  // (solved, or proved infeasible by the active-set method)
      slot.rows_held = first.delta.has_value();
      return first;
    }
    if (model.chunks() <= budget) return first;  // (nothing to resume)
    const auto [infeasible, steps] = rows_infeasible(model, i, p, eps);
    slot.rows_held = !infeasible;
    first.iterations += steps;
    if (infeasible) return first;
    LevelResult rest = solve(model, i, p, eps, budget, true);
    rest.iterations += first.iterations;
    return rest;
  }

  //! Level i's QP: the active-set method where it is cold (with CascadeSettings::active_set),
  //! else ProxSuite warm-started from the previous result for kWarmMaxIter outer iterations
  //! where that converged, then cold after cleanup, in chunks (hqp.solvers.cascade._solve_level).
  //! ``budget``: at most that many chunks of the cold solve (0: the warm attempt or the
  //! active-set method alone); ``resume``: the chunks after the first ``budget`` only, from where
  //! the budgeted call stopped, without the active-set method (solve_maybe_infeasible).
  LevelResult solve(const CascadeModel& model, size_t i, const LevelProblem& p, double eps,
                    std::optional<int> budget = std::nullopt, bool resume = false) {
    Slot& slot = slots_[i];
    const Shape shape{p.n_var(), p.A.rows(), p.n_in()};
    QP& qp = this->qp(i, shape);
    if (slot.shape != shape) {  // (Python reallocates the QP here: it starts cold)
      slot.shape = shape;
      slot.warm = false;
    }
    if (!resume) p.arrays(slot.arrays);
    qp.settings.eps_abs = eps;
    // attempt 0 warm, 1 cold, 2... the chunks of the cold solve resumed, each from the last
    // (with the active-set method the cold solve comes first: cheaper than ProxSuite's warm start)
    int first = slot.warm && !model.settings.active_set ? 0 : 1, end = 1 + model.chunks();
    if (resume) first = 1 + budget.value_or(kFirstChunks);
    else if (budget) end = std::min(end, 1 + *budget);
    Attempts run;
    run.tried_zero = resume;
    if (model.settings.active_set && !resume) {
      std::optional<LevelResult> found = by_active_set(slot, p, budget.has_value());
      if (found) return *found;
    }
    for (int attempt = first; attempt < end; ++attempt) {
      start(qp, slot.arrays, attempt, model.settings.max_iter);
      qp.solve();
      if (finish(qp, slot, p, i, run)) return run.result;
    }
    LevelResult& result = run.result;
    result.iterations = run.iterations;
    result.status = LevelStatus::not_converged;
    result.note = Note::not_converged;
    result.note_value = static_cast<double>(static_cast<int>(run.status));
    return result;
  }

 private:
  struct Slot {
    std::map<Shape, std::unique_ptr<QP>> qps, phase_qps;  // one QP per shape (prepare), and rows_infeasible's
    Shape shape{-1, -1, -1};
    bool warm = false;      // the last result converged: warm-start
    bool rows_held = true;  // its rows that may be infeasible held at its last solve
    QpArrays arrays, phase;
  };

  //! What the attempts of one solve have found so far.
  struct Attempts {
    bool tried_zero = false;  // whether the polish from delta = 0 was tried
    int iterations = 0;
    proxsuite::proxqp::QPSolverOutput status = proxsuite::proxqp::QPSolverOutput::PROXQP_NOT_RUN;
    LevelResult result;
  };

  //! Level i's QP of one shape, allocated on first use; ``phase``: rows_infeasible's.
  QP& qp(size_t i, const Shape& shape, bool phase = false) {
    using namespace proxsuite::proxqp;
    auto& qp_ptr = (phase ? slots_[i].phase_qps : slots_[i].qps)[shape];
    if (!qp_ptr) {
      const auto [n_var, n_eq, n_in] = shape;
      // (hqp.solvers.cascade.DENSE_BACKEND: the default row-updated factorisation stalls and read out of
      // bounds here on one level sequence)
      qp_ptr = std::make_unique<QP>(n_var, n_eq, n_in, true, HessianType::Dense, DenseBackend::PrimalLDLT);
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
  QP& phase_qp(size_t i, const Shape& shape) { return qp(i, shape, true); }

  //! ProxSuite's QP set up for one attempt of solve: 0 warm (the preconditioner of the previous
  //! tick is kept), 1 cold, 2... the cold solve going on from where its last chunk stopped.
  static void start(QP& qp, const QpArrays& a, int attempt, int max_iter) {
    using namespace proxsuite::proxqp;
    std::optional<dense::MatRef<double>> C;
    std::optional<dense::VecRef<double>> l, u;
    if (a.C.rows()) {
      C.emplace(a.C);
      l.emplace(a.l);
      u.emplace(a.u);
    }
    if (attempt == 0) {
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
    } else if (attempt == 1) {
      qp.cleanup();
      qp.init(a.P, a.c, a.A, a.b, C, l, u, a.lb, a.ub);
      qp.settings.initial_guess = InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS;
      qp.settings.max_iter = std::min(CascadeModel::kColdChunk, max_iter);
    } else {
      qp.settings.initial_guess = InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
      qp.settings.max_iter = CascadeModel::kColdChunk;
    }
  }

  //! After one attempt's ProxSuite solve: whether it gave level i's solution (run.result),
  //! polished to the KKT point where the active set settles (from a converged answer a
  //! refinement; from a stalled one still the exact optimum, certified by the KKT conditions).
  bool finish(const QP& qp, Slot& slot, const LevelProblem& p, size_t i, Attempts& run) {
    const auto& info = qp.results.info;
    LevelResult& result = run.result;
    run.iterations += static_cast<int>(info.iter);
    run.status = info.status;
    slot.warm = info.status == proxsuite::proxqp::QPSolverOutput::PROXQP_SOLVED && qp.results.x.allFinite();
    result.primal_residual = info.pri_res;
    result.dual_residual = info.dua_res;
    if (!qp.results.x.allFinite()) return false;
    std::optional<Vec> exact = polish(slot.arrays, p.rank, qp.results.x);
    if (slot.warm || exact) {
      auto [delta, slack] = p.split(exact ? *exact : Vec(qp.results.x));
      result.delta = std::move(delta);
      if (p.slack) result.slack = std::move(slack);
      result.iterations = run.iterations;
      result.status = LevelStatus::solved;
      return true;
    }
    if (i == 0 || p.slack || run.tried_zero) return false;
    // delta = 0 is feasible below level 1 and can be the only feasible point (joints pinned at
    // zero), the vertex ProxSuite stalls at: the polish from there, once
    run.tried_zero = true;
    exact = polish(slot.arrays, p.rank, Vec::Zero(p.n_var()));
    if (!exact) return false;
    auto [delta, slack] = p.split(*exact);
    result.delta = std::move(delta);
    result.iterations = run.iterations;
    result.status = LevelStatus::solved;
    return true;
  }

  //! The level's QP (slot.arrays) by the dual active-set method (exact); nullopt where
  //! ProxSuite's cold solve is to go on (hqp.solvers.cascade._active_set).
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
    // one KKT solve on the method's active set (hqp.solvers.cascade._active_set)
    active_set_.active_rows(slot.arrays, active_, sides_);
    if (refine(slot.arrays, p.rank, active_, sides_, refined_)) x_ = refined_;
    auto [delta, slack] = p.split(x_);
    result.delta = std::move(delta);
    if (p.slack) result.slack = std::move(slack);
    result.status = LevelStatus::solved;
    return result;
  }

  //! (whether the rows l <= C delta <= u of ``p``, which has no slack, cannot hold within its
  //! box and equalities; the Newton steps spent): the least violation min 1/2 |s|^2 s.t.
  //! A delta = 0, l <= C delta + s <= u, lb <= delta <= ub, solved cold and polished
  //! (hqp.solvers.cascade._rows_infeasible); undecided (false) where it is not solved either.
  std::pair<bool, int> rows_infeasible(const CascadeModel& model, size_t i, const LevelProblem& p, double eps) {
    using namespace proxsuite::proxqp;
    const QpArrays& a = slots_[i].arrays;  // (p's, as solve just wrote them)
    QpArrays& f = slots_[i].phase;
    least_violation(a, f);
    const Eigen::Index N = a.n_var(), k = a.C.rows(), e = a.A.rows();
    QP& qp = phase_qp(i, {N + k, e, k});
    qp.settings.eps_abs = eps;
    qp.settings.max_iter = model.settings.max_iter;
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

  //! The least violation's QP of ``a``'s rows into ``f``: the variables (x, s), min 1/2 |s|^2,
  //! A x = b, l <= C x + s <= u, lb <= x <= ub.
  static void least_violation(const QpArrays& a, QpArrays& f) {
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
  }

  std::vector<Slot> slots_;
  std::optional<std::pair<Eigen::Index, bool>> prepared_;  // (n, joint limits) prepare allocated for
  active_set::DualActiveSet active_set_;
  Vec x_, refined_;                // the active-set method's answer, and after refine
  polish_detail::Indices active_;  // its active rows, and their sides
  polish_detail::Sides sides_;
};

}  // namespace hqp
