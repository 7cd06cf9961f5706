// The external-torque estimate and the torque that keeps it out of the top levels: the C++ twin
// of hqp/runtime/disturbance.py.
#pragma once

#include <cmath>
#include <optional>
#include <tuple>

#include <hqp/row_basis.hpp>
#include <hqp/types.hpp>

namespace hqp {

//! The estimate of tau_ext and the torque that keeps it out of the top levels
//! (hqp.runtime.disturbance.ExternalTorqueCompensation): the momentum observer or a low-passed sensor.
class ExternalTorque {
 public:
  ExternalTorque(int levels, double gain, double period, bool sensor, bool reported = false)
      : levels(levels),
        sensor(sensor),
        reported(reported),
        gain_(gain),
        period_(period),
        alpha_(1.0 - std::exp(-gain * period)) {}

  const int levels;     // how many levels (from the top) tau_ext is kept out of
  const bool sensor;    // the estimate: a low-passed sensor (true) or the momentum observer
  const bool reported;  // the observer integrates the torque the drives report (tau_applied)

  void reset() {
    estimate_.reset();
    previous_.reset();
  }
  void observe(const Vec& tau_ext) {
    if (!estimate_) estimate_ = Vec::Zero(tau_ext.size());
    *estimate_ += alpha_ * (tau_ext - *estimate_);
  }
  void observe_momentum(const Mat& M, const Vec& qdot, const Vec& h, const std::optional<Vec>& tau_c_previous) {
    const Vec p = M * qdot;
    if (!previous_ || !tau_c_previous) {
      estimate_ = Vec::Zero(qdot.size());
      integral_ = Vec::Zero(qdot.size());
      p0_ = p;
    } else {
      const auto& [M_prev, qdot_prev, h_prev] = *previous_;
      integral_ += period_ * (*tau_c_previous - h_prev + *estimate_);
      integral_ += (M - M_prev) * qdot_prev;
      estimate_ = gain_ * (p - p0_ - integral_);
    }
    previous_ = std::make_tuple(M, qdot, h);
  }
  //! The torque that cancels the estimate's acceleration of the top ``levels`` levels [N m].
  Vec torque(AugmentedJacobians& rows, const Mat& M_inv) const {
    if (!estimate_) return Vec::Zero(M_inv.rows());
    const RowBasis* basis = rows.basis(levels);
    if (!basis || basis->rank() == 0) return Vec::Zero(estimate_->size());
    const Vec y = basis->B * (M_inv * *estimate_);
    return -(basis->B.transpose() * (y.array() / basis->sigma.array().square()).matrix());
  }
  const std::optional<Vec>& estimate() const { return estimate_; }

 private:
  double gain_, period_, alpha_;
  std::optional<Vec> estimate_;
  Vec integral_, p0_;
  std::optional<std::tuple<Mat, Vec, Vec>> previous_;
};

}  // namespace hqp
