// The active-set polish of a level QP's solution (hqp/solvers/polish.py, whose docstring has the
// method): ProxSuite's answer made the exact KKT point where the active set settles.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include <hqp/types.hpp>

namespace hqp {

//! One QP as ProxSuite's dense init takes it: min 1/2 x^T P x + c^T x, A x = b, l <= C x <= u,
//! and, where ``box``, lb <= x <= ub (hqp.solvers.levels.LevelProblem.qp_arrays).
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, kMaxSize, kMaxSize>;

struct QpArrays {
  RowMat P, A, C;  // (row-major, as ProxSuite takes them: no copy on the way in)
  Vec c, b, l, u, lb, ub;
  bool box = false;
  Eigen::Index n_var() const { return P.rows(); }
};

namespace polish_detail {

// (index lists kept in place: the polish allocates nothing)
using Flags = FixedVector<bool>;
using Indices = FixedVector<Eigen::Index>;
using Sides = FixedVector<int>;

constexpr double kActiveTol = 1e-6;        // hqp.solvers.polish.ACTIVE_TOL
constexpr double kFeasibilityTol = 1e-12;  // hqp.solvers.polish.FEASIBILITY_TOL
constexpr int kMaxChanges = 8;             // hqp.solvers.polish.MAX_CHANGES
constexpr double kRankTol = 1e-12;         // hqp.solvers.polish.RANK_TOL

//! The least-norm least-squares solution of A x = b, singular values below eps max(rows, cols)
//! of the largest dropped (numpy's lstsq with its default rcond). By an SVD, which keeps its
//! work in place (Eigen's complete orthogonal decomposition allocates a temporary where A is
//! rank-deficient).
inline Vec least_squares(const Mat& A, const Vec& b) {
  if (A.rows() == 0 || A.cols() == 0) return Vec::Zero(A.cols());
  Eigen::JacobiSVD<Mat> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  svd.setThreshold(std::numeric_limits<double>::epsilon() * static_cast<double>(std::max(A.rows(), A.cols())));
  return svd.solve(b);
}

//! min ||E x - f||_2 over x >= 0 (Lawson and Hanson's NNLS).
inline Vec nnls(const Mat& E, const Vec& f) {
  const Eigen::Index k = E.cols();
  Vec x = Vec::Zero(k);
  if (k == 0) return x;
  Flags passive(k, false);
  const double tol = 10.0 * std::numeric_limits<double>::epsilon() * E.cwiseAbs().colwise().sum().maxCoeff() *
                     static_cast<double>(std::max(E.rows(), k));
  for (int outer = 0; outer < 3 * k; ++outer) {
    const Vec w = E.transpose() * (f - E * x);
    Eigen::Index j = -1;
    double best = tol;
    for (Eigen::Index i = 0; i < k; ++i)
      if (!passive[i] && w(i) > best) best = w(i), j = i;
    if (j < 0) break;
    passive[j] = true;
    for (int inner = 0; inner < 3 * k; ++inner) {
      Indices index;
      for (Eigen::Index i = 0; i < k; ++i)
        if (passive[i]) index.push_back(i);
      if (index.empty()) break;  // (every variable back at 0)
      Mat E_p(E.rows(), static_cast<Eigen::Index>(index.size()));
      for (size_t i = 0; i < index.size(); ++i) E_p.col(i) = E.col(index[i]);
      const Vec z_p = least_squares(E_p, f);
      Vec z = Vec::Zero(k);
      for (size_t i = 0; i < index.size(); ++i) z(index[i]) = z_p(i);
      bool positive = true;
      for (auto i : index) positive = positive && z(i) > 0.0;
      if (positive) {
        x = z;
        break;
      }
      double alpha = 1.0;
      for (auto i : index)
        if (z(i) <= 0.0) alpha = std::min(alpha, x(i) / (x(i) - z(i)));
      x += alpha * (z - x);
      for (auto i : index)
        if (x(i) <= tol) passive[i] = false, x(i) = 0.0;
    }
  }
  return x;
}

//! Whether gradient + E0^T y + G^T z = 0 has a solution with each z of its row's sign (>= 0 at
//! an upper bound, <= 0 at a lower one, free where pinned): bounded least squares decides
//! (hqp.solvers.polish._signed_multipliers_exist). The free multipliers are projected out, the signed
//! ones found by NNLS.
inline bool signed_multipliers_exist(const Vec& gradient, const Mat& E0, const Mat& G, const Sides& side,
                                     const Flags& fixed) {
  const Eigen::Index N = gradient.size();
  Indices free_rows, signed_rows;
  for (Eigen::Index i = 0; i < G.rows(); ++i) (fixed[i] ? free_rows : signed_rows).push_back(i);
  Mat F(N, E0.rows() + static_cast<Eigen::Index>(free_rows.size()));
  F.leftCols(E0.rows()) = E0.transpose();
  for (size_t i = 0; i < free_rows.size(); ++i) F.col(E0.rows() + i) = G.row(free_rows[i]).transpose();
  Mat S(N, static_cast<Eigen::Index>(signed_rows.size()));
  for (size_t i = 0; i < signed_rows.size(); ++i) S.col(i) = side[signed_rows[i]] * G.row(signed_rows[i]).transpose();
  // the projector onto the orthogonal complement of F's columns, from an orthonormal basis of
  // them (the left singular vectors of the singular values kept as least_squares keeps them)
  Mat Q = Mat::Identity(N, N), basis(N, 0);
  if (F.cols()) {
    Eigen::JacobiSVD<Mat> svd(F, Eigen::ComputeFullU);
    svd.setThreshold(std::numeric_limits<double>::epsilon() * static_cast<double>(std::max(F.rows(), F.cols())));
    basis = svd.matrixU().leftCols(svd.rank());
    Q -= basis * basis.transpose();
  }
  const Vec w = nnls(Q * S, -(Q * gradient));
  Vec residual = gradient + S * w;
  residual -= basis * (basis.transpose() * residual);  // (what F's multipliers take up)
  return residual.cwiseAbs().maxCoeff() <= 1e-9 * (1.0 + gradient.cwiseAbs().maxCoeff());
}

//! x and the active rows' multipliers of the KKT system with the active rows as equalities;
//! false if the active rows cannot all hold (hqp.solvers.polish._kkt: the active box rows fix their
//! variables exactly and are eliminated; the other rows by a null-space method).
inline bool kkt(const QpArrays& qp, const Mat& E0, const Vec& e0, const Mat& G, const Vec& lo, const Vec& hi,
                const Sides& side, const Indices& active, Eigen::Index first_box, Vec& x, Vec& multipliers) {
  const Eigen::Index N = qp.n_var(), na = static_cast<Eigen::Index>(active.size()), r0 = E0.rows();
  Flags free(N, true);
  x = Vec::Zero(N);
  Indices general;  // indices into ``active`` of the non-box rows
  for (Eigen::Index a = 0; a < na; ++a) {
    const Eigen::Index r = active[a];
    const double value = side[r] > 0 ? hi(r) : lo(r);
    if (r >= first_box) {
      free[r - first_box] = false;
      x(r - first_box) = value;
    } else {
      general.push_back(a);
    }
  }
  Indices f;
  for (Eigen::Index j = 0; j < N; ++j)
    if (free[j]) f.push_back(j);
  const Eigen::Index nf = static_cast<Eigen::Index>(f.size()), m = r0 + static_cast<Eigen::Index>(general.size());
  Mat E(m, N);
  Vec e(m);
  E.topRows(r0) = E0;
  e.head(r0) = e0;
  for (size_t g = 0; g < general.size(); ++g) {
    const Eigen::Index r = active[general[g]];
    E.row(r0 + g) = G.row(r);
    e(r0 + g) = side[r] > 0 ? hi(r) : lo(r);
  }
  e -= E * x;  // (x is zero on the free variables)
  const Vec Px = qp.P * x;
  Mat Ef(m, nf), Pf(nf, nf);
  Vec cf(nf);
  for (Eigen::Index i = 0; i < nf; ++i) {
    Ef.col(i) = E.col(f[i]);
    for (Eigen::Index j = 0; j < nf; ++j) Pf(i, j) = qp.P(f[i], f[j]);
    cf(i) = qp.c(f[i]) + Px(f[i]);
  }
  Vec xf = Vec::Zero(nf), y = Vec::Zero(m);
  Mat Z = Mat::Identity(nf, nf);  // E's null space on the free variables
  Eigen::Index rank = 0;
  Mat U, V;
  Vec sigma;
  if (m && nf) {
    Eigen::JacobiSVD<Mat> svd(Ef, Eigen::ComputeFullU | Eigen::ComputeFullV);
    sigma = svd.singularValues();
    U = svd.matrixU();
    V = svd.matrixV();
    if (sigma.size() && sigma(0) > 0.0)
      for (Eigen::Index i = 0; i < sigma.size(); ++i) rank += sigma(i) > kRankTol * sigma(0);
    xf = V.leftCols(rank) * ((U.leftCols(rank).transpose() * e).array() / sigma.head(rank).array()).matrix();
    Z = V.rightCols(nf - rank);
  }
  if (m) {
    const Vec held = ((Ef.cwiseAbs() * xf.cwiseAbs()).array() + e.cwiseAbs().array() + 1.0) * 1e-12;
    if (((Ef * xf - e).cwiseAbs().array() > held.array()).any()) return false;
  }
  if (Z.cols()) {
    // (least squares: P is only semidefinite on a slack whose row has no inertia)
    const Mat reduced = Z.transpose() * Pf * Z;
    const Vec w = least_squares(reduced, -(Z.transpose() * (Pf * xf + cf)));
    xf += Z * w;
  }
  const Vec gradient = Pf * xf + cf;
  if (m && nf && rank)
    y = -(U.leftCols(rank) * ((V.leftCols(rank).transpose() * gradient).array() / sigma.head(rank).array()).matrix());
  if (nf && (Ef.transpose() * y + gradient).cwiseAbs().maxCoeff() > 1e-9 * (1.0 + gradient.cwiseAbs().maxCoeff()))
    return false;
  for (Eigen::Index i = 0; i < nf; ++i) x(f[i]) = xf(i);
  const Vec full_gradient = qp.P * x + qp.c + E.transpose() * y;
  multipliers = Vec::Zero(na);
  for (size_t g = 0; g < general.size(); ++g) multipliers(general[g]) = y(r0 + g);
  for (Eigen::Index a = 0; a < na; ++a)
    if (active[a] >= first_box) multipliers(a) = -full_gradient(active[a] - first_box);
  return true;
}

//! The rows of G active at x (within kActiveTol of a bound): side -1 at the lower bound, +1 at
//! the upper (the nearer where both are), +1 where the bounds are equal (fixed).
inline void initial_sides(const Mat& G, const Vec& lo, const Vec& hi, const Vec& x, Flags& fixed, Sides& side) {
  const Vec g0 = G * x;
  for (Eigen::Index i = 0; i < G.rows(); ++i) {
    fixed[i] = lo(i) == hi(i);
    const bool up = (hi(i) - g0(i)) <= kActiveTol * (1.0 + std::abs(hi(i)));
    const bool down = (g0(i) - lo(i)) <= kActiveTol * (1.0 + std::abs(lo(i)));
    if (down) side[i] = -1;
    if (up && !(down && (g0(i) - lo(i)) < (hi(i) - g0(i)))) side[i] = 1;
    if (fixed[i]) side[i] = 1;
  }
}

//! The active row, not fixed, farthest from its bound at ``point`` relative to its value; -1 if
//! none.
inline Eigen::Index farthest_active(const Mat& G, const Vec& lo, const Vec& hi, const Sides& side, const Flags& fixed,
                                    const Indices& active, const Vec& point) {
  Eigen::Index farthest = -1;
  double widest = -std::numeric_limits<double>::infinity();
  for (const Eigen::Index r : active) {
    if (fixed[r]) continue;
    const double g = G.row(r).dot(point);
    const double gap = (side[r] > 0 ? hi(r) - g : g - lo(r)) / (1.0 + std::abs(g));
    if (gap > widest) widest = gap, farthest = r;
  }
  return farthest;
}

//! The inactive row that x violates most, each side relative to its own bound and to the size
//! of the row's terms (rounding), made active at the side it violates, where it violates it by
//! more than kFeasibilityTol; whether there was one.
inline bool activate_most_violated(const Mat& G, const Vec& lo, const Vec& hi, const Vec& x, Sides& side) {
  const Vec g = G * x;
  Eigen::Index most = -1;
  double over_max = -std::numeric_limits<double>::infinity();
  const Vec size = (G.cwiseAbs() * x.cwiseAbs()).array() + 1.0;
  for (Eigen::Index i = 0; i < G.rows(); ++i) {
    if (side[i]) continue;
    const double over =
        std::max((g(i) - hi(i)) / (size(i) + std::abs(hi(i))), (lo(i) - g(i)) / (size(i) + std::abs(lo(i))));
    if (over > over_max) over_max = over, most = i;
  }
  if (most < 0 || !(over_max > kFeasibilityTol)) return false;
  side[most] = g(most) > hi(most) ? 1 : -1;
  return true;
}

//! Whether the top-left m x m triangle of R has every |R_jj| above kRankTol max |R_jj| (false
//! for NaN). (A loop: GCC 12 took Eigen's reductions of R's diagonal for reads of uninitialised
//! memory.)
inline bool independent(const Mat& R, Eigen::Index m) {
  double largest = 0.0;
  for (Eigen::Index j = 0; j < m; ++j) largest = std::max(largest, std::abs(R(j, j)));
  for (Eigen::Index j = 0; j < m; ++j)
    if (!(std::abs(R(j, j)) > kRankTol * largest)) return false;
  return true;
}

}  // namespace polish_detail

//! The KKT point of ``qp`` with the rows ``active`` of [C; I] at their bounds (``sides``: +1
//! the upper, -1 the lower) as equalities, into ``x``, for an active set known to be right and
//! independent; false where the rows are dependent or the reduced objective is not positive
//! definite (hqp.solvers.polish.refine: the box rows fix their variables, the others by a QR of E^T).
inline bool refine(const QpArrays& qp, int rank, const polish_detail::Indices& active,
                   const polish_detail::Sides& sides, Vec& x) {
  using namespace polish_detail;
  const Eigen::Index N = qp.n_var(), k = qp.C.rows();
  x.setZero(N);
  Flags free(static_cast<size_t>(N), true);
  Eigen::Index general = 0;
  for (size_t a = 0; a < active.size(); ++a) {
    const Eigen::Index r = active[a];
    if (r >= k) {
      x(r - k) = sides[a] > 0 ? qp.ub(r - k) : qp.lb(r - k);
      free[static_cast<size_t>(r - k)] = false;
    } else {
      ++general;
    }
  }
  const Eigen::Index m = rank + general;
  Mat E(m, N);
  Vec e(m);
  E.topRows(rank) = qp.A.topRows(rank);
  e.head(rank) = qp.b.head(rank);
  Eigen::Index g = rank;
  for (size_t a = 0; a < active.size(); ++a) {
    const Eigen::Index r = active[a];
    if (r >= k) continue;
    E.row(g) = qp.C.row(r);
    e(g++) = sides[a] > 0 ? qp.u(r) : qp.l(r);
  }
  e -= E * x;  // (x is zero on the free variables)
  Indices f;
  for (Eigen::Index j = 0; j < N; ++j)
    if (free[static_cast<size_t>(j)]) f.push_back(j);
  const Eigen::Index nf = static_cast<Eigen::Index>(f.size());
  if (m > nf) return false;
  const Vec Px = qp.P * x;
  Mat Eft(nf, m), Pf(nf, nf);
  Vec cf(nf);
  for (Eigen::Index i = 0; i < nf; ++i) {
    Eft.row(i) = E.col(f[i]).transpose();
    for (Eigen::Index j = 0; j < nf; ++j) Pf(i, j) = qp.P(f[i], f[j]);
    cf(i) = qp.c(f[i]) + Px(f[i]);
  }
  Vec xf = Vec::Zero(nf);
  Mat Q = Mat::Identity(nf, nf);
  if (m) {
    Eigen::HouseholderQR<Mat> qr(Eft);  // E_f^T = Q [R1; 0]
    Q = qr.householderQ();
    const Mat R1 = qr.matrixQR().topRows(m).triangularView<Eigen::Upper>();
    if (!independent(qr.matrixQR(), m)) return false;  // (R1's diagonal)
    xf = Q.leftCols(m) * R1.transpose().triangularView<Eigen::Lower>().solve(e);
  }
  if (nf > m) {
    const Mat Z = Q.rightCols(nf - m);
    const Mat reduced = Z.transpose() * Pf * Z;
    Eigen::LLT<Mat> llt(reduced);
    if (llt.info() != Eigen::Success) return false;
    xf += Z * llt.solve(-(Z.transpose() * (Pf * xf + cf)));
  }
  for (Eigen::Index i = 0; i < nf; ++i) x(f[i]) = xf(i);
  return true;
}

//! The exact optimum near ``x`` of ``qp``, of which the first ``rank`` rows of A are
//! independent; nullopt where the active set does not settle (hqp.solvers.polish.polish).
inline std::optional<Vec> polish(const QpArrays& qp, int rank, const Vec& x) {
  using namespace polish_detail;
  const Eigen::Index N = qp.n_var(), k = qp.C.rows();
  const Eigen::Index rows = k + (qp.box ? N : 0);
  if (rows == 0) return std::nullopt;
  Mat G(rows, N);
  Vec lo(rows), hi(rows);
  if (k) {
    G.topRows(k) = qp.C;
    lo.head(k) = qp.l;
    hi.head(k) = qp.u;
  }
  if (qp.box) {
    G.bottomRows(N).setIdentity();
    lo.tail(N) = qp.lb;
    hi.tail(N) = qp.ub;
  }
  const Mat E0 = qp.A.topRows(rank);
  const Vec e0 = qp.b.head(rank);
  Flags fixed(rows, false);
  Sides side(rows, 0);
  initial_sides(G, lo, hi, x, fixed, side);
  const Eigen::Index first_box = rows - (qp.box ? N : 0);  // variable j's box is row first_box + j
  Vec x_new, multipliers, point = x;                       // point: where the active rows were last chosen
  for (int change = 0; change <= kMaxChanges; ++change) {
    Indices active;
    for (Eigen::Index i = 0; i < rows; ++i)
      if (side[i]) active.push_back(i);
    const Eigen::Index na = static_cast<Eigen::Index>(active.size());
    if (!kkt(qp, E0, e0, G, lo, hi, side, active, first_box, x_new, multipliers)) {
      // the active rows cannot all hold: free the one farthest from its bound at the last point
      const Eigen::Index farthest = farthest_active(G, lo, hi, side, fixed, active, point);
      if (farthest < 0) return std::nullopt;
      side[farthest] = 0;
      continue;
    }
    point = x_new;
    const double scale = 1.0 + (na ? multipliers.cwiseAbs().maxCoeff() : 0.0);
    Eigen::Index worst = -1;
    double wrong_max = -std::numeric_limits<double>::infinity();
    for (Eigen::Index a = 0; a < na; ++a) {
      if (fixed[active[a]]) continue;
      const double wrong = -side[active[a]] * multipliers(a);
      if (wrong > wrong_max) wrong_max = wrong, worst = a;
    }
    if (worst >= 0 && wrong_max > 1e-12 * scale) {
      Mat G_active(na, N);
      Sides side_active(na, 0);
      Flags fixed_active(na, false);
      for (Eigen::Index a = 0; a < na; ++a) {
        G_active.row(a) = G.row(active[a]);
        side_active[a] = side[active[a]];
        fixed_active[a] = fixed[active[a]];
      }
      if (!signed_multipliers_exist(qp.P * x_new + qp.c, E0, G_active, side_active, fixed_active)) {
        side[active[worst]] = 0;
        continue;
      }
    }
    if (activate_most_violated(G, lo, hi, x_new, side)) continue;
    return x_new;
  }
  return std::nullopt;
}

}  // namespace hqp
