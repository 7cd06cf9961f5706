// What the binding's sources share: the conversions of Python's arrays into the tick's types,
// and the functions that bind each area of hqp._core (module.cpp calls them).
#pragma once

#include <nanobind/nanobind.h>

#include <optional>
#include <stdexcept>
#include <string>

#include <hqp/types.hpp>

namespace hqp::python {

namespace nb = nanobind;

// Python's arrays come in of any size (DynVec, MatX) and go into the tick's types, whose sizes
// are bounded (types.hpp's kMaxSize): a larger one is refused here, not written out of bounds.
using MatX = Eigen::MatrixXd;
using OptVec = std::optional<DynVec>;

template <class Dense>
void check_fits(const Dense& x, const char* what) {
  if (x.rows() > kMaxSize || x.cols() > kMaxSize)
    throw std::length_error(std::string(what) + ": the compiled tick holds at most " + std::to_string(kMaxSize) +
                            " rows and columns");
}
inline Vec vec(const DynVec& x, const char* what = "a vector") {
  check_fits(x, what);
  return x;
}
inline Mat mat(const MatX& x, const char* what = "a matrix") {
  check_fits(x, what);
  return x;
}
inline std::optional<Vec> vec(const OptVec& x, const char* what = "a vector") {
  if (!x) return std::nullopt;
  return vec(*x, what);
}

//! dual_active_set, row_basis, required_size: the solvers' parts the tests hold to Python's.
void bind_solvers(nb::module_& m);
//! Leaf, line, circle, PointReference: the Cartesian tasks' references.
void bind_references(nb::module_& m);
//! Tick: the controller, its tasks, its settings and its step.
void bind_tick(nb::module_& m);

}  // namespace hqp::python
