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
  for (int refine : {0, 3}) {
    Care care;
    care.options.max_refinements = refine;
    care.options.residual_max = 1.0;  // report, do not refuse, so both can be compared
    if (refine == 0) care.options.backward_factor = std::numeric_limits<double>::infinity();
    RiccatiInfo inf;
    const Status s = care.solve(A, B, Q, R, X, K, &inf);
    const hdtest::CareAccuracy acc = hdtest::care_accuracy(A, B, Q, R, X);
    std::printf("hard care (refinements %d, taken %d): %s, residual base %.2e final %.2e (independent %.2e), backward error "
                "%.2e (bound %.2e), margin %.2e\n",
                refine, inf.refinements, status_name(s), inf.residual_base, inf.residual, acc.relative, acc.backward,
                hdtest::care_backward_bound(n), inf.margin);
    CHECKF(s == Status::Ok, "hard care: %s", status_name(s));
    if (refine > 0) {
      CHECKF(acc.relative < 1e-13, "hard care refined residual %g", acc.relative);
      CHECKF(acc.backward <= hdtest::care_backward_bound(n), "hard care backward error %g", acc.backward);
      CHECKF(inf.residual <= inf.residual_base, "refinement must not worsen the residual");
    }
  }
  // discrete counterpart: poles within 1e-4 of the unit circle
  DynN Ad(n, n);
  DynB Bd(n, 1);
  const Status sd = c2d<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>(A, B, 0.05, Ad, Bd);
  CHECKF(sd == Status::Ok, "c2d");
  for (int refine : {0, 3}) {
    Dare dare;
    dare.options.max_refinements = refine;
    dare.options.residual_max = 1.0;
    if (refine == 0) dare.options.backward_factor = std::numeric_limits<double>::infinity();
    RiccatiInfo inf;
    const Status s = dare.solve(Ad, Bd, Q, R, X, K, &inf);
    const hdtest::DareAccuracy acc = hdtest::dare_accuracy(Ad, Bd, Q, R, X);
    std::printf("hard dare (refinements %d, taken %d): %s, residual base %.2e final %.2e (independent %.2e), normalized "
                "residual %.2e (bound %.2e)\n",
                refine, inf.refinements, status_name(s), inf.residual_base, inf.residual, acc.relative, acc.normalized,
                hdtest::dare_residual_bound(n));
    CHECKF(s == Status::Ok, "hard dare: %s", status_name(s));
    // the criterion has teeth: SDA alone, this close to the unit circle, does not meet it
    if (refine == 0) CHECKF(acc.normalized > hdtest::dare_residual_bound(n), "unrefined hard dare %g", acc.normalized);
    if (refine > 0) {
      CHECKF(acc.relative < 1e-13, "hard dare refined residual %g", acc.relative);
      CHECKF(acc.normalized <= hdtest::dare_residual_bound(n), "hard dare normalized residual %g", acc.normalized);
    }
  }
}

// ---- statuses -----------------------------------------------------------------------------------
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
void test_badly_scaled() {
  LinearModel<> lin;
  CHECKF(lin.init(nominal<>(), 120.0 / 3.6) == Status::Ok, "nominal linear model");
  const int n = 4;
  const DynN A = lin.A();
  const DynB B = lin.B().col(kDeltaR);
  DynN Ad(n, n);
  DynB Bd(n, 1);
  CHECKF((c2d<double, Eigen::Dynamic, Eigen::Dynamic, 12, 4>(A, B, 0.01, Ad, Bd)) == Status::Ok, "c2d");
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
  test_statuses();
  test_no_allocation();
  return hdtest::finish("test_riccati");
}
