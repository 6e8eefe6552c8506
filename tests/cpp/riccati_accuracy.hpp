// The accuracy criterion of the Riccati tests (test_riccati.cpp, test_riccati_fixed.cpp), computed
// here independently of the solver, from the data and the returned X only.
//
// CARE  Res(X) = A'X + XA - X B R^{-1} B' X + Q,  K = R^{-1} B' X.
//
// Criterion: the normwise backward error with respect to the data (A, B, Q, R),
//
//   eta(X) = ||Res||_F / (||Q||_F + 2 ||A||_F ||X||_F + 2 ||B||_F ||X||_F ||K||_F + ||R||_F ||K||_F^2).
//
// Perturbing A, B, Q, R by dA, dB, dQ, dR changes the residual, to first order, by
// dA'X + X dA - X dB K - K' dB' X + K' dR K + dQ, at most eps times the denominator when each
// perturbation is at most eps relative to its matrix. So eta is (a first-order lower bound on) the
// smallest relative change of the data for which X is exact, and a backward-stable method keeps
// it at a small multiple of n eps (eps = 2^-52, the spacing of doubles at 1) whatever the conditioning of the equation.
//
// Why CareSolver attains it, a priori. Its last Newton step solves the Lyapunov equation
// Acl' X + X Acl + Q + K'RK = 0 (Acl = A - B K, K from the previous iterate) by Bartels-Stewart on
// the complex Schur form: a residual of order eps (2 ||Acl|| ||X|| + ||Q + K'RK||) whatever the
// conditioning (Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., section 16.2).
// The CARE residual of the new iterate X+ is that Lyapunov residual minus (K+ - K)' R (K+ - K),
// with ||Acl|| <= ||A|| + ||B|| ||K||, so it is within the denominator above; an error in K enters
// only through that quadratic term (Newton). The solver forms G X and X G X through the gain
// (B K and (B'X)' K), never with G = B R^{-1} B' explicit, and this file evaluates the residual
// the same way: rounding in B'X acts like a perturbation of B (first order: dW' K + K' dW, no
// factor cond(R)), the solve with R like a perturbation of R. (When the solver keeps a solution
// because a Newton step did not lower the residual, that solution's residual is the lower one.)
// Every stage is a product, a unitary similarity or a triangular solve of dimension <= n, each
// with an error of at most about n eps times the norms in the denominator; as the LAPACK test
// suite does with its test ratios ||residual|| / (n ulp ||data||) (ulp = eps, threshold 30 in
// TESTING/*.in), a ratio below 30 passes:
//
//   eta(X) <= 30 n eps.
//
// Not the relative residual ||Res|| / (||Q|| + 2 ||A'X|| + ||X G X||) of RiccatiInfo::residual:
// A'X and X G X can be far smaller than ||A|| ||X|| and ||B|| ||X|| ||K|| (cancellation: a weakly
// controllable direction with a large X), and then even the exact solution rounded to double has
// a relative residual far above n eps, growing with the conditioning, with no a-priori bound.
//
// Refusals. The solver returns IllConditioned when that relative residual exceeds residual_max.
// A first-order bound on the relative forward error is kappa eta with
// kappa = ||Omega^{-1}|| D / ||X|| (D the denominator above, Omega(Z) = Acl' Z + Z Acl), and since
// Omega(X) = -(Q + K'RK), ||Omega^{-1}|| >= ||X|| / ||Q + K'RK||: kappa >= kappa_lower =
// D / ||Q + K'RK||. The relative residual is at most eta D / ||Q + K'RK|| = eta kappa_lower, so a
// backward-stable refusal implies kappa_lower 30 n eps >= residual_max: the problem's condition
// does not allow the accuracy asked for. The tests check exactly that of every refusal.
//
// DARE  Res(X) = A'XA - X - A'XB (R + B'XB)^{-1} B'XA + Q = Acl' X Acl + K'RK - X + Q,
// K = (R + B'XB)^{-1} B'XA, Acl = A - B K. DareSolver's last Hewer step solves the Stein equation
// Acl' X Acl - X + Q + K'RK = 0 by Bartels-Stewart, a residual of order
// eps (||Acl||^2 ||X|| + ||X|| + ||Q + K'RK||); the DARE residual of the new iterate is that minus
// (K+ - K)' (R + B'X+B) (K+ - K), as for the CARE. The criterion is the residual normalized by
// those terms (the -X term is no data, so this is a normalized residual rather than a backward
// error), evaluated in the closed-loop form above, with the same threshold:
//
//   ||Res||_F / (||Q||_F + ||X||_F + ||Acl||_F^2 ||X||_F + ||R||_F ||K||_F^2) <= 30 n eps.
//
// The relative residual of RiccatiInfo::residual (A'XA and the correction both near
// ||A||^2 ||X||, their difference much smaller) has no such bound.
#pragma once

#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace hdtest {

/// The bound on eta for n states, derived above.
inline double care_backward_bound(long n) { return 30.0 * double(n) * std::numeric_limits<double>::epsilon(); }

struct CareAccuracy {
  double backward{0};      ///< eta(X) above
  double relative{0};      ///< ||Res|| / (||Q|| + 2 ||A'X|| + ||X G X||), as RiccatiInfo::residual
  double kappa_lower{0};   ///< D / ||Q + K'RK||, a lower bound on the condition number kappa
};

template <class MA, class MB, class MR>
CareAccuracy care_accuracy(const MA& A, const MB& B, const MA& Q, const MR& R, const MA& X) {
  const auto W = (B.transpose() * X).eval();  // B'X
  const auto K = R.llt().solve(W).eval();     // R^{-1} B'X
  const MA XGX = W.transpose() * K;           // X G X, never with G explicit
  const MA AX = A.transpose() * X;
  const MA Res = AX + AX.transpose() - XGX + Q;
  const double D = Q.norm() + 2 * A.norm() * X.norm() + 2 * B.norm() * X.norm() * K.norm() + R.norm() * K.squaredNorm();
  CareAccuracy a;
  a.backward = Res.norm() / D;
  a.relative = Res.norm() / (Q.norm() + 2 * AX.norm() + XGX.norm());
  const double c = (Q + XGX).norm();
  a.kappa_lower = c > 0 ? D / c : std::numeric_limits<double>::infinity();
  return a;
}

/// The DARE counterpart (see the end of the comment at the top).
inline double dare_residual_bound(long n) { return 30.0 * double(n) * std::numeric_limits<double>::epsilon(); }

struct DareAccuracy {
  double normalized{0};  ///< ||Res|| / (||Q|| + ||X|| + ||Acl||^2 ||X|| + ||R|| ||K||^2)
  double relative{0};    ///< ||Res|| / (||Q|| + ||A'XA|| + ||X|| + ||Corr||), as RiccatiInfo::residual
};

template <class MA, class MB, class MR>
DareAccuracy dare_accuracy(const MA& A, const MB& B, const MA& Q, const MR& R, const MA& X) {
  const MR S = R + B.transpose() * X * B;
  const auto BXA = (B.transpose() * X * A).eval();
  const auto K = S.llt().solve(BXA).eval();  // (R + B'XB)^{-1} B'XA
  const MA Acl = A - B * K;
  const MA AXA = A.transpose() * X * A;
  const MA Corr = BXA.transpose() * K;
  const MA KRK = K.transpose() * R * K;
  // Res in the closed-loop form, stationary in K (an error in K enters to second order)
  const MA Res = Acl.transpose() * X * Acl + KRK - X + Q;
  DareAccuracy a;
  a.normalized = Res.norm() / (Q.norm() + X.norm() + Acl.squaredNorm() * X.norm() + R.norm() * K.squaredNorm());
  a.relative = (AXA - X - Corr + Q).norm() / (Q.norm() + AXA.norm() + X.norm() + Corr.norm());
  return a;
}

}  // namespace hdtest
