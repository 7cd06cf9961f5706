// The compiled task types. The reference is tasks/*.py: the same laws,
// F = K (t_d - t) + D (tdot_d - J qdot), tested against them (tests/test_compiled.py).
#pragma once

#include <cmath>
#include <complex>
#include <optional>
#include <string>
#include <vector>

#include <hqp/task.hpp>

namespace hqp {

class Rcm : public Task {
 public:
  Rcm(std::string name_, bool vector, Mat K_, Mat D_, double eps) : vector_(vector), eps_(eps) {
    name = std::move(name_);
    K = std::move(K_);
    D = std::move(D_);
  }
  int dim() const override { return vector_ ? 2 : 1; }

 protected:
  void compute_term(const Model& model, Data& data, double, Term& term) override {
    if (!data.shaft) throw std::invalid_argument("task '" + name + "': the RCM task needs a trocar in the scene");
    const Shaft& s = *data.shaft;
    const int n = model.n;
    const Vec3 r = s.trocar - s.nearest_point;
    if (!vector_) {
      Vec value(1);
      value << s.distance;
      if (s.distance < eps_) {  // at its goal: J = 0, F = 0 (tasks/rcm.py)
        term.J = Mat::Zero(1, n);
        term.F = Vec::Zero(1);
        term.error = -value;
        term.reference = Vec::Zero(1);
        term.value = value;
        return;
      }
      const Vec3 normal = r / s.distance;
      term.J = -(normal.transpose() * s.J_point);
      law(value, Target{Vec::Zero(1), {}, {}}, data.v, term);
      return;
    }
    const Vec value = s.normal_axes * r;
    Eigen::Matrix<double, 2, 3> cross;
    for (int i = 0; i < 2; ++i) cross.row(i) = Vec3(s.normal_axes.row(i).transpose()).cross(r).transpose();
    term.J = cross * s.J_angular - s.normal_axes * s.J_point;
    law(value, Target{Vec::Zero(2), {}, {}}, data.v, term);
  }

 private:
  bool vector_;
  double eps_;
};

class CartesianImpedance : public Task {
 public:
  CartesianImpedance(std::string name_, std::string frame, Mat K_, Mat D_, bool feedforward, PointReference reference)
      : frame_(std::move(frame)), feedforward_(feedforward), reference_(std::move(reference)) {
    name = std::move(name_);
    K = std::move(K_);
    D = std::move(D_);
  }
  int dim() const override { return 3; }
  void set_reference(const Vec& value, const Vec& velocity, const Vec& acceleration) override {
    for (const Vec* x : {&value, &velocity, &acceleration})
      if (x->size() != 3 || !x->allFinite())
        throw std::invalid_argument("task '" + name + "': a reference needs 3 finite numbers each");
    online_ = Target{value, velocity, acceleration};
  }
  void reset() override { online_.reset(); }

 protected:
  void compute_term(const Model& model, Data& data, double t, Term& term) override {
    const Target target = online_ ? *online_ : reference_(t);
    term.J = frame_jacobian(model, data, frame_).topRows<3>();
    law(frame_position(model, data, frame_), target, data.v, term);
    if (feedforward_ && target.acceleration)
      term.acceleration = Vec(*target.acceleration - frame_bias_acceleration(model, data, frame_));
  }

 private:
  std::string frame_;
  bool feedforward_;
  PointReference reference_;
  std::optional<Target> online_;
};

class JointCompliance : public Task {
 public:
  //! q_fixed: the posture to hold; or none and t_latch: q_d = q until t_latch, then q(t_latch).
  JointCompliance(std::string name_, Mat K_, double d, std::optional<Vec> q_fixed, std::optional<double> t_latch)
      : d_(d), q_fixed_(std::move(q_fixed)), t_latch_(t_latch) {
    name = std::move(name_);
    K = std::move(K_);
  }
  int dim() const override { return static_cast<int>(K.rows()); }
  void reset() override { latched_.reset(); }

 protected:
  void compute_term(const Model& model, Data& data, double t, Term& term) override {
    Vec q_d;
    if (q_fixed_) {
      q_d = *q_fixed_;
    } else if (latched_) {
      q_d = *latched_;
    } else if (t_latch_ && t >= *t_latch_) {
      latched_ = data.q;
      q_d = *latched_;
    } else {
      q_d = data.q;
    }
    term.error = q_d - data.q;
    term.F = K * term.error - d_ * (data.M * data.v);  // D_j = d_j M(q)
    term.J = Mat::Identity(model.n, model.n);
    term.reference = q_d;
    term.value = data.q;
  }

 private:
  double d_;
  std::optional<Vec> q_fixed_;
  std::optional<double> t_latch_;
  std::optional<Vec> latched_;
};

//! The projector's stand-in for the joint limits (tasks/joint_limit_avoidance.py): a spring
//! on each joint inside its zone, J = diag(active), with hysteresis on when a joint lets go.
class JointLimitAvoidance : public Task {
 public:
  JointLimitAvoidance(std::string name_, Vec zone_lower, Vec zone_upper, double hysteresis, double K_, double d,
                      double min_independence = 0.0)
      : zone_lower_(std::move(zone_lower)),
        zone_upper_(std::move(zone_upper)),
        hysteresis_(hysteresis),
        k_(K_),
        d_(d),
        min_independence_(min_independence),
        active_(Eigen::Array<bool, Eigen::Dynamic, 1>::Constant(zone_lower_.size(), false)) {
    name = std::move(name_);
  }
  int dim() const override { return static_cast<int>(zone_lower_.size()); }
  double min_independence() const override { return min_independence_; }
  void reset() override { active_.setConstant(false); }

 protected:
  void compute_term(const Model&, Data& data, double, Term& term) override {
    const Vec& q = data.q;
    const auto inside = (q.array() <= zone_lower_.array()) || (q.array() >= zone_upper_.array());
    const auto released =
        (q.array() > zone_lower_.array() + hysteresis_) && (q.array() < zone_upper_.array() - hysteresis_);
    active_ = (active_ || inside) && !released;
    const Vec w = active_.cast<double>().matrix();
    term.value = q;
    term.reference = q.cwiseMax(zone_lower_).cwiseMin(zone_upper_);
    term.error = term.reference - q;
    term.J = w.asDiagonal();
    const Vec rate = w.cwiseProduct(data.v);  // J qdot
    term.F = k_ * term.error - (d_ * data.M.diagonal()).cwiseProduct(rate);
  }

 private:
  Vec zone_lower_, zone_upper_;
  double hysteresis_, k_, d_, min_independence_;
  Eigen::Array<bool, Eigen::Dynamic, 1> active_;
};

//! The tool's roll about its shaft (tasks/tool_roll.py): theta = atan2(a.y, a.x) with its
//! exact Jacobian, the error wrapped into (-pi, pi].
class ToolRoll : public Task {
 public:
  ToolRoll(std::string name_, Vec3 axis, double theta_d, double K_, double D_)
      : axis_(std::move(axis)), theta_d_(theta_d), k_(K_), d_(D_) {
    name = std::move(name_);
  }
  int dim() const override { return 1; }

 protected:
  void compute_term(const Model& model, Data& data, double, Term& term) override {
    const int n = model.n;
    const Mat3 R = frame_rotation(model, data, kToolTip);
    const Vec3 x = R.col(0), y = R.col(1);
    const double c = axis_.dot(x), s = axis_.dot(y);
    const double norm = c * c + s * s;
    term.reference = Vec::Constant(1, theta_d_);
    if (norm < 1e-12) {  // the roll is undefined: no force either
      term.value = term.reference;
      term.J = Mat::Zero(1, n);
      term.F = Vec::Zero(1);
      term.error = Vec::Zero(1);
      return;
    }
    const Vec3 w = (c * y.cross(axis_) - s * x.cross(axis_)) / norm;
    term.J = w.transpose() * frame_jacobian(model, data, kToolTip).bottomRows<3>();
    const double theta = std::atan2(s, c);
    if (term.J.isZero(0.0)) {  // no motion rolls the tool here: no force either
      term.value = Vec::Constant(1, theta_d_ - std::arg(std::exp(std::complex<double>(0.0, theta_d_ - theta))));
      term.F = Vec::Zero(1);
      term.error = Vec::Zero(1);
      return;
    }
    // theta unwrapped to within pi of theta_d (numpy: angle(exp(1j x)) = atan2(sin x, cos x))
    const double wrapped = std::arg(std::exp(std::complex<double>(0.0, theta_d_ - theta)));
    term.value = Vec::Constant(1, theta_d_ - wrapped);
    term.error = term.reference - term.value;
    const double rate = (term.J * data.v)(0);
    term.F = Vec::Constant(1, k_ * term.error(0) + d_ * (0.0 - rate));
  }

 private:
  Vec3 axis_;
  double theta_d_, k_, d_;
};

//! A virtual fixture, as the projector runs it (tasks/fixtures.py): the row h >= 0 becomes an
//! equality driven to the spring-damper that holds it at the activation margin while it is
//! active (on below the margin, off past margin + hysteresis or when that law would pull it
//! towards the boundary). One row: a frame above a plane, inside a sphere, or D below a
//! tolerance.
class Fixture : public Task {
 public:
  enum class Kind { plane, sphere, rcm_tolerance };
  struct Shape {
    Kind kind = Kind::plane;
    std::string frame = kToolTip;
    Vec3 point = Vec3::Zero(), normal = Vec3::Zero();  // plane
    Vec3 centre = Vec3::Zero();                        // sphere
    double radius = 0.0;                               // sphere
    double tolerance = 0.0, eps = 1e-9;                // rcm_tolerance
  };

  Fixture(std::string name_, Shape shape, double omega, double margin, double hysteresis)
      : shape_(std::move(shape)), omega_(omega), margin_(margin), hysteresis_(hysteresis) {
    name = std::move(name_);
  }
  int dim() const override { return 1; }
  void reset() override { active_ = false; }
  bool inequality() const override { return true; }

 protected:
  void compute_term(const Model& model, Data& data, double, Term& term) override {
    const int n = model.n;
    double h = 0.0, bias = 0.0;
    Mat& J = term.bound_J;  // (the exact row; term.J is it while the fixture is active)
    J = Mat::Zero(1, n);
    constraint(model, data, h, J, bias);
    const double hdot = (J * data.v)(0);
    const double w = omega_;
    double hold = std::pow(w, 2) * (margin_ - h) - 2.0 * w * hdot - bias;
    const bool release = (h > margin_ + hysteresis_) || ((h >= margin_) && (hold <= 0.0));
    active_ = (active_ || (h < margin_)) && !release;
    if (active_) term.J = J;
    else term.J = Mat::Zero(1, n);
    if (!active_) hold = 0.0;
    term.F = Vec::Zero(1);
    term.error = Vec::Constant(1, std::min(h, 0.0));
    term.reference = Vec::Zero(1);
    term.value = Vec::Constant(1, h);
    term.acceleration = Vec::Constant(1, hold);
    term.has_bound = true;
    term.bound_lower = Vec::Constant(1, -w * w * h - 2.0 * w * hdot - bias);
  }

 private:
  void constraint(const Model& model, Data& data, double& h, Mat& J, double& bias) const {
    const Shape& s = shape_;
    if (s.kind == Kind::plane) {
      const Vec3 x = frame_position(model, data, s.frame);
      J = s.normal.transpose() * frame_jacobian(model, data, s.frame).topRows<3>();
      bias = s.normal.dot(frame_bias_acceleration(model, data, s.frame));
      h = s.normal.dot(x - s.point);
      return;
    }
    if (s.kind == Kind::sphere) {
      const Vec3 r = frame_position(model, data, s.frame) - s.centre;
      const auto J_v = frame_jacobian(model, data, s.frame).topRows<3>();
      const double distance = r.norm();
      if (distance < 1e-12) {  // at the centre: no direction, and far from the boundary
        h = s.radius;
        return;
      }
      const Vec3 u = r / distance;
      const Vec3 rdot = J_v * data.v;
      const double curvature = (rdot.dot(rdot) - std::pow(u.dot(rdot), 2)) / distance;
      bias = -u.dot(frame_bias_acceleration(model, data, s.frame)) - curvature;
      h = s.radius - distance;
      J = -(u.transpose() * J_v);
      return;
    }
    if (!data.shaft) throw std::invalid_argument("task '" + name + "': the RCM tolerance needs a trocar in the scene");
    const Shaft& shaft = *data.shaft;
    h = s.tolerance - shaft.distance;
    if (shaft.distance < s.eps) return;
    const Vec3 normal = (shaft.trocar - shaft.nearest_point) / shaft.distance;
    J = normal.transpose() * shaft.J_point;
  }

  Shape shape_;
  double omega_, margin_, hysteresis_;
  bool active_ = false;
};

}  // namespace hqp
