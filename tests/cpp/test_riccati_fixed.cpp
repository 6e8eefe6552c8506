// Tests of the Riccati solvers at compile-time size (N = 6, M = 1, the size of the design's
// augmented plant): the solves are accurate (the backward-error bound of riccati_accuracy.hpp) and
// stabilizing on a chain of integrators and on random systems, and allocate nothing on the heap.
//
// Standalone program: `test_riccati_fixed [--seed S] [--count N]` (N random 6 x 1 systems, at most
// 100); returns non-zero on failure.
#define EIGEN_RUNTIME_NO_MALLOC
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include <hitchdyn/riccati.hpp>

#include "check.hpp"
#include "no_alloc_solves.hpp"
#include "riccati_accuracy.hpp"

using namespace hitchdyn;

namespace {

using M6 = Eigen::Matrix<double, 6, 6>;
using B6 = Eigen::Matrix<double, 6, 1>;
using R1 = Eigen::Matrix<double, 1, 1>;
using K6 = Eigen::Matrix<double, 1, 6>;

double max_real_eig(const M6& M) { return Eigen::EigenSolver<M6>(M, false).eigenvalues().real().maxCoeff(); }
double max_abs_eig(const M6& M) { return Eigen::EigenSolver<M6>(M, false).eigenvalues().cwiseAbs().maxCoeff(); }

// A chain of integrators closed by a 0.3 feedback (one unstable real mode), input at the end.
void chain(M6& A, B6& B) {
  A.setZero();
  for (int i = 0; i < 5; ++i) A(i, i + 1) = 1.0;
  A(5, 0) = 0.3;
  B.setZero();
  B(5) = 1.0;
}

// ---- accuracy -------------------------------------------------------------------------------------
void test_accuracy(std::mt19937_64& rng, int count) {
  // the solvers are large (the work matrices): static storage, neither stack nor heap
  static CareSolver<double, 6, 1> care_s;
  static DareSolver<double, 6, 1> dare_s;
  CareSolver<double, 6, 1>* care = &care_s;
  DareSolver<double, 6, 1>* dare = &dare_s;
  M6 A, Q = M6::Identity(), X;
  B6 B;
  R1 R;
  R << 1.0;
  K6 K;
  chain(A, B);
  RiccatiInfo inf;
  Status s = care->solve(A, B, Q, R, X, K, &inf);
  const double bound = hdtest::care_backward_bound(6);
  const hdtest::CareAccuracy acc = hdtest::care_accuracy(A, B, Q, R, X);
  std::printf("chain care: %s, backward error %.2e (bound %.2e), refinements %d, margin %.3g\n", status_name(s), acc.backward,
              bound, inf.refinements, inf.margin);
  CHECKF(s == Status::Ok && acc.backward <= bound, "chain care: %s, backward error %.3g", status_name(s), acc.backward);
  CHECKF(max_real_eig(A - B * K) < 0, "chain care closed loop");
  const M6 Ad = 0.5 * A;
  s = dare->solve(Ad, B, Q, R, X, K);
  const hdtest::DareAccuracy dacc = hdtest::dare_accuracy(Ad, B, Q, R, X);
  CHECKF(s == Status::Ok && dacc.normalized <= hdtest::dare_residual_bound(6), "chain dare: %s, normalized residual %.3g",
         status_name(s), dacc.normalized);
  CHECKF(max_abs_eig(Ad - B * K) < 1, "chain dare closed loop");
  // random 6 x 1 systems, as in test_riccati.cpp
  std::normal_distribution<double> N01(0.0, 1.0);
  int ok = 0;
  double worst = 0, worst_d = 0;
  for (int k = 0; k < count; ++k) {
    M6 L;
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) A(i, j) = N01(rng);
    for (int i = 0; i < 6; ++i) B(i) = N01(rng);
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) L(i, j) = N01(rng);
    Q = L * L.transpose() + 1e-3 * M6::Identity();
    const double l = N01(rng);
    R << l * l + 0.1;
    s = care->solve(A, B, Q, R, X, K, &inf);
    CHECKF(s == Status::Ok || s == Status::IllConditioned, "random fixed care %d: %s", k, status_name(s));
    if (s == Status::Ok) {
      ++ok;
      const hdtest::CareAccuracy a = hdtest::care_accuracy(A, B, Q, R, X);
      worst = std::max(worst, a.backward / bound);
      CHECKF(a.backward <= bound, "random fixed care %d: backward error %.3g > %.3g (relative residual %.3g)", k, a.backward,
             bound, a.relative);
      CHECKF(max_real_eig(A - B * K) < 0, "random fixed care %d: closed loop", k);
    } else {
      // the refusal must be borne out by the condition (riccati_accuracy.hpp)
      static CareSolver<double, 6, 1> report;
      report.options.residual_max = 1.0;
      RiccatiInfo ri;
      const Status sr = report.solve(A, B, Q, R, X, K, &ri);
      if (sr == Status::IllConditioned) {
        CHECKF(ri.rcond <= report.options.rcond_min, "random fixed care %d refused with rcond %.3g", k, ri.rcond);
      } else {
        const hdtest::CareAccuracy a = hdtest::care_accuracy(A, B, Q, R, X);
        CHECKF(sr == Status::Ok && a.backward <= bound && a.kappa_lower * bound >= care->options.residual_max,
               "random fixed care %d refused: %s, backward error %.3g, condition >= %.3g", k, status_name(sr), a.backward,
               a.kappa_lower);
      }
    }
    const M6 Ads = A * (1.3 / max_abs_eig(A));
    s = dare->solve(Ads, B, Q, R, X, K);
    const hdtest::DareAccuracy da = hdtest::dare_accuracy(Ads, B, Q, R, X);
    worst_d = std::max(worst_d, da.normalized / hdtest::dare_residual_bound(6));
    CHECKF(s == Status::Ok && da.normalized <= hdtest::dare_residual_bound(6),
           "random fixed dare %d: %s, normalized residual %.3g (relative residual %.3g)", k, status_name(s), da.normalized,
           da.relative);
    if (s == Status::Ok) CHECKF(max_abs_eig(Ads - B * K) < 1, "random fixed dare %d: closed loop", k);
  }
  std::printf("random 6 x 1: %d/%d care ok (worst backward error %.3f of its bound), dare worst normalized residual %.3f of "
              "its bound\n",
              ok, count, worst, worst_d);
}

// ---- no allocation in the fixed-size solves ---------------------------------------------------------
void test_no_allocation() {
  M6 A, Q = M6::Identity(), X, Xd;
  B6 B;
  chain(A, B);
  R1 R;
  R << 1.0;
  K6 K, Kd;
  const M6 Ad = 0.5 * A;
  static CareSolver<double, 6, 1> care_s;
  static DareSolver<double, 6, 1> dare_s;
  hdtest::check_solves_allocate_nothing(care_s, dare_s, A, Ad, B, Q, R, X, K, Xd, Kd, "CareSolver<double, 6, 1>");
}

}  // namespace

int main(int argc, char** argv) {
  const hdtest::Args args = hdtest::parse(argc, argv);
  std::mt19937_64 rng(args.seed);
  std::printf("test_riccati_fixed: seed %u, count %d\n", args.seed, args.count);
  test_accuracy(rng, std::max(1, std::min(args.count, 100)));
  test_no_allocation();
  return hdtest::finish("test_riccati_fixed");
}
