// C++ tests of the core: validation, models, Jacobians, RK4, equilibria, simulation,
// the float build, and no heap allocation in the real-time path.
#define EIGEN_RUNTIME_NO_MALLOC
#include <complex>
#include <cstring>
#include <limits>

#include <hitchdyn/hitchdyn.hpp>

#include <Eigen/Eigenvalues>

#include "alloc_counter.hpp"
#include "check.hpp"

using namespace hitchdyn;

namespace {

std::mt19937_64 rng;

double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }

Params<> random_params() {
  Params<> p;
  p.m1 = uni(900, 3000);
  p.Iz1 = p.m1 * uni(1.1, 2.2);
  p.a1 = uni(0.9, 1.7);
  p.b1 = uni(1.0, 1.9);
  p.c = p.b1 + uni(0.6, 1.4);
  p.m2 = uni(200, 3500);
  p.a2 = uni(1.5, 5.0);
  p.b2 = uni(-0.3, 1.2);
  p.Iz2 = p.m2 * uni(0.6, 3.0);
  p.Cf = uni(5e4, 2.5e5);
  p.Cr = uni(5e4, 2.5e5);
  p.Ct = uni(3e4, 2.5e5);
  return p;
}

State<> random_state(double u) {
  return State<>(uni(-0.1, 0.1) * u, uni(-0.5, 0.5), uni(-0.5, 0.5), uni(-1.2, 1.2));
}

Input<> random_input() { return Input<>(uni(-0.2, 0.2), uni(-0.1, 0.1), uni(-0.1, 0.1)); }

// e^{M} by scaling and squaring with a Taylor series (test-only oracle for the linear model)
Eigen::Matrix<double, 7, 7> expm(const Eigen::Matrix<double, 7, 7>& M) {
  int s = 0;
  double n = M.lpNorm<Eigen::Infinity>();
  while (n > 0.1) { n /= 2; ++s; }
  const Eigen::Matrix<double, 7, 7> X = M / std::pow(2.0, s);
  Eigen::Matrix<double, 7, 7> E = Eigen::Matrix<double, 7, 7>::Identity(), term = E;
  for (int k = 1; k < 20; ++k) { term = term * X / k; E += term; }
  for (int i = 0; i < s; ++i) E = E * E;
  return E;
}

template <class Model>
StateMatrix<> fd_jacobian_x(const Model& m, const State<>& x, const Input<>& d, double h) {
  StateMatrix<> J;
  for (int j = 0; j < 4; ++j) {
    State<> xp = x, xm = x, fp = State<>::Zero(), fm = State<>::Zero();
    xp[j] += h;
    xm[j] -= h;
    (void)m.derivatives(xp, d, fp);
    (void)m.derivatives(xm, d, fm);
    J.col(j) = (fp - fm) / (2 * h);
  }
  return J;
}

template <class Model>
InputMatrix<> fd_jacobian_d(const Model& m, const State<>& x, const Input<>& d, double h) {
  InputMatrix<> J;
  for (int j = 0; j < 3; ++j) {
    Input<> dp = d, dm = d;
    State<> fp = State<>::Zero(), fm = State<>::Zero();
    dp[j] += h;
    dm[j] -= h;
    (void)m.derivatives(x, dp, fp);
    (void)m.derivatives(x, dm, fm);
    J.col(j) = (fp - fm) / (2 * h);
  }
  return J;
}

void test_validation() {
  const Params<> good = nominal<>();
  CHECK(validate(good));
  // every field that must be positive: zero, negative, NaN, inf are refused with the field named
  double Params<>::*fields[] = {&Params<>::m1, &Params<>::Iz1, &Params<>::a1, &Params<>::b1, &Params<>::c, &Params<>::m2,
                                &Params<>::Iz2, &Params<>::a2, &Params<>::Cf, &Params<>::Cr, &Params<>::Ct};
  const Field names[] = {Field::m1, Field::Iz1, Field::a1, Field::b1, Field::c, Field::m2,
                         Field::Iz2, Field::a2, Field::Cf, Field::Cr, Field::Ct};
  for (int i = 0; i < 11; ++i) {
    for (double bad : {0.0, -1.0, std::nan(""), double(INFINITY)}) {
      Params<> p = good;
      p.*fields[i] = bad;
      const Check c = validate(p);
      CHECK(c.status == Status::InvalidParameter);
      CHECK(c.field == names[i]);
      CHECK(c.finite == std::isfinite(bad));
      // a model refuses it at init and stays unusable; outputs untouched
      NonlinearModel<> m;
      Check mc;
      CHECK(m.init(p, 30.0, &mc) == Status::InvalidParameter);
      CHECK(mc.field == names[i]);
      State<> xd = State<>::Constant(7.0);
      CHECK(m.derivatives(State<>::Zero(), Input<>::Zero(), xd) == Status::InvalidParameter);
      CHECK(xd == State<>::Constant(7.0));
      StateMatrix<> A = StateMatrix<>::Constant(3.0);
      InputMatrix<> B = InputMatrix<>::Constant(3.0);
      CHECK(linear_model(p, 30.0, A, B) == Status::InvalidParameter);
      CHECK(A == StateMatrix<>::Constant(3.0) && B == InputMatrix<>::Constant(3.0));
    }
  }
  // b2 may be zero or negative while l2 = a2 + b2 > 0
  Params<> p = good;
  p.b2 = 0.0;
  CHECK(validate(p));
  p.b2 = -0.5;
  CHECK(validate(p));
  p.b2 = -p.a2;
  Check c = validate(p);
  CHECK(c.status == Status::InvalidParameter && c.field == Field::b2 && c.bound == -p.a2);
  p.b2 = -p.a2 + 1e-9;
  CHECK(validate(p));
  p.b2 = std::nan("");
  CHECK(validate(p).field == Field::b2);
  // speed: at least kMinSpeed, finite
  CHECK(validate_speed(kMinSpeed));
  CHECK(validate_speed(std::nextafter(kMinSpeed, 0.0)).status == Status::InvalidSpeed);
  CHECK(validate_speed(0.0).status == Status::InvalidSpeed);
  CHECK(validate_speed(-10.0).status == Status::InvalidSpeed);
  CHECK(validate_speed(std::nan("")).status == Status::InvalidSpeed);
  CHECK(validate_speed(INFINITY).status == Status::InvalidSpeed);
}

void test_points() {
  NonlinearModel<> m;
  CHECK(m.init(nominal<>(), 30.0) == Status::Ok);
  State<> xd = State<>::Constant(5.0);
  const State<> keep = xd;
  CHECK(m.derivatives(State<>(0, 0, 0, 1.5708), Input<>::Zero(), xd) == Status::HitchAngleLimit);
  CHECK(m.derivatives(State<>(0, 0, 0, -2.0), Input<>::Zero(), xd) == Status::HitchAngleLimit);
  CHECK(m.derivatives(State<>(std::nan(""), 0, 0, 0), Input<>::Zero(), xd) == Status::InvalidState);
  CHECK(m.derivatives(State<>::Zero(), Input<>(INFINITY, 0, 0), xd) == Status::InvalidInput);
  CHECK(m.derivatives(State<>::Zero(), Input<>(0, 1.6, 0), xd) == Status::InvalidInput);
  CHECK(xd == keep);
  CHECK(m.derivatives(State<>(0, 0, 0, 1.5), Input<>::Zero(), xd) == Status::Ok);  // 86 deg: accepted
  CHECK(xd.allFinite());
  // valid but extreme numbers that overflow double: a NonFinite status, never a NaN handed back
  Params<> huge = nominal<>();
  huge.Cf = 1e300;
  huge.Cr = 1e300;
  NonlinearModel<> mh;
  CHECK(mh.init(huge, 0.5) == Status::Ok);  // coefficients (Cf + Cr) / u = 4e300: finite
  State<> keep2 = State<>::Constant(2.0);
  CHECK(mh.derivatives(State<>(1e10, 1e10, 0, 0), Input<>(0.1, 0, 0), keep2) == Status::NonFinite);
  CHECK(keep2 == State<>::Constant(2.0));
  huge.Cf = 1e308;
  huge.Cr = 1e308;  // (Cf + Cr) / u overflows: both models refuse at setup and stay unready
  LinearModel<> lh;
  CHECK(lh.init(huge, 0.5) == Status::NonFinite && !lh.ready());
  NonlinearModel<> nh;
  CHECK(nh.init(huge, 0.5) == Status::NonFinite && !nh.ready());
}

template <class Model>
void check_jacobians(const char* name, double tol) {
  int worst_case = 0;
  double worst = 0;
  for (int k = 0; k < 300; ++k) {
    const Params<> p = random_params();
    const double u = uni(3, 45);
    Model m;
    if (m.init(p, u) != Status::Ok) { CHECK(false); continue; }
    const State<> x = random_state(u);
    const Input<> d = random_input();
    StateMatrix<> J;
    InputMatrix<> Jd;
    CHECK(m.jacobians(x, d, J, Jd) == Status::Ok);
    const StateMatrix<> Jn = fd_jacobian_x(m, x, d, 1e-6);
    const InputMatrix<> Jdn = fd_jacobian_d(m, x, d, 1e-7);
    // central differences: truncation O(h^2 f''') plus rounding O(eps |f| / h): about 1e-8 relative
    const double e = std::max((J - Jn).norm() / J.norm(), (Jd - Jdn).norm() / Jd.norm());
    if (e > worst) { worst = e; worst_case = k; }
  }
  std::printf("  %s Jacobian vs central differences: worst relative error %.2e (case %d)\n", name, worst, worst_case);
  CHECK_LE(worst, tol);
}

void test_jacobians() {
  check_jacobians<NonlinearModel<>>("paper model", 1e-6);
  check_jacobians<ExactModel<>>("exact model", 1e-6);
  // the linear model equals both nonlinear Jacobians at straight running (eq. (3))
  for (int k = 0; k < 200; ++k) {
    const Params<> p = random_params();
    const double u = uni(1, 50);
    LinearModel<> l;
    NonlinearModel<> n;
    ExactModel<> e;
    CHECK(l.init(p, u) == Status::Ok && n.init(p, u) == Status::Ok && e.init(p, u) == Status::Ok);
    StateMatrix<> Jn, Je;
    InputMatrix<> Bn, Be;
    CHECK(n.jacobians(State<>::Zero(), Input<>::Zero(), Jn, Bn) == Status::Ok);
    CHECK(e.jacobians(State<>::Zero(), Input<>::Zero(), Je, Be) == Status::Ok);
    CHECK_LE((Jn - l.A()).norm() / l.A().norm(), 1e-13);
    CHECK_LE((Bn - l.B()).norm() / l.B().norm(), 1e-13);
    CHECK_LE((Je - l.A()).norm() / l.A().norm(), 1e-12);
    CHECK_LE((Be - l.B()).norm() / l.B().norm(), 1e-12);
  }
}

template <class Model>
void check_symmetry(const char* name) {
  double worst = 0;
  for (int k = 0; k < 300; ++k) {
    const Params<> p = random_params();
    const double u = uni(3, 45);
    Model m;
    CHECK(m.init(p, u) == Status::Ok);
    const State<> x = random_state(u);
    const Input<> d = random_input();
    State<> a, b;
    CHECK(m.derivatives(x, d, a) == Status::Ok);
    CHECK(m.derivatives(State<>(-x), Input<>(-d), b) == Status::Ok);
    worst = std::max(worst, (a + b).norm() / a.norm());
  }
  std::printf("  %s mirror symmetry: worst |f(x,d) + f(-x,-d)| / |f| = %.2e\n", name, worst);
  CHECK_LE(worst, 1e-13);
}

void test_symmetry() {
  check_symmetry<LinearModel<>>("linear");
  check_symmetry<NonlinearModel<>>("paper");
  check_symmetry<ExactModel<>>("exact");
}

void test_rk4() {
  // exact solution of the linear model with constant input: augmented matrix exponential
  const Params<> p = nominal<>();
  const double u = 30.0;
  LinearModel<> m;
  CHECK(m.init(p, u) == Status::Ok);
  const State<> x0(0.3, 0.1, -0.05, 0.02);
  const Input<> d(0.01, -0.005, 0.0);
  const double T = 2.0;
  Eigen::Matrix<double, 7, 7> M = Eigen::Matrix<double, 7, 7>::Zero();
  M.topLeftCorner<4, 4>() = m.A() * T;
  M.topRightCorner<4, 3>() = m.B() * T;
  Eigen::Matrix<double, 7, 1> z0;
  z0 << x0, d;
  const State<> exact = (expm(M) * z0).head<4>();
  double prev_err = 0;
  for (int n : {50, 100, 200, 400}) {
    State<> x = x0;
    for (int k = 0; k < n; ++k) {
      State<> xn;
      CHECK(rk4_step(m, x, d, T / n, xn) == Status::Ok);
      x = xn;
    }
    const double err = (x - exact).norm();
    if (prev_err > 0) {
      const double order = std::log2(prev_err / err);
      std::printf("  RK4 linear: n=%d error %.3e, observed order %.2f\n", n, err, order);
      CHECK(order > 3.8 && order < 4.3);
    }
    prev_err = err;
  }
  CHECK_LE(prev_err, 1e-9);
  // nonlinear model: Richardson estimate of the order on a large-angle maneuver
  NonlinearModel<> nl;
  CHECK(nl.init(p, 8.0) == Status::Ok);
  auto run = [&](int n) {
    State<> x(0, 0, 0.8, 0.3);
    for (int k = 0; k < n; ++k) {
      State<> xn;
      CHECK(rk4_step(nl, x, Input<>(0.2, 0, 0), 3.0 / n, xn) == Status::Ok);
      x = xn;
    }
    return x;
  };
  const State<> a = run(100), b = run(200), c = run(400);
  const double order = std::log2((a - b).norm() / (b - c).norm());
  std::printf("  RK4 paper model: observed order %.2f\n", order);
  CHECK(order > 3.8 && order < 4.3);
  // the closed half-disc of radius kRk4HalfDiscRadius lies in RK4's region (StepGuard's cheap
  // bound): |R(z)| <= 1 on a fine polar grid of it, and the region's nearest boundary point in the
  // left half-plane (|z| = 2.6156 at 122.7 deg) lies outside it
  {
    auto R = [](std::complex<double> z) { return 1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0; };
    double worst = 0.0;
    for (int i = 0; i <= 2000; ++i) {
      const double ang = 0.5 * 3.141592653589793 * (1.0 + i / 2000.0);
      for (int j = 1; j <= 500; ++j) {
        const std::complex<double> z = std::polar(detail::kRk4HalfDiscRadius * j / 500.0, ang);
        worst = std::max(worst, std::abs(R(z)));
      }
    }
    CHECKF(worst <= 1.0 + 1e-15, "RK4 region holds the half-disc of radius %g: max |R| %.17g",
           detail::kRk4HalfDiscRadius, worst);
    CHECK(std::abs(R(std::polar(2.62, 122.742 * 3.141592653589793 / 180.0))) > 1.0);
  }
  // the RK4 stability bound: R(-2.7853) = 1 on the real axis; growing modes impose none
  double h = 0.0;
  CHECK(rk4_max_step(Eigen::Matrix<double, 1, 1>(-1.0), h) == Status::Ok);
  CHECK_NEAR(h, 2.785293563405282, 1e-9);
  CHECK(rk4_max_step(Eigen::Matrix<double, 1, 1>(0.5), h) == Status::Ok && std::isinf(h));
  // and it is the real boundary: a linear run just inside decays, just outside grows
  LinearModel<> slow;
  CHECK(slow.init(p, kMinSpeed) == Status::Ok);
  CHECK(rk4_max_step(slow.A(), h) == Status::Ok && h > 0 && std::isfinite(h));
  for (double f : {0.95, 1.05}) {
    State<> xs(0.1, 0.1, 0.1, 0.1);
    double half = 0.0;
    for (int k = 0; k < 4000; ++k) {
      State<> xn;
      if (rk4_step(slow, xs, Input<>::Zero(), f * h, xn) != Status::Ok) break;
      xs = xn;
      if (k == 1999) half = xs.norm();
    }
    // once the fastest mode dominates, the norm shrinks inside the bound and grows outside it
    if (f < 1) CHECK(xs.norm() < half);
    else CHECK(xs.norm() > half);
  }
  // bad step sizes are refused and leave the output untouched
  State<> out = State<>::Constant(9.0);
  CHECK(rk4_step(nl, x0, d, 0.0, out) == Status::InvalidTimeStep);
  CHECK(rk4_step(nl, x0, d, -1e-3, out) == Status::InvalidTimeStep);
  CHECK(rk4_step(nl, x0, d, std::nan(""), out) == Status::InvalidTimeStep);
  CHECK(out == State<>::Constant(9.0));
}

void test_equilibrium() {
  const Params<> p = nominal<>();
  // steady left turn at 20 km/h: r > 0, v > 0, theta < 0 (docs/model.md#1-conventions)
  NonlinearModel<> m;
  CHECK(m.init(p, 20.0 / 3.6) == Status::Ok);
  State<> x;
  EquilibriumInfo info;
  CHECK(equilibrium(m, Input<>(0.05, 0, 0), x, &info) == Status::Ok);
  CHECK(x[kR] > 0 && x[kV] > 0 && x[kTheta] < 0 && x[kPhi] == 0);
  State<> xd;
  CHECK(m.derivatives(x, Input<>(0.05, 0, 0), xd) == Status::Ok);
  CHECK_LE(xd.norm(), 1e-10);
  // for small steer, equilibrium ~ the linear steady state -A^{-1} B delta
  LinearModel<> l;
  CHECK(l.init(p, 25.0) == Status::Ok);
  NonlinearModel<> m25;
  CHECK(m25.init(p, 25.0) == Status::Ok);
  const Input<> ds(1e-4, 0, 0);
  CHECK(equilibrium(m25, ds, x) == Status::Ok);
  const State<> xl = -l.A().partialPivLu().solve(l.B() * ds);
  CHECK_LE((x - xl).norm() / xl.norm(), 1e-6);
  // the linear model's equilibrium is exactly the linear steady state
  CHECK(equilibrium(l, Input<>(0.01, 0, 0), x) == Status::Ok);
  CHECK_LE((x - 100.0 * xl).norm() / (100.0 * xl.norm()), 1e-10);
  // past the fold: no equilibrium, the fold steer reported, output untouched
  NonlinearModel<> m60;
  CHECK(m60.init(p, 60.0 / 3.6) == Status::Ok);
  State<> keep = State<>::Constant(4.0);
  CHECK(equilibrium(m60, Input<>(0.3, 0, 0), keep, &info) == Status::NoEquilibrium);
  CHECK(keep == State<>::Constant(4.0));
  CHECK(info.s_fold > 0.1 && info.s_fold < 1.0);
  // just inside the fold there is one, and its steady state is a real root
  const double df = 0.3 * info.s_fold * 0.98;
  CHECK(equilibrium(m60, Input<>(df, 0, 0), x, &info) == Status::Ok);
  CHECK(m60.derivatives(x, Input<>(df, 0, 0), xd) == Status::Ok);
  CHECK_LE(xd.norm(), 1e-9);
  // zero steer: the trivial equilibrium
  CHECK(equilibrium(m60, Input<>::Zero(), x) == Status::Ok && x.isZero(0));
  // bad steer refused
  CHECK(equilibrium(m60, Input<>(std::nan(""), 0, 0), keep) == Status::InvalidInput);
  // float build of the equilibrium
  NonlinearModel<float> mf;
  CHECK(mf.init(p.cast<float>(), 20.0f / 3.6f) == Status::Ok);
  State<float> xf;
  CHECK(equilibrium(mf, Input<float>(0.05f, 0, 0), xf) == Status::Ok);
  CHECK(m.init(p, 20.0 / 3.6) == Status::Ok);
  CHECK(equilibrium(m, Input<>(0.05, 0, 0), x) == Status::Ok);
  CHECK_LE((xf.cast<double>() - x).norm() / x.norm(), 1e-4);
}

void test_simulate() {
  const Params<> p = nominal<>();
  NonlinearModel<> m;
  CHECK(m.init(p, 30.0) == Status::Ok);
  const std::size_t n = 2001;
  std::vector<double> t(n), d(3 * n, 0.0), X(4 * n, -1.0), P(3 * n), F(9 * n);
  for (std::size_t k = 0; k < n; ++k) { t[k] = 0.001 * double(k); d[3 * k] = 0.01; }
  SimResult r = simulate(m, State<>::Zero(), Pose<>::Zero(), t.data(), n, d.data(), X.data(), P.data(), F.data());
  CHECK(r.status == Status::Ok && r.rows == n);
  // the simulation equals a loop of rk4_step
  State<> x = State<>::Zero();
  for (std::size_t k = 0; k + 1 < n; ++k) {
    State<> xn;
    CHECK(rk4_step(m, x, Input<>(0.01, 0, 0), t[k + 1] - t[k], xn) == Status::Ok);
    x = xn;
  }
  for (int j = 0; j < 4; ++j) CHECK_NEAR(X[4 * (n - 1) + j], x[j], 1e-12);
  // vehicle moves forward about u t
  CHECK_NEAR(P[3 * (n - 1)], 30.0 * 2.0, 1.0);
  // a jackknife-like run stops at the theta limit with the crossing kept
  NonlinearModel<> slow;
  CHECK(slow.init(p, 4.0) == Status::Ok);
  for (std::size_t k = 0; k < n; ++k) d[3 * k] = 0.5;
  SimOptions<double> opt;
  opt.theta_limit = 0.2;
  r = simulate(slow, State<>::Zero(), Pose<>::Zero(), t.data(), n, d.data(), X.data(), nullptr, nullptr, opt);
  CHECK(r.status == Status::HitchAngleLimit);
  CHECK(r.rows > 1 && r.rows < n);
  CHECK(std::abs(X[4 * (r.rows - 1) + 3]) > 0.2 && std::abs(X[4 * (r.rows - 2) + 3]) <= 0.2);
  // invalid grids are refused before any output is written
  std::vector<double> X2(4 * n, -7.0);
  std::vector<double> tb = t;
  tb[10] = tb[9];
  r = simulate(m, State<>::Zero(), Pose<>::Zero(), tb.data(), n, d.data(), X2.data(), nullptr, nullptr);
  CHECK(r.status == Status::InvalidTimeStep && r.rows == 0 && X2[0] == -7.0);
  std::vector<double> db = d;
  db[5] = std::nan("");
  r = simulate(m, State<>::Zero(), Pose<>::Zero(), t.data(), n, db.data(), X2.data(), nullptr, nullptr);
  CHECK(r.status == Status::InvalidInput && r.rows == 0 && X2[0] == -7.0);
}

void test_float() {
  // the float instantiation agrees with double to float precision
  const Params<> p = nominal<>();
  NonlinearModel<> md;
  NonlinearModel<float> mf;
  ExactModel<float> ef;
  LinearModel<float> lf;
  CHECK(md.init(p, 30.0) == Status::Ok && mf.init(p.cast<float>(), 30.0f) == Status::Ok);
  CHECK(ef.init(p.cast<float>(), 30.0f) == Status::Ok && lf.init(p.cast<float>(), 30.0f) == Status::Ok);
  const State<> x(0.2, 0.1, 0.05, 0.3);
  const Input<> d(0.02, 0.0, 0.0);
  State<> a;
  State<float> b, bl, be;
  CHECK(md.derivatives(x, d, a) == Status::Ok);
  CHECK(mf.derivatives(x.cast<float>(), d.cast<float>(), b) == Status::Ok);
  CHECK(lf.derivatives(x.cast<float>(), d.cast<float>(), bl) == Status::Ok);
  CHECK(ef.derivatives(x.cast<float>(), d.cast<float>(), be) == Status::Ok);
  CHECK_LE((b.cast<double>() - a).norm() / a.norm(), 1e-5);
  StateMatrix<float> J;
  InputMatrix<float> Jd;
  CHECK(mf.jacobians(x.cast<float>(), d.cast<float>(), J, Jd) == Status::Ok);
  State<float> xn;
  CHECK(rk4_step(mf, x.cast<float>(), d.cast<float>(), 1e-3f, xn) == Status::Ok);
  CHECK(xn.allFinite());
}

void test_no_allocation() {
  const Params<> p = nominal<>();
  LinearModel<> l;
  NonlinearModel<> m;
  ExactModel<> e;
  NonlinearModel<float> mf;
  CHECK(l.init(p, 30.0) == Status::Ok && m.init(p, 30.0) == Status::Ok && e.init(p, 30.0) == Status::Ok);
  CHECK(mf.init(p.cast<float>(), 30.0f) == Status::Ok);
  const State<> x(0.2, 0.1, 0.05, 0.3);
  const Input<> d(0.02, 0.01, 0.0);
  const std::size_t n = 500;
  std::vector<double> t(n), dv(3 * n, 0.01), X(4 * n), P(3 * n), F(9 * n);
  for (std::size_t k = 0; k < n; ++k) t[k] = 0.001 * double(k);
  State<> xd, xn;
  StateMatrix<> J;
  InputMatrix<> Jd;
  Forces<> f;
  State<float> xf;
  EquilibriumInfo info;
  const long before = hdtest::allocations().load();
  Eigen::internal::set_is_malloc_allowed(false);
  bool ok = true;
  ok &= l.derivatives(x, d, xd) == Status::Ok;
  ok &= m.derivatives(x, d, xd) == Status::Ok;
  ok &= e.derivatives(x, d, xd) == Status::Ok;
  ok &= m.jacobians(x, d, J, Jd) == Status::Ok;
  ok &= e.jacobians(x, d, J, Jd) == Status::Ok;
  ok &= m.forces(x, d, f) == Status::Ok;
  ok &= rk4_step(l, x, d, 1e-3, xn) == Status::Ok;
  ok &= rk4_step(m, x, d, 1e-3, xn) == Status::Ok;
  ok &= rk4_step(e, x, d, 1e-3, xn) == Status::Ok;
  ok &= rk4_step(mf, x.cast<float>(), d.cast<float>(), 1e-3f, xf) == Status::Ok;
  ok &= simulate(m, State<>::Zero(), Pose<>::Zero(), t.data(), n, dv.data(), X.data(), P.data(), F.data()).status == Status::Ok;
  ok &= equilibrium(m, Input<>(0.02, 0, 0), xn, &info) == Status::Ok;
  ok &= equilibrium(e, Input<>(0.02, 0, 0), xn, &info) == Status::Ok;
  Eigen::internal::set_is_malloc_allowed(true);
  const long after = hdtest::allocations().load();
  CHECK(ok);
  CHECK(after == before);
  std::printf("  heap allocations in the real-time path: %ld\n", after - before);
  // the counter works: an allocation is seen
  void* volatile probe = ::operator new(32);
  ::operator delete(probe);
  CHECK(hdtest::allocations().load() == after + 1);
}

void test_bicycle_limit() {
  // m2, Iz2 -> 0: the bicycle pair plus the kinematic trailer lag -u/l2 and one pole off to -inf
  const double u = 25.0;
  Params<> p = nominal<>();
  Eigen::Matrix2d Ab, Bb;
  CHECK(bicycle_model(p, u, Ab, Bb) == Status::Ok);
  const Eigen::Vector2cd lb = Eigen::EigenSolver<Eigen::Matrix2d>(Ab).eigenvalues();
  double prev = 1e9;
  for (double eps : {1e-2, 1e-3, 1e-4}) {
    Params<> q = p;
    q.m2 = p.m2 * eps;
    q.Iz2 = p.Iz2 * eps;
    LinearModel<> l;
    CHECK(l.init(q, u) == Status::Ok);
    Eigen::Vector4cd ev = Eigen::EigenSolver<Eigen::Matrix4d>(l.A()).eigenvalues();
    // distance from each expected finite pole to its nearest eigenvalue
    double err = 0;
    const std::complex<double> expect[] = {lb[0], lb[1], std::complex<double>(-u / p.l2(), 0)};
    for (const auto& z : expect) {
      double best = 1e300;
      for (int i = 0; i < 4; ++i) best = std::min(best, std::abs(ev[i] - z));
      err = std::max(err, best);
    }
    double most_negative = 0;
    for (int i = 0; i < 4; ++i) most_negative = std::min(most_negative, ev[i].real());
    std::printf("  trailer -> 0 (scale %.0e): pole error %.2e, fastest pole %.3g\n", eps, err, most_negative);
    CHECK(err < prev);
    prev = err;
  }
  CHECK_LE(prev, 1e-2);
}


// A hitch angle over the whole range, a quarter of the draws within 0.1 rad of the limit (89.9 deg).
double random_angle() {
  if (uni(0, 1) < 0.25) return std::copysign(kMaxHitchAngle - std::pow(10.0, uni(-6.0, -1.0)), uni(-1, 1));
  return uni(-1, 1) * kMaxHitchAngle;
}

// An increment for sincos_shift: uniform over its range, a third of the draws spread over decades
// down to 1e-12, and the range's two ends.
double random_increment(int k) {
  const double emax = detail::kAngleShiftMax;
  if (k % 50 == 0) return k % 100 == 0 ? emax : -emax;
  if (k % 3 == 0) return std::copysign(std::pow(10.0, uni(-12.0, std::log10(emax))), uni(-1, 1));
  return uni(-1, 1) * emax;
}

constexpr double kEps = std::numeric_limits<double>::epsilon();

// detail::sincos_shift (the stage angles of NonlinearModel::rk4): within 2 eps absolute of sin and cos
// of the exact sum theta + e (long double), and within 4 eps of libm at the rounded angle fl(theta + e).
void test_sincos_shift() {
  double w_exact = 0, w_libm = 0;
  for (int k = 0; k < 200000; ++k) {
    const double th = random_angle(), e = random_increment(k);
    double s = 0, c = 0;
    detail::sincos_shift(std::sin(th), std::cos(th), e, s, c);
    const long double a = static_cast<long double>(th) + static_cast<long double>(e);
    w_exact = std::max({w_exact, double(std::abs(s - std::sin(a))) / kEps, double(std::abs(c - std::cos(a))) / kEps});
    const double ths = th + e;
    w_libm = std::max({w_libm, std::abs(s - std::sin(ths)) / kEps, std::abs(c - std::cos(ths)) / kEps});
  }
  std::printf("  sincos_shift: worst %.2f eps from the exact sum, %.2f eps from libm at the rounded angle\n", w_exact,
              w_libm);
  CHECKF(w_exact <= 2.0, "%.3g eps", w_exact);
  CHECKF(w_libm <= 4.0, "%.3g eps", w_libm);
}

// The paper model at (x, d) in long double, by the general solve of (A1) (paper_matrices, M^{-1} by
// LU): its Jacobians, and the componentwise scales of the rounding bounds of the rates and Jacobians.
// A scale is |M^{-1}| applied to the absolute values of the terms of a right-hand side: of
// K/u q + E w (w3 = delta_t + tan theta) for the rates, of the columns of K/u and E, and of the theta
// column g = d/dtheta (K/u q + E w) - dM/dtheta q_dot (with q_dot's own scale in place of |q_dot|).
// The rates' scale adds |M^{-1}| times g's terms: the terms' sensitivity to the angle, which the
// stage sines and cosines perturb by a few eps.
struct PaperRef {
  using L = long double;
  Eigen::Matrix<L, 4, 4> J = Eigen::Matrix<L, 4, 4>::Zero();
  Eigen::Matrix<L, 4, 3> B = Eigen::Matrix<L, 4, 3>::Zero();
  Eigen::Matrix<L, 4, 4> J_scale = Eigen::Matrix<L, 4, 4>::Zero();
  Eigen::Matrix<L, 4, 3> B_scale = Eigen::Matrix<L, 4, 3>::Zero();
  Eigen::Matrix<L, 3, 1> rate_scale = Eigen::Matrix<L, 3, 1>::Zero();
};

PaperRef paper_ref(const Params<>& p, double u, const State<>& x, const Input<>& d) {
  using L = long double;
  using M3 = Eigen::Matrix<L, 3, 3>;
  using V3 = Eigen::Matrix<L, 3, 1>;
  PaperRef o;
  const Params<L> pl = p.cast<L>();
  const L ul = u, th = x[kTheta], C = std::cos(th), S = std::sin(th);
  M3 M, Ku, E;
  detail::paper_matrices(pl, ul, C, M, Ku, E);
  const M3 Mi = M.inverse(), Ma = Mi.cwiseAbs();
  const V3 q = x.head<3>().cast<L>();
  const V3 w{L(d[0]), L(d[1]), L(d[2]) + S / C};
  const V3 qd = Mi * (Ku * q + E * w);
  const V3 qs = Ma * (Ku.cwiseAbs() * q.cwiseAbs() + E.cwiseAbs() * w.cwiseAbs());  // q_dot's scale
  const L l2 = pl.l2(), m2a2 = pl.m2 * pl.a2, iu = 1 / ul, dt = d[2];
  V3 g, ga, gs;  // g, its terms' absolute values with |q_dot|, and with q_dot's scale
  g[0] = pl.Ct * S * (q[0] - pl.c * q[1]) * iu + pl.Ct * (C - S * dt) - m2a2 * S * (qd[1] + qd[2]);
  g[1] = 0;
  g[2] = -l2 * l2 * pl.Ct * S / (C * C) * iu * (q[1] + q[2]) - m2a2 * ul * S * q[1] - l2 * pl.Ct / (C * C) -
         m2a2 * S * (qd[0] - pl.c * qd[1]);
  auto terms = [&](const V3& qq) {
    V3 t;
    t[0] = std::abs(pl.Ct * S * iu) * (std::abs(q[0]) + std::abs(pl.c * q[1])) + std::abs(pl.Ct * C) +
           std::abs(pl.Ct * S * dt) + std::abs(m2a2 * S) * (qq[1] + qq[2]);
    t[1] = 0;
    t[2] = std::abs(l2 * l2 * pl.Ct * S / (C * C) * iu) * (std::abs(q[1]) + std::abs(q[2])) +
           std::abs(m2a2 * ul * S * q[1]) + std::abs(l2 * pl.Ct / (C * C)) + std::abs(m2a2 * S) * (qq[0] + pl.c * qq[1]);
    return t;
  };
  ga = terms(qd.cwiseAbs());
  gs = terms(qs);
  o.J.topLeftCorner<3, 3>() = Mi * Ku;
  o.J.block<3, 1>(0, 3) = Mi * g;
  o.J(3, 2) = 1;
  o.B.topRows<3>() = Mi * E;
  o.J_scale.topLeftCorner<3, 3>() = Ma * Ku.cwiseAbs();
  o.J_scale.block<3, 1>(0, 3) = Ma * gs;
  o.B_scale.topRows<3>() = Ma * E.cwiseAbs();
  o.rate_scale = qs + Ma * ga;
  return o;
}

// The stated bound of the step's stage rates: from sincos_shift's sin and cos they are within 8 eps
// of their scale (paper_ref) of the rates from libm's at the same stage state (random parameter
// sets, states and inputs, the angle near 90 deg in a quarter of the draws).
void test_stage_rates_bound() {
  double worst = 0;
  int n = 0;
  for (int k = 0; k < 20000; ++k) {
    const Params<> p = random_params();
    const double u = uni(kMinSpeed, 60.0);
    NonlinearModel<> m;
    if (m.init(p, u) != Status::Ok) { CHECK(false); continue; }
    State<> x = random_state(u);
    const double th = random_angle(), e = random_increment(k);
    x[kTheta] = th + e;
    if (!(std::abs(x[kTheta]) < kMaxHitchAngle)) continue;
    const Input<> d = random_input();
    double s = 0, c = 0;
    detail::sincos_shift(std::sin(th), std::cos(th), e, s, c);
    double fa[3], fb[3];
    detail::NonlinearStageAccess::rates(m, x[kV], x[kR], x[kPhi], c, s, d, fa);
    detail::NonlinearStageAccess::rates(m, x[kV], x[kR], x[kPhi], std::cos(x[kTheta]), std::sin(x[kTheta]), d, fb);
    State<> xd;
    CHECK(m.derivatives(x, d, xd) == Status::Ok);
    const PaperRef ref = paper_ref(p, u, x, d);
    for (int i = 0; i < 3; ++i) {
      CHECK(std::memcmp(&fb[i], &xd[i], sizeof(double)) == 0);  // the access forms derivatives()' rates
      const double sc = double(ref.rate_scale[i]);
      const double r = std::abs(fa[i] - fb[i]) / (kEps * sc);
      CHECKF(r <= 8.0, "rate %d: %.17g vs %.17g, %.3g eps of the scale %.3g (theta %.17g)", i, fa[i], fb[i], r, sc,
             x[kTheta]);
      worst = std::max(worst, r);
    }
    ++n;
  }
  std::printf("  stage rates from sincos_shift vs libm: worst %.2f eps of the rates' scale (%d points)\n", worst, n);
  CHECK(n > 15000);
}

// The nonlinear model's RK4 step against the generic step on the same model (through a wrapper that
// has derivatives() only): rk4_libm() gives the same bits, rk4() the same statuses, on random parameter
// sets, states, inputs and steps, including stage states past the hitch-angle limit, non-finite states
// and inputs, and overflowing steps; rk4() within the stated bound of the generic step's values for
// the steps of a run (1e-4 to 2e-2 s).
template <class M>
struct GenericOnly {  // the generic rk4_step path: derivatives() only, no rk4() of its own
  using Scalar = typename M::Scalar;
  using StateVector = typename M::StateVector;
  using InputVector = typename M::InputVector;
  const M& m;
  Status derivatives(const StateVector& x, const InputVector& d, StateVector& xd) const noexcept {
    return m.derivatives(x, d, xd);
  }
};

bool same_bits(const State<>& a, const State<>& b, const State<>& x) {
  bool bits = true;
#if defined(__FMA__) || defined(__FP_FAST_FMA)
  // with FMA the compiler may contract a * b + c differently in the two layouts: a few roundings
  for (int i = 0; i < 4; ++i) bits &= std::abs(a[i] - b[i]) <= 8 * kEps * std::max(std::abs(a[i]), std::abs(x[i]) + 1.0);
#else
  (void)x;
  for (int i = 0; i < 4; ++i) bits &= std::memcmp(&a[i], &b[i], sizeof(double)) == 0;
#endif
  return bits;
}

void test_own_rk4() {
  static_assert(detail::has_own_rk4<NonlinearModel<>>::value, "the nonlinear model has its own step");
  static_assert(detail::has_own_rk4<ExactModel<>>::value, "the exact model has its own step");
  static_assert(!detail::has_own_rk4<GenericOnly<NonlinearModel<>>>::value, "the wrapper takes the generic path");
  int same = 0, refused = 0, bounded = 0;
  double worst = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    const Params<> p = random_params();
    const double u = uni(kMinSpeed, 60.0);
    NonlinearModel<> m;
    if (m.init(p, u) != Status::Ok) continue;
    State<> x = random_state(u);
    if (trial % 5 == 0) x[kTheta] = uni(-1.0, 1.0) * kMaxHitchAngle;   // near and past the limit
    if (trial % 7 == 0) x[kTheta] = random_angle();
    if (trial % 97 == 0) x[kPhi] = std::numeric_limits<double>::infinity();
    Input<> d(uni(-0.3, 0.3), uni(-0.1, 0.1), uni(-0.1, 0.1));
    if (trial % 89 == 0) d[kDeltaT] = 2.0;                              // outside |delta| < pi/2
    const bool run_step = trial % 2 == 0;  // a step of a run, or any step up to 3 s
    const double h = std::pow(10.0, run_step ? uni(-4.0, std::log10(2e-2)) : uni(-4.0, 0.5));
    State<> a = State<>::Constant(7.0), b = State<>::Constant(7.0), c = State<>::Constant(7.0);
    const Status sa = m.rk4_libm(x, d, h, a);
    const Status sb = rk4_step(GenericOnly<NonlinearModel<>>{m}, x, d, h, b);
    const Status sc = rk4_step(m, x, d, h, c);
    CHECKF(sa == sb, "libm step status %s, generic %s", status_name(sa), status_name(sb));
    CHECKF(sc == sb, "own step status %s, generic %s", status_name(sc), status_name(sb));
    CHECKF(same_bits(a, b, x), "libm step differs from the generic step: %.17g %.17g %.17g %.17g vs %.17g %.17g %.17g %.17g",
           a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]);
    if (sb != Status::Ok) {
      CHECK(c == State<>::Constant(7.0));  // untouched on failure
      ++refused;
      continue;
    }
    ++same;
    if (!run_step) continue;
    // the bound: each stage's rates within 8 eps of their scale (test_stage_rates_bound), E, carried
    // through the later stages by |J| (to first order) and into the step by dt, plus the step's own
    // rounding; for the steps of a run (h ||J|| <= 1: the stages near x)
    const PaperRef ref = paper_ref(p, u, x, d);
    const Eigen::Matrix4d Ja = ref.J.cast<double>().cwiseAbs();
    if (!(h * Ja.rowwise().sum().maxCoeff() <= 1.0)) continue;
    const Eigen::Vector4d E(8 * kEps * double(ref.rate_scale[0]), 8 * kEps * double(ref.rate_scale[1]),
                            8 * kEps * double(ref.rate_scale[2]), 0.0);
    const Eigen::Vector4d d2 = E, d3 = E + (h / 2) * Ja * d2, d4 = E + h * Ja * d3;
    const Eigen::Vector4d prop = (h / 6) * (2 * d2 + 2 * d3 + d4);
    for (int i = 0; i < 4; ++i) {
      const double bound = 8 * kEps * (std::abs(x[i]) + std::abs(b[i])) + prop[i];
      const double r = std::abs(c[i] - b[i]) / bound;
      worst = std::max(worst, r);
      CHECKF(r <= 1.0, "own step state %d: %.17g vs %.17g, %.3g of the bound %.3g (h %.3g)", i, c[i], b[i], r, bound, h);
    }
    ++bounded;
  }
  std::printf("  own RK4 step: %d steps (rk4_libm bit-identical to the generic step, rk4 within %.2f of its "
              "bound in %d steps of a run), %d refusals with its status\n",
              same, worst, bounded, refused);
  CHECK(same > 5000 && refused > 500 && bounded > 3000);
}

// The exact model's own RK4 step against the generic step: the same bits and statuses, with and
// without a trailer steer (delta_t = 0 shares the hitch angle's sin and cos), a side force and the
// saturating tyre.
void test_own_rk4_exact() {
  int same = 0, refused = 0;
  for (int trial = 0; trial < 6000; ++trial) {
    const Params<> p = random_params();
    const double u = uni(kMinSpeed, 60.0);
    ExactModel<> m;
    if (m.init(p, u) != Status::Ok) continue;
    if (trial % 3 == 0) {
      TyreOptions<> t;
      t.kind = TyreKind::Saturating;
      if (m.init(p, u, t) != Status::Ok) continue;
    }
    if (trial % 4 == 0) CHECK(m.set_side_force(uni(-2000, 2000)) == Status::Ok);
    State<> x = random_state(u);
    if (trial % 5 == 0) x[kTheta] = uni(-1.0, 1.0) * kMaxHitchAngle;
    if (trial % 97 == 0) x[kV] = std::nan("");
    Input<> d(uni(-0.3, 0.3), uni(-0.1, 0.1), trial % 2 == 0 ? 0.0 : uni(-0.1, 0.1));
    if (trial % 89 == 0) d[kDeltaR] = -2.0;
    const double h = std::pow(10.0, uni(-4.0, 0.5));
    State<> a = State<>::Constant(7.0), b = State<>::Constant(7.0);
    const Status sa = rk4_step(m, x, d, h, a);
    const Status sb = rk4_step(GenericOnly<ExactModel<>>{m}, x, d, h, b);
    CHECKF(sa == sb, "exact own step status %s, generic %s", status_name(sa), status_name(sb));
    CHECKF(same_bits(a, b, x), "exact own step differs: %.17g %.17g %.17g %.17g vs %.17g %.17g %.17g %.17g", a[0], a[1],
           a[2], a[3], b[0], b[1], b[2], b[3]);
    if (sa == Status::Ok) ++same;
    else ++refused;
  }
  std::printf("  exact own RK4 step: %d steps bit-identical to the generic step, %d refusals with its status\n", same,
              refused);
  CHECK(same > 1500 && refused > 200);
}

// WithPose's own step (the model's own step plus the pose's stages) against the generic step of the
// 7 states (through GenericOnly: derivatives() only): rk4_libm() gives the generic step's bits and
// both give its statuses, on random parameter sets, states, poses (headings up to 1e6 rad), inputs
// and steps, including stage states past the hitch-angle limit, non-finite states and poses, and
// overflowing steps; the vehicle part is the model's own step (the same bits), and rk4() is within
// the bound below of the generic step's pose for the steps of a run, on the shifted stage headings
// and past kAngleShiftMax (libm). The bound, from the differences of the two steps:
//  - the vehicle's stage states: stage 2's are the same; stage 3's v and r differ by h/2 d2, stage
//    4's by h d3 (d2, d3 as test_own_rk4 carries the stage rates' 8 eps of their scale; 0 for the
//    exact model, whose own step is the generic step's bits);
//  - stage k's heading sin and cos (k > 1; stage 1's are the same libm call): sincos_shift is within
//    2 eps of the exact sum psi + e, which is within f |dr_{k-1}| of the generic step's psi + e', which
//    is within half an ulp (<= eps |psi_k| / 2) plus libm's error (<= eps) of the generic step's
//    libm values at the rounded angle; on the libm path both take libm at angles within
//    ulp(psi_k) + f |dr_{k-1}|: delta_k = 4 eps + eps |psi_k| + f |dr_{k-1}| covers both;
//  - stage k's pose rates u cos - v sin, u sin + v cos: within (V_k + |dv_k|) delta_k + |dv_k| plus
//    their rounding in the two steps, 3 eps V_k (V_k = |u| + |v_k|);
//  - the step: h/6 times the weighted sum of the stage rates' differences, plus the rounding of the
//    two sums, 4 eps (|z_i| + |z_next,i|) + 8 eps h/6 sum_k w_k V_k (w = 1, 2, 2, 1).
// psi's rates are the stage states' r: h/6 (2 |dr_3| + |dr_4|) plus the same rounding terms.
bool same_bits7(const Eigen::Matrix<double, 7, 1>& a, const Eigen::Matrix<double, 7, 1>& b,
                const Eigen::Matrix<double, 7, 1>& z) {
  bool bits = true;
#if defined(__FMA__) || defined(__FP_FAST_FMA)
  for (int i = 0; i < 7; ++i) bits &= std::abs(a[i] - b[i]) <= 8 * kEps * std::max(std::abs(a[i]), std::abs(z[i]) + 1.0);
#else
  (void)z;
  for (int i = 0; i < 7; ++i) bits &= std::memcmp(&a[i], &b[i], sizeof(double)) == 0;
#endif
  return bits;
}

template <class Model>
void check_pose_rk4(const char* name, int trials, bool paper) {
  using Z = Eigen::Matrix<double, 7, 1>;
  static_assert(detail::has_own_rk4<WithPose<Model>>::value, "the pose step is the model's own");
  int same = 0, refused = 0, bounded = 0, libm_path = 0, big_heading = 0;
  double worst = 0;
  for (int trial = 0; trial < trials; ++trial) {
    const Params<> p = random_params();
    const double u = uni(kMinSpeed, 60.0);
    Model m;
    if (m.init(p, u) != Status::Ok) continue;
    const WithPose<Model> sys(m);
    Z z;
    z.head<4>() = random_state(u);
    if (trial % 3 == 0) z[kR] = uni(-4.0, 4.0);                            // stage headings past 2^-6
    if (trial % 5 == 0) z[kTheta] = uni(-1.0, 1.0) * kMaxHitchAngle;       // near and past the limit
    if (trial % 97 == 0) z[kPhi] = std::numeric_limits<double>::infinity();
    z[4] = uni(-1e4, 1e4);
    z[5] = uni(-1e4, 1e4);
    const int hk = trial % 4;
    z[6] = hk == 0 ? uni(-1.0, 1.0) * 3.2 : hk == 1 ? uni(-1e3, 1e3) : hk == 2 ? std::copysign(1e3, uni(-1, 1)) + uni(-1, 1)
                                                                             : uni(-1e6, 1e6);
    if (trial % 53 == 0) z[4] = std::numeric_limits<double>::infinity();  // a pose that is not finite
    if (trial % 59 == 0) z[6] = std::nan("");
    if (trial % 61 == 0) z[5] = std::numeric_limits<double>::max();       // overflows in the step
    Input<> d(uni(-0.3, 0.3), uni(-0.1, 0.1), uni(-0.1, 0.1));
    if (trial % 89 == 0) d[kDeltaT] = 2.0;
    const bool run_step = trial % 2 == 0;
    const double h = std::pow(10.0, run_step ? uni(-4.0, std::log10(2e-2)) : uni(-4.0, 0.5));
    Z a = Z::Constant(7.0), b = Z::Constant(7.0), c = Z::Constant(7.0);
    const Status sa = sys.rk4_libm(z, d, h, a);
    const Status sb = rk4_step(GenericOnly<WithPose<Model>>{sys}, z, d, h, b);
    const Status sc = rk4_step(sys, z, d, h, c);
    CHECKF(sa == sb, "%s: libm pose step status %s, generic %s", name, status_name(sa), status_name(sb));
    CHECKF(sc == sb, "%s: pose step status %s, generic %s", name, status_name(sc), status_name(sb));
    CHECKF(same_bits7(a, b, z), "%s: libm pose step differs from the generic step (trial %d)", name, trial);
    State<> xv = State<>::Constant(7.0);
    const Status sv = rk4_step(m, State<>(z.head<4>()), d, h, xv);
    if (sb != Status::Ok) {
      CHECK(c == Z::Constant(7.0));  // untouched on failure
      ++refused;
      continue;
    }
    ++same;
    CHECK(sv == Status::Ok && same_bits(State<>(c.head<4>()), xv, State<>(z.head<4>())));  // the model's own step
    if (!run_step) continue;
    // the generic step's stages, for the bound's scales
    Z k1, k2, k3, k4;
    CHECK(sys.derivatives(z, d, k1) == Status::Ok);
    const Z z2 = z + (h / 2) * k1;
    CHECK(sys.derivatives(z2, d, k2) == Status::Ok);
    const Z z3 = z + (h / 2) * k2;
    CHECK(sys.derivatives(z3, d, k3) == Status::Ok);
    const Z z4 = z + h * k3;
    CHECK(sys.derivatives(z4, d, k4) == Status::Ok);
    Eigen::Vector4d d2 = Eigen::Vector4d::Zero(), d3 = Eigen::Vector4d::Zero();
    if (paper) {
      const PaperRef ref = paper_ref(p, u, State<>(z.head<4>()), d);
      const Eigen::Matrix4d Ja = ref.J.cast<double>().cwiseAbs();
      if (!(h * Ja.rowwise().sum().maxCoeff() <= 1.0)) continue;
      const Eigen::Vector4d E(8 * kEps * double(ref.rate_scale[0]), 8 * kEps * double(ref.rate_scale[1]),
                              8 * kEps * double(ref.rate_scale[2]), 0.0);
      d2 = E;
      d3 = E + (h / 2) * Ja * d2;
    }
    const double dv[4] = {0, 0, (h / 2) * d2[kV], h * d3[kV]}, dr[4] = {0, 0, (h / 2) * d2[kR], h * d3[kR]};
    const Z* zs[4] = {&z, &z2, &z3, &z4};
    const double f[4] = {0, h / 2, h / 2, h}, wk[4] = {1, 2, 2, 1};
    double sx = 0, sr = 0, sV = 0, sabs_r = 0;
    for (int k = 0; k < 4; ++k) {
      const double V = std::abs(u) + std::abs((*zs[k])[kV]);
      const double delta = k == 0 ? 0.0 : 4 * kEps + kEps * std::abs((*zs[k])[6]) + f[k] * dr[k - 1];
      sx += wk[k] * ((V + dv[k]) * delta + dv[k] + 3 * kEps * V);
      sr += wk[k] * dr[k];
      sV += wk[k] * V;
      sabs_r += wk[k] * std::abs((*zs[k])[kR]);
      if (k > 0 && std::abs(f[k] * (*zs[k - 1])[kR]) > 1.01 * detail::kAngleShiftMax) ++libm_path;
    }
    if (std::abs(z[6]) >= 999.0) ++big_heading;
    for (int i = 4; i < 7; ++i) {
      const double prop = i < 6 ? (h / 6) * (sx + 8 * kEps * sV) : (h / 6) * (sr + 8 * kEps * sabs_r);
      const double bound = 4 * kEps * (std::abs(z[i]) + std::abs(b[i])) + prop;
      const double r = std::abs(c[i] - b[i]) / bound;
      worst = std::max(worst, r);
      CHECKF(r <= 1.0, "%s: pose %d: %.17g vs %.17g, %.3g of the bound %.3g (h %.3g, psi %.17g)", name, i, c[i], b[i], r,
             bound, h, z[6]);
    }
    ++bounded;
  }
  std::printf("  %s pose step: %d steps (rk4_libm the generic step's bits, the vehicle the own step's), rk4 within "
              "%.2f of its bound in %d steps of a run (%d stages on libm, %d at |psi| >= 999), %d refusals\n",
              name, same, worst, bounded, libm_path, big_heading, refused);
  CHECK(same > trials / 4 && refused > trials / 40 && bounded > trials / 8 && libm_path > trials / 100 &&
        big_heading > trials / 40);
}

void test_pose_rk4() {
  static_assert(!detail::has_own_rk4<WithPose<LinearModel<>>>::value, "the linear model's pose: the generic step");
  check_pose_rk4<NonlinearModel<>>("nonlinear", 20000, true);
  check_pose_rk4<ExactModel<>>("exact", 6000, false);
}

// simulate() with and without pose_out: the same status, rows, stop, crossing row, bound and the same
// bits of the states and forces (without pose_out the pose is not integrated).
template <class Model>
void check_pose_free_run(const char* what, const Model& m, const State<>& x0, const std::vector<double>& t,
                         const std::vector<double>& d, SimOptions<double> opt, Status expect) {
  const std::size_t n = t.size();
  std::vector<double> X1(4 * n, -1.0), X2(4 * n, -2.0), P(3 * n), F1(9 * n, -1.0), F2(9 * n, -2.0);
  Pose<> pose0(3.0, -4.0, 0.7);
  const SimResult a = simulate(m, x0, pose0, t.data(), n, d.data(), X1.data(), P.data(), F1.data(), opt);
  const SimResult b = simulate(m, x0, pose0, t.data(), n, d.data(), X2.data(), nullptr, F2.data(), opt);
  CHECKF(a.status == expect && b.status == expect, "%s: %s and %s, expected %s", what, status_name(a.status),
         status_name(b.status), status_name(expect));
  CHECKF(a.rows == b.rows && a.rows > 1 && a.t_stop == b.t_stop && a.crossing_row == b.crossing_row, "%s: rows %zu vs %zu",
         what, a.rows, b.rows);
  CHECK((a.h_max == b.h_max || (std::isinf(a.h_max) && std::isinf(b.h_max))) &&
        std::memcmp(&a.pole, &b.pole, sizeof(a.pole)) == 0);
  CHECKF(std::memcmp(X1.data(), X2.data(), sizeof(double) * 4 * a.rows) == 0, "%s: states differ", what);
  CHECKF(std::memcmp(F1.data(), F2.data(), sizeof(double) * 9 * a.rows) == 0, "%s: forces differ", what);
  std::printf("  %s: %s after %zu rows (crossing row %d), with and without the pose the same bits\n", what,
              status_name(a.status), a.rows, int(a.crossing_row));
}

void test_simulate_pose_free() {
  std::vector<double> t(4001), d(3 * t.size(), 0.0);
  for (std::size_t k = 0; k < t.size(); ++k) { t[k] = 0.001 * double(k); d[3 * k] = 0.02 * std::sin(double(k) * 2e-3); }
  NonlinearModel<> m;
  CHECK(m.init(nominal<>(), 30.0) == Status::Ok);
  ExactModel<> e;
  CHECK(e.init(nominal<>(), 30.0) == Status::Ok);
  State<> x0(0.1, 0.05, 0.02, 0.03);
  check_pose_free_run("nonlinear, 4 s", m, x0, t, d, {}, Status::Ok);
  check_pose_free_run("exact, 4 s", e, x0, t, d, {}, Status::Ok);
  // the hitch-angle limit crossed inside a step (a trailer with its CG far forward jackknifes)
  Params<> pj = nominal<>();
  const double l2 = pj.a2 + pj.b2;
  pj.b2 = 0.97 * l2;
  pj.a2 = 0.03 * l2;
  std::vector<double> tj(1500), dj(3 * tj.size(), 0.0);
  for (std::size_t k = 0; k < tj.size(); ++k) tj[k] = 0.01 * double(k);
  const State<> xj(0.01, 0.01, 0.0, 0.01);
  NonlinearModel<> mj;
  ExactModel<> ej;
  CHECK(mj.init(pj, 1.2 * 16.85) == Status::Ok && ej.init(pj, 1.2 * 16.85) == Status::Ok);
  check_pose_free_run("exact, jackknife", ej, xj, tj, dj, {}, Status::HitchAngleLimit);
  std::vector<double> tj5(3000);
  for (std::size_t k = 0; k < tj5.size(); ++k) tj5[k] = 0.005 * double(k);
  dj.assign(3 * tj5.size(), 0.0);
  // the paper's model near 90 deg: its step bound falls before the crossing at 5 ms; from a fast
  // hitch rate near the limit a stage passes it
  check_pose_free_run("nonlinear, jackknife", mj, xj, tj5, dj, {}, Status::StepTooLong);
  // the crossing inside a step, as simulate() finds it (detail::hitch_crossing), with the pose and
  // on the model alone: the same fraction and states, at steps whose stages pass the model's limit
  int crossings = 0;
  for (int k = 0; k < 400; ++k) {
    const Params<> pk = random_params();
    const double u = uni(kMinSpeed, 60.0);
    NonlinearModel<> mk;
    ExactModel<> ek;
    if (mk.init(pk, u) != Status::Ok || ek.init(pk, u) != Status::Ok) continue;
    State<> xk = random_state(u);
    xk[kTheta] = std::copysign(kMaxHitchAngle - std::pow(10.0, uni(-4.0, -1.0)), uni(-1, 1));
    xk[kPhi] = std::copysign(uni(1.0, 20.0), xk[kTheta]);
    const Input<> dk = random_input();
    const double h = std::pow(10.0, uni(-3.0, -1.0));
    Eigen::Matrix<double, 7, 1> zk;
    zk << xk, uni(-100, 100), uni(-100, 100), uni(-1e3, 1e3);
    const double lim = k % 2 == 0 ? kMaxHitchAngle : 0.5 * (std::abs(xk[kTheta]) + kMaxHitchAngle);
    auto same_crossing = [&](const auto& model) {
      State<> xn;
      if (rk4_step(model, xk, dk, h, xn) != Status::HitchAngleLimit) return;
      double fa = -1, fb = -2;
      Eigen::Matrix<double, 7, 1> za = Eigen::Matrix<double, 7, 1>::Constant(7.0);
      State<> xb = State<>::Constant(8.0);
      detail::hitch_crossing(WithPose<std::decay_t<decltype(model)>>(model), zk, dk, h, lim, fa, za);
      detail::hitch_crossing(model, xk, dk, h, lim, fb, xb);
      CHECKF(fa == fb, "crossing fraction %.17g with the pose, %.17g without", fa, fb);
      if (fa > 0) {
        CHECK(same_bits(State<>(za.head<4>()), xb, xk));
        ++crossings;
      }
    };
    same_crossing(mk);
    same_crossing(ek);
  }
  std::printf("  hitch crossings inside a step, with and without the pose: %d the same\n", crossings);
  CHECK(crossings > 100);
  SimOptions<double> opt;
  opt.theta_limit = 0.5;
  check_pose_free_run("nonlinear, jackknife past a user limit", mj, xj, tj5, dj, opt, Status::HitchAngleLimit);
  // a step that leaves RK4's region along the run (StepTooLong with the bound)
  Params<> ps = nominal<>();
  ps.a1 = 4.5;
  NonlinearModel<> ms;
  CHECK(ms.init(ps, 2.0) == Status::Ok);
  std::vector<double> ts(2858), ds(3 * ts.size(), 0.0);
  for (std::size_t k = 0; k < ts.size(); ++k) ts[k] = 0.007 * double(k);
  check_pose_free_run("nonlinear, 7 ms step", ms, State<>(0, 0, 0, 1.0), ts, ds, {}, Status::StepTooLong);
  // the rows are the model's own steps and the pose the pose's own steps, bit for bit
  const std::size_t n = 2001;
  std::vector<double> X(4 * n), P(3 * n);
  const Pose<> pose0(1.0, 2.0, 1e3);
  const SimResult r = simulate(m, x0, pose0, t.data(), n, d.data(), X.data(), P.data(), nullptr);
  CHECK(r.status == Status::Ok && r.rows == n);
  const WithPose<NonlinearModel<>> sys(m);
  Eigen::Matrix<double, 7, 1> z;
  z << x0, pose0;
  State<> x = x0;
  bool bits = true;
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const Input<> dk(d[3 * k], d[3 * k + 1], d[3 * k + 2]);
    Eigen::Matrix<double, 7, 1> zn = Eigen::Matrix<double, 7, 1>::Zero();
    State<> xn = State<>::Zero();
    const double dt = t[k + 1] - t[k];
    CHECK(rk4_step(sys, z, dk, dt, zn) == Status::Ok && rk4_step(m, x, dk, dt, xn) == Status::Ok);
    z = zn;
    x = xn;
    for (int j = 0; j < 4; ++j) bits &= X[4 * (k + 1) + j] == x[j] && X[4 * (k + 1) + j] == z[j];
    for (int j = 0; j < 3; ++j) bits &= P[3 * (k + 1) + j] == z[4 + j];
  }
  CHECKF(bits, "simulate's rows are the own steps' values");
}

// The nonlinear model's Jacobians (the structured solve) against the general solve of (A1) in long
// double: each entry within 16 eps of its scale (paper_ref), on random states with the angle near
// 90 deg in a quarter of the draws.
void test_jacobians_structured() {
  double worst = 0;
  for (int k = 0; k < 5000; ++k) {
    const Params<> p = random_params();
    const double u = uni(kMinSpeed, 60.0);
    NonlinearModel<> m;
    if (m.init(p, u) != Status::Ok) { CHECK(false); continue; }
    State<> x = random_state(u);
    x[kTheta] = random_angle();
    const Input<> d = random_input();
    StateMatrix<> J;
    InputMatrix<> B;
    CHECK(m.jacobians(x, d, J, B) == Status::Ok);
    const PaperRef ref = paper_ref(p, u, x, d);
    auto entry = [&](double a, long double r, long double sc, const char* what, int i, int j) {
      if (sc == 0) { CHECKF(a == 0, "%s (%d, %d) = %.17g, expected 0", what, i, j, a); return; }
      const double e = double(std::abs(a - r) / (sc * kEps));
      worst = std::max(worst, e);
      CHECKF(e <= 16.0, "%s (%d, %d): %.17g vs %.17Lg, %.3g eps of its scale (theta %.17g)", what, i, j, a, r, e, x[kTheta]);
    };
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 4; ++j) entry(J(i, j), ref.J(i, j), i == 3 ? std::abs(ref.J(i, j)) : ref.J_scale(i, j), "J_x", i, j);
      for (int j = 0; j < 3; ++j) entry(B(i, j), ref.B(i, j), ref.B_scale(i, j), "J_delta", i, j);
    }
  }
  std::printf("  structured Jacobians vs the general solve in long double: worst %.2f eps of an entry's scale\n", worst);
}

}  // namespace

int main(int argc, char** argv) {
  const hdtest::Args args = hdtest::parse(argc, argv);
  rng.seed(args.seed);
  test_validation();
  test_points();
  test_jacobians();
  test_symmetry();
  test_rk4();
  test_sincos_shift();
  test_stage_rates_bound();
  test_own_rk4();
  test_own_rk4_exact();
  test_pose_rk4();
  test_jacobians_structured();
  test_equilibrium();
  test_simulate();
  test_simulate_pose_free();
  test_float();
  test_no_allocation();
  test_bicycle_limit();
  return hdtest::finish("test_core");
}
