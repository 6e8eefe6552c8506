// hitchdyn: the eigenvalues-only path of the sweeps, and the sweeps on threads.
//
//   poles(A, out)      the eigenvalues of A with their damping ratio and natural / damped frequency,
//                      as modal() gives them (same balancing, same eigensolver, same order, same
//                      formulas), without eigenvectors, participation factors or labels: the
//                      eigensolver runs without accumulating its transformations.
//   pole_sweep         poles of eq. (3) (N = 4) or of the bicycle model (N = 2) at every value of
//                      a sweep variable, untracked (each point in modal()'s order).
//   abscissa_grid      grid_sweep() without the trailer damping: the spectral abscissa (from poles())
//                      and optionally the critical speed at every node, found as stability_limit()
//                      finds it but with the Hurwitz test of its polynomial at each speed
//                      (critical_speed_hurwitz(), hurwitz.hpp; the eigenvalue test within rounding
//                      of the boundary).
//   parallel_ranges    [begin, end) in chunks handed out from a shared counter to up to `threads`
//                      threads, so that a costly region of a map (the critical speed costs more at
//                      some nodes than at others) does not leave one thread working alone. Every
//                      point is computed by the same code whatever the chunk, so the result is the
//                      same, bit for bit, for any number of threads.
//
// Outputs are caller-owned arrays; a point whose parameters are invalid gets its status and its
// outputs are left as they were (pole_sweep) or NaN (abscissa_grid), as in sweep.hpp.
#pragma once

#include <algorithm>
#include <array>
#include <atomic>
#include <complex>
#include <limits>
#include <system_error>
#include <thread>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "hitchdyn/detail/balance.hpp"
#include "hitchdyn/hurwitz.hpp"
#include "hitchdyn/modal.hpp"
#include "hitchdyn/sweep.hpp"

namespace hitchdyn {

/// The poles of an N x N state matrix: modal()'s eigenvalues, damping, natural and damped frequency.
template <int N>
struct Poles {
  typename Modal<N>::CVector eigenvalues{Modal<N>::CVector::Zero()};  ///< [1/s], modal()'s order
  typename Modal<N>::RVector damping{Modal<N>::RVector::Zero()};
  typename Modal<N>::RVector natural_frequency{Modal<N>::RVector::Zero()};  ///< [rad/s]
  typename Modal<N>::RVector damped_frequency{Modal<N>::RVector::Zero()};   ///< [rad/s]
};

/// The poles of A (see the file comment). NonFinite if A is not finite or the eigensolver fails;
/// `out` untouched then.
template <int N>
[[nodiscard]] Status poles(const Eigen::Matrix<double, N, N>& A, Poles<N>& out) noexcept {
  if (!A.allFinite()) return Status::NonFinite;
  Eigen::Matrix<double, N, N> Ab = A;
  Eigen::Matrix<double, N, 1> dscale;
  detail::balance(Ab, dscale);  // a similarity: the eigenvalues of A
  const Eigen::EigenSolver<Eigen::Matrix<double, N, N>> es(Ab, false);
  if (es.info() != Eigen::Success) return Status::NonFinite;
  const auto ev = es.eigenvalues();
  std::array<int, N> idx{};
  for (int i = 0; i < N; ++i) idx[i] = i;
  std::sort(idx.begin(), idx.end(), [&](int a, int b) {  // modal()'s order
    if (ev[a].imag() != ev[b].imag()) return ev[a].imag() < ev[b].imag();
    return ev[a].real() < ev[b].real();
  });
  Modal<N> m;  // only its eigenvalues and the fields detail::fill_derived computes from them
  for (int k = 0; k < N; ++k) m.eigenvalues[k] = ev[idx[k]];
  if (!m.eigenvalues.allFinite()) return Status::NonFinite;
  detail::fill_derived(m);
  out.eigenvalues = m.eigenvalues;
  out.damping = m.damping;
  out.natural_frequency = m.natural_frequency;
  out.damped_frequency = m.damped_frequency;
  return Status::Ok;
}

/// Runs f(b, e) over [begin, end) in chunks on up to `threads` threads (the caller's among them;
/// 0 or 1: all on the caller, in one call). Each thread takes the next chunk from a shared counter
/// until none is left: about 16 chunks per thread, so that the work evens out when the cost per point
/// varies across the range, at a cost of one atomic increment per chunk. If a thread cannot be had,
/// the threads that were started, the caller's included, take its chunks.
template <class F>
void parallel_ranges(int begin, int end, int threads, F&& f) noexcept {
  const int n = end - begin;
  const int workers = std::max(1, std::min({threads, n, 64}));
  if (workers <= 1) {
    if (n > 0) f(begin, end);
    return;
  }
  const int chunk = std::max(1, n / (16 * workers));
  std::atomic<long long> next{begin};  // long long: it passes `end` by up to a chunk per thread
  auto drain = [&f, &next, chunk, end]() noexcept {
    for (;;) {
      const long long b = next.fetch_add(chunk, std::memory_order_relaxed);
      if (b >= end) return;
      f(static_cast<int>(b), static_cast<int>(std::min<long long>(end, b + chunk)));
    }
  };
  std::array<std::thread, 64> pool;
  int started = 0;
  for (int w = 0; w + 1 < workers; ++w) {
    try {
      pool[static_cast<std::size_t>(w)] = std::thread(drain);
    } catch (...) {
      break;  // no thread: the others take its chunks
    }
    ++started;
  }
  drain();
  for (int w = 0; w < started; ++w) pool[static_cast<std::size_t>(w)].join();
}

/// Poles of eq. (3) (N = 4) or of the bicycle model (N = 2) at (p, u), with the parameter check.
template <int N>
[[nodiscard]] Status poles_at(const Params<>& p, double u, Poles<N>& out, Check* check = nullptr) noexcept {
  static_assert(N == 2 || N == 4, "the bicycle model (2) or the car-trailer model (4)");
  if constexpr (N == 4) {
    StateMatrix<> A;
    InputMatrix<> B;
    const Status s = linear_model(p, u, A, B, check);
    if (s != Status::Ok) return s;
    return poles(A, out);
  } else {
    Eigen::Matrix2d A, B;
    const Status s = bicycle_model(p, u, A, B, check);
    if (s != Status::Ok) return s;
    return poles(A, out);
  }
}

/// The poles of a sweep of `n` values of `var` from (base, u), on up to `threads` threads:
/// out[k], status[k] per point (each in modal()'s order, not tracked). The same poles as
/// modal_sweep(..., tracking = false) gives, without the eigenvectors.
template <int N>
void pole_sweep(const Params<>& base, double u, const Variable& var, const double* values, int n, Poles<N>* out,
                Status* status, int threads = 1) noexcept {
  parallel_ranges(0, n, threads, [&](int b, int e) noexcept {
    for (int k = b; k < e; ++k) {
      Params<> p = base;
      double uk = u;
      if (!apply(var, values[k], p, uk)) {
        status[k] = Status::InvalidArgument;
        continue;
      }
      Poles<N> m;
      const Status s = poles_at<N>(p, uk, m);
      status[k] = s;
      if (s == Status::Ok) out[k] = m;
    }
  });
}

/// grid_sweep() without the trailer damping, on up to `threads` threads: node (i, j) = values1[i],
/// values2[j] (row-major, n1 x n2): the spectral abscissa [1/s] (the largest real part of poles())
/// and, when crit != nullptr, the critical speed up to u_max [m/s] (stability_limit()'s speed, by
/// critical_speed_hurwitz(); inf when stable). A node with invalid parameters gets NaN and its status.
inline void abscissa_grid(const Params<>& base, double u, const Variable& var1, const double* values1, int n1,
                          const Variable& var2, const double* values2, int n2, double* abscissa, double* crit,
                          double u_max, Status* status, int threads = 1) noexcept {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  parallel_ranges(0, n1 * n2, threads, [&](int b, int e) noexcept {
    for (int k = b; k < e; ++k) {
      const int i = k / n2, j = k % n2;
      abscissa[k] = nan;
      if (crit != nullptr) crit[k] = nan;
      Params<> p = base;
      double uk = u;
      if (!apply(var1, values1[i], p, uk) || !apply(var2, values2[j], p, uk)) {
        status[k] = Status::InvalidArgument;
        continue;
      }
      Poles<4> m;
      Status s = poles_at<4>(p, uk, m);
      status[k] = s;
      if (s != Status::Ok) continue;
      double a = -std::numeric_limits<double>::infinity();
      for (int q = 0; q < 4; ++q) a = std::max(a, m.eigenvalues[q].real());
      abscissa[k] = a;
      if (crit != nullptr) {
        double speed = 0.0;
        bool found = false;
        s = critical_speed_hurwitz(p, u_max, speed, found);
        status[k] = s;
        if (s == Status::Ok) crit[k] = speed;
      }
    }
  });
}

}  // namespace hitchdyn
