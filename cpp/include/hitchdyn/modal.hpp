// hitchdyn: modal analysis of a state matrix (eq. (3) or a linearization of (A1)).
//
//   modal(A, out)   eigenvalues, unit right eigenvectors, participation factors, damping
//                   ratio and natural / damped frequency of each eigenvalue, and the label of
//                   each one as vehicle mode or trailer mode.
//   track(prev, cur) reorders `cur` so that each eigenvalue continues the branch of `prev`
//                   it is closest to, by eigenvector continuity (the cosine between unit
//                   eigenvectors) plus distance of the eigenvalues: a root locus built from
//                   tracked results never jumps between branches.
//
// Participation factors (Perez-Arriaga et al.): with right eigenvectors V and left eigenvectors
// W = V^{-1} (rows), p_ki = W_ik V_ki. They are dimensionless and do not depend on the units of
// the states (scaling state k by s multiplies V_ki by s and W_ik by 1/s), which raw eigenvector
// magnitudes do. Each column is normalised so that sum_k |p_ki| = 1; the *trailer share* of
// mode i is sum over the trailer states (phi, theta) of |p_ki|. In the 4-state model the trailer
// mode is the set of two eigenvalues with the largest total trailer share that does not split a
// complex-conjugate pair (one pair, or two real poles); the other two are the vehicle mode. When a pair splits into two real poles both halves keep their label (their share is
// continuous through the split), and the damping ratio of a real pole is +1 (stable) or -1
// (unstable), its natural frequency |lambda| and its damped frequency 0.
//
// Sizes are fixed at compile time (N = 2 for the bicycle model, 4 for the car-trailer models);
// nothing here allocates. Units: eigenvalues [1/s], frequencies [rad/s].
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <limits>

#include "hitchdyn/detail/balance.hpp"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "hitchdyn/status.hpp"
#include "hitchdyn/types.hpp"

namespace hitchdyn {

/// Which mode an eigenvalue belongs to.
enum class ModeLabel : std::int32_t { Vehicle = 0, Trailer = 1 };

/// The modal decomposition of an N x N state matrix.
template <int N>
struct Modal {
  using CVector = Eigen::Matrix<std::complex<double>, N, 1>;
  using CMatrix = Eigen::Matrix<std::complex<double>, N, N>;
  using RVector = Eigen::Matrix<double, N, 1>;
  using RMatrix = Eigen::Matrix<double, N, N>;

  CVector eigenvalues{CVector::Zero()};       ///< [1/s]
  CMatrix eigenvectors{CMatrix::Zero()};      ///< columns, unit 2-norm
  RMatrix participation{RMatrix::Zero()};     ///< |p_ki|, column i sums to 1
  RVector damping{RVector::Zero()};           ///< zeta = -Re/|lambda| (+1 / -1 for real poles)
  RVector natural_frequency{RVector::Zero()}; ///< omega_n = |lambda| [rad/s]
  RVector damped_frequency{RVector::Zero()};  ///< omega_d = |Im lambda| [rad/s]
  RVector trailer_share{RVector::Zero()};     ///< sum of participation over phi, theta (0 for N = 2)
  std::array<ModeLabel, N> label{};           ///< vehicle / trailer
};

namespace detail {

inline constexpr double kRealTol = 1e-9;  // |Im| below kRealTol * (1 + |lambda|) counts as a real pole

inline bool is_real_pole(const std::complex<double>& l) noexcept {
  return std::abs(l.imag()) <= kRealTol * (1.0 + std::abs(l));
}

template <int N>
void fill_derived(Modal<N>& o) noexcept {
  for (int i = 0; i < N; ++i) {
    const std::complex<double> l = o.eigenvalues[i];
    const double wn = std::abs(l);
    o.natural_frequency[i] = wn;
    if (is_real_pole(l)) {
      o.damped_frequency[i] = 0.0;
      o.damping[i] = l.real() < 0.0 ? 1.0 : (l.real() > 0.0 ? -1.0 : 0.0);
    } else {
      o.damped_frequency[i] = std::abs(l.imag());
      o.damping[i] = wn > 0.0 ? -l.real() / wn : 0.0;
    }
  }
}

template <int N>
void fill_labels(Modal<N>& o) noexcept {
  if constexpr (N == 4) {
    for (int i = 0; i < N; ++i) o.trailer_share[i] = o.participation(kPhi, i) + o.participation(kTheta, i);
    // the trailer mode is the set of two eigenvalues with the largest total trailer share that
    // does not split a complex-conjugate pair (two real poles, or one pair)
    auto conj_partner = [&](int i) {
      if (detail::is_real_pole(o.eigenvalues[i])) return -1;
      int best = -1;
      double d = std::numeric_limits<double>::infinity();
      for (int j = 0; j < N; ++j)
        if (j != i && std::abs(o.eigenvalues[j] - std::conj(o.eigenvalues[i])) < d) {
          d = std::abs(o.eigenvalues[j] - std::conj(o.eigenvalues[i]));
          best = j;
        }
      return best;
    };
    std::array<int, N> partner{};
    for (int i = 0; i < N; ++i) partner[i] = conj_partner(i);
    int bi = 0, bj = 1;
    double bs = -1.0;
    for (int i = 0; i < N; ++i)
      for (int j = i + 1; j < N; ++j) {
        const bool splits = (partner[i] >= 0 && partner[i] != j) || (partner[j] >= 0 && partner[j] != i);
        if (splits) continue;
        const double sh = o.trailer_share[i] + o.trailer_share[j];
        if (sh > bs) {
          bs = sh;
          bi = i;
          bj = j;
        }
      }
    for (int k = 0; k < N; ++k) o.label[k] = (k == bi || k == bj) ? ModeLabel::Trailer : ModeLabel::Vehicle;
  } else {
    for (int i = 0; i < N; ++i) {
      o.trailer_share[i] = 0.0;
      o.label[i] = ModeLabel::Vehicle;
    }
  }
}

template <int N>
void fill_participation(Modal<N>& o) noexcept {
  const Eigen::FullPivLU<typename Modal<N>::CMatrix> lu(o.eigenvectors);
  if (lu.isInvertible()) {
    const typename Modal<N>::CMatrix W = lu.inverse();
    for (int i = 0; i < N; ++i) {
      double s = 0.0;
      for (int k = 0; k < N; ++k) {
        o.participation(k, i) = std::abs(W(i, k) * o.eigenvectors(k, i));
        s += o.participation(k, i);
      }
      if (s > 0.0) o.participation.col(i) /= s;
    }
  } else {
    // defective matrix (exactly at a split of a pair): fall back to squared eigenvector
    // components, which is still continuous in the limit and only used for labels there
    for (int i = 0; i < N; ++i) {
      double s = 0.0;
      for (int k = 0; k < N; ++k) {
        o.participation(k, i) = std::norm(o.eigenvectors(k, i));
        s += o.participation(k, i);
      }
      if (s > 0.0) o.participation.col(i) /= s;
    }
  }
}

}  // namespace detail

namespace detail {

// The decomposition of A = D Ab D^{-1} from Ab's eigen-decomposition (eigenvectors D times Ab's).
template <int N>
[[nodiscard]] Status modal_of(const Eigen::Matrix<double, N, N>& Ab, const Eigen::Matrix<double, N, 1>& dscale,
                              Modal<N>& o) noexcept {
  Eigen::EigenSolver<Eigen::Matrix<double, N, N>> es(Ab, true);
  if (es.info() != Eigen::Success) return Status::NonFinite;
  const auto ev = es.eigenvalues();
  const typename Modal<N>::CMatrix V = dscale.template cast<std::complex<double>>().asDiagonal() * es.eigenvectors();
  std::array<int, N> idx{};
  for (int i = 0; i < N; ++i) idx[i] = i;
  std::sort(idx.begin(), idx.end(), [&](int a, int b) {
    if (ev[a].imag() != ev[b].imag()) return ev[a].imag() < ev[b].imag();
    return ev[a].real() < ev[b].real();
  });
  for (int k = 0; k < N; ++k) {
    o.eigenvalues[k] = ev[idx[k]];
    const auto col = V.col(idx[k]);
    const double n = col.norm();
    if (!(n > 0.0) || !std::isfinite(n)) return Status::NonFinite;  // a vector lost to under/overflow
    o.eigenvectors.col(k) = (col / n).eval();
  }
  fill_participation(o);
  fill_derived(o);
  fill_labels(o);
  if (!o.eigenvalues.allFinite() || !o.eigenvectors.allFinite() || !o.participation.allFinite())
    return Status::NonFinite;
  for (int k = 0; k < N; ++k)
    if (!(o.participation.col(k).sum() > 0.5)) return Status::NonFinite;  // each column sums to 1
  return Status::Ok;
}

}  // namespace detail

/// Modal decomposition of A. Eigenvalues are ordered by increasing imaginary part, then real
/// part (a deterministic order; use track() along a sweep). A is balanced first (a diagonal
/// similarity, detail::balance); if the scaling loses an eigenvector to underflow or overflow,
/// the unbalanced matrix is decomposed instead. Status NonFinite if A is not finite or neither
/// gives finite, normalizable results; `out` is untouched then.
template <int N>
[[nodiscard]] Status modal(const Eigen::Matrix<double, N, N>& A, Modal<N>& out) noexcept {
  if (!A.allFinite()) return Status::NonFinite;
  Eigen::Matrix<double, N, N> Ab = A;
  Eigen::Matrix<double, N, 1> dscale;
  detail::balance(Ab, dscale);
  Modal<N> o;
  Status s = detail::modal_of<N>(Ab, dscale, o);
  if (s != Status::Ok && !dscale.isOnes()) {
    o = Modal<N>{};
    s = detail::modal_of<N>(A, Eigen::Matrix<double, N, 1>::Ones(), o);
  }
  if (s != Status::Ok) return s;
  out = o;
  return Status::Ok;
}

/// Reorder `cur` (all its per-eigenvalue fields) so that eigenvalue i continues branch i of
/// `prev`. `pred` is the predicted eigenvalue of each branch (e.g. linear extrapolation of the
/// last two points; pass prev.eigenvalues when there is no history). The assignment minimises
/// sum_i [ (1 - |<v_prev_i, v_cur_j>|) + |pred_i - lambda_j| / (|pred_i| + |lambda_j| + 1e-12) ]
/// over all N! permutations (24 for N = 4).
template <int N>
void track(const Modal<N>& prev, const typename Modal<N>::CVector& pred, Modal<N>& cur) noexcept {
  Eigen::Matrix<double, N, N> cost;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) {
      const double c = std::abs(prev.eigenvectors.col(i).dot(cur.eigenvectors.col(j)));  // dot conjugates lhs
      const double d = std::abs(pred[i] - cur.eigenvalues[j]) /
                       (std::abs(pred[i]) + std::abs(cur.eigenvalues[j]) + 1e-12);
      cost(i, j) = (1.0 - c) + d;
    }
  std::array<int, N> perm{}, best{};
  for (int i = 0; i < N; ++i) perm[i] = best[i] = i;
  double best_cost = std::numeric_limits<double>::infinity();
  do {
    double s = 0.0;
    for (int i = 0; i < N; ++i) s += cost(i, perm[i]);
    if (s < best_cost) {
      best_cost = s;
      best = perm;
    }
  } while (std::next_permutation(perm.begin(), perm.end()));
  const Modal<N> c = cur;
  for (int i = 0; i < N; ++i) {
    const int j = best[i];
    cur.eigenvalues[i] = c.eigenvalues[j];
    cur.eigenvectors.col(i) = c.eigenvectors.col(j);
    cur.participation.col(i) = c.participation.col(j);
    cur.damping[i] = c.damping[j];
    cur.natural_frequency[i] = c.natural_frequency[j];
    cur.damped_frequency[i] = c.damped_frequency[j];
    cur.trailer_share[i] = c.trailer_share[j];
    cur.label[i] = c.label[j];
  }
}

/// Largest real part of the eigenvalues of A [1/s] (the stability margin: < 0 is stable).
template <int N>
[[nodiscard]] double spectral_abscissa(const Eigen::Matrix<double, N, N>& A) noexcept {
  Eigen::EigenSolver<Eigen::Matrix<double, N, N>> es(A, false);
  if (es.info() != Eigen::Success) return std::numeric_limits<double>::quiet_NaN();
  double m = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < N; ++i) m = std::max(m, es.eigenvalues()[i].real());
  return m;
}

}  // namespace hitchdyn
