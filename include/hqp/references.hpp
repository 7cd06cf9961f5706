// The point references of the Cartesian tasks: the reference time laws of tasks/references.py
// (minimum-jerk lines, circles with a ramp, sequences and waypoints), tested against them
// (tests/test_compiled.py).
#pragma once

#include <algorithm>
#include <cmath>
#include <optional>
#include <utility>
#include <vector>

#include <hqp/types.hpp>

namespace hqp {

//! t_d, tdot_d, tddot_d; a missing velocity is 0 in the damping term.
struct Target {
  Vec value;
  std::optional<Vec> velocity;
  std::optional<Vec> acceleration;
};

//! One leg of a point reference: a minimum-jerk line (a constant point is a line from a point
//! to itself) or a circle (tasks/references.py: _Line, _Circle).
struct Leaf {
  enum class Kind { line, circle } kind = Kind::line;
  // line
  Vec3 start = Vec3::Zero(), delta = Vec3::Zero();
  double t_start = 0.0, t_end = 1.0;
  // circle
  Vec3 e1 = Vec3::Zero(), e2 = Vec3::Zero(), centre = Vec3::Zero();
  double radius = 0.0, phase = 0.0, omega = 0.0, ramp = 0.0;

  Target operator()(double t) const { return kind == Kind::line ? line(t) : circle(t); }

 private:
  Target line(double t) const {
    const double T = t_end - t_start;
    const double tau = std::min(std::max((t - t_start) / T, 0.0), 1.0);
    const double s = std::pow(tau, 3) * (10.0 - 15.0 * tau + 6.0 * std::pow(tau, 2));
    const double ds = 30.0 * std::pow(tau, 2) * std::pow(1.0 - tau, 2) / T;
    const double dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * std::pow(tau, 2)) / std::pow(T, 2);
    return {start + s * delta, Vec(ds * delta), Vec(dds * delta)};
  }
  static double ramp_integral(double tau) {
    if (tau <= 0.0) return 0.0;
    if (tau >= 1.0) return tau - 0.5;
    return std::pow(tau, 4) * (2.5 - 3.0 * tau + std::pow(tau, 2));
  }
  static std::pair<double, double> ramp_step(double tau) {
    if (tau <= 0.0) return {0.0, 0.0};
    if (tau >= 1.0) return {1.0, 0.0};
    return {std::pow(tau, 3) * (10.0 - 15.0 * tau + 6.0 * std::pow(tau, 2)),
            30.0 * std::pow(tau, 2) * std::pow(1.0 - tau, 2)};
  }
  Target circle(double t) const {
    const double T = t_end - t_start, r = ramp;
    const double t_rel = std::min(std::max(t - t_start, 0.0), T);
    double theta, w, alpha;
    if (r > 0.0) {
      const double up = t_rel / r, down = (t_rel - T + r) / r;
      theta = omega * r * (ramp_integral(up) - ramp_integral(down));
      const auto [w_up, dw_up] = ramp_step(up);
      const auto [w_down, dw_down] = ramp_step(down);
      w = omega * (w_up - w_down);
      alpha = omega * (dw_up - dw_down) / r;
    } else {
      theta = omega * t_rel;
      w = omega;
      alpha = 0.0;
    }
    const double angle = phase + theta;
    const Vec3 radial = std::cos(angle) * e1 + std::sin(angle) * e2;
    const Vec3 tangent = -std::sin(angle) * e1 + std::cos(angle) * e2;
    const double R = radius;
    return {centre + R * radial, Vec(R * w * tangent), Vec(R * alpha * tangent - R * std::pow(w, 2) * radial)};
  }
};

//! Legs that take over one after the other (a sequence; waypoints are a sequence of lines, each
//! taking over at its own start): at time t the last part that has started (the first before
//! any). A part is (start time, its legs, whether the legs are waypoints); waypoint legs pick
//! the first leg with t < t_end (else the last), as tasks/references.py does.
struct PointReference {
  struct Part {
    double start = 0.0;
    std::vector<Leaf> legs;
  };
  std::vector<Part> parts;

  Target operator()(double t) const {
    const Part* current = &parts.front();
    for (const auto& part : parts)
      if (t >= part.start) current = &part;
    const auto& legs = current->legs;
    for (const auto& leg : legs)
      if (leg.kind == Leaf::Kind::circle || t < leg.t_end) return leg(t);
    return legs.back()(t);
  }
};

}  // namespace hqp
