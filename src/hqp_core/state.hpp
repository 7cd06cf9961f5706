// RobotState in C++: what one tick needs, computed once from (q, qdot).
// The reference is hqp/state.py; every quantity here is computed the same way (the same
// Pinocchio calls, the same Coal query) and tested against it (tests/test_compiled.py).
#pragma once

#include <coal/collision_object.h>
#include <coal/distance.h>
#include <coal/shape/geometric_shapes.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <map>
#include <memory>
#include <optional>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <stdexcept>
#include <string>
#include <vector>

namespace hqp {

//! The largest size of any vector or matrix of a tick: the joints, a level's rows, a QP's
//! variables and constraints. The tick's types have it as their maximum size, so that Eigen keeps
//! them in place rather than on the heap: after its first call a tick allocates nothing
//! (tests/test_cpp_core.py counts). A stack whose sizes exceed it is refused by the Tick
//! (check_sizes) and runs in Python.
inline constexpr int kMaxSize = 48;
using Vec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxSize, 1>;
using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxSize, kMaxSize>;
//! What comes from outside the tick (Python's arrays, Pinocchio's Data), of any size.
using DynVec = Eigen::VectorXd;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Matrix6x = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kMaxSize>;

//! A vector of at most N elements kept in place (std::vector's interface as far as the tick
//! uses it), for the index lists of the polish.
template <class T, int N = kMaxSize>
class FixedVector {
 public:
  FixedVector() = default;
  FixedVector(size_t size, const T& value) { assign(size, value); }
  void assign(size_t size, const T& value) {
    if (size > N) throw std::length_error("FixedVector: more than its capacity");
    size_ = size;
    std::fill(items_.begin(), items_.begin() + size, value);
  }
  void push_back(const T& value) {
    if (size_ == N) throw std::length_error("FixedVector: more than its capacity");
    items_[size_++] = value;
  }
  void pop_back() { --size_; }
  void clear() { size_ = 0; }
  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  T& operator[](size_t i) { return items_[i]; }
  const T& operator[](size_t i) const { return items_[i]; }
  const T* begin() const { return items_.data(); }
  const T* end() const { return items_.data() + size_; }

 private:
  std::array<T, N> items_{};
  size_t size_ = 0;
};

//! The tool shaft against the trocar point, as the RCM task needs it (hqp.state.ShaftGeometry).
struct Shaft {
  double distance = 0.0;
  Vec3 nearest_point = Vec3::Zero();
  Vec3 trocar = Vec3::Zero();
  Eigen::Matrix<double, 2, 3> normal_axes;  // rows u1, u2: the flange x and y axes
  Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxSize> J_point;
  Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxSize> J_angular;
};

inline constexpr const char* kToolTip = "tool_tip";

class State {
 public:
  State(pinocchio::Model model, const std::vector<std::string>& frames, double tool_length,
        std::optional<Vec3> trocar)
      : model_(std::move(model)), data_(model_), n_(model_.nv), tool_length_(tool_length) {
    if (n_ < 1 || n_ > kMaxSize)
      throw std::invalid_argument("the compiled tick takes 1 to " + std::to_string(kMaxSize) + " joints, the model has " +
                                  std::to_string(n_));
    std::vector<std::string> names = frames;
    names.push_back(kToolTip);
    for (const auto& name : names) {
      if (!model_.existFrame(name)) throw std::invalid_argument("frame '" + name + "' is not in the robot model");
      frame_ids_[name] = model_.getFrameId(name);
      jacobians_[name] = Matrix6x::Zero(6, n_);
      fresh_[name] = false;
    }
    if (trocar) {
      if (!(tool_length > 0.0)) throw std::invalid_argument("the RCM needs the tool length (> 0 m)");
      shaft_.emplace();
      shaft_->trocar = *trocar;
      capsule_ = std::make_shared<coal::Capsule>(0.0, tool_length);
      point_ = std::make_shared<coal::Sphere>(0.0);
      // (the functor keeps its GJK solver: coal::distance builds one, with four allocations, a call)
      distance_ = std::make_unique<coal::ComputeDistance>(capsule_.get(), point_.get());
    }
    q_ = Vec::Zero(n_);
    v_ = Vec::Zero(n_);
    M_ = Mat::Identity(n_, n_);
    L_ = Mat::Identity(n_, n_);
    M_inv_ = Mat::Identity(n_, n_);
    h_ = Vec::Zero(n_);
  }

  //! computeAllTerms, the frames, M (mirrored from its upper triangle), its Cholesky factor,
  //! M^-1 = L^-T L^-1, h, the frames' Jacobians and the shaft.
  void update(const Eigen::Ref<const DynVec>& q, const Eigen::Ref<const DynVec>& v) {
    q_ = q;
    v_ = v;
    pinocchio::computeAllTerms(model_, data_, q_, v_);
    pinocchio::updateFramePlacements(model_, data_);
    M_ = data_.M.selfadjointView<Eigen::Upper>();
    llt_.compute(M_);
    if (llt_.info() != Eigen::Success) throw std::runtime_error("the model's joint-space inertia M(q) is not positive definite");
    L_ = llt_.matrixL();
    Mat L_inv = L_.triangularView<Eigen::Lower>().solve(Mat::Identity(n_, n_));
    M_inv_.noalias() = L_inv.transpose() * L_inv;
    h_ = data_.nle;
    for (auto& [name, fresh] : fresh_) fresh = false;  // recomputed on first read, as in Python
    if (shaft_) update_shaft();
  }

  Vec gravity() { return pinocchio::computeGeneralizedGravity(model_, data_, q_); }

  Vec3 frame_position(const std::string& name) const { return data_.oMf[id(name)].translation(); }
  Mat3 frame_rotation(const std::string& name) const { return data_.oMf[id(name)].rotation(); }
  //! (6, n) [v; w] Jacobian of the frame's origin in W axes: a copy out of the joint
  //! Jacobians computeAllTerms computed, made on the first read of the tick.
  const Matrix6x& frame_jacobian(const std::string& name) {
    Matrix6x& J = jacobians_.at(name);
    bool& fresh = fresh_.at(name);
    if (!fresh) {
      J.setZero();
      pinocchio::getFrameJacobian(model_, data_, id(name), pinocchio::LOCAL_WORLD_ALIGNED, J);
      fresh = true;
    }
    return J;
  }
  //! Jdot qdot of the frame's origin in W: its classical acceleration at qddot = 0.
  Vec3 frame_bias_acceleration(const std::string& name) {
    return pinocchio::getFrameClassicalAcceleration(model_, data_, id(name), pinocchio::LOCAL_WORLD_ALIGNED).linear();
  }

  int n() const { return n_; }
  const pinocchio::Model& model() const { return model_; }
  const Vec& q() const { return q_; }
  const Vec& v() const { return v_; }
  const Mat& M() const { return M_; }
  const Mat& L() const { return L_; }
  const Mat& M_inv() const { return M_inv_; }
  const Vec& h() const { return h_; }
  const std::optional<Shaft>& shaft() const { return shaft_; }
  bool has_frame(const std::string& name) const { return frame_ids_.count(name) > 0; }

 private:
  pinocchio::FrameIndex id(const std::string& name) const { return frame_ids_.at(name); }

  void update_shaft() {
    const auto& pose = data_.oMf[id(kToolTip)];
    const Mat3 R = pose.rotation();
    const Vec3 p_tip = pose.translation();
    const Vec3 axis = R.col(2);
    // Coal's capsule is centred on its frame, along its z axis.
    coal::Transform3s shaft_tf(R, p_tip - 0.5 * tool_length_ * axis);
    coal::Transform3s trocar_tf(Mat3::Identity(), shaft_->trocar);
    result_.clear();
    const double distance = (*distance_)(shaft_tf, trocar_tf, request_, result_);
    const Vec3 c = result_.nearest_points[0];
    const Matrix6x& J_tip = frame_jacobian(kToolTip);
    const Vec3 r = c - p_tip;
    Mat3 skew;
    skew << 0.0, -r(2), r(1), r(2), 0.0, -r(0), -r(1), r(0), 0.0;
    Shaft& s = *shaft_;
    s.J_angular = J_tip.bottomRows<3>();
    s.J_point = J_tip.topRows<3>() - skew * s.J_angular;
    s.distance = std::max(distance, 0.0);
    s.nearest_point = c;
    s.normal_axes = R.leftCols<2>().transpose();
  }

  pinocchio::Model model_;
  pinocchio::Data data_;
  int n_;
  double tool_length_;
  std::map<std::string, pinocchio::FrameIndex> frame_ids_;
  std::map<std::string, Matrix6x> jacobians_;
  std::map<std::string, bool> fresh_;
  coal::DistanceRequest request_;
  coal::DistanceResult result_;
  std::optional<Shaft> shaft_;
  std::shared_ptr<coal::Capsule> capsule_;
  std::shared_ptr<coal::Sphere> point_;
  std::unique_ptr<coal::ComputeDistance> distance_;
  Eigen::LLT<Mat> llt_;
  Vec q_, v_, h_;
  Mat M_, L_, M_inv_;
};

}  // namespace hqp
