// hitchdyn: the matrix exponential and zero-order-hold discretization, allocation-free, noexcept,
// with a Status (Eigen/Core and Eigen/LU only).
//
// Badly scaled input. A state matrix whose units differ by many orders of magnitude (a state in m
// next to one in um) has entries 1e8 apart that a change of units would make comparable. Scaling
// and squaring on such a matrix picks its number of squarings by the large entries, and its
// rounding errors, of the order eps times the norm, swamp the small entries of the result. expm
// therefore balances first: a diagonal similarity D^{-1} A D by powers of two (exact in floating
// point), e^A = D e^{D^{-1} A D} D^{-1}, so each entry of the result is as accurate as in the
// units that make the matrix balanced. c2d also scales each input column by a power of two (Bd is
// linear in B), so a badly scaled B drives neither the balancing nor the number of squarings.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include <Eigen/Core>
#include <Eigen/LU>

#include "hitchdyn/detail/balance.hpp"
#include "hitchdyn/detail/mat.hpp"
#include "hitchdyn/status.hpp"

namespace hitchdyn {

namespace detail {

/// The binary exponent of a finite nonzero normal x, floor(log2 |x|), from its bits (no libm call);
/// a subnormal or zero gives -1023.
inline int binary_exponent(double x) noexcept {
  std::uint64_t bits = 0;
  std::memcpy(&bits, &x, sizeof bits);
  return static_cast<int>((bits >> 52) & 0x7ffu) - 1023;
}

/// 2^e for -1022 <= e <= 1023, exactly, from its bits.
inline double pow2(int e) noexcept {
  const std::uint64_t bits = static_cast<std::uint64_t>(e + 1023) << 52;
  double x = 0;
  std::memcpy(&x, &bits, sizeof x);
  return x;
}

/// The largest number of squarings expm accepts: 2^s stays far below the largest finite T.
template <typename T>
constexpr int max_squarings() noexcept {
  return std::numeric_limits<T>::max_exponent - 24;
}

/// e^A by scaling and squaring with a [6/6] Pade approximant, for a finite square A (balanced by
/// the caller). The scaling 2^-s brings min(||A||_1, ||A||_inf) to at most 0.5, where the [6/6]
/// approximant's backward error is below the unit roundoff (Higham 2005, theta_6 = 0.54). A norm
/// that needs more than max_squarings<T>() squarings, or that overflows although every entry is
/// finite, is refused (InvalidArgument) before any conversion of it to an integer.
template <typename T, int N, int MaxN>
Status pade_expm(const Mat<T, N, N, MaxN, MaxN>& A, Mat<T, N, N, MaxN, MaxN>& E) noexcept {
  using Mt = Mat<T, N, N, MaxN, MaxN>;
  const Eigen::Index n = A.rows();
  const T norm1 = A.cwiseAbs().colwise().sum().maxCoeff();
  const T norm_inf = A.cwiseAbs().rowwise().sum().maxCoeff();
  const T nrm = std::min(norm1, norm_inf);  // +inf when a row and a column sum overflow
  int s = 0;
  if (!(nrm <= T(0.5))) {
    const double e = std::ceil(std::log2(double(nrm) / 0.5));  // +inf or NaN for an overflowed norm
    if (!(e <= double(max_squarings<T>()))) return Status::InvalidArgument;
    s = std::max(0, static_cast<int>(e));
  }
  const Mt As = A / std::ldexp(T(1), s);
  const T c[7] = {T(1), T(0.5), T(5.0 / 44.0), T(1.0 / 66.0), T(1.0 / 792.0), T(1.0 / 15840.0), T(1.0 / 665280.0)};
  const Mt I = Mt::Identity(n, n);
  const Mt A2 = As * As;
  const Mt A4 = A2 * A2;
  const Mt A6 = A4 * A2;
  const Mt U = As * (c[1] * I + c[3] * A2 + c[5] * A4);
  const Mt V = c[0] * I + c[2] * A2 + c[4] * A4 + c[6] * A6;
  Eigen::PartialPivLU<Mt> lu(n);
  lu.compute(V - U);
  Mt R = lu.solve(V + U);
  for (int k = 0; k < s; ++k) R = (R * R).eval();
  if (!R.allFinite()) return Status::NonFinite;
  E = R;
  return Status::Ok;
}

}  // namespace detail

/// Matrix exponential: balancing by a diagonal similarity with powers of two, then scaling and
/// squaring with a [6/6] Pade approximant (allocation-free, fixed or bounded size). Status:
/// InvalidArgument (empty, not square, not finite, or a norm beyond 2^max_squarings even balanced),
/// NonFinite (the result overflows). E is untouched on failure.
template <typename T, int N, int MaxN = N>
[[nodiscard]] Status expm(const detail::Mat<T, N, N, MaxN, MaxN>& A, detail::Mat<T, N, N, MaxN, MaxN>& E) noexcept {
  using Mt = detail::Mat<T, N, N, MaxN, MaxN>;
  const Eigen::Index n = A.rows();
  if (n < 1 || A.cols() != n || !A.allFinite()) return Status::InvalidArgument;
  Mt Ab = A;
  detail::Mat<T, N, 1, MaxN, 1> d(n);
  detail::balance(Ab, d);
  // the exponents of D (powers of two); a factor that left the exponent range: no balancing
  Eigen::Matrix<int, N, 1, 0, MaxN, 1> ex(n);
  bool balanced = true;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!std::isfinite(d[i]) || !(d[i] > T(0))) { balanced = false; break; }
    ex[i] = std::ilogb(d[i]);
  }
  // the similarity is exact only while no entry of D^-1 A D leaves the normal range: undone, it must
  // give A back to the bit, else (an entry pushed into subnormals lost its bits) no balancing
  for (Eigen::Index j = 0; j < n && balanced; ++j)
    for (Eigen::Index i = 0; i < n; ++i)
      if (!(std::ldexp(Ab(i, j), ex[i] - ex[j]) == A(i, j))) { balanced = false; break; }
  // and only with factors within 2^900 of each other: undoing them multiplies an entry of e^(D^-1 A D)
  // by up to 2^(ex_i - ex_j), and the absolute rounding of a result that was computed among
  // subnormals (up to 2^-1075) must stay far below eps there
  if (balanced && ex.maxCoeff() - ex.minCoeff() > 900) balanced = false;
  if (!balanced) {
    Ab = A;
    ex.setZero();
  }
  Mt Eb(n, n);
  const Status s = detail::pade_expm<T, N, MaxN>(Ab, Eb);
  if (s != Status::Ok) return s;
  // E = D Eb D^{-1}: entry (i, j) times 2^(ex_i - ex_j), exact unless it leaves the range
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = 0; i < n; ++i) Eb(i, j) = std::ldexp(Eb(i, j), ex[i] - ex[j]);
  if (!Eb.allFinite()) return Status::NonFinite;
  E = Eb;
  return Status::Ok;
}

/// Zero-order-hold discretization: Ad = e^{A Ts}, Bd = int_0^Ts e^{A t} dt B, from the exponential
/// of [[A, B], [0, 0]] Ts (exact for any A, singular or not). Each column of B enters scaled by a
/// power of two that brings its largest entry to that of A Ts (to 1 when A is zero, to 2^-400 when
/// A Ts is smaller than that), undone
/// exactly on Bd. Status: InvalidArgument (sizes, n or m below 1; A, B or A Ts, B Ts not finite; as expm),
/// InvalidTimeStep (Ts not finite or <= 0), NonFinite (the result overflows). Ad and Bd are
/// untouched on failure.
template <typename T, int N, int M, int MaxN = N, int MaxM = M>
[[nodiscard]] Status c2d(const detail::Mat<T, N, N, MaxN, MaxN>& A, const detail::Mat<T, N, M, MaxN, MaxM>& B, T Ts,
                         detail::Mat<T, N, N, MaxN, MaxN>& Ad, detail::Mat<T, N, M, MaxN, MaxM>& Bd) noexcept {
  constexpr int NM = detail::plus(N, M);
  constexpr int MaxNM = detail::plus(MaxN, MaxM);
  const Eigen::Index n = A.rows(), m = B.cols();
  if (n < 1 || m < 1 || A.cols() != n || B.rows() != n) return Status::InvalidArgument;
  if (!std::isfinite(Ts) || !(Ts > T(0))) return Status::InvalidTimeStep;
  if (!A.allFinite() || !B.allFinite()) return Status::InvalidArgument;
  detail::Mat<T, NM, NM, MaxNM, MaxNM> Mx(n + m, n + m), E(n + m, n + m);
  Mx.setZero();
  Mx.topLeftCorner(n, n) = A * Ts;
  const T a_max = Mx.topLeftCorner(n, n).cwiseAbs().maxCoeff();
  // (A Ts far below 1, down to subnormal: B brought to 2^-400 at the least, so that B Ts's entries stay
  // normal numbers and keep their bits; at that size B drives no squaring either)
  const int a_exp = (std::isfinite(a_max) && a_max > T(0)) ? std::max(std::ilogb(a_max), -400) : 0;
  Eigen::Matrix<int, M, 1, 0, MaxM, 1> col_exp(m);
  for (Eigen::Index j = 0; j < m; ++j) {
    const T b_max = B.col(j).cwiseAbs().maxCoeff() * Ts;
    col_exp[j] = (std::isfinite(b_max) && b_max > T(0)) ? std::ilogb(b_max) - a_exp : 0;
    for (Eigen::Index i = 0; i < n; ++i) Mx(i, n + j) = std::ldexp(B(i, j) * Ts, -col_exp[j]);
  }
  const Status s = expm<T, NM, MaxNM>(Mx, E);
  if (s != Status::Ok) return s;
  detail::Mat<T, N, M, MaxN, MaxM> Bo(n, m);
  for (Eigen::Index j = 0; j < m; ++j)
    for (Eigen::Index i = 0; i < n; ++i) Bo(i, j) = std::ldexp(E(i, n + j), col_exp[j]);
  if (!Bo.allFinite()) return Status::NonFinite;
  Ad = E.topLeftCorner(n, n);
  Bd = Bo;
  return Status::Ok;
}

namespace detail {

/// 1 / k! for k = 0..20 (each the double nearest, or within one rounding of it).
inline constexpr double kInvFactorial[21] = {
    1.0, 1.0, 1.0 / 2, 1.0 / 6, 1.0 / 24, 1.0 / 120, 1.0 / 720, 1.0 / 5040, 1.0 / 40320, 1.0 / 362880,
    1.0 / 3628800, 1.0 / 39916800, 1.0 / 479001600, 1.0 / 6227020800.0, 1.0 / 87178291200.0,
    1.0 / 1307674368000.0, 1.0 / 20922789888000.0, 1.0 / 355687428096000.0, 1.0 / 6402373705728000.0,
    1.0 / 121645100408832000.0, 1.0 / 2432902008176640000.0};

/// The largest bound on the eigenvalues of A Ts for which c2d_2x1() takes its closed form.
inline constexpr double kClosedFormRadius = 0.5;

/// The closed form of c2d_2x1() for X = A Ts with eigenvalues l1, l2 (real or a complex pair):
/// by Cayley-Hamilton X^n = h_{n-1} X - det(X) h_{n-2} I, where h_j = sum_{i=0}^{j} l1^i l2^(j-i)
/// are real, h_{-1} = 0, h_0 = 1, h_j = tr(X) h_{j-1} - det(X) h_{j-2}, so
///     e^X          = a1 X + (1 - det(X) b2) I,     a1 = sum_j h_j / (j + 1)!  (= exp[l1, l2])
///     int_0^1 e^{X s} ds = b2 X + (1 - det(X) b3) I,     b2 = sum_j h_j / (j + 2)!,  b3 = sum_j h_j / (j + 3)!
/// and Bd = Ts int_0^1 e^{X s} ds b. Nothing divides by l1 - l2 or by an eigenvalue: a double or
/// nearly double eigenvalue, a zero one, and a real or a complex pair take the same steps, and no
/// coefficient cancels as ||X|| goes to 0 (a1 -> 1, b2 -> 1/2, b3 -> 1/6).
///
/// Region and bound. r = |tr X| / 2 + sqrt(((x11 - x22) / 2)^2 + |x12 x21|) bounds |l1| and |l2|
/// and is invariant under the diagonal similarities that balance X. For r <= kClosedFormRadius,
/// |h_j| <= (j + 1) r^j, so the tail of a1 after the term j = J is at most
/// sum_{j > J} r^j / j! <= 2 r^(J+1) / (J+1)!; the sums stop at the first J where that is below
/// eps / 128 (J <= 16). a1 >= e^-r sin(r) / r > 0.57 and b2, b3 > 0.2 there, so each coefficient
/// carries a relative error of a few eps (the rounding of the recurrence, whose error grows at most
/// like (j + 1) r^j, sums to below 5 eps). Each entry then has the error of a few roundings of its
/// own terms: |dAd_ij| <= c eps (|a1 x_ij| + [i = j] (1 + |det X| b2)), |dBd_i| <= c eps Ts (|1 - det X
/// b3| |b_i| + b2 sum_j |x_ij b_j|), with c below 16 (tests/cpp/test_control.cpp checks it against
/// c2d in long double), entry by entry in whatever units the state is in. false (outputs
/// untouched): outside the region, or a result that is not finite; the caller takes another path.
/// A, b and Ts are finite and Ts > 0 (the caller checks).
template <typename T>
bool c2d_2x1_closed_form(const Eigen::Matrix<T, 2, 2>& A, const Eigen::Matrix<T, 2, 1>& b, T Ts,
                         Eigen::Matrix<T, 2, 2>& Ad, Eigen::Matrix<T, 2, 1>& Bd) noexcept {
  const T x11 = A(0, 0) * Ts, x12 = A(0, 1) * Ts, x21 = A(1, 0) * Ts, x22 = A(1, 1) * Ts;
  const T tr = x11 + x22;
  const T hd = (x11 - x22) * T(0.5);
  const T p = x12 * x21;
  const T r = std::abs(tr) * T(0.5) + std::sqrt(hd * hd + std::abs(p));
  if (!(r <= T(kClosedFormRadius))) return false;  // also a NaN or an overflowed product
  const T det = x11 * x22 - p;
  const T tol = std::numeric_limits<T>::epsilon() / T(256);  // 2 r^(J+1)/(J+1)! <= eps / 128
  // j = 0: h_0 = 1
  T a1 = T(1), b2 = T(kInvFactorial[2]), b3 = T(kInvFactorial[3]);
  T h_prev = T(1), h = tr;  // h_{j-1}, h_j for j = 1
  T t = r;                  // r^j / j! for j = 1
  for (int j = 1; j <= 16; ++j) {
    a1 += h * T(kInvFactorial[j + 1]);
    b2 += h * T(kInvFactorial[j + 2]);
    b3 += h * T(kInvFactorial[j + 3]);
    t *= r * T(1.0 / double(j + 1));  // r^(j+1) / (j+1)!
    if (t <= tol) break;
    const T h_next = tr * h - det * h_prev;
    h_prev = h;
    h = h_next;
  }
  const T c0 = T(1) - det * b2;
  const T g0 = T(1) - det * b3;
  Eigen::Matrix<T, 2, 2> Ao;
  Ao << c0 + a1 * x11, a1 * x12, a1 * x21, c0 + a1 * x22;
  const Eigen::Matrix<T, 2, 1> Bo(Ts * (g0 * b[0] + b2 * (x11 * b[0] + x12 * b[1])),
                                  Ts * (g0 * b[1] + b2 * (x21 * b[0] + x22 * b[1])));
  if (!Ao.allFinite() || !Bo.allFinite()) return false;
  Ad = Ao;
  Bd = Bo;
  return true;
}

/// The zero-order hold of c2d_2x1() outside the region of its closed form: the same Ad = e^{A Ts},
/// Bd = int_0^Ts e^{A t} dt b as c2d(), by a short path for the case that needs no general
/// machinery, else by c2d() itself.
///
/// The short path: the 2 x 2 balancing D = diag(1, 2^k) (one exponent, |k| <= 200, so D^{-1} A D and
/// its undoing are exact), then A' Ts scaled by 2^-s to theta = ||A' h||_inf <= 1/2 (s <= 8), then
/// F = sum_{j=0}^{14} (A' h)^j / (j + 1)! by Horner, E = I + A' h F (the Taylor polynomial of degree
/// 15 of e^{A' h}), Bd' = h F b', and s doublings E <- E^2, Bd' <- Bd' + E Bd'. The truncation of
/// either series is below theta^16 / 16! < 2.3e-18 (relative to ||E|| >= e^-theta >= 0.6: below
/// 4e-18, a thirtieth of the double unit roundoff), so the result carries the rounding of the
/// Horner steps and of at most 8 doublings, as scaling and squaring does. A system outside that
/// region (||A Ts|| above 2^7 after balancing, off-diagonal entries more than 2^400 apart or a
/// balancing that would not be exact, input not finite) goes to c2d(). Status and untouched outputs as c2d().
template <typename T>
[[nodiscard]] Status c2d_2x1_taylor(const Eigen::Matrix<T, 2, 2>& A, const Eigen::Matrix<T, 2, 1>& b, T Ts,
                             Eigen::Matrix<T, 2, 2>& Ad, Eigen::Matrix<T, 2, 1>& Bd) noexcept {
  const bool finite = A.allFinite() && b.allFinite() && std::isfinite(Ts) && Ts > T(0);
  int k = 0;
  if (finite && A(0, 1) != T(0) && A(1, 0) != T(0)) {
    // |a12| 2^k = |a21| 2^-k, rounded: k = (e21 - e12) / 2 (any k gives an exact similarity while it
    // is checked below; this one balances)
    k = (detail::binary_exponent(double(A(1, 0))) - detail::binary_exponent(double(A(0, 1)))) / 2;
  }
  k = std::min(std::max(k, -201), 201);
  // 2^k and 2^-k, exact (a float makes 2^201 infinite, and the balancing is then refused below)
  const T s = T(detail::pow2(k)), si = T(detail::pow2(-k));
  using M2 = Eigen::Matrix<T, 2, 2>;
  using V2 = Eigen::Matrix<T, 2, 1>;
  M2 X;
  X << A(0, 0) * Ts, (A(0, 1) * s) * Ts, (A(1, 0) * si) * Ts, A(1, 1) * Ts;
  const T theta = std::max(std::abs(X(0, 0)) + std::abs(X(0, 1)), std::abs(X(1, 0)) + std::abs(X(1, 1)));
  // the balancing is kept only where it is exact: undone, it gives A and b back to the bit
  const bool exact = finite && k <= 200 && k >= -200 && (A(0, 1) * s) * si == A(0, 1) &&
                     (A(1, 0) * si) * s == A(1, 0) && (b[1] * si) * s == b[1];
  if (!exact || !(theta <= T(128))) {
    detail::Mat<T, 2, 2, 2, 2> Ao = A, Ado;
    detail::Mat<T, 2, 1, 2, 1> bo = b, Bdo;
    const Status st = c2d<T, 2, 1>(Ao, bo, Ts, Ado, Bdo);
    if (st != Status::Ok) return st;
    Ad = Ado;
    Bd = Bdo;
    return Status::Ok;
  }
  int sq = 0;
  T h = Ts, th = theta;
  while (th > T(0.5)) {
    th *= T(0.5);
    h *= T(0.5);
    ++sq;
  }
  X *= T(detail::pow2(-sq));
  // the terms 1 / (j + 1)! for j = 0..14 from kInvFactorial
  M2 F = M2::Identity() * T(kInvFactorial[15]);
  for (int j = 13; j >= 0; --j) {
    M2 P = X * F;
    P(0, 0) += T(kInvFactorial[j + 1]);
    P(1, 1) += T(kInvFactorial[j + 1]);
    F = P;
  }
  M2 E = X * F;
  E(0, 0) += T(1);
  E(1, 1) += T(1);
  V2 bb(b[0], b[1] * si);
  V2 G = h * (F * bb);
  for (int i = 0; i < sq; ++i) {
    G += E * G;
    E = E * E;
  }
  M2 Ao;
  Ao << E(0, 0), E(0, 1) * si, E(1, 0) * s, E(1, 1);
  const V2 Bo(G[0], G[1] * s);
  if (!Ao.allFinite() || !Bo.allFinite()) return Status::NonFinite;
  Ad = Ao;
  Bd = Bo;
  return Status::Ok;
}

}  // namespace detail

/// Zero-order hold of a 2-state, 1-input system (the controller's reference vehicle at a new speed):
/// the same Ad = e^{A Ts}, Bd = int_0^Ts e^{A t} dt b as c2d(). Where the eigenvalues of A Ts lie
/// within kClosedFormRadius (the bound r of detail::c2d_2x1_closed_form; r grows as Ts / u for the
/// controller's reference vehicle, which the nominal car keeps inside at the default Ts = 1 ms from
/// kMinSpeed up, at 5 ms from 2.4 m/s, at 10 ms from 4.7 m/s), by the closed form
/// e^{A Ts} = a1 A Ts + (1 - det(A Ts) b2) I with its integral, whose scalar coefficients are short
/// series in tr(A Ts) and det(A Ts) (see there for the bound); elsewhere by detail::c2d_2x1_taylor
/// (a Taylor series with squarings, or c2d() itself). Status: InvalidArgument (A or b not finite),
/// InvalidTimeStep (Ts not finite or <= 0), NonFinite (the result overflows); Ad and Bd are
/// untouched on failure.
template <typename T>
[[nodiscard]] Status c2d_2x1(const Eigen::Matrix<T, 2, 2>& A, const Eigen::Matrix<T, 2, 1>& b, T Ts,
                             Eigen::Matrix<T, 2, 2>& Ad, Eigen::Matrix<T, 2, 1>& Bd) noexcept {
  if (A.allFinite() && b.allFinite() && std::isfinite(Ts) && Ts > T(0) &&
      detail::c2d_2x1_closed_form<T>(A, b, Ts, Ad, Bd))
    return Status::Ok;
  return detail::c2d_2x1_taylor<T>(A, b, Ts, Ad, Bd);
}

}  // namespace hitchdyn
