// hitchdyn: algebraic Riccati equations (continuous and discrete) and Lyapunov/Stein equations, all
// in Eigen, noexcept, with a Status. The matrix exponential and zero-order hold are in discretize.hpp.
//
//   CARE  A' X + X A - X B R^{-1} B' X + Q = 0,              K = R^{-1} B' X,          u = -K x
//   DARE  A' X A - X - A' X B (R + B' X B)^{-1} B' X A + Q = 0, K = (R + B' X B)^{-1} B' X A
//
// Method, and why. Eigen has neither an ordered real Schur form nor QZ, so the Schur-vector method
// (Laub) is not available without writing the eigenvalue reordering. We use instead:
//   * CARE: the matrix sign function of the Hamiltonian H = [A, -G; -Q, -A'] (G = B R^{-1} B') by
//     Newton's iteration with determinant scaling (Byers 1987), X from the stable invariant subspace
//     null(sign(H) + I) by a least-squares solve, then Newton-Kleinman refinement steps (each a
//     Lyapunov equation solved by Bartels-Stewart on the complex Schur form, which needs no
//     reordering).
//   * DARE: the structure-preserving doubling algorithm (SDA, Chu-Fan-Lin 2005), which needs no
//     inverse of A, then Hewer (Newton) refinement steps on the Stein equation.
// Both base methods converge quadratically and do not need an initial stabilizing gain; their
// weakness is accuracy when the Hamiltonian / symplectic eigenvalues come close to the stability
// boundary. One or two Newton steps remove it: from a stabilizing start each step converges
// quadratically to the stabilizing solution, so the final residual is at rounding level.
//
// Scaling. Both base iterations run on a balanced copy of the problem (detail::balance_states: a
// diagonal change of state by powers of 2 that keeps the Hamiltonian structure and balances the
// weights against each other), so states in other units or weights scaled by decades do not change
// what the iteration sees. Neither iteration reaches an absolute relative step: in the quadratic
// phase the step falls to the rounding level of the problem (which grows with its size and
// conditioning) and then fluctuates there. The iteration therefore also ends when a step below
// RiccatiOptions::stall_tol no longer decreases (stagnation); the Newton refinement takes the
// solution from there, first on the balanced problem, then on the problem as given.
//
// Checks. Both solvers share the refinement and the finish (detail::refine, detail::finish): a
// step is kept only while it lowers the larger of the backward error and the relative residual, and the result is returned only with a stable
// closed loop, a backward error (CARE) / normalized residual (DARE) within
// RiccatiOptions::backward_factor n eps (the a-priori bound of a backward-stable solve is 30 n eps,
// tests/cpp/riccati_accuracy.hpp; above it: NotConverged) and a final relative residual below
// RiccatiOptions::residual_max (above it: IllConditioned, the problem's conditioning does not allow
// that accuracy). tests/python/test_riccati.py checks the solvers against SciPy (random systems
// of 1 to 12 states and 1 to 4 inputs, a seeded campaign of badly scaled ones, cheap control,
// scaled weights and units on the nominal model, a case with modes close to the stability
// boundary, scalar closed forms over many decades of Q/R), and tests/cpp/test_riccati.cpp checks
// the residual with and without the refinement.
//
// Accuracy. The refinement forms G X and X G X through the gain (B K, (B' X)' K), never with the
// explicit G (see CareSolver::solve), so the refined CARE solution is backward stable with respect
// to the data: ||Res||_F / (||Q|| + 2 ||A|| ||X|| + 2 ||B|| ||X|| ||K|| + ||R|| ||K||^2) stays below
// 30 n eps (the derivation, the DARE counterpart and the test of that bound on random systems are
// in tests/cpp/riccati_accuracy.hpp and tests/cpp/test_riccati.cpp).
// RiccatiInfo::residual, normalized by ||A'X|| and ||X G X|| instead, is no backward error: with
// cancellation in those products (a large X along a weakly controllable direction) even the exact
// solution rounded to double shows a relative residual far above eps, growing with the condition.
//
// Sizes: every routine is templated on the state count N and input count M (compile time), with
// optional maximum sizes, so `N = Eigen::Dynamic, MaxN = 12` gives a run-time size with fixed
// storage. Nothing allocates on the heap (proved for N = 6, M = 1 in tests/cpp/test_riccati_fixed.cpp
// and for N, M = Dynamic with 12 x 4 storage in tests/cpp/test_riccati.cpp).
// The solver objects are large (the 2N x 2N work matrices); keep them out of small stacks.
#pragma once

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>

#include "hitchdyn/detail/mat.hpp"
#include "hitchdyn/status.hpp"

namespace hitchdyn {

/// Diagnostics of a Riccati solve, handed out on every outcome past the input checks (a refused
/// solve reports how far it got: e.g. the rcond below rcond_min of an IllConditioned one).
struct RiccatiInfo {
  int iterations{0};           ///< sign-function or doubling iterations
  int refinements{0};          ///< Newton refinement steps taken
  double residual{0.0};        ///< relative residual ||Res||_F / (||Q||_F + ||A'X||_F + ||X A||_F + ||X G X||_F)
  double residual_base{0.0};   ///< the same before the refinement
  double rcond{0.0};           ///< reciprocal condition estimate of the subspace solve (CARE) / I + G H (DARE)
  double margin{0.0};          ///< stability margin of A - B K: -max Re(lambda) (CARE), 1 - max |lambda| (DARE)
  double backward{0.0};        ///< backward error (CARE) / normalized residual (DARE) of the result, see RiccatiOptions::backward_factor
  int balanced{0};             ///< states rescaled by the balancing (0: the iteration ran on the problem as given)
};

/// Options of the Riccati solvers.
/// Smallest reciprocal condition (estimated, 1-norm) of the DARE's R + B' X B from which a gain is
/// formed; below it the gain is refused (IllConditioned).
inline constexpr double kGainRcondMin = 1e-12;

struct RiccatiOptions {
  int max_iterations{100};     ///< sign / doubling iterations
  int max_refinements{3};      ///< Newton refinement steps (0 switches the refinement off)
  double tol{1e-13};           ///< relative step size that ends the base iteration
  double stall_tol{1e-8};      ///< a step that does not decrease ends the base iteration once the relative step (CARE) / ||A_k|| / ||A|| (DARE) is below this
  double stab_tol{1e-9};       ///< PBH: smallest singular value of [A - lambda I, B] / ||[A, B]|| below this: not stabilizable
  double rcond_min{1e-12};     ///< below this the subspace solve (CARE) is ill-conditioned
  double sda_rcond_min{1e-15}; ///< below this I + G_k H_k of the doubling (DARE) is singular to working precision
  double residual_max{1e-8};   ///< final relative residual above this: IllConditioned
  double backward_factor{100}; ///< Ok needs a backward error (CARE) / normalized residual (DARE) <= backward_factor n eps
  /// The caller vouches that (A, B) is stabilizable: the PBH test (an eigen-decomposition of A and an
  /// SVD per eigenvalue on or right of the boundary) is skipped. Nothing else is: a wrong vouch cannot
  /// give a wrong Ok, since without stabilizability there is no stabilizing solution, and the finish
  /// refuses any X whose closed loop is not stable (NoStabilizingSolution then, not NotStabilizable).
  bool stabilizable_known{false};
};

namespace detail {

/// Solve A' X + X A + C = 0 (continuous Lyapunov), or A' X A - X + C = 0 (Stein, discrete=true),
/// by the complex Schur form A = U T U^* (no reordering needed). Returns SingularMatrix when the
/// equation is singular (lambda_i + conj(lambda_j) ~ 0, or lambda_i conj(lambda_j) ~ 1).
template <typename T, int N, int MN>
Status lyapunov(const Mat<T, N, N, MN, MN>& A, const Mat<T, N, N, MN, MN>& C, bool discrete,
                Mat<T, N, N, MN, MN>& X) noexcept {
  using Cx = std::complex<T>;
  using CMat = Mat<Cx, N, N, MN, MN>;
  const Eigen::Index n = A.rows();
  Eigen::ComplexSchur<Mat<T, N, N, MN, MN>> schur(n);
  schur.compute(A);
  if (schur.info() != Eigen::Success) return Status::NotConverged;
  const CMat& U = schur.matrixU();
  const CMat& Tm = schur.matrixT();
  CMat Ch = U.adjoint() * C.template cast<Cx>() * U;
  CMat Y(n, n);
  Y.setZero();
  const T scale = std::max(T(1), A.cwiseAbs().maxCoeff());
  const T tiny = T(64) * std::numeric_limits<T>::epsilon() * scale;
  // Y = U^* X U.  Continuous: T^* Y + Y T = -Ch.  Discrete: T^* Y T - Y = -Ch.  Column j couples to
  // columns k < j only (T upper triangular), and T^* is lower triangular: forward substitution.
  for (Eigen::Index j = 0; j < n; ++j) {
    Eigen::Matrix<Cx, N, 1, 0, MN, 1> rhs = -Ch.col(j);
    if (!discrete) {
      for (Eigen::Index k = 0; k < j; ++k) rhs -= Tm(k, j) * Y.col(k);
    } else {
      Eigen::Matrix<Cx, N, 1, 0, MN, 1> acc(n);
      acc.setZero();
      for (Eigen::Index k = 0; k < j; ++k) acc += Tm(k, j) * Y.col(k);
      rhs -= Tm.adjoint() * acc;
    }
    const Cx tjj = Tm(j, j);
    for (Eigen::Index i = 0; i < n; ++i) {
      Cx s = rhs(i);
      for (Eigen::Index k = 0; k < i; ++k) s -= (discrete ? tjj : Cx(1)) * std::conj(Tm(k, i)) * Y(k, j);
      const Cx d = discrete ? (std::conj(Tm(i, i)) * tjj - Cx(1)) : (std::conj(Tm(i, i)) + tjj);
      if (!(std::abs(d) > tiny)) return Status::SingularMatrix;
      Y(i, j) = s / d;
    }
  }
  Mat<T, N, N, MN, MN> out = (U * Y * U.adjoint()).real();
  out = T(0.5) * (out + out.transpose()).eval();
  if (!out.allFinite()) return Status::NonFinite;
  X = out;
  return Status::Ok;
}

/// ||M||_F without the under- and overflow of its squares: scaled by the largest |m_ij|. (Eigen's
/// norm() squares the entries: a matrix of entries 1e-170 has norm 0, one of 1e170 norm inf, and a
/// criterion built from such norms would pass a wrong solution or stop an iteration at its start.)
template <class Derived>
typename Derived::RealScalar fro(const Eigen::MatrixBase<Derived>& M) noexcept {
  using R = typename Derived::RealScalar;
  const R s = M.cwiseAbs().maxCoeff();
  if (!(s > R(0)) || !std::isfinite(s)) return s;  // 0, inf or NaN as it is
  return s * (M / s).norm();
}

/// A relative criterion num / den to be held against a small bound: infinity (a refusal) where it
/// cannot vouch for anything, for a numerator or a denominator that is not finite, or a nonzero
/// numerator over a zero denominator.
template <typename T>
T criterion(T num, T den) noexcept {
  if (!std::isfinite(num) || !std::isfinite(den)) return std::numeric_limits<T>::infinity();
  if (den > T(0)) return num / den;
  return num == T(0) ? T(0) : std::numeric_limits<T>::infinity();
}

/// PBH test: is (A, B) stabilizable (continuous: no uncontrollable eigenvalue with Re >= 0;
/// discrete: none with |lambda| >= 1)? Eigenvalues within `margin` of the boundary count as
/// unstable (a mode on the boundary must be controllable too).
template <typename T, int N, int M, int MN, int MM>
bool stabilizable(const Mat<T, N, N, MN, MN>& A, const Mat<T, N, M, MN, MM>& B, bool discrete, double tol) noexcept {
  using Cx = std::complex<T>;
  const Eigen::Index n = A.rows(), m = B.cols();
  Eigen::EigenSolver<Mat<T, N, N, MN, MN>> es(n);
  es.compute(A, false);
  if (es.info() != Eigen::Success) return false;
  Mat<T, N, plus(N, M), MN, plus(MN, MM)> AB(n, n + m);
  AB << A, B;
  const T nrm = std::max(T(1), T(fro(AB)));
  const T boundary_tol = T(1e3) * std::numeric_limits<T>::epsilon() * nrm;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Cx lam = es.eigenvalues()(i);
    const bool unstable = discrete ? (std::abs(lam) >= T(1) - boundary_tol) : (lam.real() >= -boundary_tol);
    if (!unstable) continue;
    // smallest singular value of the n x (n+m) complex matrix P = [A - lam I, B]: that of the n x n
    // triangular factor R of P^* = Q R (Householder QR is backward stable, so this is as accurate as
    // an SVD of P itself), by a square Jacobi SVD that needs no QR preconditioner of its own
    // P scaled by a power of 2 near 1 / ||[A, B]|| (exact short of underflow, which leaves entries
    // below 1e-300 of the norm, far under the tolerance): the Householder QR forms squared norms, which
    // overflow for entries beyond 1e154 (a fuzz find: B ~ 4e233 gave a NaN factor and a
    // stabilizable pair reported NotStabilizable)
    const T s = std::ldexp(T(1), -std::ilogb(nrm));
    Mat<Cx, plus(N, M), N, plus(MN, MM), MN> Ph = (s * AB.adjoint()).template cast<Cx>();
    for (Eigen::Index k = 0; k < n; ++k) Ph(k, k) -= s * std::conj(lam);
    Eigen::HouseholderQR<Mat<Cx, plus(N, M), N, plus(MN, MM), MN>> qr(Ph);
    const Mat<Cx, N, N, MN, MN> Rf = qr.matrixQR().topRows(n).template triangularView<Eigen::Upper>();
    Eigen::JacobiSVD<Mat<Cx, N, N, MN, MN>, Eigen::NoQRPreconditioner> svd(Rf);
    const T smin = svd.singularValues()(n - 1);
    if (!(smin > T(tol) * (s * nrm))) return false;
  }
  return true;
}

/// Does S + rel 2^-e nrm I have a Cholesky factor, S = 2^-e Q with 2^-e nrm in [1, 2)? Q finite, nrm
/// its largest |q_ij| or the smallest normal if that is larger (so 2^-e stays finite); read from
/// the lower triangle, as the factorization reads it. The power of 2 is exact (short of the underflow
/// of entries below 2^-1022 of the largest), so the test sees Q's shape, not its scale. The factor's
/// diagonal must come out finite too: Eigen's LLT refuses a pivot <= 0 but lets a NaN pivot through,
/// and a NaN can arise in an indefinite S (a pivot near the smallest subnormal, entries of the factor
/// near 1e162 whose products overflow to inf - inf); a NaN in row k of the factor reaches its pivot.
template <typename T, int N, int MN>
bool cholesky_shifted(const Mat<T, N, N, MN, MN>& Q, T nrm, T rel) noexcept {
  const T s = std::ldexp(T(1), -std::ilogb(nrm));
  Mat<T, N, N, MN, MN> S = s * Q;
  S.diagonal().array() += rel * (s * nrm);
  Eigen::LLT<Mat<T, N, N, MN, MN>> llt(Q.rows());
  llt.compute(S);
  return llt.info() == Eigen::Success && llt.matrixLLT().diagonal().allFinite();
}

/// Q symmetric positive semidefinite to 1e-10 of its largest entry: finite, symmetric to that, and
/// Q + 1e-10 max |q_ij| I positive definite by a Cholesky factorization. It replaces the eigenvalue
/// test lambda_min(Q) >= -1e-10 max |q_ij| (a symmetric eigen-solve, as was the test of R: 0.6 us of
/// a 6-state solve against 0.15 us now, and two eigen-solver instantiations fewer to compile).
/// Strictness against that test, with S = 2^-e Q (max |s_ij| in [1, 2), ||S||_2 <= n max |s_ij|),
/// t = 1e-10 max |s_ij| the shift, u = eps / 2, bounds from Higham, Accuracy and Stability of
/// Numerical Algorithms (2nd ed., ch. 10):
///  * an accepted Q: a factorization that runs to its end is exact for S + t I + E with
///    |E| <= gamma_{n+1} |L| |L'|, so ||E||_2 <= about n (n + 1) u ||S + t I||_2, and
///    lambda_min(S) >= -t - n^2 (n + 1) u max |s_ij|: at most 2.1e-13 of the largest entry past the
///    old threshold for n = 12 (the most the Python layer passes);
///  * a refused Q: the factorization runs to its end on every symmetric H with
///    20 n^(3/2) u kappa_2(H) <= 1 (Demmel's condition, ibid.), so a refused S has
///    lambda_min(S) < -t + 20 n^(5/2) u max |s_ij|, below -t + 1.2e-12 max |s_ij| for n = 12: every Q
///    with an eigenvalue under -1.012e-10 of its largest entry is refused as before (every indefinite
///    weight worth the name; the tests' Q = diag(1, -1)).
/// The eigenvalue test was no sharper: its computed eigenvalues carry errors of c n u ||Q||_2 as well.
/// In the band between, either test may go either way and no Ok depends on it: the solvers symmetrize
/// Q and solve with it as given, and the finish checks the closed loop and the backward error against
/// that Q whatever its sign, so an accepted Q within 1e-10 of semidefinite gets a checked answer or a
/// refusal. Q = 0 is accepted (the shift keeps the factor positive).
template <typename T, int N, int MN>
bool symmetric_psd(const Mat<T, N, N, MN, MN>& Q) noexcept {
  if (!Q.allFinite()) return false;
  const T nrm = std::max(T(Q.cwiseAbs().maxCoeff()), std::numeric_limits<T>::min());
  if (!((Q - Q.transpose()).cwiseAbs().maxCoeff() <= T(1e-10) * nrm)) return false;
  return cholesky_shifted<T, N, MN>(Q, nrm, T(1e-10));
}

/// R symmetric positive definite: finite, nonzero, symmetric to 1e-10 of its largest entry, and R
/// (scaled by a power of 2) has a Cholesky factor, the factorization the solvers form R^-1 with.
/// Against the eigenvalue test it replaces (computed lambda_min(R) > 0), by the bounds above with
/// t = 0: an accepted R has lambda_min(R) > -m^2 (m + 1) u max |r_ij| (within rounding of singular,
/// as the eigenvalue test accepted with a computed lambda_min of +1e-17), a refused one
/// lambda_min(R) < 20 m^(5/2) u max |r_ij|. Every R = 0, negative or indefinite is refused as
/// before, and an R singular in its digits (such as [1 1; 1 1]: a zero pivot) more reliably than by a
/// computed eigenvalue that may round to either sign. An accepted R near singular still has to pass
/// the finish: the gain formed from it and a backward error that includes ||R|| ||K||^2.
template <typename T, int M, int MM>
bool symmetric_pd(const Mat<T, M, M, MM, MM>& R) noexcept {
  if (!R.allFinite()) return false;
  const T nrm = T(R.cwiseAbs().maxCoeff());
  if (!(nrm > T(0))) return false;
  if (!((R - R.transpose()).cwiseAbs().maxCoeff() <= T(1e-10) * nrm)) return false;
  return cholesky_shifted<T, M, MM>(R, nrm, T(0));
}

/// Hands the diagnostics of a solve out (when asked for) and returns its status: every outcome past
/// the input checks reports how far the solve got (the iterations, rcond, residuals reached).
inline Status reported(RiccatiInfo* info, const RiccatiInfo& inf, Status s) noexcept {
  if (info != nullptr) *info = inf;
  return s;
}

/// The input checks shared by CareSolver and DareSolver, in this order: sizes (n >= 1, m >= 1, B
/// n x m, Q n x n, R m x m), finite A and B, Q symmetric PSD and R symmetric PD (InvalidArgument),
/// then the PBH test of (A, B) on the continuous or discrete stability boundary (NotStabilizable).
template <typename T, int N, int M, int MN, int MM>
Status check_riccati_inputs(const Mat<T, N, N, MN, MN>& A, const Mat<T, N, M, MN, MM>& B,
                            const Mat<T, N, N, MN, MN>& Q, const Mat<T, M, M, MM, MM>& R, bool discrete,
                            double stab_tol, bool stabilizable_known = false) noexcept {
  const Eigen::Index n = A.rows(), m = B.cols();
  if (n < 1 || A.cols() != n || B.rows() != n || m < 1 || Q.rows() != n || Q.cols() != n || R.rows() != m ||
      R.cols() != m)
    return Status::InvalidArgument;
  if (!A.allFinite() || !B.allFinite()) return Status::InvalidArgument;
  if (!symmetric_psd<T, N, MN>(Q) || !symmetric_pd<T, M, MM>(R)) return Status::InvalidArgument;
  if (!stabilizable_known && !stabilizable<T, N, M, MN, MM>(A, B, discrete, stab_tol)) return Status::NotStabilizable;
  return Status::Ok;
}

/// Symplectic balancing of the Hamiltonian [A, -G; -Q, -A'] (the DARE's symplectic pencil has the
/// same blocks): the change of state x = D x~, D = diag(d) with powers of 2, turns (A, G, Q) into
/// (D^-1 A D, D^-1 G D^-1, D Q D), in place, and the solution into X~ = D X D. A power-of-2 scaling
/// is exact (short of underflow), so it changes what the iteration sees, not the problem. For state
/// i it multiplies the off-diagonal row i of A and row i of G by 1/d_i, the off-diagonal column i of
/// A and row i of Q by d_i; d_i is the power of 2 nearest to (r_i / c_i)^(1/4), r_i and c_i the
/// squared norms of those, which minimizes c_i d^2 + r_i / d^2: Osborne's iteration (as in LAPACK's
/// xGEBAL) constrained to keep the Hamiltonian structure, in sweeps until nothing changes. A uniform
/// d scales G by 1/d^2 and Q by d^2 (the same as scaling Q and R by d^2, under which X scales by
/// d^2 and K stays), so a first uniform d, the power of 2 nearest to (||G|| / ||Q||)^(1/4) within
/// 2^+-500 (double), balances the weights against each other whatever their units; then each Osborne factor
/// is at most 2^8 a step and 2^256 in all. Returns the number of states rescaled.
template <typename T, int N, int MN>
int balance_states(Mat<T, N, N, MN, MN>& A, Mat<T, N, N, MN, MN>& G, Mat<T, N, N, MN, MN>& Q,
                   Eigen::Matrix<T, N, 1, 0, MN, 1>& d) noexcept {
  const Eigen::Index n = A.rows();
  constexpr int kSweeps = 20, kStepExp = 8, kTotalExp = 256;
  // 2^+-500 in double (2^+-52 in float): d^2 stays representable with room to spare
  constexpr int kUniformExp = (std::numeric_limits<T>::max_exponent - 24) / 2;
  Eigen::Matrix<int, N, 1, 0, MN, 1> total(n);
  total.setZero();
  d.setOnes(n);
  const T gn = fro(G), qn = fro(Q);
  int uniform = 0;
  if (gn > T(0) && qn > T(0) && std::isfinite(gn) && std::isfinite(qn)) {
    uniform = std::clamp(int(std::lround((std::log2(gn) - std::log2(qn)) / T(4))), -kUniformExp, kUniformExp);
    if (uniform != 0) {
      const T f2 = std::ldexp(T(1), 2 * uniform);
      G /= f2;
      Q *= f2;
      d.setConstant(n, std::ldexp(T(1), uniform));
    }
  }
  for (int sweep = 0; sweep < kSweeps; ++sweep) {
    bool changed = false;
    for (Eigen::Index i = 0; i < n; ++i) {
      T r = G.row(i).squaredNorm(), c = Q.row(i).squaredNorm();
      for (Eigen::Index j = 0; j < n; ++j) {
        if (j == i) continue;
        r += A(i, j) * A(i, j);
        c += A(j, i) * A(j, i);
      }
      if (!(r > T(0)) || !(c > T(0)) || !std::isfinite(r) || !std::isfinite(c)) continue;
      // finite positive r, c: the difference of the logarithms is within +-2200, then clamped
      const T l = std::clamp((std::log2(r) - std::log2(c)) / T(4), T(-kStepExp), T(kStepExp));
      const int e = std::clamp(int(std::lround(l)), -kTotalExp - total(i), kTotalExp - total(i));
      if (e == 0) continue;
      const T f = std::ldexp(T(1), e);
      if (!(c * f * f + r / (f * f) < T(0.95) * (c + r))) continue;
      A.row(i) /= f;
      A.col(i) *= f;
      G.row(i) /= f;
      G.col(i) /= f;
      Q.row(i) *= f;
      Q.col(i) *= f;
      d(i) *= f;
      total(i) += e;
      changed = true;
    }
    if (!changed) break;
  }
  return uniform != 0 ? int(n) : int((total.array() != 0).count());
}

/// The Newton refinement shared by CareSolver and DareSolver: from X whose criterion is `res`, Xn
/// solves the equation of A - B K(X) with C (Newton-Kleinman, or Hewer when discrete); a step is
/// kept only while it lowers the criterion, and the steps end after `steps` or once the measured
/// criterion is at the rounding level of its own evaluation, (n + 3) eps: the residual's terms are
/// products with inner products of length n (A' X, B' X; the DARE's A' X A chains two), whose
/// computed values carry errors up to
/// about n eps |A'| |X| entrywise (the dot-product bound), and three sums add 3 eps of the terms; each
/// criterion divides by norms at least those of the terms, so even the exact solution rounded to
/// double can measure (n + 3) eps and a further step cannot be shown to improve on that (the terms
/// in the inputs' count m add to the bound; leaving them out only keeps steps the bound would skip).
/// X and res are updated, `taken` counts the steps kept.
///   `gain(X, K, C)`: the gain K(X) and the constant term C = Q + K' R K of the closed loop's
///     Lyapunov (continuous) or Stein (discrete) equation; false if there is no gain.
///   `residual(X)`: the criterion, the larger of the backward error (CARE) / normalized residual
///     (DARE) that finish checks and the relative residual. (Not the relative residual alone: with
///     ||A' X A|| far above ||Acl' X Acl|| it reaches eps while the backward error is still far
///     from its bound; nor the backward error alone, which can reach eps first.)
template <typename T, int N, int M, int MN, int MM, class Gain, class Residual>
void refine(const Mat<T, N, N, MN, MN>& A, const Mat<T, N, M, MN, MM>& B, Mat<T, N, N, MN, MN>& X, T& res,
            bool discrete, int steps, int& taken, Gain&& gain, Residual&& residual) noexcept {
  using StateMat = Mat<T, N, N, MN, MN>;
  using GainMat = Mat<T, M, N, MM, MN>;
  const Eigen::Index n = A.rows(), m = B.cols();
  const T floor = T(n + 3) * std::numeric_limits<T>::epsilon();
  for (int k = 0; k < steps; ++k) {
    if (res <= floor) break;
    GainMat Kk(m, n);
    StateMat C(n, n);
    if (!gain(X, Kk, C)) break;
    const StateMat Acl = A - B * Kk;
    StateMat Xn(n, n);
    if (lyapunov<T, N, MN>(Acl, C, discrete, Xn) != Status::Ok) break;
    const T rn = residual(Xn);
    if (!(rn < res)) break;
    X = Xn;
    res = rn;
    ++taken;
  }
}

/// The power of 2 for the gain's products: where the scale of B' X, max|B| max|X|, lies below
/// 1024 min_normal (to a factor of 2: the binary exponents summed, so the test cannot underflow),
/// the products would be formed among subnormals, whose rounding is absolute (a fuzz find: X ~ 3e-208
/// and B ~ 2e-110, every term of B' X below the smallest subnormal, so K came out 0, reported Ok,
/// where the gain of X is 6e-312). The gains are then formed with X 2^s, B' X 2^s near 2^(-max_exponent / 2),
/// and undone by 2^-s at the end (ldexp, one rounding), as accurate as at an ordinary scale; the
/// finish's floor then refuses a nonzero K in the subnormal range. 0 otherwise (the products as they
/// are, to the bit) and for a zero B or X. X 2^s cannot overflow: the exponent of its largest entry
/// is -max_exponent / 2 - ilogb(max|B|), and ilogb(max|B|) lies between the smallest subnormal's
/// exponent and max_exponent / 2 here.
template <typename T, class DB, class DX>
int gain_scale(const Eigen::MatrixBase<DB>& B, const Eigen::MatrixBase<DX>& X) noexcept {
  const T b = B.cwiseAbs().maxCoeff(), x = X.cwiseAbs().maxCoeff();
  if (!(b > T(0)) || !(x > T(0)) || !std::isfinite(b) || !std::isfinite(x)) return 0;
  const int e = std::ilogb(b) + std::ilogb(x);
  const int floor = std::ilogb(T(1024) * std::numeric_limits<T>::min());
  return e < floor ? -(std::numeric_limits<T>::max_exponent / 2) - e : 0;
}

/// M 2^e entry by entry (ldexp: exact unless the result leaves the normal range, then one rounding).
template <class D>
typename D::PlainObject times_pow2(const Eigen::MatrixBase<D>& M, int e) noexcept {
  using S = typename D::Scalar;
  return M.unaryExpr([e](S v) { return std::ldexp(v, e); });
}

/// The finish shared by CareSolver and DareSolver, for X in the problem's own coordinates with
/// relative residual inf.residual: the gain of X (`gain` as for refine), its closed loop's margin
/// (-max Re lambda, or 1 - max |lambda|), NoStabilizingSolution for a closed loop that is not
/// stable by more than 8 n eps ||A - B K||, IllConditioned for a backward error that overflows, NotConverged for a backward error (`backward(X)`: CARE) / normalized residual (DARE)
/// above options.backward_factor n eps (the criterion of tests/cpp/riccati_accuracy.hpp, whose
/// a-priori bound for a backward-stable solve is 30 n eps: the solve did not reach it),
/// IllConditioned for a gain that does not exist or a relative residual above
/// options.residual_max, and for a nonzero X whose largest entry is below 1024 min_normal: near and
/// in the subnormal range rounding is absolute (up to half the smallest subnormal an operation), so
/// X itself and the criterion's terms lose the eps-relative accuracy the check relies on; above that
/// floor those absolute errors (at most about n^2 of them in a term, n <= 12) stay far below eps ||X||,
/// and ||X|| is part of every criterion's denominator (scale Q and R up below it). X_out and K_out are
/// written on Ok only; the diagnostics on every outcome.
template <typename T, int N, int M, int MN, int MM, class Gain, class Backward>
Status finish(const Mat<T, N, N, MN, MN>& A, const Mat<T, N, M, MN, MM>& B, const Mat<T, N, N, MN, MN>& X,
              bool discrete, const RiccatiOptions& options, RiccatiInfo& inf, RiccatiInfo* info, Gain&& gain,
              Backward&& backward, Mat<T, N, N, MN, MN>& X_out, Mat<T, M, N, MM, MN>& K_out) noexcept {
  using StateMat = Mat<T, N, N, MN, MN>;
  using GainMat = Mat<T, M, N, MM, MN>;
  const Eigen::Index n = A.rows(), m = B.cols();
  GainMat K(m, n);
  StateMat C(n, n);
  const T xmax = X.cwiseAbs().maxCoeff();
  if (xmax > T(0) && xmax < T(1024) * std::numeric_limits<T>::min())
    return reported(info, inf, Status::IllConditioned);
  if (!gain(X, K, C)) return reported(info, inf, Status::IllConditioned);
  // the same floor for the gain: a nonzero K below 1024 min_normal was formed among subnormals, whose
  // absolute rounding the gain's products carry and amplify (fuzz finds: K ~ 1e-316 from X ~ 1e-213)
  const T kmax = K.cwiseAbs().maxCoeff();
  if (kmax > T(0) && kmax < T(1024) * std::numeric_limits<T>::min()) return reported(info, inf, Status::IllConditioned);
  const StateMat Acl = A - B * K;
  Eigen::EigenSolver<StateMat> es(n);
  es.compute(Acl, false);
  if (es.info() != Eigen::Success) return reported(info, inf, Status::NotConverged);
  T worst = -std::numeric_limits<T>::infinity();  // max Re lambda, or max |lambda|
  for (Eigen::Index i = 0; i < n; ++i)
    worst = std::max(worst, discrete ? T(std::abs(es.eigenvalues()(i))) : T(es.eigenvalues()(i).real()));
  inf.margin = discrete ? double(T(1) - worst) : double(-worst);
  // stable beyond the rounding of the computed eigenvalues (of order eps ||Acl||): a margin within
  // it certifies nothing
  // (n max |a_ij| bounds ||Acl||_2 and does not overflow where the Frobenius norm's squares would)
  const T slack = T(8) * T(n) * std::numeric_limits<T>::epsilon() * (T(n) * Acl.cwiseAbs().maxCoeff());
  if (!(discrete ? worst < T(1) - slack : worst < -slack)) return reported(info, inf, Status::NoStabilizingSolution);
  inf.backward = double(backward(X));
  // the check itself overflows (e.g. ||R|| ||K||^2 beyond the largest double): nothing can vouch for X
  if (!std::isfinite(inf.backward)) return reported(info, inf, Status::IllConditioned);
  if (!(inf.backward <= options.backward_factor * double(n) * double(std::numeric_limits<T>::epsilon())))
    return reported(info, inf, Status::NotConverged);
  if (!(inf.residual <= options.residual_max)) return reported(info, inf, Status::IllConditioned);
  X_out = X;
  K_out = K;
  return reported(info, inf, Status::Ok);
}

/// What CareSolver and DareSolver share: the matrix types, the options, the input checks and the
/// balanced copy of the problem the base iteration runs on.
template <typename T, int N, int M, int MaxN, int MaxM>
class RiccatiSolverBase {
 public:
  using StateMat = Mat<T, N, N, MaxN, MaxN>;
  using InputMat = Mat<T, N, M, MaxN, MaxM>;
  using WeightMat = Mat<T, M, M, MaxM, MaxM>;
  using GainMat = Mat<T, M, N, MaxM, MaxN>;

  RiccatiOptions options{};

 protected:
  using StateVec = Eigen::Matrix<T, N, 1, 0, MaxN, 1>;

  /// The input checks (check_riccati_inputs), then: R factored (rllt_), Qs_ = Q symmetrized,
  /// G = B R^{-1} B' and the balanced (A, G, Q) in Ab_, Gb_, Qb_ with the scaling d_ (all ones when
  /// the balanced data would not be finite), the count of rescaled states in inf.balanced;
  /// IllConditioned when G itself is not finite in the scalar type.
  Status prepare(const StateMat& A, const InputMat& B, const StateMat& Q, const WeightMat& R, bool discrete,
                 RiccatiInfo& inf) noexcept {
    const Status valid = check_riccati_inputs<T, N, M, MaxN, MaxM>(A, B, Q, R, discrete, options.stab_tol,
                                                                 options.stabilizable_known);
    if (valid != Status::Ok) return valid;
    rllt_.compute(R);
    Qs_ = T(0.5) * (Q + Q.transpose());
    Gb_ = B * rllt_.solve(B.transpose());
    Gb_ = T(0.5) * (Gb_ + Gb_.transpose()).eval();
    Ab_ = A;
    Qb_ = Qs_;
    inf.balanced = balance_states<T, N, MaxN>(Ab_, Gb_, Qb_, d_);
    Bb_ = d_.cwiseInverse().asDiagonal() * B;
    if (!Ab_.allFinite() || !Gb_.allFinite() || !Qb_.allFinite() || !Bb_.allFinite()) {
      Ab_ = A;
      Qb_ = Qs_;
      Gb_ = B * rllt_.solve(B.transpose());
      Gb_ = T(0.5) * (Gb_ + Gb_.transpose()).eval();
      Bb_ = B;
      d_.setOnes(A.rows());
      inf.balanced = 0;
    }
    // G = B R^-1 B' itself overflows (a fuzz find: B ~ 4e233, R ~ 1e-5): nothing after this can form
    // a trustworthy X or K from it (that solve returned X = Q and K = -0 as Ok); refused, scale B or R
    if (!Gb_.allFinite()) {
      inf.rcond = std::numeric_limits<double>::infinity();
      return Status::IllConditioned;
    }
    return Status::Ok;
  }

  /// X = D^-1 X~ D^-1: a solution of the balanced problem in the problem's own coordinates.
  StateMat unbalanced(const StateMat& Xb) const noexcept {
    return d_.cwiseInverse().asDiagonal() * Xb * d_.cwiseInverse().asDiagonal();
  }

  /// The Newton refinement of a base solution Xb of the balanced problem, first on the balanced
  /// problem (`gain_b`, criterion `crit_b`), then on the problem as given (`gain`, `crit`; the
  /// balanced steps are dropped if they raised its criterion); returns X in the problem's own
  /// coordinates, its relative residual (`residual`) in inf.residual, that of Xb in
  /// inf.residual_base. The criterion is that of refine.
  template <class GainB, class CritB, class Gain, class Crit, class Residual>
  StateMat refined(const StateMat& A, const InputMat& B, StateMat Xb, bool discrete, RiccatiInfo& inf, GainB&& gain_b,
                   CritB&& crit_b, Gain&& gain, Crit&& crit, Residual&& residual) const noexcept {
    const StateMat X0 = unbalanced(Xb);
    inf.residual_base = double(residual(X0));
    const T c0 = crit(X0);
    int taken = 0;
    if (inf.balanced > 0) {
      T cb = crit_b(Xb);
      refine<T, N, M, MaxN, MaxM>(Ab_, Bb_, Xb, cb, discrete, options.max_refinements, taken, gain_b, crit_b);
    }
    StateMat X = unbalanced(Xb);
    T c = crit(X);
    if (!(c <= c0)) {
      X = X0;
      c = c0;
      taken = 0;
    }
    refine<T, N, M, MaxN, MaxM>(A, B, X, c, discrete, options.max_refinements, taken, gain, crit);
    inf.refinements = taken;
    inf.residual = double(residual(X));
    return X;
  }

  Eigen::LLT<WeightMat> rllt_;
  StateMat Qs_, Ab_, Gb_, Qb_;
  InputMat Bb_;
  StateVec d_;
};

}  // namespace detail

// -------------------------------------------------------------------------------------------------
/// Continuous-time algebraic Riccati equation and LQR gain (python-control's `lqr` convention).
///
/// `solve(A, B, Q, R, X, K)`: X (N x N) the stabilizing solution, K = R^{-1} B' X (M x N), so that
/// A - B K is Hurwitz. Status: InvalidArgument (sizes, non-finite, Q not symmetric PSD, R not
/// symmetric PD), NotStabilizable (PBH test), NoStabilizingSolution (Hamiltonian eigenvalues on the
/// imaginary axis, e.g. an undetectable mode there; or a closed loop that is not stable),
/// IllConditioned (subspace solve or final residual), NotConverged (the iteration, or a backward
/// error above its bound). X and K are untouched on failure.
template <typename T, int N, int M, int MaxN = N, int MaxM = M>
class CareSolver : public detail::RiccatiSolverBase<T, N, M, MaxN, MaxM> {
  using Base = detail::RiccatiSolverBase<T, N, M, MaxN, MaxM>;

 public:
  using typename Base::GainMat;
  using typename Base::InputMat;
  using typename Base::StateMat;
  using typename Base::WeightMat;
  using Base::options;
  static constexpr int N2 = detail::twice(N);
  static constexpr int MaxN2 = detail::twice(MaxN);
  using HamMat = detail::Mat<T, N2, N2, MaxN2, MaxN2>;

  [[nodiscard]] Status solve(const StateMat& A, const InputMat& B, const StateMat& Q, const WeightMat& R,
                             StateMat& X_out, GainMat& K_out, RiccatiInfo* info = nullptr) noexcept {
    RiccatiInfo inf;
    const Status valid = this->prepare(A, B, Q, R, false, inf);
    if (valid != Status::Ok) return detail::reported(info, inf, valid);
    const Eigen::Index n = A.rows();
    const StateMat& Qs = this->Qs_;
    // balanced Hamiltonian, sign function by scaled Newton iteration
    const Status sign = sign_iteration(n, inf);
    if (sign != Status::Ok) return detail::reported(info, inf, sign);
    // [W12; W22 + I] X = -[W11 + I; W21]
    detail::Mat<T, N2, N, MaxN2, MaxN> Lhs(2 * n, n), Rhs(2 * n, n);
    Lhs << Z_.topRightCorner(n, n), Z_.bottomRightCorner(n, n) + StateMat::Identity(n, n);
    Rhs << -(Z_.topLeftCorner(n, n) + StateMat::Identity(n, n)), -Z_.bottomLeftCorner(n, n);
    Eigen::ColPivHouseholderQR<detail::Mat<T, N2, N, MaxN2, MaxN>> qr(2 * n, n);
    qr.compute(Lhs);
    const auto& Rq = qr.matrixR();
    const T r0 = std::abs(Rq(0, 0));
    const T rn = std::abs(Rq(n - 1, n - 1));
    inf.rcond = r0 > T(0) ? double(rn / r0) : 0.0;
    if (!(inf.rcond > options.rcond_min)) return detail::reported(info, inf, Status::IllConditioned);
    StateMat Xb = qr.solve(Rhs);
    Xb = T(0.5) * (Xb + Xb.transpose()).eval();
    if (!Xb.allFinite() || !this->unbalanced(Xb).allFinite()) return detail::reported(info, inf, Status::IllConditioned);
    // Newton-Kleinman refinement from the (already stabilizing) base solution, on the balanced problem
    // and then on the problem as given (what the backward error is measured in):
    //   Acl' Xn + Xn Acl + Q + K' R K = 0,  Acl = A - B K,  K = R^{-1} B' X.
    // G X and X G X are formed through the gain (B K and (B' X)' K), not with the explicit G: when the
    // gain is small next to |B'| |X| (a weakly controllable direction, X large) the product G X has
    // rounding errors of order u |G| |X|, far above u |B| |K|, and they would limit every Newton step
    // and every residual evaluation to that level. An error in K itself enters the next iterate
    // only to second order (Newton).
    const auto gain_for = [&](const InputMat& Bx, const StateMat& Qx) noexcept {
      return [&, Bx_ = &Bx, Qx_ = &Qx](const StateMat& Xc, GainMat& K, StateMat& C) noexcept {
        StateMat XGX(n, n);
        gain_terms(*Bx_, Xc, K, XGX);
        C = *Qx_ + XGX;
        return true;
      };
    };
    const auto gain = gain_for(B, Qs);
    const auto backward = [&](const StateMat& Xc) noexcept { return backward_error(A, B, Qs, R, Xc); };
    const StateMat X = this->refined(
        A, B, Xb, false, inf, gain_for(this->Bb_, this->Qb_),
        [&](const StateMat& Xc) noexcept {
          return std::max(backward_error(this->Ab_, this->Bb_, this->Qb_, R, Xc), residual(this->Ab_, this->Bb_, this->Qb_, Xc));
        },
        gain, [&](const StateMat& Xc) noexcept { return std::max(backward(Xc), residual(A, B, Qs, Xc)); },
        [&](const StateMat& Xc) noexcept { return residual(A, B, Qs, Xc); });
    return detail::finish<T, N, M, MaxN, MaxM>(A, B, X, false, options, inf, info, gain, backward, X_out, K_out);
  }

 private:
  /// The sign of the balanced Hamiltonian [Ab, -Gb; -Qb, -Ab'] (n the state count) into Z_, by the
  /// Newton iteration with determinant scaling; inf.iterations counts its steps. NoStabilizingSolution
  /// when an iterate is singular or not finite, the iteration does not converge or its result is
  /// not a sign matrix.
  [[nodiscard]] Status sign_iteration(Eigen::Index n, RiccatiInfo& inf) noexcept {
    Z_.resize(2 * n, 2 * n);
    Z_ << this->Ab_, -this->Gb_, -this->Qb_, -this->Ab_.transpose();
    Eigen::PartialPivLU<HamMat> lu(2 * n);
    bool converged = false, scaling = true;
    const T dn = T(2 * n);
    T last_step = std::numeric_limits<T>::infinity();
    for (int it = 0; it < options.max_iterations; ++it) {
      lu.compute(Z_);
      const auto& LU = lu.matrixLU();
      T logdet = 0;
      for (Eigen::Index i = 0; i < 2 * n; ++i) logdet += std::log(std::abs(LU(i, i)));
      Zi_ = lu.inverse();
      // singular to working precision: an eigenvalue at (or within rounding of) 0, on the imaginary
      // axis. (The spread of the pivots is no such test: cheap control puts Hamiltonian eigenvalues
      // 1e8 apart, and the pivots of a well-posed problem 1e16 apart.) The reciprocal condition in
      // the 1-norm from the inverse itself, 1 / (||Z||_1 ||Z^-1||_1): no dearer than an estimate once
      // the inverse is formed, and never above it (an estimate of ||Z^-1||_1 bounds it from below),
      // so it refuses whatever the estimate refused; a zero pivot gives an inverse with inf or NaN,
      // and the test fails on either.
      const T zi_norm = Zi_.cwiseAbs().colwise().sum().maxCoeff();
      const T z_norm = Z_.cwiseAbs().colwise().sum().maxCoeff();
      if (!(T(1) / (z_norm * zi_norm) > std::numeric_limits<T>::epsilon()) || !std::isfinite(logdet))
        return Status::NoStabilizingSolution;
      const T c = scaling ? std::exp(logdet / dn) : T(1);  // determinant scaling
      Zn_ = T(0.5) * (Z_ / c + c * Zi_);
      const T step = (Zn_ - Z_).template lpNorm<1>();
      const T size = Zn_.template lpNorm<1>();
      Z_ = Zn_;
      inf.iterations = it + 1;
      if (!Z_.allFinite()) return Status::NoStabilizingSolution;
      if (step <= T(options.tol) * size) { converged = true; break; }
      // the error of the unscaled step, from the step measured: Z_{k+1} - S = Z_k^-1 (Z_k - S)^2 / 2
      // exactly (S = sign(H) commutes with Z_k, S^2 = I), and Z_k - S = (Z_k - Z_{k+1}) + (Z_{k+1} - S),
      // so with d = ||Z_{k+1} - Z_k||_1 and z = ||Z_k^-1||_1, e = ||Z_{k+1} - S||_1 satisfies
      // e <= z (d + e)^2 / 2, whose smaller root is below z d^2 (as long as 2 z d < 1/2). Once that
      // is below tol ||Z_{k+1}|| in the entrywise norm (at least the operator norm), the iterate is
      // as close as the next step would show: end here, not one inversion later. (The refinement and
      // the backward-error check of the finish still decide on the result.)
      if (!scaling && T(2) * zi_norm * step < T(0.5) && zi_norm * step * step <= T(options.tol) * size) {
        converged = true;
        break;
      }
      // stagnation: in the quadratic phase a step that does not decrease is rounding noise, the
      // iterate is as close to sign(H) as the arithmetic allows (the Newton refinement does the rest)
      if (!scaling && step <= T(options.stall_tol) * size && step >= last_step) { converged = true; break; }
      last_step = step;
      // once close, stop scaling and let the quadratic convergence finish
      if (step <= T(1e-2) * size) scaling = false;
    }
    if (!converged) return Status::NoStabilizingSolution;
    // not a sign matrix: eigenvalues on or near the imaginary axis. Relative to ||Z||^2: the sign of an
    // ill-conditioned Hamiltonian is large, and Z^2 carries rounding of order eps ||Z||^2 cond.
    const T zn = Z_.template lpNorm<1>();
    if (!(((Zn_ * Zn_).eval() - HamMat::Identity(2 * n, 2 * n)).template lpNorm<1>() <= T(1e-6) * T(2 * n) * std::max(T(1), zn * zn)))
      return Status::NoStabilizingSolution;
    return Status::Ok;
  }

  /// K = R^{-1} B' X and X G X = (B' X)' K (symmetrized), with R factored in rllt_.
  void gain_terms(const InputMat& B, const StateMat& X, GainMat& K, StateMat& XGX) const noexcept {
    const int s = detail::gain_scale<T>(B, X);
    if (s == 0) {
      const GainMat W = B.transpose() * X;
      K = this->rllt_.solve(W);
      XGX = W.transpose() * K;
    } else {  // B' X in the subnormal range: formed with X 2^s (detail::gain_scale)
      const StateMat Xs = detail::times_pow2(X, s);
      const GainMat Ws = B.transpose() * Xs;
      const GainMat Ks = this->rllt_.solve(Ws);
      K = detail::times_pow2(Ks, -s);
      XGX = detail::times_pow2(detail::times_pow2((Ws.transpose() * Ks).eval(), -s), -s);
    }
    XGX = T(0.5) * (XGX + XGX.transpose()).eval();
  }

  T residual(const StateMat& A, const InputMat& B, const StateMat& Q, const StateMat& X) const noexcept {
    GainMat K(B.cols(), X.cols());
    StateMat XGX(X.rows(), X.cols());
    gain_terms(B, X, K, XGX);
    const StateMat AX = A.transpose() * X;
    const StateMat Res = AX + AX.transpose() - XGX + Q;
    return detail::criterion(T(detail::fro(Res)), T(detail::fro(Q) + T(2) * detail::fro(AX) + detail::fro(XGX)));
  }

  /// ||Res||_F / (||Q|| + 2 ||A|| ||X|| + 2 ||B|| ||X|| ||K|| + ||R|| ||K||^2), the normwise
  /// backward error with respect to (A, B, Q, R) to first order (tests/cpp/riccati_accuracy.hpp).
  T backward_error(const StateMat& A, const InputMat& B, const StateMat& Q, const WeightMat& R,
                   const StateMat& X) const noexcept {
    GainMat K(B.cols(), X.cols());
    StateMat XGX(X.rows(), X.cols());
    gain_terms(B, X, K, XGX);
    const StateMat AX = A.transpose() * X;
    const StateMat Res = AX + AX.transpose() - XGX + Q;
    const T xn = detail::fro(X), kn = detail::fro(K);
    const T den = detail::fro(Q) + T(2) * detail::fro(A) * xn + T(2) * detail::fro(B) * xn * kn + detail::fro(R) * kn * kn;
    return detail::criterion(T(detail::fro(Res)), den);
  }

  HamMat Z_, Zn_, Zi_;
};

// -------------------------------------------------------------------------------------------------
/// Discrete-time algebraic Riccati equation and LQR gain (python-control's `dlqr` convention):
/// K = (R + B' X B)^{-1} B' X A, A - B K Schur stable. Statuses as CareSolver (unit circle in
/// place of the imaginary axis).
template <typename T, int N, int M, int MaxN = N, int MaxM = M>
class DareSolver : public detail::RiccatiSolverBase<T, N, M, MaxN, MaxM> {
  using Base = detail::RiccatiSolverBase<T, N, M, MaxN, MaxM>;

 public:
  using typename Base::GainMat;
  using typename Base::InputMat;
  using typename Base::StateMat;
  using typename Base::WeightMat;
  using Base::options;

  [[nodiscard]] Status solve(const StateMat& A, const InputMat& B, const StateMat& Q, const WeightMat& R,
                             StateMat& X_out, GainMat& K_out, RiccatiInfo* info = nullptr) noexcept {
    RiccatiInfo inf;
    const Status valid = this->prepare(A, B, Q, R, true, inf);
    if (valid != Status::Ok) return detail::reported(info, inf, valid);
    const Eigen::Index n = A.rows();
    const StateMat& Qs = this->Qs_;
    // SDA on the balanced data: A_{k+1} = A_k W^{-1} A_k, G_{k+1} = G_k + A_k W^{-1} G_k A_k',
    // H_{k+1} = H_k + A_k' H_k W^{-1} A_k, W = I + G_k H_k; H_k -> X.
    StateMat Ak = this->Ab_, Gk = this->Gb_, Hk = this->Qb_;
    Eigen::PartialPivLU<StateMat> lu(n);
    bool converged = false;
    inf.rcond = 1.0;
    T last_step = std::numeric_limits<T>::infinity();
    const T a0 = std::max(detail::fro(Ak), std::numeric_limits<T>::min());
    for (int it = 0; it < options.max_iterations; ++it) {
      const StateMat W = StateMat::Identity(n, n) + Gk * Hk;
      lu.compute(W);
      inf.rcond = double(lu.rcond());
      if (!(inf.rcond > options.sda_rcond_min)) return detail::reported(info, inf, Status::IllConditioned);
      const StateMat WiA = lu.solve(Ak);           // W^{-1} A_k
      const StateMat WiG = lu.solve(Gk);           // W^{-1} G_k
      const StateMat Hn = Hk + Ak.transpose() * Hk * WiA;
      const StateMat Gn = Gk + Ak * WiG * Ak.transpose();
      const StateMat An = Ak * WiA;
      const T step = detail::fro(Hn - Hk);
      Hk = T(0.5) * (Hn + Hn.transpose());
      Gk = T(0.5) * (Gn + Gn.transpose());
      Ak = An;
      inf.iterations = it + 1;
      if (!Hk.allFinite() || !Ak.allFinite()) return detail::reported(info, inf, Status::NoStabilizingSolution);
      const T size = detail::fro(Hk);
      if (step <= T(options.tol) * size) { converged = true; break; }
      // stagnation: H_{k+1} - H_k = A_k' H_k W^{-1} A_k, so once A_k has fallen below stall_tol (relative
      // to A_0) the steps are rounding noise, and a step that does not decrease ends the iteration. (The
      // relative step alone says nothing early on: from a large Q it is small while H_k still grows.)
      if (detail::fro(Ak) <= T(options.stall_tol) * a0 && step >= last_step) { converged = true; break; }
      last_step = step;
    }
    if (!converged) return detail::reported(info, inf, Status::NoStabilizingSolution);
    if (!this->unbalanced(Hk).allFinite()) return detail::reported(info, inf, Status::IllConditioned);
    // Hewer refinement, on the balanced problem and then on the problem as given:
    //   Acl' Xn Acl - Xn + Q + K' R K = 0,  Acl = A - B K,  K = (R + B' X B)^{-1} B' X A.
    const auto gain_for = [&](const StateMat& Ax, const InputMat& Bx, const StateMat& Qx) noexcept {
      return [&, Ax_ = &Ax, Bx_ = &Bx, Qx_ = &Qx](const StateMat& Xc, GainMat& K, StateMat& C) noexcept {
        if (!gain(*Ax_, *Bx_, R, Xc, K)) return false;
        C = *Qx_ + K.transpose() * R * K;
        return true;
      };
    };
    const auto gain_o = gain_for(A, B, Qs);
    const auto backward = [&](const StateMat& Xc) noexcept { return normalized_residual(A, B, Qs, R, Xc); };
    const StateMat X = this->refined(
        A, B, Hk, true, inf, gain_for(this->Ab_, this->Bb_, this->Qb_),
        [&](const StateMat& Xc) noexcept {
          return std::max(normalized_residual(this->Ab_, this->Bb_, this->Qb_, R, Xc), residual(this->Ab_, this->Bb_, this->Qb_, R, Xc));
        },
        gain_o, [&](const StateMat& Xc) noexcept { return std::max(backward(Xc), residual(A, B, Qs, R, Xc)); },
        [&](const StateMat& Xc) noexcept { return residual(A, B, Qs, R, Xc); });
    return detail::finish<T, N, M, MaxN, MaxM>(A, B, X, true, options, inf, info, gain_o, backward, X_out, K_out);
  }

 private:
  static bool gain(const StateMat& A, const InputMat& B, const WeightMat& R, const StateMat& X, GainMat& K) noexcept {
    const int sc = detail::gain_scale<T>(B, X);
    if (sc != 0) return gain_scaled(A, B, R, X, sc, K);
    const WeightMat S = R + B.transpose() * X * B;
    Eigen::LLT<WeightMat> llt(S.rows());
    llt.compute(S);
    if (llt.info() != Eigen::Success) return false;
    // K carries S's condition times the rounding: an S singular to about 12 digits gives no gain to
    // trust (a fuzz find: R = 2^15 I beside a rank-one B' X B of 1.7e17, K off in its fifth digit
    // while the Ok was claimed)
    if (!(llt.rcond() >= T(kGainRcondMin))) return false;
    K = llt.solve(B.transpose() * X * A);
    return K.allFinite();
  }

  /// gain() with B' X in the subnormal range: B' X 2^sc formed first (detail::gain_scale), then
  /// S = R + (B' X 2^sc B) 2^-sc and K = S^-1 (B' X 2^sc A) 2^-sc, the same checks of S.
  static bool gain_scaled(const StateMat& A, const InputMat& B, const WeightMat& R, const StateMat& X, int sc,
                          GainMat& K) noexcept {
    const GainMat Ws = B.transpose() * detail::times_pow2(X, sc);
    const WeightMat S = R + detail::times_pow2((Ws * B).eval(), -sc);
    Eigen::LLT<WeightMat> llt(S.rows());
    llt.compute(S);
    if (llt.info() != Eigen::Success) return false;
    if (!(llt.rcond() >= T(kGainRcondMin))) return false;
    const GainMat Ks = llt.solve(Ws * A);
    K = detail::times_pow2(Ks, -sc);
    return K.allFinite();
  }

  static T residual(const StateMat& A, const InputMat& B, const StateMat& Q, const WeightMat& R, const StateMat& X) noexcept {
    const WeightMat S = R + B.transpose() * X * B;
    const GainMat BXA = B.transpose() * X * A;
    Eigen::LLT<WeightMat> llt(S.rows());
    llt.compute(S);
    const StateMat AXA = A.transpose() * X * A;
    const StateMat Corr = BXA.transpose() * llt.solve(BXA);
    const StateMat Res = AXA - X - Corr + Q;
    return detail::criterion(T(detail::fro(Res)), T(detail::fro(Q) + detail::fro(AXA) + detail::fro(X) + detail::fro(Corr)));
  }

  /// ||Res||_F / (||Q|| + ||X|| + ||Acl||^2 ||X|| + ||R|| ||K||^2), Res in the closed-loop form
  /// Acl' X Acl + K' R K - X + Q (tests/cpp/riccati_accuracy.hpp); infinity without a gain.
  static T normalized_residual(const StateMat& A, const InputMat& B, const StateMat& Q, const WeightMat& R,
                               const StateMat& X) noexcept {
    GainMat K(B.cols(), X.cols());
    if (!gain(A, B, R, X, K)) return std::numeric_limits<T>::infinity();
    const StateMat Acl = A - B * K;
    const StateMat Res = Acl.transpose() * X * Acl + K.transpose() * R * K - X + Q;
    const T xn = detail::fro(X), an = detail::fro(Acl), kn = detail::fro(K);
    return detail::criterion(T(detail::fro(Res)), T(detail::fro(Q) + xn + an * an * xn + detail::fro(R) * kn * kn));
  }
};

}  // namespace hitchdyn
