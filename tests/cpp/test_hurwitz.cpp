// The Hurwitz test of eq. (3) (hurwitz.hpp) against the eigenvalues: its polynomial against the
// characteristic polynomial of u A(u), its certain verdicts against the sign of the spectral
// abscissa, and its critical speed against stability_limit() over random parameter sets and the
// corner cases (stable throughout, unstable at the lowest speed, a divergence where a4 -> 0, two
// modes crossing at once), and the critical-speed map on any number of threads.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Eigenvalues>

#include <hitchdyn/hurwitz.hpp>
#include <hitchdyn/sweep_poles.hpp>

#include "check.hpp"

using namespace hitchdyn;

namespace {

constexpr double kUMax = 70.0;

// a valid parameter set around nominal(): every field scaled by [0.5, 2], b2 in [-1, 1]
Params<> random_params(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> f(0.5, 2.0), b2(-1.0, 1.0);
  for (;;) {
    Params<> p = nominal();
    p.m1 *= f(rng), p.Iz1 *= f(rng), p.a1 *= f(rng), p.b1 *= f(rng), p.c *= f(rng), p.m2 *= f(rng);
    p.Iz2 *= f(rng), p.a2 *= f(rng), p.b2 = b2(rng), p.Cf *= f(rng), p.Cr *= f(rng), p.Ct *= f(rng);
    if (validate(p)) return p;
  }
}

// the coefficients of prod (s - u lambda_i) over the eigenvalues of A(u)
std::array<double, 4> coefficients_from_eigenvalues(const Params<>& p, double u, double& scale) {
  StateMatrix<> A;
  InputMatrix<> B;
  (void)linear_model(p, u, A, B);
  const Eigen::EigenSolver<StateMatrix<>> es(A, false);
  std::array<std::complex<double>, 5> c{1.0, 0.0, 0.0, 0.0, 0.0};  // c[k]: coefficient of s^(4-k)
  scale = 0.0;
  for (int i = 0; i < 4; ++i) {
    const std::complex<double> r = u * es.eigenvalues()[i];
    scale = std::max(scale, std::abs(r));
    for (int k = i + 1; k >= 1; --k) c[std::size_t(k)] -= r * c[std::size_t(k - 1)];
  }
  return {c[1].real(), c[2].real(), c[3].real(), c[4].real()};
}

// the speeds agree to the bisection's width: both brackets hold the crossing, each hi - lo <= rel_tol hi
bool same_speed(double a, double b, double rel_tol = StabilityOptions{}.rel_tol) {
  if (std::isinf(a) || std::isinf(b)) return a == b;
  return std::abs(a - b) <= rel_tol * std::max(a, b) * (1.0 + 1e-12);
}

void check_against_stability_limit(const Params<>& p, double u_max, const char* what, int& n_eig) {
  StabilityLimit e, h;
  int unc = 0;
  const Status se = stability_limit(p, u_max, e);
  const Status sh = stability_limit_hurwitz(p, u_max, h, {}, nullptr, &unc);
  n_eig += unc;
  CHECKF(se == sh, "%s: status %d against %d", what, int(sh), int(se));
  if (se != Status::Ok || sh != Status::Ok) return;
  CHECKF(e.found == h.found, "%s: found %d against %d", what, int(h.found), int(e.found));
  CHECKF(same_speed(e.speed, h.speed), "%s: speed %.17g against %.17g", what, h.speed, e.speed);
  if (e.speed == h.speed) CHECKF(e.oscillatory == h.oscillatory, "%s: kind", what);
  double speed = 0.0;
  bool found = false;
  CHECK(critical_speed_hurwitz(p, u_max, speed, found) == Status::Ok);
  CHECK(found == h.found);
  CHECK(speed == h.speed);
}

void test_routh_derivation() {
  // the quartic's test against its roots: (s - r1)...(s - r4) for roots on both sides of the axis
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> d(-3.0, 3.0);
  int both = 0;
  for (int t = 0; t < 2000; ++t) {
    std::array<std::complex<double>, 4> r;
    if (t % 2 == 0) {  // two complex pairs
      r[0] = {d(rng), d(rng)}, r[1] = std::conj(r[0]), r[2] = {d(rng), d(rng)}, r[3] = std::conj(r[2]);
    } else {  // a pair and two real roots
      r[0] = {d(rng), d(rng)}, r[1] = std::conj(r[0]), r[2] = {d(rng), 0.0}, r[3] = {d(rng), 0.0};
    }
    std::array<std::complex<double>, 5> c{1.0, 0.0, 0.0, 0.0, 0.0};
    double amax = -1e300;
    for (int i = 0; i < 4; ++i) {
      amax = std::max(amax, r[std::size_t(i)].real());
      for (int k = i + 1; k >= 1; --k) c[std::size_t(k)] -= r[std::size_t(i)] * c[std::size_t(k - 1)];
    }
    const double a1 = c[1].real(), a2 = c[2].real(), a3 = c[3].real(), a4 = c[4].real();
    const bool hurwitz = a1 > 0 && a3 > 0 && a4 > 0 && a1 * a2 * a3 - a3 * a3 - a1 * a1 * a4 > 0;
    if (std::abs(amax) < 1e-6) continue;  // too near the axis for the double arithmetic of this check
    both += hurwitz == (amax < 0);
    CHECKF(hurwitz == (amax < 0), "quartic with abscissa %g: Hurwitz says %d", amax, int(hurwitz));
  }
  CHECK(both > 1900);
}

void test_polynomial_and_verdicts(std::mt19937_64& rng, int count) {
  std::uniform_real_distribution<double> us(kMinSpeed, kUMax);
  int certain = 0, total = 0;
  for (int t = 0; t < count; ++t) {
    const Params<> p = random_params(rng);
    HurwitzSpeedTest h;
    CHECK(h.init(p) == Status::Ok);
    if (!h.ready()) continue;
    std::vector<double> speeds{us(rng), us(rng), kMinSpeed, kUMax};
    StabilityLimit lim;
    if (stability_limit(p, kUMax, lim) == Status::Ok && lim.found)  // speeds at the boundary
      for (double r : {1e-4, 1e-7, 1e-9, 1e-11, 1e-13})
        for (double sgn : {-1.0, 1.0}) speeds.push_back(lim.speed * (1.0 + sgn * r));
    for (double u : speeds) {
      if (!(u >= kMinSpeed)) continue;
      double scale = 0.0;
      const auto ce = coefficients_from_eigenvalues(p, u, scale);
      const auto ch = h.coefficients(u);
      for (int k = 0; k < 4; ++k)  // a_k scales as |u lambda|^k
        CHECKF(std::abs(ch[std::size_t(k)] - ce[std::size_t(k)]) <= 1e-9 * std::pow(scale, k + 1),
               "a%d at u = %g: %.17g against %.17g", k + 1, u, ch[std::size_t(k)], ce[std::size_t(k)]);
      const int v = h.verdict(u);
      const int e = detail::unstable_by_eigenvalues(p, u);
      ++total;
      if (v >= 0) {
        ++certain;
        CHECKF(v == e, "verdict %d against the eigenvalues' %d at u = %.17g", v, e, u);
      }
    }
  }
  // the uncertain band is narrow: nearly every verdict certain, even at 1e-9 from the boundary
  CHECKF(certain > total * 9 / 10, "%d of %d verdicts certain", certain, total);
}

void test_random_sets(std::mt19937_64& rng, int count) {
  int n_eig = 0;
  for (int t = 0; t < count; ++t) {
    const Params<> p = random_params(rng);
    check_against_stability_limit(p, kUMax, "random set", n_eig);
  }
  // the eigenvalue test decides only within rounding of the boundary: rarely
  CHECKF(n_eig <= count / 10, "%d eigenvalue tests over %d sets", n_eig, count);
}

// Masses, inertias and cornering stiffnesses all times 2^k leave A(u) as it is, so the critical speed
// must not move; at 2^-137 the products of the coefficients underflowed and the map reported 37.8 m/s
// (Ok) where the eigenvalues say 34.8 (the test's bounds are relative: they did not hold there)
void test_uniform_scaling() {
  const double b2s[] = {-0.18718, 0.1, -0.3, 0.0}, a2s[] = {2.1333, 2.9333, 2.5, 3.2};
  int n_eig = 0;
  for (int k = -160; k <= 160; k += 3)
    for (int q = 0; q < 4; ++q) {
      Params<> p = nominal<double>();
      const double lam = std::ldexp(1.0, k);
      p.m1 *= lam; p.Iz1 *= lam; p.m2 *= lam; p.Iz2 *= lam; p.Cf *= lam; p.Cr *= lam; p.Ct *= lam;
      p.b2 = b2s[q];
      p.a2 = a2s[q];
      check_against_stability_limit(p, kUMax, "uniformly scaled set", n_eig);
    }
}

void test_corner_cases() {
  int n_eig = 0;
  const Params<> p = nominal();
  {  // stable everywhere in the range
    double speed = 0.0;
    bool found = true;
    CHECK(critical_speed_hurwitz(p, kUMax, speed, found) == Status::Ok);
    CHECK(!found);
    CHECK(std::isinf(speed));
    check_against_stability_limit(p, kUMax, "stable", n_eig);
  }
  {  // unstable at the lowest speed: the trailer's CG far behind its axle
    Params<> q = p;
    q.b2 = -3.1;  // l2 = 0.1 m
    StabilityLimit e;
    CHECK(stability_limit(q, kUMax, e) == Status::Ok);
    CHECK(e.found && e.speed == kMinSpeed);
    check_against_stability_limit(q, kUMax, "unstable at the lowest speed", n_eig);
  }
  {  // divergence: a real pole through zero, a4 -> 0 (the car oversteers)
    Params<> q = p;
    q.Cr = 0.8e5;
    StabilityLimit e;
    CHECK(stability_limit(q, kUMax, e) == Status::Ok);
    CHECK(e.found && !e.oscillatory);
    check_against_stability_limit(q, kUMax, "divergence", n_eig);
    HurwitzSpeedTest h;
    CHECK(h.init(q) == Status::Ok);
    // the crossing is where a4 changes sign, and the test is certain within 1e-8 of it
    CHECK(h.coefficients(e.speed * (1 - 1e-8))[3] > 0.0);
    CHECK(h.coefficients(e.speed * (1 + 1e-8))[3] < 0.0);
    CHECK(h.verdict(e.speed * (1 - 1e-8)) == 0);
    CHECK(h.verdict(e.speed * (1 + 1e-8)) == 1);
  }
  {  // two modes cross at once: the Cr where the limit turns from snaking to divergence
    Params<> q = p;
    q.b2 = -0.2;
    auto kind = [&](double cr) {
      Params<> r = q;
      r.Cr = cr;
      StabilityLimit e;
      (void)stability_limit(r, kUMax, e);
      return e.oscillatory;
    };
    double lo = 0.5e5, hi = 0.8e5;  // divergence first at lo, snaking first at hi
    CHECK(!kind(lo) && kind(hi));
    for (int k = 0; k < 60 && hi - lo > 1e-9 * hi; ++k) {
      const double mid = 0.5 * (lo + hi);
      (kind(mid) ? hi : lo) = mid;
    }
    for (int k = -20; k <= 20; ++k) {  // nodes on both sides of the switch and at it
      Params<> r = q;
      r.Cr = lo + (hi - lo) * k / 2.0;
      check_against_stability_limit(r, kUMax, "two modes", n_eig);
    }
  }
  {  // u_max below the crossing, and a coarse grid and a wide tolerance
    Params<> q = p;
    q.b2 = -0.5;
    check_against_stability_limit(q, 10.0, "range below the crossing", n_eig);
    StabilityOptions o;
    o.grid = 7;
    o.rel_tol = 1e-4;
    StabilityLimit e, h;
    CHECK(stability_limit(q, kUMax, e, o) == Status::Ok);
    CHECK(stability_limit_hurwitz(q, kUMax, h, o) == Status::Ok);
    CHECK(same_speed(e.speed, h.speed, o.rel_tol));
  }
  {  // refusals: the statuses of stability_limit()
    Params<> q = p;
    q.m2 = -1.0;
    double speed = 1.0;
    bool found = false;
    StabilityLimit e;
    CHECK(critical_speed_hurwitz(q, kUMax, speed, found) == stability_limit(q, kUMax, e));
    CHECK(speed == 1.0);
    CHECK(critical_speed_hurwitz(p, 0.1, speed, found) == stability_limit(p, 0.1, e));
    StabilityOptions o;
    o.grid = 0;
    CHECK(critical_speed_hurwitz(p, kUMax, speed, found, o) == Status::InvalidArgument);
    CHECK(speed == 1.0);
  }
}

void test_map_threads() {
  // the map with the critical speed: stability_limit's speed at every node, the same bits on any
  // number of threads
  const Params<> p = nominal();
  const int n1 = 13, n2 = 11;
  std::vector<double> m2(n1), fr(n2);
  for (int i = 0; i < n1; ++i) m2[std::size_t(i)] = 500.0 + 2500.0 * i / (n1 - 1);
  for (int j = 0; j < n2; ++j) fr[std::size_t(j)] = -0.3 + 0.55 * j / (n2 - 1);
  const Variable v1{Field::m2, Scaling::InertiaWithMass}, v2{Field::b2, Scaling::CgFraction};
  std::vector<double> ab1(n1 * n2), cr1(ab1.size()), ab(ab1.size()), cr(ab1.size());
  std::vector<Status> st1(ab1.size()), st(ab1.size());
  abscissa_grid(p, 20.0, v1, m2.data(), n1, v2, fr.data(), n2, ab1.data(), cr1.data(), kUMax, st1.data(), 1);
  int found = 0;
  for (int i = 0; i < n1; ++i)
    for (int j = 0; j < n2; ++j) {
      const std::size_t k = std::size_t(i * n2 + j);
      Params<> q = p;
      double u = 20.0;
      (void)apply(v1, m2[std::size_t(i)], q, u);
      (void)apply(v2, fr[std::size_t(j)], q, u);
      StabilityLimit e;
      const Status s = stability_limit(q, kUMax, e);
      CHECK(st1[k] == s);
      CHECKF(same_speed(cr1[k], e.speed), "node (%d, %d): %.17g against %.17g", i, j, cr1[k], e.speed);
      found += e.found;
    }
  CHECK(found > 10 && found < n1 * n2);  // the grid holds stable and unstable nodes
  for (int threads : {2, 3, 8}) {
    abscissa_grid(p, 20.0, v1, m2.data(), n1, v2, fr.data(), n2, ab.data(), cr.data(), kUMax, st.data(), threads);
    for (std::size_t k = 0; k < ab.size(); ++k) {
      CHECK(st[k] == st1[k]);
      CHECK(std::memcmp(&cr[k], &cr1[k], sizeof(double)) == 0);
      CHECK(std::memcmp(&ab[k], &ab1[k], sizeof(double)) == 0);
    }
  }
}

// parallel_ranges hands every index of [begin, end) to exactly one call, in chunks within the range,
// for any size against any thread count (more threads than points, the 64-thread cap, one point)
void test_parallel_ranges_cover() {
  for (int n : {0, 1, 2, 15, 16, 17, 1000, 4097})
    for (int threads : {0, 1, 2, 3, 8, 64, 100}) {
      const int begin = 7;
      std::vector<std::atomic<int>> seen(static_cast<std::size_t>(n));
      for (auto& c : seen) c.store(0);
      std::atomic<int> bad{0};
      parallel_ranges(begin, begin + n, threads, [&](int b, int e) noexcept {
        if (!(begin <= b && b < e && e <= begin + n)) { bad.fetch_add(1); return; }
        for (int k = b; k < e; ++k) seen[static_cast<std::size_t>(k - begin)].fetch_add(1);
      });
      CHECKF(bad.load() == 0, "n %d threads %d: a chunk outside the range", n, threads);
      int once = 0;
      for (auto& c : seen) once += c.load() == 1 ? 1 : 0;
      CHECKF(once == n, "n %d threads %d: %d of %d indices visited exactly once", n, threads, once, n);
    }
}

}  // namespace

int main(int argc, char** argv) {
  const hdtest::Args args = hdtest::parse(argc, argv);
  std::mt19937_64 rng(args.seed);
  test_routh_derivation();
  test_polynomial_and_verdicts(rng, std::max(1, args.count / 4));
  test_random_sets(rng, std::max(1, args.count / 2));
  test_corner_cases();
  test_uniform_scaling();
  test_map_threads();
  test_parallel_ranges_cover();
  return hdtest::finish("test_hurwitz");
}
