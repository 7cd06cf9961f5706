// The row bases of the levels' augmented Jacobians, with the truncated inverse of hqp/core/linalg.py
// (the row basis of the inertia-whitened augmented Jacobian), shared by the projector, the
// cascade and the external torque's compensation. The reference is hqp/core/linalg.py.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <hqp/term.hpp>
#include <hqp/types.hpp>

namespace hqp {

//! Independent rows B of an augmented Jacobian with B M^-1 B^T = diag(sigma^2).
struct RowBasis {
  Mat B;
  Vec sigma;
  int dropped = 0;
  int rank() const { return static_cast<int>(B.rows()); }
};

//! J L^-T for M = L L^T.
inline Mat whiten(const Mat& J, const Mat& L) {
  // X L^T = J  <=>  L X^T = J^T
  return L.triangularView<Eigen::Lower>().solve(J.transpose()).transpose();
}

using Svd = Eigen::JacobiSVD<Mat>;

//! A level's decompositions, kept from tick to tick (their work arrays are then allocated once).
struct RowBasisWork {
  Mat Wt;                        // (n, m) W^T = L^-1 J_A^T
  Eigen::HouseholderQR<Mat> qr;  // of W^T = Q R
  Mat R_inv;                     // (m, m)
  Svd svd;                       // the truncated SVD, where the QR cannot certify full rank
};

//! How far inside the rank threshold the QR's certificate must be: sigma_min / sigma_max at least
//! this many times rank_tol, by bounds that hold whatever the rounding of the SVD would be.
inline constexpr double kCertificateMargin = 2.0;

//! The row basis of hqp/core/linalg.py's ``row_basis``, computed the cheap way where it can be.
//!
//! Python's reference takes the SVD W = U S V^T of the whitened rows W = J_A L^-T (M = L L^T)
//! and keeps B = U_k^T J_A, sigma = s_k: the rows whose singular value exceeds rank_tol s_0.
//! Where W has full row rank (m <= n) with room to spare, every basis of J_A's rows gives the
//! same projections, and B = R^-T J_A from the QR W^T = Q R does, with sigma = 1 (B M^-1 B^T =
//! R^-T W W^T R^-1 = I; it is U^T J_A / s turned by an orthogonal m x m matrix). The QR and two
//! small triangular solves cost a fraction of a JacobiSVD (~1.3 us of a 7.7 us tick, two bases
//! a tick on paper.yaml). Full rank is certified by s_min >= 1 / |R^-1|_F and s_max <= |R|_F
//! (W's singular values are R's): where 1 / (|R^-1|_F |R|_F) exceeds kCertificateMargin *
//! rank_tol, the SVD would keep every row as well. Elsewhere (near rank deficiency, more rows
//! than joints, non-finite rows) the SVD decides, as in Python.
inline void row_basis(const Mat& J_A, const Mat& L, double rank_tol, RowBasisWork& w, RowBasis& basis) {
  const int m = static_cast<int>(J_A.rows()), n = static_cast<int>(J_A.cols());
  if (m == 0 || n == 0) {
    basis.B = Mat::Zero(0, n);
    basis.sigma = Vec::Zero(0);
    basis.dropped = m;
    return;
  }
  if (m <= n) {
    w.Wt = L.triangularView<Eigen::Lower>().solve(J_A.transpose());
    w.qr.compute(w.Wt);
    w.R_inv.setIdentity(m, m);
    w.qr.matrixQR().topLeftCorner(m, m).template triangularView<Eigen::Upper>().solveInPlace(w.R_inv);
    const Mat& QR = w.qr.matrixQR();
    double norm_R2 = 0.0;  // |R|_F^2 (R: the upper triangle of QR's top m rows)
    for (int j = 0; j < m; ++j) norm_R2 += QR.col(j).head(j + 1).squaredNorm();
    const double norm_R = std::sqrt(norm_R2);
    const double norm_R_inv = w.R_inv.norm();
    if (std::isfinite(norm_R) && std::isfinite(norm_R_inv) && norm_R > 0.0 &&
        1.0 > kCertificateMargin * rank_tol * norm_R * norm_R_inv) {
      basis.B.noalias() = w.R_inv.transpose() * J_A;
      basis.sigma.setOnes(m);
      basis.dropped = 0;
      return;
    }
  }
  Svd& svd = w.svd;
  svd.compute(whiten(J_A, L), Eigen::ComputeThinU);
  const Vec& s = svd.singularValues();
  if (!(s(0) > 0.0 && std::isfinite(s(0)))) {
    basis.B = Mat::Zero(0, n);
    basis.sigma = Vec::Zero(0);
    basis.dropped = m;
    return;
  }
  const double threshold = rank_tol * s(0);
  int k = 0;
  for (int i = 0; i < s.size(); ++i) k += s(i) > threshold;
  basis.B = svd.matrixU().leftCols(k).transpose() * J_A;
  basis.sigma = s.head(k);
  basis.dropped = m - k;
}

//! Lambda_{i|N} = (J M^-1 N J^T)^-1 with the damped inverse of hqp.core.linalg.nullspace_task_inertia.
inline Mat nullspace_task_inertia(const Mat& J, const Mat& L, const RowBasis* basis, double damping = 1e-5) {
  const Mat J_white = whiten(J, L);
  Mat P = J_white;
  if (basis && basis->rank()) {
    const Mat W = (whiten(basis->B, L).array().colwise() / basis->sigma.array()).matrix();
    P = P - (P * W.transpose()) * W;
  }
  const Mat G = J_white * J_white.transpose();
  const double scale = Eigen::SelfAdjointEigenSolver<Mat>(G, Eigen::EigenvaluesOnly).eigenvalues().maxCoeff();
  const int m = static_cast<int>(J.rows());
  if (!(scale > 0.0)) return Mat::Zero(m, m);
  Eigen::SelfAdjointEigenSolver<Mat> eig(P * P.transpose());
  const double mu = damping * scale;
  const Vec w = eig.eigenvalues().cwiseMax(0.0);
  const Vec f = (w.array() / (w.array().square() + mu * mu)).matrix();
  return eig.eigenvectors() * f.asDiagonal() * eig.eigenvectors().transpose();
}

//! Each level's row basis of the rows above it, once per tick (hqp.core.linalg.AugmentedJacobians).
//! Kept by the tick from one tick to the next: its SVDs and bases are then allocated once.
class AugmentedJacobians {
 public:
  explicit AugmentedJacobians(double rank_tol) : rank_tol_(rank_tol) {}

  //! This tick's rows. ``equalities_only``: an inequality level (a term with a bound) adds no
  //! rows for the levels below (the cascade's hqp.solvers.levels.equality_rows).
  void reset(const std::vector<Term>& terms, const Mat& L, bool equalities_only = false) {
    L_ = &L;
    int rows = 0;
    ends_.clear();
    ends_.push_back(0);
    auto count = [equalities_only](const Term& term) {
      return equalities_only && term.has_bound ? 0 : static_cast<int>(term.J.rows());
    };
    for (const auto& term : terms) ends_.push_back(rows += count(term));
    const int n = terms.empty() ? 0 : static_cast<int>(terms.front().J.cols());
    stacked_.resize(rows, n);
    for (size_t i = 0; i < terms.size(); ++i)
      if (count(terms[i])) stacked_.middleRows(ends_[i], terms[i].J.rows()) = terms[i].J;
    // (levels + 1: the external torque's, below them all)
    if (bases_.size() != terms.size() + 1) {
      bases_.resize(terms.size() + 1);
      work_.resize(terms.size() + 1);
    }
    fresh_.assign(terms.size() + 1, false);
  }
  //! The basis above level i (nullptr at the top level).
  const RowBasis* basis(size_t i) {
    if (i == 0) return nullptr;
    if (i >= bases_.size()) throw std::out_of_range("no level " + std::to_string(i));
    if (!fresh_[i]) {
      row_basis(stacked_.topRows(ends_[i]), *L_, rank_tol_, work_[i], bases_[i]);
      fresh_[i] = true;
    }
    return &bases_[i];
  }

 private:
  double rank_tol_;
  const Mat* L_ = nullptr;
  std::vector<RowBasisWork> work_;  // each level's decompositions, kept for their work arrays
  Mat stacked_;
  FixedVector<int, kMaxSize + 1> ends_;
  std::vector<RowBasis> bases_;
  FixedVector<bool, kMaxSize + 1> fresh_;
};

}  // namespace hqp
