// Joint position and velocity limits as a box on the next step's joint acceleration: the
// position, velocity and viability bounds of hqp/solvers/joint_limits.py (its docstring has the
// derivation), per joint.
#pragma once

#include <algorithm>
#include <cmath>

#include <hqp/types.hpp>

namespace hqp {

//! A box on the commanded joint acceleration qddot = M^-1 tau + drift [rad/s^2]
//! (hqp.core.contract.AccelerationBounds).
struct AccelerationBounds {
  Vec lower, upper, drift;
};

class JointLimits {
 public:
  JointLimits(Vec q_lower, Vec q_upper, Vec velocity, Vec deceleration, double period)
      : q_lower_(std::move(q_lower)),
        q_upper_(std::move(q_upper)),
        velocity_(std::move(velocity)),
        deceleration_(std::move(deceleration)),
        period_(period) {
    const auto n = q_lower_.size();
    if (q_upper_.size() != n || velocity_.size() != n || deceleration_.size() != n)
      throw std::invalid_argument("joint limits need q_lower, q_upper, velocity, deceleration of one size");
    if (!(q_lower_.array() < q_upper_.array()).all())
      throw std::invalid_argument("joint limits need q_lower < q_upper");
    if (!(velocity_.array() > 0.0).all() || !(deceleration_.array() > 0.0).all())
      throw std::invalid_argument("joint limits need velocity and deceleration limits > 0");
    if (!(period_ > 0.0)) throw std::invalid_argument("joint limits need a control period > 0 s");
  }

  //! (lower, upper) on qddot over the next step from q [rad], v [rad/s]; lower <= upper.
  void acceleration_bounds(const Vec& q, const Vec& v, Vec& lower, Vec& upper) const {
    const auto n = q.size();
    lower.resize(n);
    upper.resize(n);
    for (Eigen::Index j = 0; j < n; ++j) {
      const double A = deceleration_(j);
      double hi = upper_bound(q(j), v(j), q_upper_(j), velocity_(j), A);
      double lo = -upper_bound(-q(j), -v(j), -q_lower_(j), velocity_(j), A);
      hi = std::max(hi, -A);  // beyond a limit: ask for full braking, not more
      lo = std::min(lo, A);
      if (lo > hi) lo = hi = 0.5 * (lo + hi);
      lower(j) = lo;
      upper(j) = hi;
    }
  }

 private:
  //! The smallest of the position, velocity and viability upper bounds [rad/s^2].
  double upper_bound(double q, double v, double q_max, double v_max, double A) const {
    const double dt = period_;
    const double position = 2.0 * (q_max - q - dt * v) / (dt * dt);
    const double velocity = (v_max - v) / dt;
    const double discriminant =
        A * A * std::pow(dt, 4) - 4.0 * A * std::pow(dt, 3) * v + 8.0 * A * dt * dt * (q_max - q);
    const double viability =
        discriminant >= 0.0 ? (-(2.0 * dt * v + A * dt * dt) + std::sqrt(discriminant)) / (2.0 * dt * dt) : -A;
    return std::min(std::min(position, velocity), viability);
  }

  Vec q_lower_, q_upper_, velocity_, deceleration_;
  double period_;
};

}  // namespace hqp
