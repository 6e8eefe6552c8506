// Tests of the control core around the Riccati solvers: matrix exponential and zero-order hold,
// the reference vehicle (eqs. 5-7), the real-time controller (limits, fallbacks, interpolation,
// exact reference discretization), the closed loop with an LQR design made here, the float build,
// and no heap allocation in the tick and the closed-loop simulation.
//
// Standalone program: `test_control [--seed S] [--count N]` (accepted for a uniform command
// line; these tests are deterministic); returns non-zero on failure.
#define EIGEN_RUNTIME_NO_MALLOC
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include <hitchdyn/controller.hpp>
#include <hitchdyn/reference_model.hpp>
#include <hitchdyn/discretize.hpp>
#include <hitchdyn/riccati.hpp>

#include "alloc_counter.hpp"
#include "check.hpp"

using namespace hitchdyn;

namespace {

// ---- expm / c2d ---------------------------------------------------------------------------------
void test_c2d() {
  Eigen::Matrix<double, 1, 1> a, b, Ad, Bd;
  a << -3.0;
  b << 2.0;
  CHECKF((c2d<double, 1, 1>(a, b, 0.1, Ad, Bd)) == Status::Ok, "c2d scalar");
  CHECKF(std::abs(Ad(0, 0) - std::exp(-0.3)) < 1e-15, "Ad %.17g", Ad(0, 0));
  CHECKF(std::abs(Bd(0, 0) - (std::exp(-0.3) - 1) / -3.0 * 2.0) < 1e-15, "Bd %.17g", Bd(0, 0));
  // double integrator (singular A): Ad = [1 T; 0 1], Bd = [T^2/2; T]
  Eigen::Matrix2d A2;
  Eigen::Vector2d B2, Bd2;
  Eigen::Matrix2d Ad2;
  A2 << 0, 1, 0, 0;
  B2 << 0, 1;
  CHECKF((c2d<double, 2, 1>(A2, B2, 0.7, Ad2, Bd2)) == Status::Ok, "c2d double integrator");
  CHECKF(std::abs(Ad2(0, 1) - 0.7) < 1e-15 && std::abs(Bd2(0) - 0.245) < 1e-15 && std::abs(Bd2(1) - 0.7) < 1e-15,
        "double integrator");
  // a rotation over a long interval (scaling and squaring)
  A2 << 0, 5, -5, 0;
  CHECKF((c2d<double, 2, 1>(A2, B2, 3.0, Ad2, Bd2)) == Status::Ok, "c2d rotation");
  CHECKF(std::abs(Ad2(0, 0) - std::cos(15.0)) < 1e-13 && std::abs(Ad2(0, 1) - std::sin(15.0)) < 1e-13, "rotation");
  CHECKF((c2d<double, 2, 1>(A2, B2, -1.0, Ad2, Bd2)) == Status::InvalidTimeStep, "negative Ts");
}

// Badly scaled units: A = D A0 D^-1, B = D B0 S (states 1e8 apart, inputs 1e-6 apart) has the
// discretization D Ad0 D^-1, D Bd0 S of the well-scaled (A0, B0). Every entry must keep its
// relative accuracy, not only the large ones.
void test_c2d_badly_scaled() {
  Eigen::Matrix3d A0;
  Eigen::Matrix<double, 3, 2> B0;
  A0 << -0.8, 1.3, 0.4,
        -2.1, -0.3, 0.9,
         0.5, -1.7, -1.1;
  B0 << 0.7, -0.2,
        0.3, 1.1,
        -0.9, 0.4;
  const double Ts = 0.2;
  Eigen::Matrix3d Ad0;
  Eigen::Matrix<double, 3, 2> Bd0;
  CHECKF((c2d<double, 3, 2>(A0, B0, Ts, Ad0, Bd0)) == Status::Ok, "c2d well scaled");
  const double scales[][3] = {{1.0, 1e8, 1.0}, {1e-4, 1.0, 1e4}, {1.0, 1e8, 1e-8}};
  for (const auto& sc : scales) {
    const Eigen::Vector3d D(sc[0], sc[1], sc[2]);
    const Eigen::Vector2d S(1.0, 1e-6);
    const Eigen::Matrix3d A = D.asDiagonal() * A0 * D.cwiseInverse().asDiagonal();
    const Eigen::Matrix<double, 3, 2> B = D.asDiagonal() * B0 * S.asDiagonal();
    const Eigen::Matrix3d Ad_ref = D.asDiagonal() * Ad0 * D.cwiseInverse().asDiagonal();
    const Eigen::Matrix<double, 3, 2> Bd_ref = D.asDiagonal() * Bd0 * S.asDiagonal();
    Eigen::Matrix3d Ad;
    Eigen::Matrix<double, 3, 2> Bd;
    CHECKF((c2d<double, 3, 2>(A, B, Ts, Ad, Bd)) == Status::Ok, "c2d badly scaled");
    const double ea = ((Ad - Ad_ref).cwiseAbs().array() / Ad_ref.cwiseAbs().array()).maxCoeff();
    const double eb = ((Bd - Bd_ref).cwiseAbs().array() / Bd_ref.cwiseAbs().array()).maxCoeff();
    CHECKF(ea < 1e-12 && eb < 1e-12, "badly scaled c2d (D = %g, %g, %g): largest relative entry error Ad %.3g, Bd %.3g",
           sc[0], sc[1], sc[2], ea, eb);
  }
  // a finite matrix whose row and column sums overflow: refused with a status (the norm is never
  // converted to an integer), the output untouched
  const double big = std::numeric_limits<double>::max();
  Eigen::Matrix2d H, E = Eigen::Matrix2d::Constant(7.0);
  H << big, big, big, big;
  CHECKF((expm<double, 2>(H, E)) == Status::InvalidArgument && E(0, 0) == 7.0, "expm of an overflowing norm");
  Eigen::Matrix2d Ad2 = Eigen::Matrix2d::Constant(7.0);
  Eigen::Vector2d Bd2 = Eigen::Vector2d::Constant(7.0);
  CHECKF((c2d<double, 2, 1>(H, Eigen::Vector2d(1.0, 1.0), 1.0, Ad2, Bd2)) == Status::InvalidArgument &&
             Ad2(0, 0) == 7.0 && Bd2(0) == 7.0,
         "c2d of an overflowing norm");
  // a large but balanced-away norm is fine: [[0, 2^900], [-2^-900, 0]] is a unit rotation in other units
  Eigen::Matrix2d Rm;
  Rm << 0.0, std::ldexp(1.0, 900), -std::ldexp(1.0, -900), 0.0;
  CHECKF((expm<double, 2>(Rm, E)) == Status::Ok && std::abs(E(0, 0) - std::cos(1.0)) < 1e-15 &&
             std::abs(E(0, 1) / std::ldexp(1.0, 900) - std::sin(1.0)) < 1e-15,
         "expm of a rotation in units 2^900 apart: %.17g %.17g", E(0, 0), E(0, 1));
  // float: a norm of 2e38 would need 2^129, which is no float (the scaling would give 0 and e^A = I)
  Eigen::Matrix2f F;
  Eigen::Matrix2f Ef = Eigen::Matrix2f::Constant(7.0f);
  F << 1e38f, 1e38f, 1e38f, 1e38f;
  CHECKF((expm<float, 2>(F, Ef)) == Status::InvalidArgument && Ef(0, 0) == 7.0f, "float expm of a huge norm");
}

// ---- the 2 x 2 zero-order hold of the controller's reference vehicle ----------------------------
// c2d_2x1 (Taylor series on the balanced, scaled matrix) against the general c2d (Pade, balancing)
// and closed forms: a Jordan block, a rotation, a badly scaled matrix, the fallback region, and the
// controller's reference discretization at new speeds.
double rel_err(const Eigen::MatrixXd& X, const Eigen::MatrixXd& R) {
  const double n = R.cwiseAbs().maxCoeff();
  return (X - R).cwiseAbs().maxCoeff() / (n > 0 ? n : 1.0);
}

void test_c2d_2x1() {
  std::mt19937_64 gen(20030301);
  std::uniform_real_distribution<double> un(-1.0, 1.0);
  int short_path = 0;
  double worst = 0.0;
  for (int trial = 0; trial < 4000; ++trial) {
    Eigen::Matrix2d A;
    for (int i = 0; i < 4; ++i) A(i / 2, i % 2) = un(gen) * std::pow(10.0, 3.0 * un(gen));
    if (trial % 7 == 0) A(1, 0) = 0.0;                      // triangular
    if (trial % 11 == 0) A(0, 0) = A(1, 1);                 // repeated diagonal
    // one draw a statement: the order of evaluation of a call's arguments is unspecified (gcc and
    // clang differ), and the draws must be the same matrices with every compiler
    const double b0 = un(gen);
    const double b0_exp = un(gen);
    const double b1 = un(gen);
    const Eigen::Vector2d b(b0 * std::pow(10.0, 2.0 * b0_exp), b1);
    const double Ts = std::pow(10.0, -4.0 + 3.0 * (un(gen) + 1.0) / 2.0);
    Eigen::Matrix2d Ad, Adr;
    Eigen::Vector2d Bd, Bdr;
    const Status sr = c2d<double, 2, 1>(A, b, Ts, Adr, Bdr);
    const Status s = c2d_2x1<double>(A, b, Ts, Ad, Bd);
    CHECKF(s == sr, "c2d_2x1 status %d against c2d %d", int(s), int(sr));
    if (s != Status::Ok || sr != Status::Ok) continue;
    const double norm = std::max(std::abs(A(0, 0)) + std::abs(A(0, 1)), std::abs(A(1, 0)) + std::abs(A(1, 1))) * Ts;
    if (norm <= 100.0) ++short_path;
    // both carry the rounding of their squarings: s doublings of a product each (2^s about
    // 2 ||A Ts||) multiply the rounding of the scaled exponential by up to 2^s, so the bound grows
    // with the norm (eps norm, times a margin of 64), relative to ||Ad|| >= the spectral radius.
    // Bd = int_0^Ts e^{A s} ds b is summed from the integrals over Ts / 2^s, Ts / 2^(s-1), ...,
    // each of the size of Ts ||b|| max_s ||e^{A s}||, and can cancel (a rotation through whole
    // turns gives Bd = 0): its rounding is relative to that size, not to ||Bd||
    const double tol = 64.0 * 2.2e-16 * std::max(1.0, norm);
    double hump = std::max(1.0, Adr.cwiseAbs().maxCoeff());
    for (int q = 1; q < 8; ++q) {
      Eigen::Matrix2d Aq;
      Eigen::Vector2d Bq;
      if (c2d<double, 2, 1>(A, b, Ts * q / 8.0, Aq, Bq) == Status::Ok) hump = std::max(hump, Aq.cwiseAbs().maxCoeff());
    }
    const double bd_scale = std::max(Bdr.cwiseAbs().maxCoeff(), Ts * b.cwiseAbs().maxCoeff() * hump);
    const double ea = rel_err(Ad, Adr), eb = (Bd - Bdr).cwiseAbs().maxCoeff() / bd_scale;
    worst = std::max(worst, std::max(ea, eb) / tol);
    CHECKF(ea <= tol && eb <= tol, "c2d_2x1 against c2d (||A Ts|| %.3g): Ad %.3g, Bd %.3g, bound %.3g", norm, ea, eb, tol);
  }
  CHECKF(short_path > 1000, "the draws reach the short path (%d)", short_path);
  std::printf("c2d_2x1: %d short-path draws, worst error / bound %.3g\n", short_path, worst);
  // the draw that clang's order of evaluation gave: a rotation through about two turns (||A Ts||
  // 37.3), where Bd cancels to 1/110 of Ts ||b||. Against c2d in long double both paths are within
  // the bound of the scale of their sums (c2d's error is 6e-13 of ||Bd|| itself, 5e-15 of that scale)
  {
    Eigen::Matrix2d Ar;
    Ar << -0x1.3b1395873a082p-5, -0x1.f628401972398p+8, 0x1.d0ee3728a3ed3p+5, 0x1.140fb8b79e4f6p-10;
    const Eigen::Vector2d br(-0x1.6ba4acd593fe9p-3, 0x1.73ad333d557e8p-2);
    const double Tr = 0x1.301840330221ep-4;
    Eigen::Matrix<long double, 2, 2> Adl;
    Eigen::Matrix<long double, 2, 1> Bdl;
    Eigen::Matrix<long double, 2, 2> Al = Ar.cast<long double>();
    Eigen::Matrix<long double, 2, 1> bl = br.cast<long double>();
    CHECK((c2d<long double, 2, 1>(Al, bl, static_cast<long double>(Tr), Adl, Bdl)) == Status::Ok);
    Eigen::Matrix2d Ad1, Ad2;
    Eigen::Vector2d Bd1, Bd2;
    CHECK(c2d_2x1<double>(Ar, br, Tr, Ad1, Bd1) == Status::Ok && (c2d<double, 2, 1>(Ar, br, Tr, Ad2, Bd2)) == Status::Ok);
    const double norm = std::max(std::abs(Ar(0, 0)) + std::abs(Ar(0, 1)), std::abs(Ar(1, 0)) + std::abs(Ar(1, 1))) * Tr;
    const double tol = 64.0 * 2.2e-16 * norm;
    const double scale = Tr * br.cwiseAbs().maxCoeff() * std::max(1.0, double(Adl.cwiseAbs().maxCoeff()));
    const Eigen::Vector2d Bref = Bdl.cast<double>();
    CHECKF(Bref.cwiseAbs().maxCoeff() < scale / 100.0, "the case cancels: ||Bd|| %.3g, scale %.3g", Bref.cwiseAbs().maxCoeff(), scale);
    CHECKF((Bd1 - Bref).cwiseAbs().maxCoeff() <= tol * scale && (Bd2 - Bref).cwiseAbs().maxCoeff() <= tol * scale,
           "the cancelling rotation: c2d_2x1 %.3g, c2d %.3g of Ts ||b||", (Bd1 - Bref).cwiseAbs().maxCoeff() / scale,
           (Bd2 - Bref).cwiseAbs().maxCoeff() / scale);
    CHECKF(rel_err(Ad1, Adl.cast<double>()) <= tol && rel_err(Ad2, Adl.cast<double>()) <= tol, "the cancelling rotation: Ad");
  }

  // a Jordan block: e^{J t} = e^{l t} [[1, t], [0, 1]], Bd = int_0^T e^{J s} ds b in closed form
  const double l = -3.0, T = 0.05;
  Eigen::Matrix2d J;
  J << l, 1.0, 0.0, l;
  Eigen::Matrix2d Ad;
  Eigen::Vector2d Bd;
  CHECKF(c2d_2x1<double>(J, Eigen::Vector2d(0.0, 1.0), T, Ad, Bd) == Status::Ok, "c2d_2x1 Jordan block");
  const double e = std::exp(l * T);
  const double i0 = std::expm1(l * T) / l;        // int_0^T e^{l s} ds
  const double i1 = (T * e - i0) / l;             // int_0^T s e^{l s} ds
  CHECKF(std::abs(Ad(0, 0) - e) <= 4e-16 && std::abs(Ad(0, 1) - T * e) <= 4e-16 * T && Ad(1, 0) == 0.0 &&
             std::abs(Bd(0) - i1) <= 1e-15 * i1 && std::abs(Bd(1) - i0) <= 1e-15 * i0,
         "c2d_2x1 Jordan block against the closed form: %.17g %.17g %.17g %.17g", Ad(0, 0), Ad(0, 1), Bd(0), Bd(1));
  // a rotation [[0, w], [-w, 0]] over T: [[cos, sin], [-sin, cos]], Bd of b = (0, 1): ((1 - cos)/w, sin/w)
  const double w = 7.0;
  Eigen::Matrix2d Rm;
  Rm << 0.0, w, -w, 0.0;
  CHECKF(c2d_2x1<double>(Rm, Eigen::Vector2d(0.0, 1.0), 0.3, Ad, Bd) == Status::Ok, "c2d_2x1 rotation");
  CHECKF(std::abs(Ad(0, 0) - std::cos(2.1)) < 1e-15 && std::abs(Ad(0, 1) - std::sin(2.1)) < 1e-15 &&
             std::abs(Bd(0) - (1.0 - std::cos(2.1)) / w) < 1e-15 && std::abs(Bd(1) - std::sin(2.1) / w) < 1e-15,
         "c2d_2x1 rotation against the closed form");
  // badly scaled: the same rotation with r in units 1e8 smaller; entries exact to rounding
  Eigen::Matrix2d Rs;
  Rs << 0.0, w * 1e-8, -w * 1e8, 0.0;
  CHECKF(c2d_2x1<double>(Rs, Eigen::Vector2d(0.0, 1e8), 0.3, Ad, Bd) == Status::Ok, "c2d_2x1 badly scaled");
  CHECKF(std::abs(Ad(0, 1) / 1e-8 - std::sin(2.1)) < 1e-14 && std::abs(Ad(1, 0) / 1e8 + std::sin(2.1)) < 1e-14 &&
             std::abs(Bd(1) / 1e8 - std::sin(2.1) / w) < 1e-14,
         "c2d_2x1 badly scaled entries: %.17g %.17g", Ad(0, 1), Ad(1, 0));
  // refusals as c2d: Ts, non-finite input, overflow; outputs untouched
  Ad.setConstant(7.0);
  Bd.setConstant(7.0);
  CHECKF(c2d_2x1<double>(J, Eigen::Vector2d(0.0, 1.0), 0.0, Ad, Bd) == Status::InvalidTimeStep && Ad(0, 0) == 7.0,
         "c2d_2x1 Ts = 0");
  J(0, 1) = std::numeric_limits<double>::quiet_NaN();
  CHECKF(c2d_2x1<double>(J, Eigen::Vector2d(0.0, 1.0), T, Ad, Bd) == Status::InvalidArgument && Bd(0) == 7.0,
         "c2d_2x1 NaN entry");
  Eigen::Matrix2d G;
  G << 400.0, 0.0, 0.0, 400.0;
  CHECKF(c2d_2x1<double>(G, Eigen::Vector2d(1.0, 1.0), 2.0, Ad, Bd) == Status::NonFinite && Ad(0, 0) == 7.0,
         "c2d_2x1 overflow");
}

// The closed form of c2d_2x1 (Cayley-Hamilton, eigenvalues within kClosedFormRadius) against c2d in
// long double (eps 2^-63: 2^11 times finer than double, so its own error is far below the bound
// tested) and against the Taylor path, entry by entry with the bound that
// detail::c2d_2x1_closed_form states: |dAd_ij| <= c eps (|a1 x_ij| + [i = j] (1 + |det X| b2)),
// |dBd_i| <= c eps Ts (|1 - det X b3| |b_i| + b2 sum_j |x_ij b_j|), c = 16, where X = A Ts and
// a1 <= e^r, b2 <= e^r / 2, b3 <= e^r / 6 (|h_j| <= (j + 1) r^j) give the scale used here.
struct CfScale {
  Eigen::Matrix2d a;
  Eigen::Vector2d b;
};
CfScale closed_form_scale(const Eigen::Matrix2d& A, const Eigen::Vector2d& b, double Ts, double r) {
  const Eigen::Matrix2d X = A * Ts;
  const double det = std::abs(X(0, 0) * X(1, 1)) + std::abs(X(0, 1) * X(1, 0));
  const double er = std::exp(r);
  CfScale s;
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j) s.a(i, j) = er * std::abs(X(i, j)) + (i == j ? 1.0 + det * er / 2.0 : 0.0);
    s.b[i] = Ts * ((1.0 + det * er / 6.0) * std::abs(b[i]) + er / 2.0 * (std::abs(X(i, 0) * b[0]) + std::abs(X(i, 1) * b[1])));
  }
  return s;
}
// the eigenvalue bound r of detail::c2d_2x1_closed_form
double closed_form_radius(const Eigen::Matrix2d& X) {
  const double hd = (X(0, 0) - X(1, 1)) / 2.0;
  return std::abs(X.trace()) / 2.0 + std::sqrt(hd * hd + std::abs(X(0, 1) * X(1, 0)));
}
// worst error / bound over Ad and Bd (the closed form's), against c2d in long double; -1 if c2d_2x1
// did not take the closed form
double closed_form_error(const Eigen::Matrix2d& A, const Eigen::Vector2d& b, double Ts, double& vs_taylor) {
  Eigen::Matrix2d Ad, Adt;
  Eigen::Vector2d Bd, Bdt;
  if (!detail::c2d_2x1_closed_form<double>(A, b, Ts, Ad, Bd)) return -1.0;
  Eigen::Matrix2d Ad2;
  Eigen::Vector2d Bd2;
  CHECKF(c2d_2x1<double>(A, b, Ts, Ad2, Bd2) == Status::Ok && Ad2 == Ad && Bd2 == Bd, "c2d_2x1 takes the closed form");
  Eigen::Matrix<long double, 2, 2> Al = A.cast<long double>(), Adl;
  Eigen::Matrix<long double, 2, 1> bl = b.cast<long double>(), Bdl;
  CHECKF((c2d<long double, 2, 1>(Al, bl, static_cast<long double>(Ts), Adl, Bdl)) == Status::Ok, "long double c2d");
  const CfScale sc = closed_form_scale(A, b, Ts, closed_form_radius(A * Ts));
  const double eps = std::numeric_limits<double>::epsilon();
  double worst = 0.0;
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 2; ++j)
      worst = std::max(worst, double(std::abs(static_cast<long double>(Ad(i, j)) - Adl(i, j))) / (16.0 * eps * sc.a(i, j)));
    worst = std::max(worst, double(std::abs(static_cast<long double>(Bd[i]) - Bdl[i])) / (16.0 * eps * sc.b[i]));
  }
  // the Taylor path: its rounding is normwise, relative to ||e^{A' Ts}|| in the balanced units
  // (at most one doubling here); both within 16 eps of the balanced scale
  vs_taylor = 0.0;
  if (detail::c2d_2x1_taylor<double>(A, b, Ts, Adt, Bdt) == Status::Ok) {
    // the balancing of c2d_2x1_taylor: D = diag(1, 2^k), k from the off-diagonal exponents
    int k = 0;
    if (A(0, 1) != 0.0 && A(1, 0) != 0.0) k = (std::ilogb(A(1, 0)) - std::ilogb(A(0, 1))) / 2;
    k = std::min(std::max(k, -200), 200);
    const double dk = std::ldexp(1.0, k);
    Eigen::Matrix2d Eb = Ad, Tb = Adt;
    Eb(0, 1) /= dk; Tb(0, 1) /= dk; Eb(1, 0) *= dk; Tb(1, 0) *= dk;
    const Eigen::Vector2d Gb(Bd[0], Bd[1] / dk), Gt(Bdt[0], Bdt[1] / dk);
    const double bs = Ts * std::max(std::abs(b[0]), std::abs(b[1] / dk)) * std::exp(0.5) * 2.0;
    vs_taylor = std::max(rel_err(Eb, Tb) / (32.0 * eps), (Gb - Gt).cwiseAbs().maxCoeff() / (32.0 * eps * bs));
  }
  return worst;
}

void test_c2d_2x1_closed_form() {
  std::mt19937_64 gen(20030302);
  std::uniform_real_distribution<double> un(-1.0, 1.0);
  double worst = 0.0, worst_t = 0.0;
  int taken[4] = {0, 0, 0, 0};
  const char* kind_name[4] = {"complex pair", "real pair", "near-double", "double (Jordan)"};
  for (int trial = 0; trial < 20000; ++trial) {
    const int kind = trial % 4;
    // a stable 2 x 2 with the chosen eigenvalues: M in a real normal form, then a random similarity
    // (condition up to ~1e3) and random units (a diagonal similarity up to 1e4 apart)
    const double sigma = -std::pow(10.0, 2.0 * un(gen));  // Re l, 1e-2 .. 1e2 [1/s]
    Eigen::Matrix2d M;
    if (kind == 0) {
      const double w = std::abs(sigma) * std::pow(10.0, 2.0 * un(gen));
      M << sigma, w, -w, sigma;
    } else if (kind == 1) {
      const double l2 = sigma * std::pow(10.0, 2.0 * (un(gen) + 1.0) / 2.0);
      M << sigma, un(gen) * std::abs(sigma), 0.0, l2;
    } else if (kind == 2) {
      const double split = std::pow(10.0, -4.0 - 8.0 * (un(gen) + 1.0) / 2.0);  // 1e-4 .. 1e-12
      const double w = std::abs(sigma) * split;
      if (un(gen) < 0.0) M << sigma, w, -w, sigma;          // complex, nearly real
      else M << sigma * (1.0 + split), 1.0 * std::abs(sigma), 0.0, sigma;  // real, nearly double
    } else {
      M << sigma, std::abs(sigma) * std::pow(10.0, un(gen)), 0.0, sigma;
    }
    Eigen::Matrix2d V;
    for (int i = 0; i < 4; ++i) V(i / 2, i % 2) = un(gen);
    V += Eigen::Matrix2d::Identity() * 1.5 * un(gen);
    if (!(std::abs(V.determinant()) > 1e-3 * V.cwiseAbs().maxCoeff() * V.cwiseAbs().maxCoeff())) continue;
    Eigen::Matrix2d A = V * M * V.inverse();
    const double units = std::pow(10.0, 4.0 * un(gen));
    A(0, 1) *= units;
    A(1, 0) /= units;
    const double bu = un(gen);
    const Eigen::Vector2d b(un(gen), bu * units);
    // Ts so that the eigenvalue bound r spans 1e-6 .. the region's edge (and a little past it)
    const double r1 = closed_form_radius(A);
    const double Ts = std::pow(10.0, -6.0 + 6.05 * (un(gen) + 1.0) / 2.0) * detail::kClosedFormRadius / r1;
    double vt = 0.0;
    const double e = closed_form_error(A, b, Ts, vt);
    if (e < 0.0) {
      CHECKF(!(closed_form_radius(A * Ts) <= 0.4999), "closed form refused at r = %.3g", closed_form_radius(A * Ts));
      continue;
    }
    ++taken[kind];
    CHECKF(e <= 1.0, "closed form (%s, r %.3g, Ts %.3g) against c2d in long double: %.3g of its bound",
           kind_name[kind], closed_form_radius(A * Ts), Ts, e);
    CHECKF(vt <= 1.0, "closed form (%s, r %.3g) against the Taylor path: %.3g of the bound", kind_name[kind],
           closed_form_radius(A * Ts), vt);
    worst = std::max(worst, e);
    worst_t = std::max(worst_t, vt);
  }
  for (int k = 0; k < 4; ++k) CHECKF(taken[k] > 2000, "closed-form draws of %s: %d", kind_name[k], taken[k]);
  std::printf("c2d_2x1 closed form: %d/%d/%d/%d draws (complex/real/near-double/double), worst error / bound %.3g "
              "(long double c2d), %.3g (Taylor path)\n", taken[0], taken[1], taken[2], taken[3], worst, worst_t);

  // the controller's reference vehicle over its whole speed range and sample times 0.1 .. 10 ms
  const Params<> p = nominal<>();
  double worst_ref = 0.0;
  int n_ref = 0;
  for (double Ts : {1e-4, 1e-3, 5e-3, 1e-2}) {
    for (double u = kMinSpeed; u <= 60.0; u *= 1.01) {
      Eigen::Matrix2d Ar;
      Eigen::Vector2d Br;
      double Kf = 0;
      if (reference_vehicle(p, u, Ar, Br, Kf) != Status::Ok) continue;
      double vt = 0.0;
      const double e = closed_form_error(Ar, Br, Ts, vt);
      // r grows as Ts / u: at the default 1 ms the closed form holds down to kMinSpeed
      const double r = closed_form_radius(Ar * Ts);
      CHECKF((e >= 0.0) == (r <= detail::kClosedFormRadius) && (Ts > 1e-3 || e >= 0.0),
             "the reference vehicle at %g m/s, Ts %g (r %.3g): closed form %d", u, Ts, r, int(e >= 0.0));
      if (e < 0.0) continue;
      CHECKF(e <= 1.0 && vt <= 1.0, "reference vehicle at %g m/s, Ts %g: %.3g, %.3g of the bound", u, Ts, e, vt);
      worst_ref = std::max(worst_ref, std::max(e, vt));
      ++n_ref;
    }
  }
  CHECKF(n_ref > 1000, "reference speeds %d", n_ref);
  std::printf("c2d_2x1 closed form on the reference vehicle: %d speeds x sample times, worst error / bound %.3g\n",
              n_ref, worst_ref);
  // past the region: not taken, and c2d_2x1 still answers (by the Taylor path)
  Eigen::Matrix2d Big;
  Big << -2.0, 1.0, -1.0, -2.0;
  Eigen::Matrix2d Ad;
  Eigen::Vector2d Bd;
  CHECK(!detail::c2d_2x1_closed_form<double>(Big, Eigen::Vector2d(1.0, 0.0), 1.0, Ad, Bd));
  CHECK(c2d_2x1<double>(Big, Eigen::Vector2d(1.0, 0.0), 1.0, Ad, Bd) == Status::Ok);
  // zero matrix: Ad = I, Bd = Ts b exactly
  CHECK(detail::c2d_2x1_closed_form<double>(Eigen::Matrix2d::Zero(), Eigen::Vector2d(3.0, -2.0), 0.25, Ad, Bd) &&
        Ad == Eigen::Matrix2d::Identity() && Bd == Eigen::Vector2d(0.75, -0.5));
}

// ---- the status vocabulary ---------------------------------------------------------------------
void test_status() {
  CHECKF(kStatusCount == 20, "%d status codes", kStatusCount);
  for (int i = 0; i < kStatusCount; ++i) {
    const Status s = static_cast<Status>(i);
    CHECKF(std::string(status_name(s)) != "Unknown" && std::string(status_message(s)) != "unknown status",
           "status %d has a name and a message", i);
  }
  CHECKF(std::string(status_name(Status::NoStabilizingSolution)) == "NoStabilizingSolution", "status_name");
  CHECKF(std::string(status_message(Status::FallbackSpeed)) == "speed outside the gain schedule: fallback command",
         "status_message");
  CHECKF(std::string(status_name(static_cast<Status>(kStatusCount))) == "Unknown", "out of range");
  // is_ok: Ok and the controller's warnings (a usable command), nothing else
  CHECKF(is_ok(Status::Ok) && is_ok(Status::CommandSaturated) && is_ok(Status::FallbackMeasurement) &&
             is_ok(Status::FallbackSpeed) && is_ok(Status::MeasurementRejected) && is_warning(Status::MeasurementRejected),
         "is_ok of Ok and the warnings");
  CHECKF(!is_ok(Status::StepTooLong), "StepTooLong is a stop");
  for (int i = 1; i < 15; ++i) CHECKF(!is_ok(static_cast<Status>(i)) && !is_warning(static_cast<Status>(i)), "is_ok(%d)", i);
  CHECKF(!is_warning(Status::Ok), "Ok is no warning");
}

// ---- reference vehicle --------------------------------------------------------------------------
void test_reference() {
  const Params<> p = nominal<>();
  for (double u : {5.0, 15.0, 25.0, 33.3, 45.0}) {
    double Kf = 0, f = 0;
    CHECKF(zero_sideslip_ratio(p, u, Kf) == Status::Ok, "Kf");
    const double l1 = p.l1();
    const double Kc = (p.m1 * p.a1 * u * u / (p.Cr * l1) - p.b1) / (p.a1 + p.m1 * p.b1 * u * u / (p.Cf * l1));
    CHECKF(std::abs(Kf - Kc) < 1e-13 * (1 + std::abs(Kc)), "Kf %.17g closed form %.17g", Kf, Kc);
    // zero steady sideslip of the reference
    ReferenceModel<> ref;
    CHECKF(reference_model(p, u, ref) == Status::Ok, "reference");
    const Eigen::Vector2d xs = -ref.A.inverse() * ref.B;
    CHECKF(std::abs(xs[0]) < 1e-12 * std::abs(xs[1]) * u, "v_d steady %.3g", xs[0]);
    // f(u): closed form of docs/model.md#8-the-steady-hitch-angle-7 (point mass m_h = m2 b2 / l2 at the hitch)
    CHECKF(hitch_angle_gain(p, u, f) == Status::Ok, "f");
    const double l2 = p.l2(), mh = p.m2 * p.b2 / l2;
    Eigen::Matrix2d Nm;
    Nm << -(p.Cf + p.Cr) / u, (-p.a1 * p.Cf + p.b1 * p.Cr) / u - (p.m1 + mh) * u,
        (-p.a1 * p.Cf + p.b1 * p.Cr) / u, -(p.a1 * p.a1 * p.Cf + p.b1 * p.b1 * p.Cr) / u + p.c * mh * u;
    const Eigen::Vector2d rhs(-(p.Cf + Kf * p.Cr), -(p.a1 * p.Cf - Kf * p.b1 * p.Cr));
    const Eigen::Vector2d vr = Nm.lu().solve(rhs);
    const double fc = (vr[0] - (p.c + l2) * vr[1]) / u + p.m2 * p.a2 * u * vr[1] / (l2 * p.Ct);
    CHECKF(std::abs(f - fc) < 1e-11 * std::abs(fc), "f(u) %.17g closed form %.17g", f, fc);
  }
  double k = 7;
  CHECKF(zero_sideslip_ratio(p, 0.1, k) == Status::InvalidSpeed && k == 7, "speed refused, output untouched");
}

// ---- controller ---------------------------------------------------------------------------------
void make_schedule(GainPoint<>* g, int n) {
  for (int i = 0; i < n; ++i) {
    g[i].u = 10.0 + 5.0 * i;
    g[i].Kx << 0.01 * i, 0.2, -0.05 * i, 0.3;
    g[i].Kref << 0.1, -0.2 * i;
    g[i].Kff = 0.1 * i;
  }
}

void test_controller() {
  const Params<> p = nominal<>();
  GainPoint<> g[5];
  make_schedule(g, 5);
  ControllerLimits<> lim;
  lim.Ts = 0.001;
  lim.max_angle = 0.05;
  lim.max_rate = 0.5;
  Controller<> c;
  ControllerCheck chk;
  // refused setups
  ControllerLimits<> bad = lim;
  bad.Ts = 0;
  CHECKF(c.init(p, g, 5, bad, &chk) == Status::InvalidTimeStep && chk.which == ControllerCheck::Item::Ts, "Ts = 0");
  bad = lim;
  bad.max_angle = 2.0;
  CHECKF(c.init(p, g, 5, bad, &chk) == Status::InvalidArgument && chk.which == ControllerCheck::Item::MaxAngle, "max_angle");
  GainPoint<> g2[5];
  make_schedule(g2, 5);
  g2[3].u = g2[2].u;
  CHECKF(c.init(p, g2, 5, lim, &chk) == Status::InvalidArgument && chk.index == 3, "speeds not increasing");
  make_schedule(g2, 5);
  g2[1].Kx[2] = std::nan("");
  CHECKF(c.init(p, g2, 5, lim, &chk) == Status::InvalidArgument && chk.which == ControllerCheck::Item::Gain, "NaN gain");
  // an oversteering car (Cr = 60 kN/rad): its reference vehicle loses stability at
  // u_c = sqrt(Cf Cr l1^2 / (m1 (a1 Cf - b1 Cr))) = 19.77 m/s, so the schedule's 20 m/s is refused
  Params<> over = p;
  over.Cr = 60000;
  CHECKF(c.init(over, g, 5, lim, &chk) == Status::InvalidArgument && chk.which == ControllerCheck::Item::Reference &&
             chk.index == 2 && chk.value == 20.0,
         "unstable reference at a schedule speed: index %d", chk.index);
  CHECKF(c.init(over, g, 2, lim, &chk) == Status::Ok, "the same car with its schedule below u_c");
  c = Controller<>();
  CHECKF(!c.ready(), "not ready after refusals");
  double dr = 1.0;
  CHECKF(c.tick(State<>::Zero(), 0.0, 20.0, dr) == Status::InvalidParameter && dr == 0.0, "tick before init");
  CHECKF(c.init(p, g, 5, lim, &chk) == Status::Ok, "init");

  // interpolation: linear between schedule points, held at the ends
  GainPoint<> gi;
  c.interpolate(17.5, gi);
  CHECKF(std::abs(gi.Kx[0] - 0.015) < 1e-15 && std::abs(gi.Kref[1] + 0.3) < 1e-15 && std::abs(gi.Kff - 0.15) < 1e-15,
        "interpolate");
  c.interpolate(100.0, gi);
  CHECKF(gi.Kff == g[4].Kff, "held at end");

  // exact reference discretization: x_ref after k ticks of constant delta_f vs the continuous solution
  const double u = 22.0, df = 0.02;
  ReferenceModel<> ref;
  CHECKF(reference_model(p, u, ref) == Status::Ok, "ref");
  c.reset();
  State<> x = State<>::Zero();
  Status s = Status::Ok;
  for (int k = 0; k < 500; ++k) s = c.tick(x, df, u, dr);
  (void)s;
  Eigen::Matrix<double, 3, 3> Mx = Eigen::Matrix<double, 3, 3>::Zero(), E;
  Mx.topLeftCorner<2, 2>() = ref.A * 0.5;
  Mx.topRightCorner<2, 1>() = ref.B * 0.5;
  CHECKF((expm<double, 3>(Mx, E)) == Status::Ok, "expm");
  const Eigen::Vector2d xr_exact = E.topRightCorner<2, 1>() * df;
  CHECKF((c.reference_state() - xr_exact).norm() < 1e-12 * xr_exact.norm(), "reference after 0.5 s: %.3g",
        (c.reference_state() - xr_exact).norm());

  // the discretization at a new speed (c2d_2x1 on the reference vehicle formed without validating p
  // again) against the general c2d on reference_vehicle()'s matrices, at speeds across the schedule
  c.reset();
  for (double us = 10.0; us <= 30.0; us += 0.37) {
    CHECKF(c.tick(State<>::Zero(), 0.0, us, dr) == Status::Ok, "tick at %g m/s", us);
    Eigen::Matrix2d Ar, Adr;
    Eigen::Vector2d Br, Bdr;
    double Kf;
    CHECKF(reference_vehicle(p, us, Ar, Br, Kf) == Status::Ok &&
               (c2d<double, 2, 1>(Ar, Br, c.limits().Ts, Adr, Bdr)) == Status::Ok,
           "reference vehicle at %g m/s", us);
    CHECKF(rel_err(c.reference_Ad(), Adr) < 1e-14 && rel_err(c.reference_Bd(), Bdr) < 1e-14,
           "reference discretization at %g m/s: Ad %.3g, Bd %.3g", us, rel_err(c.reference_Ad(), Adr),
           rel_err(c.reference_Bd(), Bdr));
  }

  // command law and saturation: a large state gives a clamped, rate-limited command
  c.reset();
  x << 0, 0, 0, 1.0;  // K_theta 0.3 at every point -> target -0.3 - ...
  s = c.tick(x, 0.0, 20.0, dr);
  CHECKF(s == Status::CommandSaturated && std::abs(dr + 0.0005) < 1e-15, "rate limit: %s %g", status_name(s), dr);
  for (int k = 0; k < 200; ++k) s = c.tick(x, 0.0, 20.0, dr);
  CHECKF(s == Status::CommandSaturated && std::abs(dr + 0.05) < 1e-15, "angle limit %g", dr);
  // unsaturated: exact law
  c.reset();
  x << 0.001, 0.0002, -0.0001, 0.00005;  // K_x x = 8.5e-5 rad, inside the rate step of 5e-4 rad
  s = c.tick(x, 0.0, 20.0, dr);
  c.interpolate(20.0, gi);
  CHECKF(s == Status::Ok && std::abs(dr - (-gi.Kx.dot(x))) < 1e-16, "law: %s %g", status_name(s), dr);

  // fallbacks: NaN measurement, infinite steer, speed out of the schedule; command finite, to 0 at the rate limit
  c.reset();
  x << 0, 0, 0, 1.0;
  for (int k = 0; k < 200; ++k) s = c.tick(x, 0.0, 20.0, dr);
  const double before = dr;
  State<> xn = x;
  xn[1] = std::nan("");
  s = c.tick(xn, 0.0, 20.0, dr);
  CHECKF(s == Status::FallbackMeasurement && std::isfinite(dr) && std::abs(dr - (before + 0.0005)) < 1e-15,
        "NaN measurement: %s %g", status_name(s), dr);
  s = c.tick(x, std::numeric_limits<double>::infinity(), 20.0, dr);
  CHECKF(s == Status::FallbackMeasurement && std::isfinite(dr), "inf steer");
  CHECKF(c.reference_state().allFinite(), "reference stays finite");
  s = c.tick(x, 0.0, 5.0, dr);
  CHECKF(s == Status::FallbackSpeed && std::isfinite(dr), "speed below schedule");
  s = c.tick(x, 0.0, std::nan(""), dr);
  CHECKF(s == Status::FallbackSpeed && std::isfinite(dr), "NaN speed");
  for (int k = 0; k < 200; ++k) s = c.tick(xn, 0.0, 20.0, dr);
  CHECKF(dr == 0.0, "fallback reaches zero rear steer, %g", dr);
  // huge but finite state: a finite command
  x << 1e308, 1e308, -1e308, 1e308;
  s = c.tick(x, 0.0, 20.0, dr);
  CHECKF(std::isfinite(dr), "overflow guarded: %s %g", status_name(s), dr);
  {
    GainPoint<> big[1];
    big[0].u = 20.0;
    big[0].Kx << 10.0, 10.0, 10.0, 10.0;
    Controller<> c2;
    CHECKF(c2.init(p, big, 1, lim) == Status::Ok, "init big");
    x << 1e308, 1e308, 1e308, 1e308;  // K_x x = 4e309: overflows to inf
    s = c2.tick(x, 0.0, 20.0, dr);
    CHECKF(s == Status::FallbackMeasurement && dr == 0.0, "overflow to inf: %s %g", status_name(s), dr);
  }
}

// ---- closed loop with an LQR design made here, on an unstable loading -------------------------------
void test_closed_loop() {
  Params<> p = nominal<>();
  p.b2 = -0.25;  // trailer CG behind its axle: snaking at moderate speed
  const double u = 25.0;
  LinearModel<> lin;
  CHECKF(lin.init(p, u) == Status::Ok, "lin");
  const double maxre = lin.A().eigenvalues().real().maxCoeff();
  CHECKF(maxre > 0, "open loop unstable at 25 m/s: %g", maxre);
  // full-state LQR on the plant alone (4 states, delta_r), no reference tracking
  CareSolver<double, 4, 1> care;
  Eigen::Matrix4d Q = Eigen::Matrix4d::Identity(), X;
  Eigen::Matrix<double, 4, 1> B2 = lin.B().col(kDeltaR);
  Eigen::Matrix<double, 1, 1> R;
  R << 0.1;
  Eigen::Matrix<double, 1, 4> K;
  CHECKF(care.solve(lin.A(), B2, Q, R, X, K) == Status::Ok, "plant lqr");
  GainPoint<> g[2];
  g[0].u = 20.0;
  g[1].u = 30.0;
  g[0].Kx = g[1].Kx = K;
  ControllerLimits<> lim;
  lim.Ts = 0.002;
  lim.max_angle = 0.1;
  lim.max_rate = 1.0;
  Controller<> c;
  CHECKF(c.init(p, g, 2, lim) == Status::Ok, "init");
  NonlinearModel<> m;
  CHECKF(m.init(p, u) == Status::Ok, "plant");
  constexpr std::size_t n = 5001;  // 5 s at dt = 1 ms, controller every 2 ms
  // the run's buffers in static storage: 200 KB off the stack, and no std::vector, whose inlined
  // deallocation GCC 12 flags (-Wmismatched-new-delete) against alloc_counter.hpp's operator new
  static std::array<double, n> df{}, dro{};
  static std::array<double, 4 * n> xo{};
  static std::array<double, 2 * n> xr{};
  static std::array<std::int32_t, n> st{};
  State<> x0;
  x0 << 0, 0, 0.05, 0.02;
  // the loop of the design alone: an ideal actuator (tests/cpp/test_closed_loop.cpp tests the actuator)
  ClosedLoopOptions<> ideal;
  ideal.actuator = ActuatorParams<>::ideal();
  ClosedLoopResult r = simulate_closed_loop(m, c, x0, 0.001, 2, n, df.data(), xo.data(), xr.data(), dro.data(), st.data(),
                                            nullptr, ideal);
  CHECKF(r.plant_status == Status::Ok && r.rows == n && r.ticks == 2501, "closed loop ran: %s rows %zu ticks %zu",
        status_name(r.plant_status), r.rows, r.ticks);
  const double th_end = std::abs(xo[4 * (n - 1) + 3]);
  CHECKF(th_end < 1e-4, "closed loop settles: |theta(5 s)| = %g", th_end);
  // the command is held between ticks
  CHECKF(dro[1] == dro[0] && dro[3] == dro[2], "zero-order hold");
  // open loop diverges
  c.reset();
  GainPoint<> z[1];
  z[0].u = 25.0;
  CHECKF(c.init(p, z, 1, lim) == Status::Ok, "zero gain");
  r = simulate_closed_loop(m, c, x0, 0.001, 2, n, df.data(), xo.data(), xr.data(), dro.data(), st.data(), nullptr, ideal);
  const double th_ol = std::abs(xo[4 * (r.rows - 1) + 3]);
  CHECKF(th_ol > 0.02 || r.plant_status == Status::HitchAngleLimit, "open loop grows: %g", th_ol);
}

// ---- float instantiation --------------------------------------------------------------------------
void test_float() {
  const Params<float> p = nominal<float>();
  GainPoint<float> g[2];
  g[0].u = 10.f;
  g[1].u = 40.f;
  g[0].Kx << 0.f, 0.1f, 0.2f, 0.3f;
  g[1].Kx = g[0].Kx;
  ControllerLimits<float> lim;
  Controller<float> c;
  CHECKF(c.init(p, g, 2, lim) == Status::Ok, "float init");
  float dr = 0;
  State<float> x;
  x << 0.f, 0.f, 0.f, 0.001f;
  const Status s = c.tick(x, 0.01f, 20.f, dr);
  CHECKF(s == Status::Ok && std::abs(dr + 0.0003f) < 1e-7f, "float tick %s %g", status_name(s), double(dr));
}

// ---- no allocation in the real-time path ----------------------------------------------------------
void test_no_allocation() {
  const Params<> p = nominal<>();
  GainPoint<> g[5];
  make_schedule(g, 5);
  ControllerLimits<> lim;
  Controller<> c;
  CHECKF(c.init(p, g, 5, lim) == Status::Ok, "init");
  NonlinearModel<> m;
  CHECKF(m.init(p, 25.0) == Status::Ok, "model");
  constexpr std::size_t n = 2000;
  static std::array<double, n> df{}, dro{};
  static std::array<double, 4 * n> xo{};
  static std::array<double, 2 * n> xr{};
  static std::array<std::int32_t, n> st{};
  df.fill(0.01);
  State<> x;
  x << 0.01, 0.02, 0.0, -0.01;
  double dr = 0;
  Status s4 = Status::Ok;
  const long before = hdtest::allocations().load();
  Eigen::internal::set_is_malloc_allowed(false);
  for (int k = 0; k < 1000; ++k) {
    const Status s = c.tick(x, 0.01, 20.0 + 0.01 * k, dr);
    if (s != Status::Ok && s != Status::CommandSaturated) s4 = s;
  }
  ClosedLoopResult r = simulate_closed_loop(m, c, x, 0.001, 1, n, df.data(), xo.data(), xr.data(), dro.data(), st.data());
  Eigen::internal::set_is_malloc_allowed(true);
  const long after = hdtest::allocations().load();
  CHECKF(after == before, "operator new called %ld times in the real-time path", after - before);
  CHECKF(s4 == Status::Ok, "ticks: %s", status_name(s4));
  CHECKF(r.plant_status == Status::Ok && r.rows == n, "closed loop in the no-allocation run");
  std::printf("sizeof(Controller<double>) = %zu bytes, heap allocations in the real-time path: %ld\n", sizeof(Controller<>),
              after - before);
  CHECK(hdtest::counter_sees_allocation());
}

}  // namespace

int main(int argc, char** argv) {
  const hdtest::Args args = hdtest::parse(argc, argv);
  std::printf("test_control: seed %u, count %d\n", args.seed, args.count);
  test_status();
  test_c2d();
  test_c2d_badly_scaled();
  test_c2d_2x1();
  test_c2d_2x1_closed_form();
  test_reference();
  test_controller();
  test_closed_loop();
  test_no_allocation();
  test_float();
  return hdtest::finish("test_control");
}
