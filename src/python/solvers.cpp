// The solvers' parts of hqp._core that the tests hold to their Python twins: the cascade's dual
// active-set solve of one QP and its refinement (active_set.hpp, polish.hpp), a level's row
// basis (row_basis.hpp), and the size a stack needs (types.hpp).
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include <memory>
#include <optional>
#include <stdexcept>
#include <vector>

#include <hqp/active_set.hpp>
#include <hqp/level_problem.hpp>
#include <hqp/row_basis.hpp>
#include <hqp/types.hpp>

#include "common.hpp"

namespace hqp::python {

namespace {

//! One QP as QpArrays, its sizes checked.
QpArrays qp_arrays(const MatX& P, const DynVec& c, const MatX& A, const DynVec& b, const MatX& C, const DynVec& l,
                   const DynVec& u, const DynVec& lb, const DynVec& ub, int rank) {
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
  return qp;
}

//! (status 0 solved / 1 infeasible / 2 failed, x, steps, active rows of [C; I], their sides,
//! the refined x or None)
nb::tuple dual_active_set(const MatX& P, const DynVec& c, const MatX& A, const DynVec& b, const MatX& C,
                          const DynVec& l, const DynVec& u, const DynVec& lb, const DynVec& ub, int rank,
                          bool feasible) {
  const QpArrays qp = qp_arrays(P, c, A, b, C, l, u, lb, ub, rank);
  const Eigen::Index N = qp.n_var();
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
}

//! A level's row basis as the tick computes it (the QR where it certifies full rank, else the
//! truncated SVD), for the tests against hqp.core.linalg.row_basis: (B, sigma, dropped).
nb::tuple basis_of(const MatX& J_A, const MatX& L, double rank_tol) {
  if (L.rows() != L.cols() || J_A.cols() != L.rows() || J_A.rows() > kMaxSize || L.rows() > kMaxSize)
    throw std::invalid_argument("row_basis: inconsistent or oversized arrays");
  auto work = std::make_unique<RowBasisWork>();  // (large: kept off the stack)
  RowBasis basis;
  row_basis(Mat(J_A), Mat(L), rank_tol, *work, basis);
  return nb::make_tuple(MatX(basis.B), DynVec(basis.sigma), basis.dropped);
}

}  // namespace

void bind_solvers(nb::module_& m) {
  m.def("dual_active_set", &dual_active_set, nb::arg("P"), nb::arg("c"), nb::arg("A"), nb::arg("b"), nb::arg("C"),
        nb::arg("l"), nb::arg("u"), nb::arg("lb"), nb::arg("ub"), nb::arg("rank"), nb::arg("feasible") = false);
  m.def("row_basis", &basis_of, nb::arg("J_A"), nb::arg("L"), nb::arg("rank_tol"));
  m.def("required_size", &required_size, nb::arg("n"), nb::arg("dims"), nb::arg("inequality"), nb::arg("cascade"),
        nb::arg("saturation") = false);
  // the codes a tick's output carries per level (Tick.layout's "status" and "note"), by name
  nb::enum_<LevelStatus>(m, "LevelStatus")
      .value("SOLVED", LevelStatus::solved)
      .value("SATURATED", LevelStatus::saturated)
      .value("NOT_CONVERGED", LevelStatus::not_converged)
      .value("INVALID_INPUT", LevelStatus::invalid_input)
      .value("SKIPPED", LevelStatus::skipped);
  nb::enum_<Note>(m, "Note")
      .value("NONE", Note::none)
      .value("INVALID_TERM", Note::invalid_term)
      .value("NOT_CONVERGED", Note::not_converged)
      .value("SATURATED", Note::saturated)
      .value("MISSED_BOUND", Note::missed_bound)
      .value("WIDENED", Note::widened)
      .value("INVALID_DYNAMICS", Note::invalid_dynamics)
      .value("INFEASIBLE", Note::infeasible);
}

}  // namespace hqp::python
