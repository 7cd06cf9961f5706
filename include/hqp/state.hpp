// The per-tick state (Pinocchio's Data, as against its Model): what one tick needs, computed
// once from (q, qdot) by update(model, data, q, v), and the frame quantities the tasks read.
// The reference is hqp/model/state.py's RobotState; every quantity here is computed the same way (the
// same Pinocchio calls, the same Coal query) and tested against it (tests/test_compiled.py).
#pragma once

#include <coal/collision_object.h>
#include <coal/distance.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <memory>
#include <optional>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/data.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include <hqp/model.hpp>

namespace hqp {

//! The tool shaft against the trocar point, as the RCM task needs it (hqp.model.state.ShaftGeometry).
struct Shaft {
  double distance = 0.0;
  Vec3 nearest_point = Vec3::Zero();
  Vec3 trocar = Vec3::Zero();
  Eigen::Matrix<double, 2, 3> normal_axes;  // rows u1, u2: the flange x and y axes
  Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxSize> J_point;
  Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxSize> J_angular;
};

//! The workspace of one Model: every buffer a tick's state update writes, allocated once.
struct Data {
  explicit Data(const Model& model)
      : robot(model.robot),
        q(Vec::Zero(model.n)),
        v(Vec::Zero(model.n)),
        h(Vec::Zero(model.n)),
        M(Mat::Identity(model.n, model.n)),
        L(Mat::Identity(model.n, model.n)),
        M_inv(Mat::Identity(model.n, model.n)),
        jacobians(model.frame_count(), Matrix6x::Zero(6, model.n)),
        fresh(model.frame_count(), false) {
    if (model.trocar) {
      shaft.emplace();
      shaft->trocar = *model.trocar;
      // (the functor keeps its GJK solver: coal::distance builds one, with four allocations, a call)
      distance = std::make_unique<coal::ComputeDistance>(model.shaft.get(), model.point.get());
    }
  }

  pinocchio::Data robot;  // Pinocchio's workspace for Model::robot
  Vec q, v;               // (n,) [rad], [rad/s]
  Vec h;                  // (n,) C qdot + g [N m]
  Mat M, L, M_inv;        // (n, n): M = L L^T
  Eigen::LLT<Mat> llt;
  std::vector<Matrix6x> jacobians;  // (6, n) per Model::Frame::slot, made on the first read of a tick
  std::vector<bool> fresh;          // per slot: whether this tick's Jacobian is made
  std::optional<Shaft> shaft;       // where the model has a trocar
  coal::DistanceRequest request;
  coal::DistanceResult result;
  std::unique_ptr<coal::ComputeDistance> distance;
};

//! Frame ``name``'s origin in W [m].
inline Vec3 frame_position(const Model& model, const Data& data, const std::string& name) {
  return data.robot.oMf[model.frame(name).id].translation();
}
inline Mat3 frame_rotation(const Model& model, const Data& data, const std::string& name) {
  return data.robot.oMf[model.frame(name).id].rotation();
}

//! (6, n) [v; w] Jacobian of the frame's origin in W axes: a copy out of the joint Jacobians
//! computeAllTerms computed, made on the first read of the tick.
inline const Matrix6x& frame_jacobian(const Model& model, Data& data, const std::string& name) {
  const Model::Frame& frame = model.frame(name);
  Matrix6x& J = data.jacobians[frame.slot];
  if (!data.fresh[frame.slot]) {
    J.setZero();
    pinocchio::getFrameJacobian(model.robot, data.robot, frame.id, pinocchio::LOCAL_WORLD_ALIGNED, J);
    data.fresh[frame.slot] = true;
  }
  return J;
}

//! Jdot qdot of the frame's origin in W: its classical acceleration at qddot = 0 [m/s^2].
inline Vec3 frame_bias_acceleration(const Model& model, Data& data, const std::string& name) {
  return pinocchio::getFrameClassicalAcceleration(model.robot, data.robot, model.frame(name).id,
                                                  pinocchio::LOCAL_WORLD_ALIGNED)
      .linear();
}

//! g(q) [N m] at the last update's q.
inline Vec gravity(const Model& model, Data& data) {
  return pinocchio::computeGeneralizedGravity(model.robot, data.robot, data.q);
}

namespace detail {

//! The shaft's distance to the trocar (Coal), its nearest point and that point's Jacobians.
inline void update_shaft(const Model& model, Data& data) {
  const auto& pose = data.robot.oMf[model.frame(kToolTip).id];
  const Mat3 R = pose.rotation();
  const Vec3 p_tip = pose.translation();
  const Vec3 axis = R.col(2);
  Shaft& s = *data.shaft;
  // Coal's capsule is centred on its frame, along its z axis.
  coal::Transform3s shaft_tf(R, p_tip - 0.5 * model.tool_length * axis);
  coal::Transform3s trocar_tf(Mat3::Identity(), s.trocar);
  data.result.clear();
  const double distance = (*data.distance)(shaft_tf, trocar_tf, data.request, data.result);
  const Vec3 c = data.result.nearest_points[0];
  const Matrix6x& J_tip = frame_jacobian(model, data, kToolTip);
  const Vec3 r = c - p_tip;
  Mat3 skew;
  skew << 0.0, -r(2), r(1), r(2), 0.0, -r(0), -r(1), r(0), 0.0;
  s.J_angular = J_tip.bottomRows<3>();
  s.J_point = J_tip.topRows<3>() - skew * s.J_angular;
  s.distance = std::max(distance, 0.0);
  s.nearest_point = c;
  s.normal_axes = R.leftCols<2>().transpose();
}

}  // namespace detail

//! The state at (q [rad], v [rad/s]): computeAllTerms, the frames, M (mirrored from its upper
//! triangle), its Cholesky factor, M^-1 = L^-T L^-1, h, and the shaft.
inline void update(const Model& model, Data& data, const Eigen::Ref<const DynVec>& q,
                   const Eigen::Ref<const DynVec>& v) {
  data.q = q;
  data.v = v;
  pinocchio::computeAllTerms(model.robot, data.robot, data.q, data.v);
  pinocchio::updateFramePlacements(model.robot, data.robot);
  data.M = data.robot.M.selfadjointView<Eigen::Upper>();
  data.llt.compute(data.M);
  if (data.llt.info() != Eigen::Success)
    throw std::runtime_error("the model's joint-space inertia M(q) is not positive definite");
  data.L = data.llt.matrixL();
  Mat L_inv = data.L.triangularView<Eigen::Lower>().solve(Mat::Identity(model.n, model.n));
  data.M_inv.noalias() = L_inv.transpose() * L_inv;
  data.h = data.robot.nle;
  std::fill(data.fresh.begin(), data.fresh.end(), false);  // recomputed on first read, as in Python
  if (data.shaft) detail::update_shaft(model, data);
}

}  // namespace hqp
