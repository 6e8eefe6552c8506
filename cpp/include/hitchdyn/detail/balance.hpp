// hitchdyn: diagonal balancing of a square matrix before an eigen-decomposition.
#pragma once

#include <cmath>

#include <Eigen/Core>

namespace hitchdyn {
namespace detail {

/// Balance A in place by a diagonal similarity D^{-1} A D with powers of two (exact in floating
/// point; the eigenvalues are unchanged), equalizing each row's and column's off-diagonal norms
/// (Parlett-Reinsch, as LAPACK's gebal without permutations). A badly scaled matrix (entries
/// 1e100 apart) otherwise gives the QR iteration eigenvalues wrong in every digit. d gets D.
template <typename Mat, typename Vec>
void balance(Mat& A, Vec& d) noexcept {
  using T = typename Mat::Scalar;
  const Eigen::Index n = A.rows();
  d.setOnes();
  const T radix = T(2), radix2 = radix * radix;  // as LAPACK: steps of 2, balanced within 4
  for (int sweep = 0; sweep < 64; ++sweep) {
    bool changed = false;
    for (Eigen::Index i = 0; i < n; ++i) {
      T c = 0, r = 0;
      for (Eigen::Index j = 0; j < n; ++j) {
        if (j == i) continue;
        c += std::abs(A(j, i));
        r += std::abs(A(i, j));
      }
      if (!(c > T(0)) || !(r > T(0)) || !std::isfinite(c) || !std::isfinite(r)) continue;
      // scaling row i by 1/f and column i by f turns (c, r) into (c f, r / f): find the power
      // of two that brings them within a factor radix^2 of each other
      T f = 1;
      const T s = c + r;
      T cc = c, rr = r;
      while (cc < rr / radix2 && f < T(1e150)) { cc *= radix; rr /= radix; f *= radix; }
      while (cc >= rr * radix2 && f > T(1e-150)) { cc /= radix; rr *= radix; f /= radix; }
      if (cc + rr < T(0.95) * s) {
        changed = true;
        d[i] *= f;
        A.row(i) /= f;
        A.col(i) *= f;
      }
    }
    if (!changed) break;
  }
}

}  // namespace detail
}  // namespace hitchdyn
