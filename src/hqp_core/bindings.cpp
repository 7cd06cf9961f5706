// nanobind bindings of the compiled tick: hqp._core. Built by scikit-build-core from
// pyproject.toml (CMakeLists.txt); the Python side is hqp/compiled.py.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/serialization/model.hpp>

#include "tick.hpp"

namespace nb = nanobind;
using namespace hqp;

namespace {

// Python's arrays come in of any size (DynVec, MatX) and go into the tick's types, whose sizes
// are bounded (state.hpp's kMaxSize): a larger one is refused here, not written out of bounds.
using MatX = Eigen::MatrixXd;
using OptVec = std::optional<DynVec>;
//! A tick's optional torque input: a contiguous float64 vector, the array itself (not a copy)
using TorqueArg = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
Eigen::Map<const DynVec> view(const TorqueArg& x) { return {x.data(), static_cast<Eigen::Index>(x.shape(0))}; }

template <class Dense>
void check_fits(const Dense& x, const char* what) {
  if (x.rows() > kMaxSize || x.cols() > kMaxSize)
    throw std::length_error(std::string(what) + ": the compiled tick holds at most " + std::to_string(kMaxSize) +
                            " rows and columns");
}
Vec vec(const DynVec& x, const char* what = "a vector") {
  check_fits(x, what);
  return x;
}
Mat mat(const MatX& x, const char* what = "a matrix") {
  check_fits(x, what);
  return x;
}
std::optional<Vec> vec(const OptVec& x, const char* what = "a vector") {
  if (!x) return std::nullopt;
  return vec(*x, what);
}

Leaf line(const Vec3& start, const Vec3& goal, double t_start, double t_end) {
  Leaf leaf;
  leaf.kind = Leaf::Kind::line;
  leaf.start = start;
  leaf.delta = goal - start;
  leaf.t_start = t_start;
  leaf.t_end = t_end;
  return leaf;
}

Leaf circle(const Vec3& e1, const Vec3& e2, const Vec3& centre, double radius, double phase,
            double t_start, double t_end, double omega, double ramp) {
  Leaf leaf;
  leaf.kind = Leaf::Kind::circle;
  leaf.e1 = e1;
  leaf.e2 = e2;
  leaf.centre = centre;
  leaf.radius = radius;
  leaf.phase = phase;
  leaf.t_start = t_start;
  leaf.t_end = t_end;
  leaf.omega = omega;
  leaf.ramp = ramp;
  return leaf;
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "The compiled control tick (hqp.compiled is its Python side).";
  // how the module was built (hqp bench records it with the machine)
  m.def("build_info", [] {
    nb::dict info;
#ifdef NDEBUG
    info["ndebug"] = true;
#else
    info["ndebug"] = false;
#endif
#ifdef __OPTIMIZE__
    info["optimized"] = true;
#else
    info["optimized"] = false;
#endif
    info["compiler"] = std::string(__VERSION__);
    info["eigen"] = std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                    std::to_string(EIGEN_MINOR_VERSION);
    return info;
  });

  // the largest size of a tick's vectors and matrices (state.hpp): larger stacks run in Python
  m.attr("MAX_SIZE") = kMaxSize;
  // the cascade's dual active-set solve of one QP and its refinement (tests against the Python
  // twin, hqp/active_set.py): (status 0 solved / 1 infeasible / 2 failed, x, steps, active rows
  // of [C; I], their sides, the refined x or None)
  m.def("dual_active_set", [](const Eigen::MatrixXd& P, const DynVec& c, const Eigen::MatrixXd& A, const DynVec& b,
                              const Eigen::MatrixXd& C, const DynVec& l, const DynVec& u, const DynVec& lb,
                              const DynVec& ub, int rank, bool feasible) {
    const Eigen::Index N = P.rows();
    if (P.cols() != N || c.size() != N || A.cols() != N || b.size() != A.rows() || C.cols() != N ||
        l.size() != C.rows() || u.size() != C.rows() || lb.size() != N || ub.size() != N || rank > A.rows() ||
        N > kMaxSize || A.rows() > kMaxSize || C.rows() > kMaxSize)
      throw std::invalid_argument("dual_active_set: inconsistent or oversized arrays");
    QpArrays qp;
    qp.P = P;
    qp.c = c;
    qp.A = A;
    qp.b = b;
    qp.C = C;
    qp.l = l;
    qp.u = u;
    qp.lb = lb;
    qp.ub = ub;
    qp.box = true;
    active_set::DualActiveSet solver;
    Vec x(N), refined(N);
    const auto [status, steps] = solver.solve(qp, rank, x, feasible);
    polish_detail::Indices rows;
    polish_detail::Sides sides;
    std::vector<int> active, side;
    std::optional<DynVec> exact;
    if (status == active_set::Status::solved) {
      solver.active_rows(qp, rows, sides);
      for (size_t k = 0; k < rows.size(); ++k) {
        active.push_back(static_cast<int>(rows[k]));
        side.push_back(sides[k]);
      }
      if (refine(qp, rank, rows, sides, refined)) exact = DynVec(refined);
    }
    return nb::make_tuple(static_cast<int>(status), DynVec(x), steps, active, side, exact);
  }, nb::arg("P"), nb::arg("c"), nb::arg("A"), nb::arg("b"), nb::arg("C"), nb::arg("l"), nb::arg("u"),
     nb::arg("lb"), nb::arg("ub"), nb::arg("rank"), nb::arg("feasible") = false);
  // a level's row basis as the tick computes it (projector.hpp's row_basis: the QR where it
  // certifies full rank, else the truncated SVD), for the tests against hqp.linalg.row_basis:
  // (B, sigma, dropped)
  m.def("row_basis", [](const Eigen::MatrixXd& J_A, const Eigen::MatrixXd& L, double rank_tol) {
    if (L.rows() != L.cols() || J_A.cols() != L.rows() || J_A.rows() > kMaxSize || L.rows() > kMaxSize)
      throw std::invalid_argument("row_basis: inconsistent or oversized arrays");
    auto work = std::make_unique<RowBasisWork>();  // (large: kept off the stack)
    RowBasis basis;
    row_basis(Mat(J_A), Mat(L), rank_tol, *work, basis);
    return nb::make_tuple(Eigen::MatrixXd(basis.B), DynVec(basis.sigma), basis.dropped);
  }, nb::arg("J_A"), nb::arg("L"), nb::arg("rank_tol"));
  m.def("required_size", &required_size, nb::arg("n"), nb::arg("dims"), nb::arg("inequality"), nb::arg("cascade"));

  nb::class_<Leaf>(m, "Leaf");
  m.def("line", &line, nb::arg("start"), nb::arg("goal"), nb::arg("t_start"), nb::arg("t_end"));
  m.def("circle", &circle, nb::arg("e1"), nb::arg("e2"), nb::arg("centre"), nb::arg("radius"),
        nb::arg("phase"), nb::arg("t_start"), nb::arg("t_end"), nb::arg("omega"), nb::arg("ramp"));

  nb::class_<PointReference>(m, "PointReference")
      .def(nb::init<>())
      .def("add_part", [](PointReference& r, double start, std::vector<Leaf> legs) {
        r.parts.push_back({start, std::move(legs)});
      });

  nb::class_<Tick>(m, "Tick")
      .def("__init__",
           [](Tick* self, const std::string& model, const std::vector<std::string>& frames, double tool_length,
              std::optional<Vec3> trocar, const DynVec& lower, const DynVec& upper, bool gravity, bool coriolis,
              const OptVec& friction, double rank_tol) {
             pinocchio::Model pin_model;
             pin_model.loadFromString(model);
             auto state = std::make_unique<State>(std::move(pin_model), frames, tool_length, trocar);
             new (self) Tick(std::move(state), vec(lower, "lower"), vec(upper, "upper"), gravity, coriolis,
                             vec(friction, "friction"), rank_tol);
           },
           nb::arg("model"), nb::arg("frames"), nb::arg("tool_length"), nb::arg("trocar").none(),
           nb::arg("lower"), nb::arg("upper"), nb::arg("gravity"), nb::arg("coriolis"),
           nb::arg("friction").none(), nb::arg("rank_tol"))
      .def("add_rcm", [](Tick& tick, std::string name, bool vector, const MatX& K, const MatX& D, double eps) {
        tick.add(std::make_unique<Rcm>(std::move(name), vector, mat(K, "K"), mat(D, "D"), eps));
      })
      .def("add_cartesian_impedance", [](Tick& tick, std::string name, std::string frame, const MatX& K,
                                         const MatX& D, bool feedforward, PointReference reference) {
        if (!tick.state().has_frame(frame)) throw std::invalid_argument("frame '" + frame + "' is not registered");
        tick.add(std::make_unique<CartesianImpedance>(std::move(name), std::move(frame), mat(K, "K"), mat(D, "D"),
                                                      feedforward, std::move(reference)));
      })
      .def("add_joint_compliance", [](Tick& tick, std::string name, const MatX& K, double d, const OptVec& q_fixed,
                                      std::optional<double> t_latch) {
        tick.add(std::make_unique<JointCompliance>(std::move(name), mat(K, "K"), d, vec(q_fixed, "q_fixed"), t_latch));
      }, nb::arg("name"), nb::arg("K"), nb::arg("d"), nb::arg("q_fixed").none(), nb::arg("t_latch").none())
      .def("add_joint_limit_avoidance", [](Tick& tick, std::string name, const DynVec& zone_lower,
                                           const DynVec& zone_upper, double hysteresis, double K, double d) {
        tick.add(std::make_unique<JointLimitAvoidance>(std::move(name), vec(zone_lower, "zone_lower"),
                                                       vec(zone_upper, "zone_upper"), hysteresis, K, d));
      })
      .def("add_tool_roll", [](Tick& tick, std::string name, Vec3 axis, double theta_d, double K, double D) {
        tick.add(std::make_unique<ToolRoll>(std::move(name), std::move(axis), theta_d, K, D));
      })
      // a virtual fixture: kind "plane" (frame, point, normal), "sphere" (frame, centre,
      // radius) or "rcm_tolerance" (tolerance, eps), with its bound's omega, margin, hysteresis
      .def("add_fixture", [](Tick& tick, std::string name, const std::string& kind, std::string frame, Vec3 point,
                             Vec3 normal, Vec3 centre, double radius, double tolerance, double eps, double omega,
                             double margin, double hysteresis) {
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
      }, nb::arg("name"), nb::arg("kind"), nb::arg("frame") = kToolTip, nb::arg("point") = Vec3::Zero().eval(),
         nb::arg("normal") = Vec3::Zero().eval(), nb::arg("centre") = Vec3::Zero().eval(), nb::arg("radius") = 0.0,
         nb::arg("tolerance") = 0.0, nb::arg("eps") = 1e-9, nb::arg("omega") = 20.0, nb::arg("margin") = 0.002,
         nb::arg("hysteresis") = 0.001)
      .def("set_external", &Tick::set_external, nb::arg("levels"), nb::arg("gain"), nb::arg("period"), nb::arg("sensor"),
           nb::arg("reported") = false)
      .def("set_ranges", [](Tick& tick, const DynVec& lo, const DynVec& hi, const DynVec& vmax,
                            std::optional<DynVec> tau_ext_max) {
        tick.set_ranges(vec(lo, "lo"), vec(hi, "hi"), vec(vmax, "vmax"));
        if (tau_ext_max) tick.set_torque_range(vec(*tau_ext_max, "tau_ext_max"));
      }, nb::arg("lo"), nb::arg("hi"), nb::arg("vmax"), nb::arg("tau_ext_max").none() = nb::none())
      // the cascade of ProxSuite QPs in place of the projector (call after the last task)
      .def("set_cascade", [](Tick& tick, double rank_tol, int max_iter, double eps_abs,
                             std::optional<double> task_weight, bool active_set) {
        tick.set_cascade(CascadeSettings{rank_tol, max_iter, eps_abs, task_weight, active_set});
      }, nb::arg("rank_tol"), nb::arg("max_iter"), nb::arg("eps_abs"), nb::arg("task_weight").none(),
         nb::arg("active_set") = true)
      .def("set_joint_limits", [](Tick& tick, const DynVec& q_lower, const DynVec& q_upper, const DynVec& velocity,
                                  const DynVec& deceleration, double period) {
        tick.set_joint_limits(JointLimits(vec(q_lower, "q_lower"), vec(q_upper, "q_upper"), vec(velocity, "velocity"),
                                          vec(deceleration, "deceleration"), period));
      })
      .def_prop_ro("output_size", &Tick::output_size)
      // One tick into ``out`` (output_size doubles). Returns 0 when it was computed; -1, and
      // nothing computed, when t, q, v or tau_ext is not a measurement the tick accepts (the
      // Python check then says why); 1 + i when task i's term was not finite (the tasks ran,
      // nothing after them: Tick::compute's NonFiniteTerm).
      .def("step", [](Tick& tick, double t, const Eigen::Ref<const DynVec>& q, const Eigen::Ref<const DynVec>& v,
                      nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> out,
                      std::optional<TorqueArg> tau_ext, std::optional<TorqueArg> tau_applied) {
        // (ndarrays, not std::optional<Eigen::Ref>: an optional's caster drops the copy a Ref
        // would point into, had an input been converted; these hold the array they view)
        if (out.shape(0) != tick.output_size()) throw std::invalid_argument("out has the wrong size");
        if (!std::isfinite(t) || !tick.accepts(q, v)) return -1;
        if (tau_ext && !tick.accepts_torque(view(*tau_ext))) return -1;
        if (tau_applied && !tick.accepts_torque(view(*tau_applied))) return -1;
        if (tick.needs_measurement() && !tau_ext) return -1;
        if (tick.needs_reported_torque() && !tau_applied) return -1;
        try {
          tick.compute(t, q, v, tau_ext ? tau_ext->data() : nullptr, tau_applied ? tau_applied->data() : nullptr);
        } catch (const NonFiniteTerm& error) {
          return static_cast<int>(error.index) + 1;
        }
        tick.write(out.data());
        return 0;
      }, nb::arg("t").noconvert(), nb::arg("q").noconvert(), nb::arg("v").noconvert(), nb::arg("out"),
         nb::arg("tau_ext").noconvert().none() = nb::none(), nb::arg("tau_applied").noconvert().none() = nb::none())
      // the C++ tick alone, ``count`` times at one state: seconds per tick (for profiling)
      .def("time_compute", [](Tick& tick, double t, const Eigen::Ref<const DynVec>& q,
                              const Eigen::Ref<const DynVec>& v, int count) {
        if (!tick.accepts(q, v)) throw std::invalid_argument("time_compute: q or v is not a measurement the tick accepts");
        const auto start = std::chrono::steady_clock::now();
        for (int i = 0; i < count; ++i) tick.compute(t, q, v);
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / count;
      })
      // the last tick's stages [ns]: update, tasks, solve, other (hqp bench)
      .def_prop_ro("stage_ns", [](const Tick& tick) {
        const auto& s = tick.stage_ns();
        return DynVec(Eigen::Map<const DynVec>(s.data(), 4));
      })
      // the floor a tick is measured against: Pinocchio's computeAllTerms alone at (q, v), on a
      // Data of its own, ``count`` times: seconds per call
      .def("time_floor", [](const Tick& tick, const Eigen::Ref<const DynVec>& q,
                            const Eigen::Ref<const DynVec>& v, int count) {
        const pinocchio::Model& model = tick.state().model();
        static thread_local std::unique_ptr<pinocchio::Data> data;
        static thread_local const pinocchio::Model* owner = nullptr;
        if (!data || owner != &model) data = std::make_unique<pinocchio::Data>(model), owner = &model;
        if (q.size() != model.nq || v.size() != model.nv) throw std::invalid_argument("q and v need one entry per joint");
        const DynVec qq = q, vv = v;
        const auto start = std::chrono::steady_clock::now();
        for (int i = 0; i < count; ++i) pinocchio::computeAllTerms(model, *data, qq, vv);
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / count;
      })
      .def_prop_ro("estimate", [](const Tick& tick) -> OptVec {
        const auto estimate = tick.external_estimate();
        if (!estimate) return std::nullopt;
        return DynVec(*estimate);
      })
      .def("reset", &Tick::reset)
      .def("set_reference", [](Tick& tick, size_t i, const DynVec& value, const DynVec& velocity,
                                  const DynVec& acceleration) {
        tick.task(i).set_reference(vec(value, "value"), vec(velocity, "velocity"), vec(acceleration, "acceleration"));
      });
}
