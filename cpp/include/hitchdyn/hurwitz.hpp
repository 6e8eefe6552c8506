// hitchdyn: the critical speed of eq. (3) from the Hurwitz test of its characteristic polynomial.
//
//   HurwitzSpeedTest    the stability of (3) at any speed from the characteristic polynomial of
//                       A(u), set up once per parameter set: a few dozen flops a speed instead of
//                       a 4 x 4 eigenvalue problem, with a rounding bound, "uncertain" within it.
//   critical_speed_hurwitz, stability_limit_hurwitz
//                       stability_limit() with that test: the same speed grid, the same bisection
//                       and (but for the eigensolver's own rounding at the boundary) the same
//                       result; at a speed where the test is uncertain (within its rounding bound
//                       of the boundary, or not finite) the eigenvalue test of stability_limit()
//                       decides.
//
// The polynomial. A(u) of eq. (3) is M4^-1 K4(u), M4 = diag(M, 1), K4 = [K(u), E(:, 2); 0 0 1 0],
// M and E of (A1) independent of u and K(u) = K0 / u + K1 u, K1 only in the column of r (the
// terms of the forward speed times the yaw rate). The eigenvalues of u A(u) are u times those of
// A(u) (u > 0: the same stability), and det(s I - u A(u)) = det(s M4 - C(u)) / det M with the
// pencil C(u) = u K4(u) = [K0 + u^2 K1, u E(:, 2); 0 0 u 0]. Expanding along its last row,
// [0, 0, -u, s], with D the 3 x 3 determinant, w = u^2 and the columns c_j = s M(:, j) - K0(:, j)
// (j = 0, 2), c1 = s M(:, 1) - K0(:, 1) - w K1(:, 1):
//     det(s M4 - C) = s D(c0, c1, c2) - w D(c0, c1, E(:, 2)),
// and by linearity in each column (detail::pencil_coefficients), a polynomial
// q4 s^4 + q3 s^3 + q2 s^2 + q1 s + q0 whose q_j are polynomials of degree <= 2 in
// w, q4 = det M. Their coefficients come once per parameter set from 18 3 x 3 determinants of
// the columns of M, K0, K1 and E, in long double; a speed then costs 8 multiply-adds, without a
// division and without M^-1.
//
// The Hurwitz test of a quartic s^4 + a1 s^3 + a2 s^2 + a3 s + a4, from the Routh array:
//     s^4 | 1                              a2    a4
//     s^3 | a1                             a3
//     s^2 | b1 = (a1 a2 - a3) / a1         a4
//     s^1 | d1 = (b1 a3 - a1 a4) / b1
//     s^0 | a4
// All roots are in the open left half plane iff the first column has no sign change, i.e. (the
// leading 1 being positive) a1 > 0, b1 > 0, d1 > 0, a4 > 0. Given a1 > 0 and b1 > 0, d1 > 0 iff
// b1 a3 > a1 a4, and multiplying by a1 > 0: (a1 a2 - a3) a3 > a1^2 a4, i.e.
//     H = a1 a2 a3 - a3^2 - a1^2 a4 > 0.
// So Routh implies a1 > 0, a4 > 0, H > 0 and a3 > 0 (b1 a3 > a1 a4 > 0 with b1 > 0). Conversely,
// from a1 > 0, a3 > 0, a4 > 0 and H > 0: a3 (a1 a2 - a3) = H + a1^2 a4 > 0, so a1 a2 - a3 > 0 and
// b1 > 0; then d1 = H / (a1 b1) > 0. Hence: stable iff a1 > 0, a3 > 0, a4 > 0 and H > 0 (a2 > 0
// follows). Unstable (spectral abscissa >= 0) otherwise; a real pole crossing zero is a4 = 0 (the
// static-stability limit), a complex pair crossing the imaginary axis H = 0. With a_k =
// q_(4-k) / q4 and q4 > 0 (the polynomial times -1 if det M < 0): q3, q1, q0 > 0 and
// H q4^3 = q3 q2 q1 - q4 q1^2 - q3^2 q0 > 0.
//
// Rounding. Each coefficient of q_j is a sum of products of entries of M, K0, K1 and E; the same
// sums with every entry replaced by the magnitudes of its terms and every sign by + (m, a
// permanent instead of a determinant) bound each term. The long double coefficient is within
// 512 long-double units of m of the exact one (of the parameters as given: far more than the
// roughly 30 units of its operations); rounded to double and evaluated by Horner at w (rounded),
// q_j(u) is within e_j(w) = sum (512 u_L m + 16 u |q|) w^i of the exact q_j(u). e_j is a
// polynomial of nonnegative coefficients, increasing in u: its value at the highest speed of a
// block of the grid bounds the block. H is then within the propagated bound of the products
// (each |xyz - XYZ| <= ex (|y| + ey)(|z| + ez) + |x| ey (|z| + ez) + |x| |y| ez) plus its own
// rounding. A sign within its bound is uncertain, and the eigenvalue test decides; so a certain
// verdict is that of eq. (3) with the parameters as given, and the two tests differ only where
// the eigenvalue test's own rounding (of A(u) and of the eigensolver) decides the sign of a
// spectral abscissa within rounding of zero.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Core>
#include <Eigen/LU>

#include "hitchdyn/models.hpp"
#include "hitchdyn/params.hpp"
#include "hitchdyn/status.hpp"
#include "hitchdyn/sweep.hpp"

namespace hitchdyn {

namespace detail {

/// K(u) of paper_matrices() at C = 1 (the linear model) split by its speed dependence:
/// K(u) = K0 / u + K1 u, with K0m the magnitudes of the terms of K0 (each entry the sum of the
/// absolute values of its terms: a bound on the rounding of the entry as paper_matrices forms it).
template <typename T>
void linear_stiffness_parts(const Params<T>& p, Eigen::Matrix<T, 3, 3>& K0, Eigen::Matrix<T, 3, 3>& K0m,
                            Eigen::Matrix<T, 3, 3>& K1) noexcept {
  using std::abs;
  const T l2 = p.l2();
  const T m2a2 = p.m2 * p.a2;
  K0(0, 0) = -(p.Cf + p.Cr + p.Ct);
  K0m(0, 0) = p.Cf + p.Cr + p.Ct;
  K0(0, 1) = -p.a1 * p.Cf + p.b1 * p.Cr + (p.c + l2) * p.Ct;
  K0m(0, 1) = abs(p.a1 * p.Cf) + abs(p.b1 * p.Cr) + (abs(p.c) + abs(p.a2) + abs(p.b2)) * abs(p.Ct);
  K0(0, 2) = l2 * p.Ct;
  K0m(0, 2) = (abs(p.a2) + abs(p.b2)) * abs(p.Ct);
  K0(1, 0) = -(p.a1 + p.c) * p.Cf + (p.b1 - p.c) * p.Cr;
  K0m(1, 0) = (abs(p.a1) + abs(p.c)) * abs(p.Cf) + (abs(p.b1) + abs(p.c)) * abs(p.Cr);
  K0(1, 1) = -p.a1 * (p.a1 + p.c) * p.Cf + p.b1 * (p.c - p.b1) * p.Cr;
  K0m(1, 1) = abs(p.a1) * (abs(p.a1) + abs(p.c)) * abs(p.Cf) + abs(p.b1) * (abs(p.c) + abs(p.b1)) * abs(p.Cr);
  K0(1, 2) = T(0);
  K0m(1, 2) = T(0);
  K0(2, 0) = l2 * p.Ct;
  K0m(2, 0) = K0m(0, 2);
  K0(2, 1) = -l2 * (p.c + l2) * p.Ct;
  K0m(2, 1) = (abs(p.a2) + abs(p.b2)) * (abs(p.c) + abs(p.a2) + abs(p.b2)) * abs(p.Ct);
  K0(2, 2) = -l2 * l2 * p.Ct;
  K0m(2, 2) = (abs(p.a2) + abs(p.b2)) * (abs(p.a2) + abs(p.b2)) * abs(p.Ct);
  K1.setZero();
  K1(0, 1) = -(p.m1 + p.m2);
  K1(1, 1) = -p.m1 * p.c;
  K1(2, 1) = m2a2;
}

/// det[a b c] of three columns; Magnitudes = true: the permanent (every sign +), for columns of
/// magnitudes (the sum of the magnitudes of the determinant's terms).
template <bool Magnitudes, typename V>
auto det3(const V& a, const V& b, const V& c) noexcept {
  if constexpr (Magnitudes)
    return a(0) * (b(1) * c(2) + b(2) * c(1)) + a(1) * (b(0) * c(2) + b(2) * c(0)) + a(2) * (b(0) * c(1) + b(1) * c(0));
  else
    return a(0) * (b(1) * c(2) - b(2) * c(1)) - a(1) * (b(0) * c(2) - b(2) * c(0)) + a(2) * (b(0) * c(1) - b(1) * c(0));
}

/// The coefficients q[i][j] of s^i w^j (w = u^2) of det(s M4 - C(u)) (see the file comment) from
/// the columns x_j = M(:, j), y_j = -K0(:, j), k = -K1(:, 1) and e = E(:, 2), by multilinearity:
///     det = s (D(c0, c1, c2) + w D(c0, k, c2)) - w (D(c0, c1, e) + w D(c0, k, e)),  c_j = s x_j + y_j.
/// Magnitudes = true: the same with the columns' magnitudes, every sign +.
template <bool Magnitudes, typename V, typename L>
void pencil_coefficients(const V (&x)[3], const V (&y)[3], const V& k, const V& e, L (&q)[5][3]) noexcept {
  for (auto& r : q)
    for (L& v : r) v = L(0);
  const L sg = Magnitudes ? L(1) : L(-1);
  for (int i0 = 0; i0 < 2; ++i0) {
    const V& c0 = i0 ? x[0] : y[0];
    for (int i2 = 0; i2 < 2; ++i2) {
      const V& c2 = i2 ? x[2] : y[2];
      for (int i1 = 0; i1 < 2; ++i1) q[1 + i0 + i1 + i2][0] += det3<Magnitudes>(c0, i1 ? x[1] : y[1], c2);
      q[1 + i0 + i2][1] += det3<Magnitudes>(c0, k, c2);
    }
    for (int i1 = 0; i1 < 2; ++i1) q[i0 + i1][1] += sg * det3<Magnitudes>(c0, i1 ? x[1] : y[1], e);
    q[i0][2] += sg * det3<Magnitudes>(c0, k, e);
  }
}

/// Horner's value of c[0] + c[1] w + c[2] w^2.
inline double horner2(const std::array<double, 3>& c, double w) noexcept { return (c[2] * w + c[1]) * w + c[0]; }

}  // namespace detail

/// The Hurwitz test of eq. (3) at any speed for one parameter set (see the file comment).
class HurwitzSpeedTest {
 public:
  /// Sets the test up for a parameter set validated before (validate()). NonFinite when the
  /// coefficients are not finite, not of the degrees of the file comment, or the sign of det M is
  /// not certain: the test is then unusable (the eigenvalue test remains).
  [[nodiscard]] Status init(const Params<>& p) noexcept {
    using L = long double;
    using std::abs;
    ready_ = false;
    const Params<L> pl = p.cast<L>();
    Eigen::Matrix<L, 3, 3> M, Ku, Ec, K0, K0m, K1;
    detail::paper_matrices(pl, L(1), L(1), M, Ku, Ec);
    detail::linear_stiffness_parts(pl, K0, K0m, K1);
    // one power of 2 for every matrix, so that their largest entry is about 1: exact, and every
    // coefficient (a sum of products of three entries, one per column) scales by its cube, so the
    // roots and the signs are the same; it keeps the coefficients and their products in range
    // where the set's masses and stiffnesses are far from 1 (where long double is double, the
    // coefficients themselves would underflow)
    {
      const L big = std::max({M.cwiseAbs().maxCoeff(), K0.cwiseAbs().maxCoeff(), K0m.cwiseAbs().maxCoeff(),
                              K1.cwiseAbs().maxCoeff(), Ec.cwiseAbs().maxCoeff()});
      if (!(big > L(0)) || !std::isfinite(big)) return Status::NonFinite;
      const L c = std::ldexp(L(1), -std::ilogb(big));
      M *= c;
      K0 *= c;
      K0m *= c;
      K1 *= c;
      Ec *= c;
    }
    using V = Eigen::Matrix<L, 3, 1>;
    const V x[3] = {M.col(0), M.col(1), M.col(2)}, y[3] = {-K0.col(0), -K0.col(1), -K0.col(2)};
    const V xm[3] = {M.col(0).cwiseAbs(), M.col(1).cwiseAbs(), M.col(2).cwiseAbs()};
    const V ym[3] = {K0m.col(0), K0m.col(1), K0m.col(2)};
    L q[5][3], qm[5][3];
    detail::pencil_coefficients<false>(x, y, V(-K1.col(1)), V(Ec.col(2)), q);
    detail::pencil_coefficients<true>(xm, ym, V(K1.col(1).cwiseAbs()), V(Ec.col(2).cwiseAbs()), qm);
    // the polynomial over a power of 2 near its leading coefficient (exact; the same roots)
    if (!(std::abs(q[4][0]) > L(0)) || !std::isfinite(q[4][0])) return Status::NonFinite;
    {
      const L c = std::ldexp(L(1), -std::ilogb(q[4][0]));
      for (int i = 0; i <= 4; ++i)
        for (int j = 0; j <= 2; ++j) {
          q[i][j] *= c;
          qm[i][j] *= c;
        }
    }
    // the bound of each coefficient in double: the long double computation (gl of its terms'
    // magnitudes), its rounding to double, and Horner's rounding at any w = u^2, w rounded
    // (Higham's gamma_4 of the magnitudes of the terms, and 2 units a power of w): gl m + 16 ud |q|
    const double ud = 0.5 * std::numeric_limits<double>::epsilon();
    const L gl = L(512) * L(0.5) * std::numeric_limits<L>::epsilon();
    bool ok = true;
    for (int i = 0; i <= 4; ++i)
      for (int j = 0; j <= 2; ++j) {
        const L v = q[i][j], m = qm[i][j];
        ok = ok && std::isfinite(double(v)) && std::isfinite(double(m)) && double(m) < 1e300;
        const double vd = double(v);
        const double w = (double(gl * m) + 16.0 * ud * std::abs(vd)) * (1.0 + 64.0 * ud);
        if (i < 4) {
          q_[std::size_t(i)][std::size_t(j)] = vd;
          w_[std::size_t(i)][std::size_t(j)] = w;
        } else if (j == 0) {
          q4_ = vd;
          e4_ = w;
        }
      }
    if (!ok || !(std::abs(q4_) > e4_)) return Status::NonFinite;
    if (q4_ < 0.0)  // the conditions below are for q4 > 0: the polynomial times -1
      for (auto& row : q_)
        for (double& coef : row) coef = -coef;
    q4_ = std::abs(q4_);
    ready_ = true;
    return Status::Ok;
  }

  bool ready() const noexcept { return ready_; }

  /// The bounds of the coefficients at u (nonnegative polynomials: increasing in u > 0, so a
  /// bound at u is a bound at every lower speed).
  std::array<double, 4> bounds(double u) const noexcept {
    const double w = u * u;
    return {detail::horner2(w_[0], w), detail::horner2(w_[1], w), detail::horner2(w_[2], w), detail::horner2(w_[3], w)};
  }

  /// At speed u > 0, with bounds(v) for some v >= u: 1 unstable (certain), 0 stable (certain),
  /// -1 uncertain (within the rounding bound, or not finite).
  int verdict(double u, const std::array<double, 4>& e) const noexcept {
    // det(s M4 - C(u)) / sign(det M) = q4 s^4 + q3 s^3 + q2 s^2 + q1 s + q0, q4 > 0, and
    // a_k = q_(4-k) / q4: the conditions a1, a3, a4 > 0 and H q4^3 = q3 q2 q1 - q4 q1^2 - q3^2 q0 > 0
    const double w = u * u;
    const double q0 = detail::horner2(q_[0], w), q1 = detail::horner2(q_[1], w);
    const double q2 = detail::horner2(q_[2], w), q3 = detail::horner2(q_[3], w);
    const double h = q3 * q2 * q1 - q4_ * q1 * q1 - q3 * q3 * q0;
    const double a0 = std::abs(q0), a1 = std::abs(q1), a2 = std::abs(q2), a3 = std::abs(q3);
    // |x y z - X Y Z| <= ex (|y| + ey)(|z| + ez) + |x| ey (|z| + ez) + |x| |y| ez for |x - X| <= ex, ...
    const double b1 = a1 + e[1], b3 = a3 + e[3];
    const double eh = (e[3] * (a2 + e[2]) * b1 + a3 * e[2] * b1 + a3 * a2 * e[1] + e4_ * b1 * b1 +
                       q4_ * e[1] * (a1 + b1) + e[3] * (a3 + b3) * (a0 + e[0]) + a3 * a3 * e[0] +
                       4.0 * kUnit * (a3 * a2 * a1 + q4_ * a1 * a1 + a3 * a3 * a0)) *
                      (1.0 + 32.0 * kUnit);
    // the bounds are relative: where a nonzero term, coefficient or bound has come near the
    // subnormal range (its relative error unbounded), nothing is certain
    const double tiny = std::numeric_limits<double>::min() / std::numeric_limits<double>::epsilon();
    auto small = [tiny](double x) noexcept { return x != 0.0 && !(x >= tiny); };
    auto small3 = [&](double x, double y, double z) noexcept { return x != 0.0 && y != 0.0 && z != 0.0 && small(x * y * z); };
    if (small(a0) || small(a1) || small(a2) || small(a3) || small(e[0]) || small(e[1]) || small(e[2]) ||
        small(e[3]) || small(eh) || small3(a3, a2, a1) || small3(q4_, a1, a1) || small3(a3, a3, a0))
      return -1;
    // a comparison with a NaN or an infinite bound is false: uncertain
    if (q3 < -e[3] || q1 < -e[1] || q0 < -e[0] || h < -eh) return 1;  // one condition surely fails
    if (q3 > e[3] && q1 > e[1] && q0 > e[0] && h > eh) return 0;      // all surely hold
    return -1;
  }
  int verdict(double u) const noexcept { return verdict(u, bounds(u)); }

  /// The coefficients a1..a4 of det(s I - u A(u)) at u (for tests).
  std::array<double, 4> coefficients(double u) const noexcept {
    const double w = u * u;
    return {detail::horner2(q_[3], w) / q4_, detail::horner2(q_[2], w) / q4_, detail::horner2(q_[1], w) / q4_,
            detail::horner2(q_[0], w) / q4_};
  }

 private:
  static constexpr double kUnit = 0.5 * std::numeric_limits<double>::epsilon();
  std::array<std::array<double, 3>, 4> q_{}, w_{};  // q_[j]: the coefficient of s^j, w_[j] its bound
  double q4_{1.0}, e4_{0.0};
  bool ready_{false};
};

namespace detail {

/// limit_search() over the Hurwitz test: the grid in blocks of kBlock speeds, each block with the
/// coefficient bounds at its highest speed; the bisection with the bounds at each speed; the
/// eigenvalue test where the Hurwitz test is uncertain. `n_eig` counts the eigenvalue tests.
[[nodiscard]] inline Status hurwitz_search(const Params<>& p, const HurwitzSpeedTest& h, double u_max,
                                           const StabilityOptions& opt, bool& found, double& speed,
                                           int& n_eig) noexcept {
  constexpr int kBlock = 8;
  std::array<int, kBlock> block{};
  int block_start = 0, block_end = 0;  // the grid indices [block_start, block_end) have verdicts
  auto grid_speed = [&](int k) { return kMinSpeed + (u_max - kMinSpeed) * double(k) / double(opt.grid); };
  return limit_search(
      u_max, opt,
      [&](double u, int k) noexcept {
        int v;
        if (k >= 0) {
          if (k >= block_end) {  // the next block: the bounds at its highest speed
            block_start = k;
            block_end = k + std::min(kBlock, opt.grid + 1 - k);  // no int overflow near INT_MAX
            const std::array<double, 4> e = h.bounds(grid_speed(block_end - 1));
            for (int i = 0; i < kBlock; ++i)
              block[std::size_t(i)] = k + i < block_end ? h.verdict(grid_speed(k + i), e) : -1;
          }
          v = block[std::size_t(k - block_start)];
        } else {
          v = h.verdict(u);
        }
        if (v >= 0) return v;
        ++n_eig;
        return unstable_by_eigenvalues(p, u);
      },
      found, speed);
}

}  // namespace detail

/// The critical speed of stability_limit() by the Hurwitz test (see the file comment): `speed`
/// receives StabilityLimit::speed (inf when stable up to u_max), `found` whether (3) loses
/// stability in [kMinSpeed, u_max]. The statuses of stability_limit() but for its last step (the
/// mode at the critical speed, which this does not compute). On Ok, `uncertain`, if given,
/// receives the number of speeds the eigenvalue test decided. Outputs untouched on failure.
[[nodiscard]] inline Status critical_speed_hurwitz(const Params<>& p, double u_max, double& speed, bool& found,
                                                   const StabilityOptions& opt = {}, Check* check = nullptr,
                                                   int* uncertain = nullptr) noexcept {
  Check c = validate(p);
  if (c) c = validate_speed(u_max);
  if (check != nullptr) *check = c;
  if (!c) return c.status;
  if (opt.grid < 1 || !(opt.rel_tol >= kMinStabilityRelTol)) return Status::InvalidArgument;
  HurwitzSpeedTest h;
  // A(u) too extreme for double at either end of the range: the eigenvalue test throughout, so
  // that a matrix linear_model() refuses is refused here too
  StateMatrix<> A;
  InputMatrix<> B;
  const bool usable = h.init(p) == Status::Ok && linear_model(p, kMinSpeed, A, B) == Status::Ok &&
                      linear_model(p, u_max, A, B) == Status::Ok;
  int n_eig = 0;
  bool f = false;
  double sp = 0.0;
  const Status s = usable ? detail::hurwitz_search(p, h, u_max, opt, f, sp, n_eig)
                          : detail::limit_search(
                                u_max, opt,
                                [&](double u, int) noexcept {
                                  ++n_eig;
                                  return detail::unstable_by_eigenvalues(p, u);
                                },
                                f, sp);
  if (s != Status::Ok) return s;
  if (uncertain != nullptr) *uncertain = n_eig;
  found = f;
  speed = f ? sp : std::numeric_limits<double>::infinity();
  return Status::Ok;
}

/// stability_limit() with the Hurwitz test (critical_speed_hurwitz(), then the mode at the
/// critical speed as stability_limit() finds it): the same statuses and, but for the eigensolver's
/// rounding within its error of the boundary, the same StabilityLimit.
[[nodiscard]] inline Status stability_limit_hurwitz(const Params<>& p, double u_max, StabilityLimit& out,
                                                    const StabilityOptions& opt = {}, Check* check = nullptr,
                                                    int* uncertain = nullptr) noexcept {
  bool found = false;
  double speed = 0.0;
  const Status s = critical_speed_hurwitz(p, u_max, speed, found, opt, check, uncertain);
  if (s != Status::Ok) return s;
  return detail::limit_result(p, found, speed, out);
}

}  // namespace hitchdyn
