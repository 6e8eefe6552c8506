// hitchdyn::detail: a small forward-mode dual number with a fixed number of directions.
//
// Used to differentiate the exact planar model exactly (to rounding), without allocation.
// Only the operations the models need are provided.
#pragma once

#include <array>
#include <cmath>

namespace hitchdyn::detail {

template <typename T, int N>
struct Dual {
  T v{0};                 ///< value
  std::array<T, N> d{};   ///< partial derivatives

  constexpr Dual() noexcept = default;
  constexpr Dual(T value) noexcept : v(value) {}  // NOLINT: implicit from a constant

  /// The independent variable number i (0-based) with value `value`.
  static constexpr Dual variable(T value, int i) noexcept {
    Dual x(value);
    x.d[static_cast<std::size_t>(i)] = T(1);
    return x;
  }

  constexpr Dual& operator+=(const Dual& o) noexcept { v += o.v; for (int i = 0; i < N; ++i) d[i] += o.d[i]; return *this; }
  constexpr Dual& operator-=(const Dual& o) noexcept { v -= o.v; for (int i = 0; i < N; ++i) d[i] -= o.d[i]; return *this; }
  constexpr Dual& operator*=(const Dual& o) noexcept {
    for (int i = 0; i < N; ++i) d[i] = d[i] * o.v + v * o.d[i];
    v *= o.v;
    return *this;
  }
  constexpr Dual& operator/=(const Dual& o) noexcept {
    const T inv = T(1) / o.v;
    const T q = v * inv;
    for (int i = 0; i < N; ++i) d[i] = (d[i] - q * o.d[i]) * inv;
    v = q;
    return *this;
  }
};

template <typename T, int N> constexpr Dual<T, N> operator-(Dual<T, N> a) noexcept { a.v = -a.v; for (auto& x : a.d) x = -x; return a; }
template <typename T, int N> constexpr Dual<T, N> operator+(Dual<T, N> a, const Dual<T, N>& b) noexcept { return a += b; }
template <typename T, int N> constexpr Dual<T, N> operator-(Dual<T, N> a, const Dual<T, N>& b) noexcept { return a -= b; }
template <typename T, int N> constexpr Dual<T, N> operator*(Dual<T, N> a, const Dual<T, N>& b) noexcept { return a *= b; }
template <typename T, int N> constexpr Dual<T, N> operator/(Dual<T, N> a, const Dual<T, N>& b) noexcept { return a /= b; }
template <typename T, int N> constexpr Dual<T, N> operator+(Dual<T, N> a, T b) noexcept { a.v += b; return a; }
template <typename T, int N> constexpr Dual<T, N> operator+(T b, Dual<T, N> a) noexcept { a.v += b; return a; }
template <typename T, int N> constexpr Dual<T, N> operator-(Dual<T, N> a, T b) noexcept { a.v -= b; return a; }
template <typename T, int N> constexpr Dual<T, N> operator-(T b, const Dual<T, N>& a) noexcept { return Dual<T, N>(b) - a; }
template <typename T, int N> constexpr Dual<T, N> operator*(Dual<T, N> a, T b) noexcept { a.v *= b; for (auto& x : a.d) x *= b; return a; }
template <typename T, int N> constexpr Dual<T, N> operator*(T b, Dual<T, N> a) noexcept { return a * b; }
template <typename T, int N> constexpr Dual<T, N> operator/(Dual<T, N> a, T b) noexcept { return a * (T(1) / b); }
template <typename T, int N> constexpr Dual<T, N> operator/(T b, const Dual<T, N>& a) noexcept { return Dual<T, N>(b) / a; }

/// Apply f with value fv and derivative dfv at a.v (chain rule).
template <typename T, int N>
constexpr Dual<T, N> chain(const Dual<T, N>& a, T fv, T dfv) noexcept {
  Dual<T, N> r(fv);
  for (int i = 0; i < N; ++i) r.d[i] = dfv * a.d[i];
  return r;
}

template <typename T, int N> Dual<T, N> sin(const Dual<T, N>& a) noexcept { using std::sin; using std::cos; return chain(a, sin(a.v), cos(a.v)); }
template <typename T, int N> Dual<T, N> cos(const Dual<T, N>& a) noexcept { using std::sin; using std::cos; return chain(a, cos(a.v), -sin(a.v)); }
template <typename T, int N> Dual<T, N> atan2(const Dual<T, N>& y, const Dual<T, N>& x) noexcept {
  using std::atan2;
  const T den = x.v * x.v + y.v * y.v;
  Dual<T, N> r(atan2(y.v, x.v));
  for (int i = 0; i < N; ++i) r.d[i] = (x.v * y.d[i] - y.v * x.d[i]) / den;
  return r;
}

/// Value of a plain scalar or a dual, for code generic in the scalar type.
template <typename T> constexpr T value_of(T x) noexcept { return x; }
template <typename T, int N> constexpr T value_of(const Dual<T, N>& x) noexcept { return x.v; }

}  // namespace hitchdyn::detail
