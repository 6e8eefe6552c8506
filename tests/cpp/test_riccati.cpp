// Tests of the Riccati solvers at run-time size with fixed storage (N = Eigen::Dynamic, at most 12
// states and 4 inputs, the size the Python bindings use): scalar closed forms, random systems
// against the a-priori backward-error bound of riccati_accuracy.hpp, the hard cases near the
// stability boundary, the statuses, and no heap allocation in a solve.
//
// Standalone program: `test_riccati [--seed S] [--count N]` (N random systems, at most 300);
// returns non-zero on failure.
#define EIGEN_RUNTIME_NO_MALLOC
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <type_traits>

#include <hitchdyn/discretize.hpp>
#include <hitchdyn/models.hpp>
#include <hitchdyn/params.hpp>
#include <hitchdyn/riccati.hpp>

#include "check.hpp"
#include "no_alloc_solves.hpp"
#include "riccati_accuracy.hpp"

using namespace hitchdyn;

namespace {

using DynN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 12, 12>;
using DynB = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 12, 4>;
using DynR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;
using DynK = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 12>;
using Care = CareSolver<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>;
using Dare = DareSolver<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>;

double max_real_eig(const DynN& M) { return M.eigenvalues().real().maxCoeff(); }
double max_abs_eig(const DynN& M) { return M.eigenvalues().cwiseAbs().maxCoeff(); }

// ---- the weight checks (Cholesky with a shift) against the eigenvalue test they replaced ----------
// The reference: computed lambda_min(Q) >= -1e-10 max |q_ij| (Q) and > 0 (R), by a symmetric
// eigen-solve in long double (its own rounding far below the band the checks' comments bound).
// Q = U diag(lam) U' with U a random orthogonal matrix and lam_min placed at known multiples of the
// threshold: every Q the eigenvalue test refuses by more than the band (1.2e-12 of the largest entry
// for n <= 12) is refused, every Q it accepts by more than the band (2.1e-13) is accepted, at every
// size 1-12 and at scales 2^-1000 .. 2^1000 (the verdict sees Q's shape, not its scale).
DynN orthogonal(std::mt19937_64& rng, int n) {
  std::normal_distribution<double> g;
  DynN M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = g(rng);
  Eigen::HouseholderQR<DynN> qr(M);
  return qr.householderQ() * DynN::Identity(n, n);
}

void test_weight_checks(std::mt19937_64& rng) {
  using LD = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
  std::uniform_real_distribution<double> uni(0.1, 1.0);
  int refused = 0, accepted = 0;
  for (int n = 1; n <= 12; ++n) {
    for (int rep = 0; rep < 20; ++rep) {
      const DynN U = orthogonal(rng, n);
      // lam_min / max |q_ij| at these multiples of the threshold 1e-10 (negative: past it), or 0, or
      // a positive minimum; the other eigenvalues in [0.1, 1]
      for (double f : {-1e6, -100.0, -2.0, -1.05, -0.95, -0.5, 0.0, 0.5, 3.0}) {
        Eigen::VectorXd lam(n);
        for (int i = 0; i < n; ++i) lam(i) = uni(rng);
        lam(rep % n) = n == 1 ? (f < -1.0 ? -1.0 : 1.0) : 0.0;  // n = 1: the sign alone
        DynN Q = U * lam.asDiagonal() * U.transpose();
        Q = 0.5 * (Q + Q.transpose()).eval();
        if (n > 1) {
          const double qmax0 = Q.cwiseAbs().maxCoeff();
          Q += (f * 1e-10 * qmax0) * U.col(rep % n) * U.col(rep % n).transpose();
          Q = 0.5 * (Q + Q.transpose()).eval();
        }
        const double qmax = Q.cwiseAbs().maxCoeff();
        const LD Ql = Q.cast<long double>();
        Eigen::SelfAdjointEigenSolver<LD> es(Ql, Eigen::EigenvaluesOnly);
        const double lmin = double(es.eigenvalues().minCoeff()) / qmax;  // relative to the largest entry
        const bool refuse_clearly = lmin < -1e-10 - 1.2e-12, accept_clearly = lmin > -1e-10 + 2.1e-13;
        for (int e : {0, -1000, -300, 300, 1000}) {
          const DynN Qe = std::ldexp(1.0, e) * Q;
          const bool ok = detail::symmetric_psd<double, Eigen::Dynamic, 12>(Qe);
          if (refuse_clearly) CHECKF(!ok, "Q n=%d lam_min=%.3e of max, 2^%d: accepted", n, lmin, e);
          if (accept_clearly) CHECKF(ok, "Q n=%d lam_min=%.3e of max, 2^%d: refused", n, lmin, e);
          refused += refuse_clearly;
          accepted += accept_clearly;
        }
        // R (at most 4 x 4): positive definite iff the eigenvalue test says lambda_min > 0, outside
        // the band of 20 m^(5/2) u of the largest entry
        if (n <= 4) {
          const DynR R = Q;
          const bool ok = detail::symmetric_pd<double, Eigen::Dynamic, 4>(R);
          const double band = 20.0 * std::pow(double(n), 2.5) * 1.2e-16;
          if (lmin < -band) CHECKF(!ok, "R n=%d lam_min=%.3e of max: accepted", n, lmin);
          if (lmin > band) CHECKF(ok, "R n=%d lam_min=%.3e of max: refused", n, lmin);
        }
      }
    }
  }
  // both sides of the threshold were exercised at every scale (4 multiples past it, 5 inside)
  CHECKF(refused >= 12 * 20 * 4 * 5 && accepted >= 12 * 20 * 5 * 5, "weight checks: %d refused, %d accepted", refused,
         accepted);
  const auto psd = [](const DynN& M) { return detail::symmetric_psd<double, Eigen::Dynamic, 12>(M); };
  const auto pd = [](const DynR& M) { return detail::symmetric_pd<double, Eigen::Dynamic, 4>(M); };
  // the edges: Q = 0 and a semidefinite Q of rank one are weights; R singular in its digits is not
  CHECKF(psd(DynN::Zero(3, 3)), "Q = 0 refused");
  DynN Q1 = DynN::Ones(4, 4);
  CHECKF(psd(Q1), "Q = 1 1' refused");
  CHECKF(!psd(DynN(-Q1)), "Q = -1 1' accepted");
  DynR R2(2, 2);
  R2 << 1, 1, 1, 1;
  CHECKF(!pd(R2), "R = [1 1; 1 1] accepted");
  R2 << 1e-300, 0, 0, 2e-300;
  CHECKF(pd(R2), "R = diag(1e-300, 2e-300) refused");
  R2 << std::numeric_limits<double>::denorm_min(), 0, 0, 1;
  CHECKF(pd(R2), "R = diag(denorm_min, 1) refused");
  R2 << 0, 0, 0, 1;
  CHECKF(!pd(R2), "R = diag(0, 1) accepted");
  R2 << 1, 0, 0, -1e-300;
  CHECKF(!pd(R2), "R = diag(1, -1e-300) accepted");
  R2 << 1, 0.5, 0.4, 1;
  CHECKF(!pd(R2), "R not symmetric accepted");
}

// ---- closed forms -------------------------------------------------------------------------------
void test_scalar_closed_forms() {
  Care care;
  Dare dare;
  for (double a : {-2.0, 0.0, 0.5, 3.0}) {
    for (double q : {1e-3, 1.0, 7.0}) {
      for (double r : {0.01, 1.0, 50.0}) {
        DynN A(1, 1), Q(1, 1), X(1, 1);
        DynB B(1, 1);
        DynR R(1, 1);
        DynK K(1, 1);
        A << a; B << 1.0; Q << q; R << r;
        // CARE: 2 a X - X^2 / r + q = 0  ->  X = r (a + sqrt(a^2 + q / r)) = q / (sqrt(a^2 + q / r) - a)
        // (the first form for a >= 0, the second for a < 0: no cancellation); A = 0: X = sqrt(q r)
        Status s = care.solve(A, B, Q, R, X, K);
        const double sq = std::sqrt(a * a + q / r);
        const double Xc = a >= 0 ? r * (a + sq) : q / (sq - a);
        CHECKF(s == Status::Ok && std::abs(X(0, 0) - Xc) <= 1e-12 * Xc, "care a=%g q=%g r=%g: %s X=%.17g want %.17g", a, q,
               r, status_name(s), X(0, 0), Xc);
        if (a == 0.0) CHECKF(std::abs(X(0, 0) - std::sqrt(q * r)) <= 1e-12 * std::sqrt(q * r), "S = sqrt(QR)");
        CHECKF(std::abs(K(0, 0) - Xc / r) <= 1e-12 * Xc / r, "care K a=%g q=%g r=%g", a, q, r);
        // DARE: X^2 + X (r - a^2 r - q) - q r = 0 (positive root)
        s = dare.solve(A, B, Q, R, X, K);
        const double bq = r - a * a * r - q;
        const double Xd = (-bq + std::sqrt(bq * bq + 4 * q * r)) / 2;
        CHECKF(s == Status::Ok && std::abs(X(0, 0) - Xd) <= 1e-11 * Xd, "dare a=%g q=%g r=%g: %s X=%.17g want %.17g", a, q,
               r, status_name(s), X(0, 0), Xd);
        CHECKF(std::abs(K(0, 0) - X(0, 0) * a / (r + X(0, 0))) <= 1e-12 * (1 + std::abs(K(0, 0))), "dare K a=%g q=%g r=%g",
               a, q, r);
      }
    }
  }
}

// A refusal (IllConditioned) must have its documented cause, and the problem's condition must bear
// it out (riccati_accuracy.hpp): solve again reporting instead of refusing (residual_max = 1).
// Returns the lower bound on the condition number (0 when the subspace solve refused).
double check_refusal(const DynN& A, const DynB& B, const DynN& Q, const DynR& R, const RiccatiOptions& opt,
                     const char* what) {
  static Care report;
  report.options = opt;
  report.options.residual_max = 1.0;
  const Eigen::Index n = A.rows(), m = B.cols();
  DynN X(n, n);
  DynK K(m, n);
  RiccatiInfo ri;
  const Status sr = report.solve(A, B, Q, R, X, K, &ri);
  if (sr == Status::IllConditioned) {
    CHECKF(ri.rcond <= opt.rcond_min, "%s refused with rcond %.3g", what, ri.rcond);
    return 0.0;
  }
  const double bound = hdtest::care_backward_bound(n);
  const hdtest::CareAccuracy acc = hdtest::care_accuracy(A, B, Q, R, X);
  CHECKF(sr == Status::Ok && ri.residual > opt.residual_max, "%s: refused, then %s, residual %.3g", what, status_name(sr),
         ri.residual);
  CHECKF(acc.backward <= bound, "%s (refused): backward error %.3g > %.3g", what, acc.backward, bound);
  CHECKF(acc.kappa_lower * bound >= opt.residual_max, "%s refused a problem with condition >= %.3g only (residual %.3g)", what,
         acc.kappa_lower, ri.residual);
  return acc.kappa_lower;
}

// ---- random systems -----------------------------------------------------------------------------
// Gaussian A (n x n, 1 <= n <= 12) and B (n x m, m <= 4), Q = L L' + 1e-3 I, R = L L' + 0.1 I. A
// single-input system with 10-12 states is often ill-conditioned (X up to ~1e10, kappa ~1e20):
// the backward-error bound holds all the same, and a refusal must be justified (see
// riccati_accuracy.hpp).
void test_random(std::mt19937_64& rng, int count) {
  std::normal_distribution<double> N01(0.0, 1.0);
  std::uniform_int_distribution<int> nd(1, 12), md(1, 4);
  Care care;
  Dare dare;
  int ok_c = 0, refused_c = 0, ok_d = 0;
  double worst_eta = 0, worst_rel = 0, worst_d = 0, worst_dn = 0;
  for (int k = 0; k < count; ++k) {
    const int n = nd(rng), m = std::min(md(rng), n);
    DynN A(n, n), Q(n, n), X(n, n);
    DynB B(n, m);
    DynR R(m, m);
    DynK K(m, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) A(i, j) = N01(rng);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j) B(i, j) = N01(rng);
    DynN Lq(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) Lq(i, j) = N01(rng);
    Q = Lq * Lq.transpose() + 1e-3 * DynN::Identity(n, n);
    DynR Lr(m, m);
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j) Lr(i, j) = N01(rng);
    R = Lr * Lr.transpose() + 0.1 * DynR::Identity(m, m);
    RiccatiInfo inf;
    Status s = care.solve(A, B, Q, R, X, K, &inf);
    const double bound = hdtest::care_backward_bound(n);
    CHECKF(s == Status::Ok || s == Status::IllConditioned, "random care %d (n=%d m=%d): %s", k, n, m, status_name(s));
    if (s == Status::Ok) {
      ++ok_c;
      const hdtest::CareAccuracy acc = hdtest::care_accuracy(A, B, Q, R, X);
      worst_eta = std::max(worst_eta, acc.backward / bound);
      worst_rel = std::max(worst_rel, acc.relative);
      CHECKF(acc.backward <= bound,
             "random care %d (n=%d m=%d): backward error %.3g > 30 n eps = %.3g (relative residual %.3g, "
             "refinements %d, solver's residual %.3g, base %.3g)",
             k, n, m, acc.backward, bound, acc.relative, inf.refinements, inf.residual, inf.residual_base);
      CHECKF(max_real_eig(A - B * K) < 0, "random care %d: closed loop not stable", k);
    } else if (s == Status::IllConditioned) {
      ++refused_c;
      const std::string what = ::hdtest::format("random care %d (n=%d m=%d)", k, n, m);
      (void)check_refusal(A, B, Q, R, care.options, what.c_str());
    }
    // discrete: scale A to spectral radius around 1.3 (some unstable modes)
    const DynN Ad = A * (1.3 / max_abs_eig(A));
    s = dare.solve(Ad, B, Q, R, X, K);
    CHECKF(s == Status::Ok, "random dare %d n=%d m=%d: %s", k, n, m, status_name(s));
    if (s == Status::Ok) {
      ++ok_d;
      const hdtest::DareAccuracy acc = hdtest::dare_accuracy(Ad, B, Q, R, X);
      worst_d = std::max(worst_d, acc.relative);
      worst_dn = std::max(worst_dn, acc.normalized / hdtest::dare_residual_bound(n));
      CHECKF(acc.relative < 1e-12, "random dare %d residual %g (n=%d m=%d)", k, acc.relative, n, m);
      CHECKF(acc.normalized <= hdtest::dare_residual_bound(n), "random dare %d: normalized residual %.3g > 30 n eps (n=%d m=%d)",
             k, acc.normalized, n, m);
      CHECKF(max_abs_eig(Ad - B * K) < 1, "random dare %d: closed loop not stable", k);
    }
  }
  std::printf("random: %d/%d care ok, %d refused (worst backward error %.3f of its bound 30 n eps, worst relative "
              "residual %.2e), %d/%d dare ok (worst normalized residual %.3f of its bound, worst relative residual %.2e)\n",
              ok_c, count, refused_c, worst_eta, worst_rel, ok_d, count, worst_dn, worst_d);
}

// ---- hard cases: the refinement is what makes the base methods accurate -----------------------------
void test_hard_cases() {
  // A lightly damped oscillator chain with a tiny control weight on a nearly uncontrollable mode and
  // an almost undetectable one: Hamiltonian eigenvalues within ~1e-4 of the imaginary axis.
  const int n = 6;
  DynN A(n, n), Q(n, n), X(n, n);
  DynB B(n, 1);
  DynR R(1, 1);
  DynK K(1, n);
  A.setZero();
  for (int i = 0; i < 3; ++i) {
    const double w = 1.0 + i;
    A(2 * i, 2 * i + 1) = w;
    A(2 * i + 1, 2 * i) = -w;
    A(2 * i + 1, 2 * i + 1) = -1e-4;
  }
  B << 0, 1, 0, 1e-3, 0, 1;
  Q.setIdentity();
  Q(2, 2) = Q(3, 3) = 1e-8;
  R << 1e-6;
  // each solver unrefined (with no bound on its backward error) and with three refinement steps; it
  // reports, does not refuse, so that both can be compared
  const auto configured = [](auto& solver, int refine) {
    solver.options.max_refinements = refine;
    solver.options.residual_max = 1.0;
    if (refine == 0) solver.options.backward_factor = std::numeric_limits<double>::infinity();
  };
  // one solve and its report: the criterion is the backward error (CARE) or the normalized residual (DARE)
  struct HardRun {
    Status s;
    double criterion, bound;
  };
  const auto run = [&](auto& solver, const DynN& Ax, const DynB& Bx, int refine) {
    constexpr bool care = std::is_same_v<std::decay_t<decltype(solver)>, Care>;
    const char* what = care ? "care" : "dare";
    configured(solver, refine);
    RiccatiInfo inf;
    const Status s = solver.solve(Ax, Bx, Q, R, X, K, &inf);
    double relative, criterion, bound;
    if constexpr (care) {
      const hdtest::CareAccuracy acc = hdtest::care_accuracy(Ax, Bx, Q, R, X);
      relative = acc.relative, criterion = acc.backward, bound = hdtest::care_backward_bound(n);
    } else {
      const hdtest::DareAccuracy acc = hdtest::dare_accuracy(Ax, Bx, Q, R, X);
      relative = acc.relative, criterion = acc.normalized, bound = hdtest::dare_residual_bound(n);
    }
    std::printf("hard %s (refinements %d, taken %d): %s, residual base %.2e final %.2e (independent %.2e), %s %.2e "
                "(bound %.2e), margin %.2e\n",
                what, refine, inf.refinements, status_name(s), inf.residual_base, inf.residual, relative,
                care ? "backward error" : "normalized residual", criterion, bound, inf.margin);
    CHECKF(s == Status::Ok, "hard %s: %s", what, status_name(s));
    if (refine > 0) {
      CHECKF(relative < 1e-13, "hard %s refined residual %g", what, relative);
      CHECKF(criterion <= bound, "hard %s criterion %g (bound %g)", what, criterion, bound);
      if (care) CHECKF(inf.residual <= inf.residual_base, "refinement must not worsen the residual");
    }
    return HardRun{s, criterion, bound};
  };
  for (int refine : {0, 3}) {
    Care care;
    (void)run(care, A, B, refine);
  }
  // discrete counterpart: poles within 1e-4 of the unit circle
  DynN Ad(n, n);
  DynB Bd(n, 1);
  const Status sd = c2d<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>(A, B, 0.05, Ad, Bd);
  CHECKF(sd == Status::Ok, "c2d");
  for (int refine : {0, 3}) {
    Dare dare;
    const HardRun r = run(dare, Ad, Bd, refine);
    // the criterion has teeth: SDA alone, this close to the unit circle, does not meet it
    if (refine == 0) CHECKF(r.criterion > r.bound, "unrefined hard dare %g", r.criterion);
  }
}

// ---- statuses -----------------------------------------------------------------------------------
/// RiccatiOptions::stabilizable_known skips the PBH test and nothing else: a wrong vouch must not
/// give an Ok (no stabilizing solution exists, so some later check refuses), and a right one gives the
/// same result, bit for bit, as the solve with the test.
void test_stabilizable_known() {
  DynN A(2, 2), Q(2, 2), X(2, 2), X0(2, 2);
  DynB B(2, 1);
  DynR R(1, 1);
  DynK K(1, 2), K0(1, 2);
  Q.setIdentity();
  R << 1;
  const auto check_pair = [&](const char* what, bool stabilizable) {
    Care care, vouched;
    Dare dare, dvouched;
    vouched.options.stabilizable_known = true;
    dvouched.options.stabilizable_known = true;
    X.setConstant(42.0);
    K.setConstant(42.0);
    const Status sc = vouched.solve(A, B, Q, R, X, K);
    if (!stabilizable) {
      CHECKF(care.solve(A, B, Q, R, X0, K0) == Status::NotStabilizable, "%s: care without the vouch", what);
      CHECKF(sc != Status::Ok, "%s: vouched care gave Ok", what);
      CHECKF(X(0, 0) == 42.0 && K(0, 0) == 42.0, "%s: vouched care wrote its outputs on failure", what);
    } else {
      CHECKF(care.solve(A, B, Q, R, X0, K0) == Status::Ok && sc == Status::Ok, "%s: care %s", what, status_name(sc));
      CHECKF(X == X0 && K == K0, "%s: vouched care differs", what);
    }
    // the discrete counterpart: the same pair with A scaled into the unit circle's terms
    const DynN Ad = DynN::Identity(2, 2) + 0.1 * A;
    X.setConstant(42.0);
    K.setConstant(42.0);
    const Status sd = dvouched.solve(Ad, B, Q, R, X, K);
    if (!stabilizable) {
      CHECKF(dare.solve(Ad, B, Q, R, X0, K0) == Status::NotStabilizable, "%s: dare without the vouch", what);
      CHECKF(sd != Status::Ok, "%s: vouched dare gave Ok", what);
      CHECKF(X(0, 0) == 42.0 && K(0, 0) == 42.0, "%s: vouched dare wrote its outputs on failure", what);
    } else {
      CHECKF(dare.solve(Ad, B, Q, R, X0, K0) == Status::Ok && sd == Status::Ok, "%s: dare %s", what, status_name(sd));
      CHECKF(X == X0 && K == K0, "%s: vouched dare differs", what);
    }
    std::printf("stabilizable_known, %s: care %s, dare %s\n", what, status_name(sc), status_name(sd));
  };
  A << 1, 0, 0, -1;
  B << 0, 1;
  check_pair("unstable mode not reachable", false);
  A << 0, 0, 0, -1;
  check_pair("integrator not reachable", false);
  A << 1, 0, 0, -1;
  B << 1, 1;
  check_pair("reachable", true);
}

void test_statuses() {
  Care care;
  Dare dare;
  DynN A(2, 2), Q(2, 2), X(2, 2);
  DynB B(2, 1);
  DynR R(1, 1);
  DynK K(1, 2);
  Q.setIdentity();
  R << 1;
  X.setConstant(42.0);
  K.setConstant(42.0);
  // unstable mode not reachable
  A << 1, 0, 0, -1;
  B << 0, 1;
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "care not stabilizable");
  CHECKF(X(0, 0) == 42.0 && K(0, 0) == 42.0, "output untouched on failure");
  B << 1e-13, 1;
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "care nearly not stabilizable");
  // weakly stabilizable: the unstable mode reached through a coupling of 1e-7 (X ~ 1e14), or 1e-5
  for (double coupling : {1e-7, 1e-5, 1e-4}) {
    B << coupling, 1;
    RiccatiInfo inf;
    const Status sw = care.solve(A, B, Q, R, X, K, &inf);
    const std::string what = ::hdtest::format("coupling %g", coupling);
    double kappa = -1;
    if (sw == Status::IllConditioned) kappa = check_refusal(A, B, Q, R, care.options, what.c_str());
    else CHECKF(sw == Status::Ok && hdtest::care_accuracy(A, B, Q, R, X).backward <= hdtest::care_backward_bound(2),
                "%s: %s", what.c_str(), status_name(sw));
    std::printf("weakly stabilizable care, coupling %g: %s, rcond %.2e, residual %.2e, condition >= %.2e\n", coupling,
                status_name(sw), inf.rcond, inf.residual, kappa);
  }
  X.setConstant(42.0);
  // marginal mode on the imaginary axis: must be controllable
  A << 0, 0, 0, -1;
  B << 0, 1;
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "care integrator not reachable");
  // stabilizable, but (Q, A) not detectable on the imaginary axis: no stabilizing solution
  A << 0, 1, -1, 0;
  B << 0, 1;
  Q.setZero();
  Status s = care.solve(A, B, Q, R, X, K);
  CHECKF(s == Status::NoStabilizingSolution, "care imaginary-axis mode, Q = 0: %s", status_name(s));
  CHECKF(X(0, 0) == 42.0, "output untouched on failure");
  Q.setIdentity();
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::Ok, "care oscillator, Q = I");
  // bad weights and sizes
  const DynN Xok = X;
  R << 0;
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "R = 0");
  CHECKF(dare.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "dare R = 0");
  R << -1;
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "R < 0");
  R << 1;
  Q << 1, 0, 0, -1;
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "Q indefinite");
  CHECKF(dare.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "dare Q indefinite");
  Q << 1, 0.5, 0, 1;
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "Q not symmetric");
  Q.setIdentity();
  {
    DynN Q3 = DynN::Identity(3, 3);
    CHECKF(care.solve(A, B, Q3, R, X, K) == Status::InvalidArgument, "Q of the wrong size");
    CHECKF(dare.solve(A, B, Q3, R, X, K) == Status::InvalidArgument, "dare Q of the wrong size");
    DynR R2 = DynR::Identity(2, 2);
    CHECKF(care.solve(A, B, Q, R2, X, K) == Status::InvalidArgument, "R of the wrong size");
  }
  B(1, 0) = std::numeric_limits<double>::infinity();
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "B not finite");
  CHECKF(dare.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "dare B not finite");
  B << 0, 1;
  A(0, 0) = std::nan("");
  CHECKF(care.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "A not finite");
  CHECKF(dare.solve(A, B, Q, R, X, K) == Status::InvalidArgument, "dare A not finite");
  CHECKF(X == Xok, "output untouched on failure");
  // discrete
  A << 2, 0, 0, 0.5;
  B << 0, 1;
  CHECKF(dare.solve(A, B, Q, R, X, K) == Status::NotStabilizable, "dare not stabilizable");
  const double c = std::cos(0.3), sn = std::sin(0.3);
  A << c, sn, -sn, c;
  Q.setZero();
  s = dare.solve(A, B, Q, R, X, K);
  CHECKF(s == Status::NoStabilizingSolution, "dare unit-circle mode, Q = 0: %s", status_name(s));
}

// ---- badly scaled, well-posed problems on the nominal model --------------------------------------
// Refused with NoStabilizingSolution before the balancing and the stagnation stop (the iteration
// stalled at a relative step of 2-4e-13, above its stopping tolerance): cheap control, weights
// scaled by 1e6, states in milli-units (a diagonal similarity x = T x~: A~ = T^-1 A T, B~ = T^-1 B,
// Q~ = T Q T, and the solution X~ = T X T). Each must be solved with Ok, a stable closed loop and
// the a-priori backward-error bound; the rescaled solutions must map back onto the unscaled ones.
/// The nominal model at 120 km/h with the rear steer as the input, continuous and at 10 ms (zero-order hold).
struct NominalProblem {
  DynN A, Ad;
  DynB B, Bd;
};

NominalProblem nominal_problem() {
  LinearModel<> lin;
  CHECKF(lin.init(nominal<>(), 120.0 / 3.6) == Status::Ok, "nominal linear model");
  NominalProblem p{lin.A(), DynN(4, 4), lin.B().col(kDeltaR), DynB(4, 1)};
  CHECKF((c2d<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>(p.A, p.B, 0.01, p.Ad, p.Bd)) == Status::Ok, "c2d");
  return p;
}

void test_badly_scaled() {
  const NominalProblem np = nominal_problem();
  const int n = 4;
  const DynN &A = np.A, &Ad = np.Ad;
  const DynB &B = np.B, &Bd = np.Bd;
  static Care care;
  static Dare dare;
  const auto solve_both = [&](const DynN& Ac, const DynB& Bc, const DynN& Adc, const DynB& Bdc, const DynN& Q,
                              const DynR& R, DynN& X, DynN& Xd, const char* what) {
    DynK K(1, n), Kd(1, n);
    RiccatiInfo inf;
    const Status s = care.solve(Ac, Bc, Q, R, X, K, &inf);
    const hdtest::CareAccuracy acc = hdtest::care_accuracy(Ac, Bc, Q, R, X);
    CHECKF(s == Status::Ok && acc.backward <= hdtest::care_backward_bound(n) && max_real_eig(Ac - Bc * K) < 0,
           "care %s: %s, backward error %.3g (bound %.3g)", what, status_name(s), acc.backward,
           hdtest::care_backward_bound(n));
    const Status sd = dare.solve(Adc, Bdc, Q, R, Xd, Kd, &inf);
    const hdtest::DareAccuracy dacc = hdtest::dare_accuracy(Adc, Bdc, Q, R, Xd);
    CHECKF(sd == Status::Ok && dacc.normalized <= hdtest::dare_residual_bound(n) && max_abs_eig(Adc - Bdc * Kd) < 1,
           "dare %s: %s, normalized residual %.3g (bound %.3g)", what, status_name(sd), dacc.normalized,
           hdtest::dare_residual_bound(n));
  };
  const DynN I = DynN::Identity(n, n);
  DynN X(n, n), Xd(n, n);
  DynR R(1, 1);
  for (double r : {3e-4, 1e-4, 1e-6}) {
    R << r;
    const std::string what = ::hdtest::format("R = %g", r);
    solve_both(A, B, Ad, Bd, I, R, X, Xd, what.c_str());
  }
  R << 1.0;
  solve_both(A, B, Ad, Bd, 1e6 * I, R, X, Xd, "Q = 1e6 I");
  DynN X1(n, n), Xd1(n, n);
  solve_both(A, B, Ad, Bd, I, R, X1, Xd1, "Q = I");
  const double t_sets[2][4] = {{1e-3, 1e-3, 1e-3, 1e-3}, {1e-3, 1.0, 1e3, 1e-3}};
  for (const auto& t : t_sets) {
    DynN T = DynN::Zero(n, n), Ti = DynN::Zero(n, n);
    for (int i = 0; i < n; ++i) {
      T(i, i) = t[i];
      Ti(i, i) = 1.0 / t[i];
    }
    const DynN At = Ti * A * T, Adt = Ti * Ad * T, Qt = T * I * T;
    const DynB Bt = Ti * B, Bdt = Ti * Bd;
    const std::string what = ::hdtest::format("states scaled by (%g, %g, %g, %g)", t[0], t[1], t[2], t[3]);
    solve_both(At, Bt, Adt, Bdt, Qt, R, X, Xd, what.c_str());
    // X~ = T X T back in the unscaled units: the same solution, to the conditioning of the problem
    const double e = (Ti * X * Ti - X1).norm() / X1.norm(), ed = (Ti * Xd * Ti - Xd1).norm() / Xd1.norm();
    CHECKF(e < 1e-8 && ed < 1e-8, "%s: back in the given units the solution differs by %.3g (care), %.3g (dare)",
           what.c_str(), e, ed);
  }
}

// ---- weights at the ends of the floating-point range ------------------------------------------
// The equation is homogeneous: (Q, R) -> (s Q, s R) gives s X and the same K, exactly for s a power
// of 2. Criteria built from Eigen's norm() (which squares the entries) saw the residual of a
// solution of size 1e-302 as 0: the doubling stopped after one step and returned that X as Ok.
void test_extreme_weights() {
  const NominalProblem np = nominal_problem();
  const int n = 4;
  const DynN Q = DynN::Identity(n, n);
  static Care care;
  static Dare dare;
  DynR R(1, 1);
  R << 1.0;
  DynN X1(n, n), Xd1(n, n);
  DynK K1(1, n), Kd1(1, n);
  CHECKF(care.solve(np.A, np.B, Q, R, X1, K1) == Status::Ok && dare.solve(np.Ad, np.Bd, Q, R, Xd1, Kd1) == Status::Ok,
         "the unscaled problem");
  for (int k : {-1000, -900, -500, 500, 900}) {
    const double sc = std::ldexp(1.0, k);
    DynN X(n, n), Xd(n, n);
    DynK K(1, n), Kd(1, n);
    const Status s = care.solve(np.A, np.B, sc * Q, sc * R, X, K), sd = dare.solve(np.Ad, np.Bd, sc * Q, sc * R, Xd, Kd);
    // an Ok must be the solution; a refusal is allowed only beyond 2^+-900, where X G X's entries leave the range
    const bool may_refuse = std::abs(k) > 900;
    CHECKF(s == Status::Ok || (may_refuse && s != Status::Ok), "care, weights scaled by 2^%d: %s", k, status_name(s));
    CHECKF(sd == Status::Ok || (may_refuse && sd != Status::Ok), "dare, weights scaled by 2^%d: %s", k, status_name(sd));
    if (s == Status::Ok) {
      const double e = (std::ldexp(1.0, -k) * X - X1).norm() / X1.norm(), ek = (K - K1).norm() / K1.norm();
      CHECKF(e < 1e-10 && ek < 1e-10, "care, weights scaled by 2^%d: X / s differs by %.3g, K by %.3g", k, e, ek);
    }
    if (sd == Status::Ok) {
      const double e = (std::ldexp(1.0, -k) * Xd - Xd1).norm() / Xd1.norm(), ek = (Kd - Kd1).norm() / Kd1.norm();
      CHECKF(e < 1e-10 && ek < 1e-10, "dare, weights scaled by 2^%d: X / s differs by %.3g, K by %.3g", k, e, ek);
    }
  }
  // the input the fuzz harness found: a nearly uncontrolled DARE (B ~ 1e-110) with Q ~ 1e-302, whose
  // solution is X11 = Q11 / (1 - a11^2) to rounding (K ~ 1e-110 X11 / R)
  DynN A2(2, 2), Q2(2, 2), X2(2, 2);
  DynB B2(2, 1);
  DynR R2(1, 1);
  DynK K2(1, 2);
  A2 << -0.125, 1.1511053428638775e-168, 0, 0;
  B2 << 2.0924533031498805e-110, 2.0924533037294956e-110;
  Q2 << 1.4330332474818041e-302, 0, 0, 0;
  R2 << 1.1920928955078125e-07;
  const Status s2 = dare.solve(A2, B2, Q2, R2, X2, K2);
  const double x11 = Q2(0, 0) / (1.0 - A2(0, 0) * A2(0, 0));
  CHECKF(s2 == Status::Ok && std::abs(X2(0, 0) - x11) <= 4 * std::numeric_limits<double>::epsilon() * x11,
         "tiny DARE: %s, X11 %.17g against %.17g", status_name(s2), X2(0, 0), x11);
  // another fuzz find: B ~ 2e-110 against X ~ 3e-208, so every term of B' X lies below the smallest
  // subnormal; (B' X) A came out 0 and K = 0 was reported Ok, where the gain of X is 6.3e-312 (the
  // term B2 X21 A12 / R). The gain's products are now formed at a scale clear of the subnormal range
  // and undone at the end: K is then a nonzero subnormal, which the finish refuses as it refuses
  // any K formed among subnormals (an Ok would have to carry that K to rounding)
  {
    DynN A4(2, 2), Q4(2, 2), X4(2, 2);
    DynB B4(2, 1);
    DynR R4(1, 1);
    DynK K4(1, 2);
    A4 << 0.125, 579546124.77149534, 0, 0;
    B4 << 2.092453303745745e-110, 2.0924533037294956e-110;
    Q4 << 8.3510597255916414e-226, 8.3510601326941735e-226, 8.3510601326941735e-226, 8.3510605397967447e-226;
    R4 << 1.1920928955078125e-07;
    X4.setConstant(9.0);
    K4.setConstant(9.0);
    const Status s6 = dare.solve(A4, B4, Q4, R4, X4, K4);
    // the gain of the solution X = Q + A' X A - ..., K2 = B2 X21 A12 / R to first order in B: nonzero
    const double k2 = B4(1) * Q4(1, 0) * A4(0, 1) / R4(0, 0);
    CHECKF(s6 != Status::Ok || (K4(0, 1) != 0.0 && std::abs(K4(0, 1) - k2) <= 1e-3 * std::abs(k2)),
           "DARE with B' X below the subnormals: %s, K %.6g %.6g (the gain's K2 about %.6g)", status_name(s6), K4(0, 0),
           K4(0, 1), k2);
    CHECKF(s6 == Status::Ok || (X4(0, 0) == 9.0 && K4(0, 0) == 9.0), "DARE refused: X and K untouched");
  }
  // a second fuzz find: Q = 1.6e-316 (subnormal), so X is subnormal too and known to ~25 bits, which
  // the criterion in double cannot see: refused; the same problem with Q scaled by 2^200 is solved
  // and is 2^200 times the first's solution as it would be (B' X B stays negligible against R)
  A2 << 0.3750000000000001, 0.3750000000000001, 0.3750000000000001, 0.3750000000000001;
  B2 << 3.823586146486942e-145, -9.747084767624351e-159;
  Q2 << 1.6190314e-316, 0, 0, 0;
  R2 << 1024.0;
  X2.setConstant(9.0);
  const Status s3 = dare.solve(A2, B2, Q2, R2, X2, K2);
  CHECKF(s3 == Status::IllConditioned && X2(0, 0) == 9.0, "subnormal DARE: %s (IllConditioned, X untouched)",
         status_name(s3));
  // a third fuzz find: a CARE whose G = B R^-1 B' overflows (b = 4.1e233, r = 1.2e-5; the solution,
  // X = 3.5e-267, is a double, but G is not): it came back Ok with X = Q and K = -0; now refused
  {
    CareSolver<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4> care1;
    DynN Ag(1, 1), Qg(1, 1), Xg(1, 1);
    DynB Bg(1, 1);
    DynR Rg(1, 1);
    DynK Kg(1, 1);
    Ag << -9.7978178940738907e-77;
    Bg << 4.1458930201297671e+233;
    Qg << 1.7573138352253844e-61;
    Rg << 1.184654823305209e-05;
    Xg.setConstant(9.0);
    Kg.setConstant(9.0);
    const Status s5 = care1.solve(Ag, Bg, Qg, Rg, Xg, Kg);
    CHECKF(s5 == Status::IllConditioned && Xg(0, 0) == 9.0 && Kg(0, 0) == 9.0,
           "CARE with an overflowing G: %s (IllConditioned, X and K untouched)", status_name(s5));
  }
  const DynN Q3 = std::ldexp(1.0, 200) * Q2;
  const Status s4 = dare.solve(A2, B2, Q3, R2, X2, K2);
  // X = sum_k A'^k Q A^k with A = 0.375 [1 1; 1 1] = 0.75 P (P the projection on (1, 1) / sqrt 2):
  // X11 = Q11 (1 + sum_{k>=1} 0.75^(2k) / 4) = Q11 (1 + 0.5625 / (4 (1 - 0.5625)))
  const double x11b = Q3(0, 0) * (1.0 + 0.5625 / (4.0 * (1.0 - 0.5625)));
  CHECKF(s4 == Status::Ok && std::abs(X2(0, 0) - x11b) <= 1e-14 * x11b, "scaled-up DARE: %s, X11 %.17g against %.17g",
         status_name(s4), X2(0, 0), x11b);
}

// ---- c2d with a state matrix far below 1 ------------------------------------------------------
// B's columns were scaled to the size of A Ts: with A Ts subnormal (a fuzz find: 3.07e-319) B Ts went
// subnormal too and Bd came back with 12 bits (3.184326171875 for 3.184313725476386). With A Ts this
// small, Bd = B Ts and Ad = I + A Ts to rounding.
void test_c2d_tiny_state_matrix() {
  for (double a : {3.0727918777450488e-319, 1e-300, 1e-200, 1e-100}) {
    DynN A = DynN::Zero(3, 3), Ad(3, 3);
    DynB B(3, 1), Bd(3, 1);
    A(0, 1) = a;
    A(1, 2) = a;
    B << 3.184313725476386, 1.0, -2.0;
    const Status s = c2d<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>(A, B, 1.0, Ad, Bd);
    CHECKF(s == Status::Ok && (Bd - B).cwiseAbs().maxCoeff() <= 4 * std::numeric_limits<double>::epsilon() * 3.2 &&
               (Ad - DynN::Identity(3, 3) - A).cwiseAbs().maxCoeff() <= 4 * std::numeric_limits<double>::epsilon(),
           "c2d with A entries %g: %s, Bd - B Ts %.3g", a, status_name(s), (Bd - B).cwiseAbs().maxCoeff());
  }
  // a fuzz find: subnormal entries beside entries of 3.5; the balancing pushed entries into subnormals
  // and Ad(1, 2) came back 0.0015. Against the series: Ad = I + A Ts + (A Ts)^2 / 2 + ... to 1e-15
  DynN A(3, 3), Ad(3, 3), Ser = DynN::Identity(3, 3), term = DynN::Identity(3, 3);
  DynB B = DynB::Zero(3, 2), Bd(3, 2);
  A << 1.398315822562911e-76, 9.5612732567030032e-308, -3.5137253999710083, -3.5137253999710083,
      -3.5137253999710083, -3.5137253999710083, 1.6060595590625211e-314, -0.0, 0.0;
  B(0, 0) = 1.1298139424497297e-76;
  const double Ts = 0.015625;
  for (int k = 1; k <= 20; ++k) {
    term = (term * A * Ts / double(k)).eval();
    Ser += term;
  }
  const Status s = c2d<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>(A, B, Ts, Ad, Bd);
  CHECKF(s == Status::Ok && (Ad - Ser).cwiseAbs().maxCoeff() <= 1e-15, "c2d with subnormal entries: %s, Ad(1, 2) %.17g against %.17g",
         status_name(s), Ad(1, 2), Ser(1, 2));
}

// ---- no allocation in a solve -------------------------------------------------------------------
void test_no_allocation() {
  // the 6-state chain of test_riccati_fixed.cpp, at run-time size
  DynN A(6, 6), Q(6, 6), X(6, 6), Xd(6, 6);
  DynB B(6, 1);
  DynR R(1, 1);
  DynK K(1, 6), Kd(1, 6);
  A.setZero();
  for (int i = 0; i < 5; ++i) A(i, i + 1) = 1.0;
  A(5, 0) = 0.3;
  B.setZero();
  B(5, 0) = 1.0;
  Q.setIdentity();
  R << 1.0;
  const DynN Ad = 0.5 * A;
  // the solvers are large (the work matrices): static storage, neither stack nor heap
  static Care care_s;
  static Dare dare_s;
  hdtest::check_solves_allocate_nothing(care_s, dare_s, A, Ad, B, Q, R, X, K, Xd, Kd,
                                        "CareSolver<double, Dynamic, Dynamic, 12, 4>");
  CHECKF(hdtest::care_accuracy(A, B, Q, R, X).backward <= hdtest::care_backward_bound(6), "care in the no-allocation run");
  CHECKF(hdtest::dare_accuracy(Ad, B, Q, R, Xd).normalized <= hdtest::dare_residual_bound(6), "dare in the no-allocation run");
}

}  // namespace

int main(int argc, char** argv) {
  const hdtest::Args args = hdtest::parse(argc, argv);
  std::mt19937_64 rng(args.seed);
  std::printf("test_riccati: seed %u, count %d\n", args.seed, args.count);
  test_scalar_closed_forms();
  test_random(rng, std::max(1, std::min(args.count, 300)));
  test_hard_cases();
  test_badly_scaled();
  test_extreme_weights();
  test_c2d_tiny_state_matrix();
  test_statuses();
  test_stabilizable_known();
  test_weight_checks(rng);
  test_no_allocation();
  return hdtest::finish("test_riccati");
}
