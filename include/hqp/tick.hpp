// One control tick in C++ (hqp.runtime.controller.Controller._tick): the state update, each task's term,
// the compensation h (with the external torque's, where configured), the row bases, the solver
// (the projector, or the cascade of QPs with the joint limits), the clip to the torque box.
// The tick's constant configuration (TickModel, with the robot's Model) is apart from its
// per-tick workspace (TickData, with the robot's Data), as Pinocchio's model and data are.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include <hqp/cascade.hpp>
#include <hqp/external_torque.hpp>
#include <hqp/fixed_rows.hpp>
#include <hqp/joint_limits.hpp>
#include <hqp/projector.hpp>
#include <hqp/tasks.hpp>

namespace hqp {

//! A task whose term this tick is not finite (its J, F, feed-forward acceleration or inequality
//! rows): Tick::compute stops after the tasks, before the compensation, the observer and the
//! solver, so nothing that lasts beyond the tick has seen it.
struct NonFiniteTerm : std::runtime_error {
  NonFiniteTerm(size_t index_, const std::string& name)
      : std::runtime_error("task '" + name + "' computed a non-finite term"), index(index_) {}
  size_t index;  // the task's position in the stack
};

//! Whether every entry of a term's J, F, acceleration and bound rows is finite.
inline bool finite(const Term& term) {
  return term.J.allFinite() && term.F.allFinite() && (!term.acceleration || term.acceleration->allFinite()) &&
         (!term.has_bound || (term.bound_J.allFinite() && term.bound_lower.allFinite()));
}

//! The measurements a tick accepts (hqp.runtime.controller.JointRanges' fast check).
struct Ranges {
  Vec lo, hi;  // (n,) [rad]
  Vec vmax;    // (n,) [rad/s], |qdot| <= vmax
};

//! A tick's constant configuration: set when the controller is built, never by a tick.
struct TickModel {
  Vec lower, upper;                      // (n,) the torque box [N m]
  bool gravity = true, coriolis = true;  // what h compensates
  std::optional<Vec> friction;           // (n,) the known viscous friction b [N m s/rad]
  double rank_tol = 1e-9;                // the row bases' (row_basis.hpp)
  std::optional<Ranges> ranges;
  std::optional<Vec> tau_ext_max;  // (n,) the largest |tau_ext| a measurement may have [N m]
};

//! A tick's workspace: every buffer of the tick after the state's, kept from tick to tick (so
//! that after the first call nothing is allocated), and what the last tick computed.
struct TickData {
  explicit TickData(double rank_tol) : rows(rank_tol), projector(rank_tol) {}
  std::vector<Term> terms;  // per task, written by Task::compute
  AugmentedJacobians rows;  // each level's row basis
  ProjectorResult projector;
  CascadeResult cascade;
  AccelerationBounds bounds;
  std::vector<Vec> levels;   // per task, its level's torque [N m]
  std::vector<int> dropped;  // per task, the dependent rows dropped above it
  Vec tau_c, tau, h, raw;    // (n,) [N m]: commanded, the solver's, the compensation, tau + h
  bool clipped = false;
  std::optional<Vec> tau_c_previous;
  std::optional<Vec> applied;  // the reported torque of this tick (kept: no allocation a tick)
  std::array<double, 4> stage_ns{};
};

class Tick {
 public:
  Tick(Model model, Vec lower, Vec upper, bool gravity, bool coriolis, std::optional<Vec> friction, double rank_tol)
      : model_(std::move(model)),
        data_(model_),
        config_{std::move(lower), std::move(upper), gravity, coriolis, std::move(friction), rank_tol, {}, {}},
        work_(rank_tol) {}

  void add(std::unique_ptr<Task> task) {
    drops_fixed_rows_ = drops_fixed_rows_ || task->min_independence() > 0.0;
    tasks_.push_back(std::move(task));
    check_sizes();
  }

  //! The measurements the tick accepts (hqp.runtime.controller.JointRanges' fast check).
  void set_ranges(Vec lo, Vec hi, Vec vmax) { config_.ranges = Ranges{std::move(lo), std::move(hi), std::move(vmax)}; }
  //! Whether q and v are finite and within the ranges (NaN fails every comparison).
  bool accepts(const Eigen::Ref<const DynVec>& q, const Eigen::Ref<const DynVec>& v) const {
    if (q.size() != model_.n || v.size() != model_.n) return false;
    if (!config_.ranges) return q.allFinite() && v.allFinite();
    const Ranges& r = *config_.ranges;
    return (r.lo.array() <= q.array()).all() && (q.array() <= r.hi.array()).all() &&
           (v.array().abs() <= r.vmax.array()).all();
  }

  //! The largest |tau_ext| a measurement may have (hqp.runtime.controller.JointRanges.tau_ext_max).
  void set_torque_range(Vec tau_ext_max) { config_.tau_ext_max = std::move(tau_ext_max); }
  //! Whether a measured external torque has one finite entry per joint, within its range.
  bool accepts_torque(const Eigen::Ref<const DynVec>& tau_ext) const {
    if (tau_ext.size() != model_.n || !tau_ext.allFinite()) return false;
    return !config_.tau_ext_max || (tau_ext.array().abs() <= config_.tau_ext_max->array()).all();
  }

  //! The cascade in place of the projector (hqp.solvers.cascade), with the torque box of the clip.
  void set_cascade(CascadeSettings settings) {
    std::vector<int> dims;
    std::vector<bool> inequality;
    for (const auto& task : tasks_) dims.push_back(task->dim()), inequality.push_back(task->inequality());
    cascade_.emplace(std::move(dims), std::move(inequality), config_.lower, config_.upper, settings);
    check_sizes();
  }
  //! The joint limits the cascade keeps (hqp.solvers.joint_limits), and the projector where it
  //! saturates joints (set_saturation).
  void set_joint_limits(JointLimits limits) { joint_limits_.emplace(std::move(limits)); }
  //! The projector keeps the joint limits by saturation (hqp.solvers.projector.saturate).
  void set_saturation(bool saturation) { saturation_ = saturation, check_sizes(); }

  //! The output's fields, in their order, the one definition of its layout: ``write`` copies
  //! them, ``layout`` lists their offsets. ``visit(name, task, size, data)`` gets each field
  //! (``task``: its task's index, -1 for the tick's own; ``data``: ``size`` doubles, or nullptr
  //! where the field is not written this tick) and ``matrix(name, task, J)`` each row-major
  //! (rows, n) matrix: tau_c, tau, h, clipped, the rows dropped over all levels, whether every
  //! level is plain (solved in closed form, without a note), then per task value, reference,
  //! error, F, has_acceleration, acceleration, J, its level's torque, dropped, its level's status,
  //! iterations, primal and dual residual, note and note value (``Note``), then, for an
  //! inequality task, its bound's J and lower. The sizes are the model's and the tasks'
  //! dimensions; before the first tick every ``data`` is nullptr (``layout`` reads none).
  template <class Visit, class Matrix>
  void walk(Visit&& visit, Matrix&& matrix) const {
    const TickData& w = work_;
    const size_t n = model_.n;
    const bool ticked = w.terms.size() == tasks_.size() && w.levels.size() == tasks_.size() &&
                        w.dropped.size() == tasks_.size() && w.tau_c.size() == model_.n;
    auto data = [ticked](const Vec& x) { return ticked ? x.data() : nullptr; };
    visit("tau_c", -1, n, data(w.tau_c));
    visit("tau", -1, n, data(w.tau));
    visit("h", -1, n, data(w.h));
    const double clipped = w.clipped ? 1.0 : 0.0;
    const double dropped = ticked ? dropped_total() : 0.0, plain = ticked && plain_levels() ? 1.0 : 0.0;
    visit("clipped", -1, 1, ticked ? &clipped : nullptr);
    visit("dropped_total", -1, 1, ticked ? &dropped : nullptr);
    visit("plain", -1, 1, ticked ? &plain : nullptr);
    for (size_t i = 0; i < tasks_.size(); ++i) walk_task(i, ticked, visit, matrix);
  }
  template <class Visit, class Matrix>
  void walk_task(size_t i, bool ticked, Visit&& visit, Matrix&& matrix) const {
    const int task = static_cast<int>(i);
    const size_t m = tasks_[i]->dim(), n = model_.n;
    const Term* term = ticked ? &work_.terms[i] : nullptr;
    auto data = [term](const Vec& x) { return term ? x.data() : nullptr; };
    static const Vec none;
    visit("value", task, m, data(term ? term->value : none));
    visit("reference", task, m, data(term ? term->reference : none));
    visit("error", task, m, data(term ? term->error : none));
    visit("F", task, m, data(term ? term->F : none));
    const bool accelerates = term && term->acceleration;
    const double has_acceleration = accelerates ? 1.0 : 0.0, dropped = term ? work_.dropped[i] : 0.0;
    visit("has_acceleration", task, 1, term ? &has_acceleration : nullptr);
    visit("acceleration", task, m, accelerates ? term->acceleration->data() : nullptr);
    matrix("J", task, m, term ? &term->J : nullptr);
    visit("level", task, n, term ? work_.levels[i].data() : nullptr);
    visit("dropped", task, 1, term ? &dropped : nullptr);
    walk_level(i, term != nullptr, visit);
    if (tasks_[i]->inequality()) {
      matrix("bound_J", task, m, term ? &term->bound_J : nullptr);
      visit("bound_lower", task, m, data(term ? term->bound_lower : none));
    }
  }
  //! Each level's status and note: the cascade's, or the projector's (its saturation's).
  const std::vector<LevelResult>& results() const { return cascade_ ? work_.cascade.results : work_.projector.results; }
  //! Level i's status, iterations, primal and dual residual, note and note value.
  template <class Visit>
  void walk_level(size_t i, bool ticked, Visit&& visit) const {
    double fields[kLevelFields] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    if (ticked) {
      const LevelResult& r = results()[i];
      fields[0] = static_cast<int>(r.status), fields[1] = r.iterations, fields[2] = r.primal_residual;
      fields[3] = r.dual_residual, fields[4] = static_cast<int>(r.note), fields[5] = r.note_value;
    }
    static const char* const names[kLevelFields] = {"status", "iterations", "primal", "dual", "note", "note_value"};
    for (size_t f = 0; f < kLevelFields; ++f) visit(names[f], static_cast<int>(i), 1, ticked ? &fields[f] : nullptr);
  }
  //! The rows dropped over all levels, for the output's summary of them.
  double dropped_total() const {
    int dropped = 0;
    for (int d : work_.dropped) dropped += d;
    return dropped;
  }
  //! Whether every level is plain: solved in closed form, without a note (then a tick's levels
  //! are read without their fields: hqp/runtime/compiled.py).
  bool plain_levels() const {
    for (const LevelResult& r : results())
      if (!(r.status == LevelStatus::solved && r.iterations == 0 && r.primal_residual == 0.0 &&
            r.dual_residual == 0.0 && r.note == Note::none))
        return false;
    return true;
  }
  static constexpr size_t kLevelFields = 6;

  //! The size of ``write``'s output (``walk``'s fields).
  size_t output_size() const {
    size_t size = 0;
    walk([&size](const char*, int, size_t s, const double*) { size += s; },
         [&size, this](const char*, int, size_t rows, const Mat*) { size += rows * model_.n; });
    return size;
  }
  //! Each field's offset in ``write``'s output: (name, task, offset, size), in their order.
  std::vector<std::tuple<std::string, int, size_t, size_t>> layout() const {
    std::vector<std::tuple<std::string, int, size_t, size_t>> fields;
    size_t k = 0;
    walk([&](const char* name, int task, size_t s, const double*) { fields.emplace_back(name, task, k, s), k += s; },
         [&](const char* name, int task, size_t rows, const Mat*) {
           fields.emplace_back(name, task, k, rows * model_.n), k += rows * model_.n;
         });
    return fields;
  }
  //! The last tick's output into ``out`` (``output_size`` doubles); a field not written this
  //! tick (an absent acceleration) keeps what ``out`` held.
  void write(double* out) const {
    const size_t n = model_.n;
    walk(
        [&out](const char*, int, size_t size, const double* data) {
          if (data) std::copy(data, data + size, out);
          out += size;
        },
        [&out, n](const char*, int, size_t rows, const Mat* J) {
          if (J)
            Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(out, J->rows(), n) = *J;
          out += rows * n;
        });
  }

  void set_external(int levels, double gain, double period, bool sensor, bool reported = false) {
    external_.emplace(levels, gain, period, sensor, reported);
  }
  bool needs_measurement() const { return external_ && external_->sensor; }
  bool needs_reported_torque() const { return external_ && !external_->sensor && external_->reported; }
  std::optional<Vec> external_estimate() const { return external_ ? external_->estimate() : std::nullopt; }

  //! One tick. ``tau_ext``: the measured external torque (n,), or nullptr; ``tau_applied``: the
  //! torque the drives report having applied over the last period (n,), or nullptr.
  void compute(double t, const Eigen::Ref<const DynVec>& q, const Eigen::Ref<const DynVec>& v,
               const double* tau_ext = nullptr, const double* tau_applied = nullptr) {
    check_inputs(t, q, v, tau_ext, tau_applied);
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    update(model_, data_, q, v);
    const auto t1 = Clock::now();
    TickData& w = work_;
    w.terms.resize(tasks_.size());
    for (size_t i = 0; i < tasks_.size(); ++i) tasks_[i]->compute(model_, data_, t, w.terms[i]);
    for (size_t i = 0; i < w.terms.size(); ++i)
      if (!finite(w.terms[i])) throw NonFiniteTerm(i, tasks_[i]->name);
    const auto t2 = Clock::now();
    compensation(w.h);
    w.rows.reset(w.terms, data_.L, cascade_.has_value());
    if (drops_fixed_rows_) drop_fixed_rows(tasks_, w.terms, w.rows, data_.L, cascade_.has_value());
    if (external_) compensate_external(tau_ext, tau_applied);
    const auto t3 = Clock::now();
    solve();
    const auto t4 = Clock::now();
    w.raw = w.tau + w.h;
    if (!w.raw.allFinite()) throw std::runtime_error("non-finite torque");
    w.tau_c = w.raw.cwiseMax(config_.lower).cwiseMin(config_.upper);
    w.clipped = ((w.tau_c - w.raw).cwiseAbs().array() > 1e-9).any();
    w.tau_c_previous = w.tau_c;
    const auto t5 = Clock::now();
    auto ns = [](auto d) {
      return static_cast<double>(std::chrono::duration_cast<std::chrono::nanoseconds>(d).count());
    };
    w.stage_ns = {ns(t1 - t0), ns(t2 - t1), ns(t4 - t3), ns((t3 - t2) + (t5 - t4))};
  }

  //! The last tick's stages [ns]: the state update, the tasks' terms, the solver, the rest (the
  //! compensation, the row bases, the observer, the clip) - hqp bench's breakdown.
  const std::array<double, 4>& stage_ns() const { return work_.stage_ns; }

  void reset() {
    for (auto& task : tasks_) task->reset();
    if (external_) external_->reset();
    if (cascade_) cascade_->reset();
    work_.tau_c_previous.reset();
  }
  Task& task(size_t i) { return *tasks_.at(i); }
  size_t size() const { return tasks_.size(); }
  const Model& model() const { return model_; }
  const Data& data() const { return data_; }
  const TickModel& config() const { return config_; }
  const TickData& work() const { return work_; }
  const std::vector<Term>& terms() const { return work_.terms; }
  const std::vector<Vec>& levels() const { return work_.levels; }
  const std::vector<int>& dropped() const { return work_.dropped; }
  const Vec& tau_c() const { return work_.tau_c; }
  const Vec& tau() const { return work_.tau; }
  const Vec& h() const { return work_.h; }
  bool clipped() const { return work_.clipped; }

 private:
  void check_inputs(double t, const Eigen::Ref<const DynVec>& q, const Eigen::Ref<const DynVec>& v,
                    const double* tau_ext, const double* tau_applied) const {
    if (q.size() != model_.n || v.size() != model_.n)
      throw std::invalid_argument("q and v must have one entry per joint");
    if (!std::isfinite(t)) throw std::invalid_argument("t must be finite");
    if (needs_measurement() && !tau_ext)
      throw std::invalid_argument("this controller compensates a measured external torque: pass tau_ext");
    if (needs_reported_torque() && !tau_applied)
      throw std::invalid_argument(
          "this controller's observer integrates the torque the drives report: pass tau_applied");
  }

  //! That every vector and matrix of a tick fits in kMaxSize (required_size); otherwise
  //! std::length_error (the Python side then runs the stack in Python).
  void check_sizes() const {
    std::vector<int> dims;
    std::vector<bool> inequality;
    for (const auto& task : tasks_) dims.push_back(task->dim()), inequality.push_back(task->inequality());
    const int need = required_size(model_.n, dims, inequality, cascade_.has_value(), saturation_);
    if (need > kMaxSize)
      throw std::length_error("the compiled tick holds at most " + std::to_string(kMaxSize) +
                              " rows; this stack needs " + std::to_string(need));
  }

  //! h of eq. (2): Cqdot + g as configured, plus the known joint friction b qdot.
  void compensation(Vec& h) {
    if (config_.gravity && config_.coriolis) {
      h = data_.h;
    } else if (!config_.gravity && !config_.coriolis) {
      h.setZero(model_.n);
    } else {
      const Vec g = gravity(model_, data_);
      h = config_.gravity ? g : Vec(data_.h - g);
    }
    if (config_.friction) h += config_.friction->cwiseProduct(data_.v);
  }

  //! The external torque's estimate updated, and its compensation added to h.
  void compensate_external(const double* tau_ext, const double* tau_applied) {
    TickData& w = work_;
    if (external_->sensor) {
      external_->observe(Eigen::Map<const Vec>(tau_ext, model_.n));
    } else if (external_->reported) {
      w.applied = Eigen::Map<const Vec>(tau_applied, model_.n);
      external_->observe_momentum(data_.M, data_.v, w.h, w.applied);
    } else {
      external_->observe_momentum(data_.M, data_.v, w.h, w.tau_c_previous);
    }
    w.h += external_->torque(w.rows, data_.M_inv);
  }

  //! The solver's tau, levels and dropped rows: the cascade's, or the projector's.
  void solve() {
    TickData& w = work_;
    if (cascade_) {
      const AccelerationBounds* bounds = acceleration_bounds();
      cascade_->solve(w.terms, data_.L, data_.M_inv, w.h, bounds, w.rows, w.cascade);
      w.tau = w.cascade.tau;
      w.levels = w.cascade.levels;
      w.dropped = w.cascade.dropped;
    } else {
      projector_solve(w.terms, data_.L, data_.M_inv, w.rows, w.projector,
                      saturation_ ? acceleration_bounds() : nullptr);
      w.tau = w.projector.tau;
      w.levels = w.projector.levels;
      w.dropped = w.projector.dropped;
    }
  }

  //! The joint limits as a box on qddot = M^-1 tau + drift, the drift being what h and the
  //! estimated external torque accelerate beyond the model's C qdot + g + b qdot
  //! (hqp.runtime.controller.Controller._acceleration_bounds); nullptr without joint limits.
  const AccelerationBounds* acceleration_bounds() {
    if (!joint_limits_) return nullptr;
    AccelerationBounds& bounds = work_.bounds;
    joint_limits_->acceleration_bounds(data_.q, data_.v, bounds.lower, bounds.upper);
    Vec unbalanced = work_.h - data_.h;
    if (config_.friction) unbalanced -= config_.friction->cwiseProduct(data_.v);
    if (external_ && external_->estimate()) unbalanced += *external_->estimate();
    bounds.drift = data_.M_inv * unbalanced;
    return &bounds;
  }

  Model model_;
  Data data_;  // (after model_: made from it)
  TickModel config_;
  TickData work_;
  std::vector<std::unique_ptr<Task>> tasks_;
  bool drops_fixed_rows_ = false;  // some task has a min_independence
  bool saturation_ = false;        // the projector saturates joints at their limits
  std::optional<Cascade> cascade_;
  std::optional<JointLimits> joint_limits_;
  std::optional<ExternalTorque> external_;
};

}  // namespace hqp
