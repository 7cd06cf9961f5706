// One control tick in C++ (hqp.controller.Controller._tick): the state update, each task's term,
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
#include <vector>

#include <hqp/cascade.hpp>
#include <hqp/external_torque.hpp>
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

//! The measurements a tick accepts (hqp.controller.JointRanges' fast check).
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
  explicit TickData(double rank_tol) : rows(rank_tol) {}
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
    tasks_.push_back(std::move(task));
    check_sizes();
  }

  //! The measurements the tick accepts (hqp.controller.JointRanges' fast check).
  void set_ranges(Vec lo, Vec hi, Vec vmax) { config_.ranges = Ranges{std::move(lo), std::move(hi), std::move(vmax)}; }
  //! Whether q and v are finite and within the ranges (NaN fails every comparison).
  bool accepts(const Eigen::Ref<const DynVec>& q, const Eigen::Ref<const DynVec>& v) const {
    if (q.size() != model_.n || v.size() != model_.n) return false;
    if (!config_.ranges) return q.allFinite() && v.allFinite();
    const Ranges& r = *config_.ranges;
    return (r.lo.array() <= q.array()).all() && (q.array() <= r.hi.array()).all() &&
           (v.array().abs() <= r.vmax.array()).all();
  }

  //! The largest |tau_ext| a measurement may have (hqp.controller.JointRanges.tau_ext_max).
  void set_torque_range(Vec tau_ext_max) { config_.tau_ext_max = std::move(tau_ext_max); }
  //! Whether a measured external torque has one finite entry per joint, within its range.
  bool accepts_torque(const Eigen::Ref<const DynVec>& tau_ext) const {
    if (tau_ext.size() != model_.n || !tau_ext.allFinite()) return false;
    return !config_.tau_ext_max || (tau_ext.array().abs() <= config_.tau_ext_max->array()).all();
  }

  //! The cascade in place of the projector (hqp.cascade), with the torque box of the clip.
  void set_cascade(CascadeSettings settings) {
    std::vector<int> dims;
    std::vector<bool> inequality;
    for (const auto& task : tasks_) dims.push_back(task->dim()), inequality.push_back(task->inequality());
    cascade_.emplace(std::move(dims), std::move(inequality), config_.lower, config_.upper, settings);
    check_sizes();
  }
  //! The joint limits the cascade keeps (hqp.joint_limits); the projector ignores them.
  void set_joint_limits(JointLimits limits) { joint_limits_.emplace(std::move(limits)); }

  //! The size of ``write``'s output: tau_c, tau, h, clipped, the rows dropped over all levels,
  //! whether every level is plain (solved in closed form, without a note), then per task value, reference,
  //! error, F, has_acceleration, acceleration, J (row-major), its level's torque, dropped, then
  //! its level's status, iterations, primal and dual residual, note and note value
  //! (cascade.hpp's Note), then, for an inequality task, its bound's J (row-major) and lower.
  size_t output_size() const {
    const size_t n = model_.n;
    size_t size = 3 * n + 3;
    for (const auto& task : tasks_) {
      const size_t m = task->dim();
      size += 5 * m + 1 + m * n + n + 1 + kLevelFields;
      if (task->inequality()) size += m * n + m;
    }
    return size;
  }
  static constexpr size_t kLevelFields = 6;
  void write(double* out) const {
    const int n = model_.n;
    auto put = [&out](const Vec& x) {
      std::copy(x.data(), x.data() + x.size(), out);
      out += x.size();
    };
    const TickData& w = work_;
    put(w.tau_c);
    put(w.tau);
    put(w.h);
    *out++ = w.clipped ? 1.0 : 0.0;
    // a summary of the levels' fields, so that a tick like most (no row dropped; every level
    // solved in closed form, without a note) is read without them (hqp/compiled.py)
    int dropped = 0;
    for (int d : w.dropped) dropped += d;
    *out++ = dropped;
    bool plain = true;
    if (cascade_)
      for (const LevelResult& r : w.cascade.results)
        plain = plain && r.status == LevelStatus::solved && r.iterations == 0 && r.primal_residual == 0.0 &&
                r.dual_residual == 0.0 && r.note == Note::none;
    *out++ = plain ? 1.0 : 0.0;
    for (size_t i = 0; i < w.terms.size(); ++i) {
      const Term& term = w.terms[i];
      put(term.value);
      put(term.reference);
      put(term.error);
      put(term.F);
      *out++ = term.acceleration ? 1.0 : 0.0;
      if (term.acceleration) put(*term.acceleration);
      else out += term.value.size();
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(out, term.J.rows(), n) =
          term.J;
      out += term.J.rows() * n;
      put(w.levels[i]);
      *out++ = w.dropped[i];
      if (cascade_) {
        const LevelResult& r = w.cascade.results[i];
        *out++ = static_cast<double>(static_cast<int>(r.status));
        *out++ = r.iterations;
        *out++ = r.primal_residual;
        *out++ = r.dual_residual;
        *out++ = static_cast<double>(static_cast<int>(r.note));
        *out++ = r.note_value;
      } else {
        std::fill(out, out + kLevelFields, 0.0);
        out += kLevelFields;
      }
      if (tasks_[i]->inequality()) {
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(out, term.bound_J.rows(),
                                                                                           n) = term.bound_J;
        out += term.bound_J.rows() * n;
        put(term.bound_lower);
      }
    }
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
    const int need = required_size(model_.n, dims, inequality, cascade_.has_value());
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
      projector_solve(w.terms, data_.L, data_.M_inv, w.rows, w.projector);
      w.tau = w.projector.tau;
      w.levels = w.projector.levels;
      w.dropped = w.projector.dropped;
    }
  }

  //! The joint limits as a box on qddot = M^-1 tau + drift, the drift being what h and the
  //! estimated external torque accelerate beyond the model's C qdot + g + b qdot
  //! (hqp.controller.Controller._acceleration_bounds); nullptr without joint limits.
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
  std::optional<Cascade> cascade_;
  std::optional<JointLimits> joint_limits_;
  std::optional<ExternalTorque> external_;
};

}  // namespace hqp
