// The tick's vector and matrix types, their maximum size, and the size a stack needs.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cstddef>
#include <stdexcept>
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
    if (size > static_cast<size_t>(N)) throw std::length_error("FixedVector: more than its capacity");
    size_ = size;
    std::fill(items_.begin(), items_.begin() + size, value);
  }
  void push_back(const T& value) {
    if (size_ == static_cast<size_t>(N)) throw std::length_error("FixedVector: more than its capacity");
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

//! The largest size a tick's vectors and matrices need, for n joints and levels of the sizes
//! ``dims`` (``inequality``: which are inequality levels): the stack of every task's rows and,
//! with the cascade, the rows of its largest polish, that of a least violation (the n joint rows
//! and each inequality level's rows twice, as rows and as their violation's variables, the n box
//! rows, an inequality level's slack three times); with the projector's ``saturation``, up to n rows
//! more above the stack. At most kMaxSize fits.
inline int required_size(int n, const std::vector<int>& dims, const std::vector<bool>& inequality, bool cascade,
                         bool saturation = false) {
  int rows = 0, inequality_rows = 0, slack = 0;
  for (size_t i = 0; i < dims.size(); ++i) {
    rows += dims[i];
    if (inequality.at(i)) inequality_rows += dims[i], slack = std::max(slack, dims[i]);
  }
  const int need = std::max(n, rows + (saturation ? n : 0));
  return cascade ? std::max(need, 3 * n + 2 * inequality_rows + 3 * slack) : need;
}

}  // namespace hqp
