// The controller of hqp._core (tick.hpp's Tick): built from the Python controller's model and
// settings, its tasks added one by one, then stepped once per tick (hqp/runtime/compiled.py).
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <memory>
#include <optional>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/serialization/model.hpp>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <hqp/redundancy.hpp>
#include <hqp/tick.hpp>

#include "common.hpp"

namespace hqp::python {

namespace {

using TickClass = nb::class_<Tick>;
//! A tick's optional torque input: a contiguous float64 vector, the array itself (not a copy)
using TorqueArg = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using OutArg = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Ref = Eigen::Ref<const DynVec>;

// A heap-allocation counter preloaded into the process (bench/allocations.py's) defines this;
// otherwise the weak reference is null and nothing is called. It counts the C++ tick's own.
extern "C" void hqp_allocations_count(int on) __attribute__((weak));

//! Counting on for its lifetime, where a counter is loaded.
struct CountedAllocations {
  CountedAllocations() {
    if (hqp_allocations_count) hqp_allocations_count(1);
  }
  ~CountedAllocations() {
    if (hqp_allocations_count) hqp_allocations_count(0);
  }
  CountedAllocations(const CountedAllocations&) = delete;
  CountedAllocations& operator=(const CountedAllocations&) = delete;
};

Eigen::Map<const DynVec> view(const TorqueArg& x) { return {x.data(), static_cast<Eigen::Index>(x.shape(0))}; }

//! The tick of the robot serialised in ``model`` (Pinocchio's string archive).
void make_tick(Tick* self, const std::string& model, const std::vector<std::string>& frames, double tool_length,
               std::optional<Vec3> trocar, const DynVec& lower, const DynVec& upper, bool gravity, bool coriolis,
               const OptVec& friction, double rank_tol) {
  pinocchio::Model robot;
  robot.loadFromString(model);
  Model tick_model(std::move(robot), frames, tool_length, trocar);
  new (self) Tick(std::move(tick_model), vec(lower, "lower"), vec(upper, "upper"), gravity, coriolis,
                  vec(friction, "friction"), rank_tol);
}

//! A virtual fixture: kind "plane" (frame, point, normal), "sphere" (frame, centre, radius) or
//! "rcm_tolerance" (tolerance, eps), with its bound's omega, margin, hysteresis.
void add_fixture(Tick& tick, std::string name, const std::string& kind, std::string frame, Vec3 point, Vec3 normal,
                 Vec3 centre, double radius, double tolerance, double eps, double omega, double margin,
                 double hysteresis) {
  Fixture::Shape shape;
  if (kind == "plane") shape.kind = Fixture::Kind::plane;
  else if (kind == "sphere") shape.kind = Fixture::Kind::sphere;
  else if (kind == "rcm_tolerance") shape.kind = Fixture::Kind::rcm_tolerance;
  else throw std::invalid_argument("unknown fixture kind '" + kind + "'");
  shape.frame = std::move(frame);
  shape.point = point;
  shape.normal = normal;
  shape.centre = centre;
  shape.radius = radius;
  shape.tolerance = tolerance;
  shape.eps = eps;
  tick.add(std::make_unique<Fixture>(std::move(name), shape, omega, margin, hysteresis));
}

//! The tasks, each added below those before it.
void def_tasks(TickClass& c) {
  c.def("add_rcm", [](Tick& tick, std::string name, bool vector, const MatX& K, const MatX& D, double eps) {
    tick.add(std::make_unique<Rcm>(std::move(name), vector, mat(K, "K"), mat(D, "D"), eps));
  });
  c.def("add_cartesian_impedance", [](Tick& tick, std::string name, std::string frame, const MatX& K, const MatX& D,
                                      bool feedforward, PointReference reference) {
    if (!tick.model().has_frame(frame)) throw std::invalid_argument("frame '" + frame + "' is not registered");
    tick.add(std::make_unique<CartesianImpedance>(std::move(name), std::move(frame), mat(K, "K"), mat(D, "D"),
                                                  feedforward, std::move(reference)));
  });
  c.def(
      "add_joint_compliance",
      [](Tick& tick, std::string name, const MatX& K, double d, const OptVec& q_fixed, std::optional<double> t_latch) {
        tick.add(std::make_unique<JointCompliance>(std::move(name), mat(K, "K"), d, vec(q_fixed, "q_fixed"), t_latch));
      },
      nb::arg("name"), nb::arg("K"), nb::arg("d"), nb::arg("q_fixed").none(), nb::arg("t_latch").none());
  c.def("add_joint_limit_avoidance", [](Tick& tick, std::string name, const DynVec& zone_lower,
                                        const DynVec& zone_upper, double hysteresis, double K, double d,
                                        double min_independence) {
    tick.add(std::make_unique<JointLimitAvoidance>(std::move(name), vec(zone_lower, "zone_lower"),
                                                   vec(zone_upper, "zone_upper"), hysteresis, K, d, min_independence));
  });
  c.def("add_redundancy", [](Tick& tick, std::string name, const DynVec& zone_lower, const DynVec& zone_upper,
                             double zone, double k_w, double k_l, double max_torque, double d, double t_start,
                             double ramp) {
    tick.add(std::make_unique<Redundancy>(std::move(name), vec(zone_lower, "zone_lower"), vec(zone_upper, "zone_upper"),
                                          zone, k_w, k_l, max_torque, d, t_start, ramp));
  });
  c.def("add_tool_roll", [](Tick& tick, std::string name, Vec3 axis, double theta_d, double K, double D) {
    tick.add(std::make_unique<ToolRoll>(std::move(name), std::move(axis), theta_d, K, D));
  });
  const Vec3 zero = Vec3::Zero();
  c.def("add_fixture", &add_fixture, nb::arg("name"), nb::arg("kind"), nb::arg("frame") = kToolTip,
        nb::arg("point") = zero, nb::arg("normal") = zero, nb::arg("centre") = zero, nb::arg("radius") = 0.0,
        nb::arg("tolerance") = 0.0, nb::arg("eps") = 1e-9, nb::arg("omega") = 20.0, nb::arg("margin") = 0.002,
        nb::arg("hysteresis") = 0.001);
}

//! The settings beyond the constructor's: the compensation, the ranges, the cascade, the joint
//! limits.
void def_settings(TickClass& c) {
  c.def("set_external", &Tick::set_external, nb::arg("levels"), nb::arg("gain"), nb::arg("period"), nb::arg("sensor"),
        nb::arg("reported") = false);
  c.def(
      "set_ranges",
      [](Tick& tick, const DynVec& lo, const DynVec& hi, const DynVec& vmax, std::optional<DynVec> tau_ext_max) {
        tick.set_ranges(vec(lo, "lo"), vec(hi, "hi"), vec(vmax, "vmax"));
        if (tau_ext_max) tick.set_torque_range(vec(*tau_ext_max, "tau_ext_max"));
      },
      nb::arg("lo"), nb::arg("hi"), nb::arg("vmax"), nb::arg("tau_ext_max").none() = nb::none());
  // the cascade of ProxSuite QPs in place of the projector (call after the last task)
  c.def(
      "set_cascade",
      [](Tick& tick, double rank_tol, int max_iter, double eps_abs, std::optional<double> task_weight,
         bool active_set) { tick.set_cascade(CascadeSettings{rank_tol, max_iter, eps_abs, task_weight, active_set}); },
      nb::arg("rank_tol"), nb::arg("max_iter"), nb::arg("eps_abs"), nb::arg("task_weight").none(),
      nb::arg("active_set") = false);
  c.def("set_joint_limits", [](Tick& tick, const DynVec& q_lower, const DynVec& q_upper, const DynVec& velocity,
                               const DynVec& deceleration, double period) {
    tick.set_joint_limits(JointLimits(vec(q_lower, "q_lower"), vec(q_upper, "q_upper"), vec(velocity, "velocity"),
                                      vec(deceleration, "deceleration"), period));
  });
  // the projector keeps the joint limits (set_joint_limits) by saturation
  c.def("set_saturation", &Tick::set_saturation, nb::arg("saturation"));
}

//! One tick into ``out`` (output_size doubles). Returns 0 when it was computed; -1, and nothing
//! computed, when t, q, v or tau_ext is not a measurement the tick accepts (the Python check then
//! says why); 1 + i when task i's term was not finite (the tasks ran, nothing after them:
//! Tick::compute's NonFiniteTerm).
int step(Tick& tick, double t, const Ref& q, const Ref& v, OutArg out, std::optional<TorqueArg> tau_ext,
         std::optional<TorqueArg> tau_applied) {
  // (ndarrays, not std::optional<Eigen::Ref>: an optional's caster drops the copy a Ref would
  // point into, had an input been converted; these hold the array they view)
  if (out.shape(0) != tick.output_size()) throw std::invalid_argument("out has the wrong size");
  if (!std::isfinite(t) || !tick.accepts(q, v)) return -1;
  if (tau_ext && !tick.accepts_torque(view(*tau_ext))) return -1;
  if (tau_applied && !tick.accepts_torque(view(*tau_applied))) return -1;
  if (tick.needs_measurement() && !tau_ext) return -1;
  if (tick.needs_reported_torque() && !tau_applied) return -1;
  try {
    const CountedAllocations counted;
    tick.compute(t, q, v, tau_ext ? tau_ext->data() : nullptr, tau_applied ? tau_applied->data() : nullptr);
  } catch (const NonFiniteTerm& error) {
    return static_cast<int>(error.index) + 1;
  }
  tick.write(out.data());
  return 0;
}

//! The C++ tick alone, ``count`` times at one state: seconds per tick (for profiling).
double time_compute(Tick& tick, double t, const Ref& q, const Ref& v, int count) {
  if (!tick.accepts(q, v)) throw std::invalid_argument("time_compute: q or v is not a measurement the tick accepts");
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < count; ++i) tick.compute(t, q, v);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / count;
}

//! The floor a tick is measured against: Pinocchio's computeAllTerms alone at (q, v), on a Data
//! of its own, ``count`` times: seconds per call.
double time_floor(const Tick& tick, const Ref& q, const Ref& v, int count) {
  const pinocchio::Model& model = tick.model().robot;
  static thread_local std::unique_ptr<pinocchio::Data> data;
  static thread_local const pinocchio::Model* owner = nullptr;
  if (!data || owner != &model) data = std::make_unique<pinocchio::Data>(model), owner = &model;
  if (q.size() != model.nq || v.size() != model.nv) throw std::invalid_argument("q and v need one entry per joint");
  const DynVec qq = q, vv = v;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < count; ++i) pinocchio::computeAllTerms(model, *data, qq, vv);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / count;
}

//! The step, its timings, the estimate, the reset and the online references.
void def_run(TickClass& c) {
  c.def_prop_ro("output_size", &Tick::output_size);
  // the output's fields: (name, task (-1: the tick's own), offset, size), in their order
  c.def_prop_ro("layout", &Tick::layout);
  c.def("step", &step, nb::arg("t").noconvert(), nb::arg("q").noconvert(), nb::arg("v").noconvert(), nb::arg("out"),
        nb::arg("tau_ext").noconvert().none() = nb::none(), nb::arg("tau_applied").noconvert().none() = nb::none());
  c.def("time_compute", &time_compute);
  // the last tick's stages [ns]: update, tasks, solve, other (hqp bench)
  c.def_prop_ro("stage_ns", [](const Tick& tick) {
    const auto& s = tick.stage_ns();
    return DynVec(Eigen::Map<const DynVec>(s.data(), 4));
  });
  c.def("time_floor", &time_floor);
  c.def_prop_ro("estimate", [](const Tick& tick) -> OptVec {
    const auto estimate = tick.external_estimate();
    if (!estimate) return std::nullopt;
    return DynVec(*estimate);
  });
  c.def("reset", &Tick::reset);
  c.def("set_reference",
        [](Tick& tick, size_t i, const DynVec& value, const DynVec& velocity, const DynVec& acceleration) {
          tick.task(i).set_reference(vec(value, "value"), vec(velocity, "velocity"), vec(acceleration, "acceleration"));
        });
}

}  // namespace

void bind_tick(nb::module_& m) {
  TickClass c(m, "Tick");
  c.def("__init__", &make_tick, nb::arg("model"), nb::arg("frames"), nb::arg("tool_length"), nb::arg("trocar").none(),
        nb::arg("lower"), nb::arg("upper"), nb::arg("gravity"), nb::arg("coriolis"), nb::arg("friction").none(),
        nb::arg("rank_tol"));
  def_tasks(c);
  def_settings(c);
  def_run(c);
}

}  // namespace hqp::python
