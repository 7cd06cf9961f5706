// The lowest level's redundancy resolution (tasks/redundancy.py): J = I, F = sat(k_w grad log w
// + F_lim) - d_j M qdot, w the manipulability of the arm's spatial Jacobian.
#pragma once

#include <Eigen/Cholesky>
#include <string>
#include <utility>

#include <hqp/task.hpp>

namespace hqp {

//! d log w / dq (n) [1/rad] of the spatial Jacobian S (6, n) [linear; angular] of a serial chain
//! of revolute joints: sum over j > k of G_j . (S_k x S_j), G = (S S^T + eps^2 I)^-1 S
//! (tasks.redundancy.log_manipulability_gradient).
inline void log_manipulability_gradient(const Matrix6x& S, double eps, Matrix6x& G, Vec& grad) {
  Eigen::Matrix<double, 6, 6> A = S * S.transpose();
  A.diagonal().array() += eps * eps;
  G = Eigen::LDLT<Eigen::Matrix<double, 6, 6>>(A).solve(S);
  const Eigen::Index n = S.cols();
  grad.setZero(n);
  for (Eigen::Index k = 0; k + 1 < n; ++k) {
    const Vec3 vk = S.col(k).head<3>(), wk = S.col(k).tail<3>();
    double sum = 0.0;
    for (Eigen::Index j = k + 1; j < n; ++j) {
      const Vec3 vj = S.col(j).head<3>(), wj = S.col(j).tail<3>();
      sum += G.col(j).head<3>().dot(wk.cross(vj) + vk.cross(wj)) + G.col(j).tail<3>().dot(wk.cross(wj));
    }
    grad(k) = sum;
  }
}

class Redundancy : public Task {
 public:
  static constexpr double kEpsilon = 1e-6;  // tasks.redundancy.EPSILON

  Redundancy(std::string name_, Vec zone_lower, Vec zone_upper, double zone, double k_w, double k_l, double max_torque,
             double d, double t_start = 0.0, double ramp = 0.0)
      : zone_lower_(std::move(zone_lower)),
        zone_upper_(std::move(zone_upper)),
        zone_(zone),
        k_w_(k_w),
        k_l_(k_l),
        max_torque_(max_torque),
        d_(d),
        t_start_(t_start),
        ramp_(ramp) {
    name = std::move(name_);
  }
  int dim() const override { return static_cast<int>(zone_lower_.size()); }

 protected:
  //! The gradient torque's share at time t (tasks.redundancy.Redundancy.scale).
  double scale(double t) const {
    if (t < t_start_) return 0.0;
    return t >= t_start_ + ramp_ ? 1.0 : (t - t_start_) / ramp_;
  }

  void compute_term(const Model&, Data& data, double t, Term& term) override {
    const Vec& q = data.q;
    const Eigen::Index n = q.size();
    const double share = scale(t);
    // F_lim = -k_l s, s = (q - upper)/zone above the zone's edge, (q - lower)/zone below it
    term.F = -d_ * (data.M * data.v);
    if (share > 0.0) {
      torque_ = -k_l_ * ((q - zone_upper_).cwiseMax(0.0) / zone_ - (zone_lower_ - q).cwiseMax(0.0) / zone_);
      if (k_w_ != 0.0) {
        log_manipulability_gradient(data.robot.J, kEpsilon, G_, grad_);
        torque_ += k_w_ * grad_;
      }
      term.F += share * torque_.cwiseMax(-max_torque_).cwiseMin(max_torque_);
    }
    term.value = q;
    term.reference = q;
    term.error.setZero(n);
    term.J.setIdentity(n, n);
  }

 private:
  Vec zone_lower_, zone_upper_;
  double zone_, k_w_, k_l_, max_torque_, d_, t_start_, ramp_;
  Matrix6x G_;
  Vec grad_, torque_;
};

}  // namespace hqp
