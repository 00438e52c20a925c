#pragma once
// The few operations the contact law needs beyond + - * /, with one spelling for `double` and
// for `xsimd::batch<double>`: select (branch-free choice), sqrt, max, min, abs.
#include <cmath>
#include <xsimd/xsimd.hpp>

namespace dem::simd {

using Batch = xsimd::batch<double>;  // the build's native width (AVX-512: 8 lanes)
using BatchMask = xsimd::batch_bool<double>;
inline constexpr std::size_t kWidth = Batch::size;

template <class T>
struct MaskOf {
  using type = bool;
};
template <class A>
struct MaskOf<xsimd::batch<double, A>> {
  using type = xsimd::batch_bool<double, A>;
};
template <class T>
using Mask = typename MaskOf<T>::type;

inline double select(bool m, double a, double b) {
  return m ? a : b;
}
template <class A>
xsimd::batch<double, A> select(const xsimd::batch_bool<double, A>& m,
                               const xsimd::batch<double, A>& a, const xsimd::batch<double, A>& b) {
  return xsimd::select(m, a, b);
}

inline double sqrt(double a) {
  return std::sqrt(a);
}
template <class A>
xsimd::batch<double, A> sqrt(const xsimd::batch<double, A>& a) {
  return xsimd::sqrt(a);
}
inline double max(double a, double b) {
  return a > b ? a : b;
}
template <class A>
xsimd::batch<double, A> max(const xsimd::batch<double, A>& a, const xsimd::batch<double, A>& b) {
  return xsimd::max(a, b);
}
inline double min(double a, double b) {
  return a < b ? a : b;
}
template <class A>
xsimd::batch<double, A> min(const xsimd::batch<double, A>& a, const xsimd::batch<double, A>& b) {
  return xsimd::min(a, b);
}

inline double abs(double a) {
  return std::fabs(a);
}
template <class A>
xsimd::batch<double, A> abs(const xsimd::batch<double, A>& a) {
  return xsimd::abs(a);
}

// The largest of a batch's lanes.
template <class A>
double largest_lane(const xsimd::batch<double, A>& a) {
  alignas(64) double lane[xsimd::batch<double, A>::size];
  a.store_aligned(lane);
  double m = lane[0];
  for (const double v : lane) m = v > m ? v : m;
  return m;
}

}  // namespace dem::simd
