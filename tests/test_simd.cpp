// The lane type of the explicit-SIMD pair loops (core/simd.hpp): its refined reciprocal and
// reciprocal square root against the exact operations, its gathers and selects, and the kernels'
// branch-free derivative evaluated lane by lane against the scalar one.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "sph/core/simd.hpp"
#include "sph/kernels/kernels.hpp"

namespace {

using namespace sph;
using simd::lanes, simd::vd, simd::vi;

TEST(Simd, RefinedReciprocalsAreWithinTwoUnitsInTheLastPlace) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> mantissa(1.0, 2.0);
  std::uniform_int_distribution<int> exponent(-60, 60);
  double worst_rsqrt = 0.0, worst_rcp = 0.0;
  for (int n = 0; n < 20000; ++n) {
    vd x;
    for (int l = 0; l < lanes; ++l) x[l] = std::ldexp(mantissa(rng), exponent(rng));
    const vd rs = simd::rsqrt(x), rc = simd::reciprocal(x);
    for (int l = 0; l < lanes; ++l) {
      const double es = 1.0 / std::sqrt(x[l]), ec = 1.0 / x[l];
      worst_rsqrt = std::max(worst_rsqrt, std::abs(rs[l] - es) / es);
      worst_rcp = std::max(worst_rcp, std::abs(rc[l] - ec) / ec);
    }
  }
  const double ulp = std::ldexp(1.0, -52);
  EXPECT_LE(worst_rsqrt, 2.0 * ulp);
  EXPECT_LE(worst_rcp, 2.0 * ulp);
}

TEST(Simd, GathersSelectsAndReductionsActLaneByLane) {
  std::vector<double> values(100);
  std::vector<std::int32_t> classes(100);
  for (int i = 0; i < 100; ++i) values[i] = 0.5 * i, classes[i] = i % 3 == 0 ? -1 : i;
  std::vector<std::uint32_t> idx(lanes);
  for (int l = 0; l < lanes; ++l) idx[l] = static_cast<std::uint32_t>(97 - 13 * l);
  const vi j = simd::load_index(idx.data());
  const vd g = simd::gather(values.data(), j);
  const vi c = simd::gather(classes.data(), j);
  const vd picked = simd::select(c < 0, g, simd::broadcast<vd>(-1.0));
  double sum = 0.0, top = -1e300, low = 1e300;
  for (int l = 0; l < lanes; ++l) {
    EXPECT_EQ(g[l], 0.5 * idx[l]);
    EXPECT_EQ(c[l], classes[idx[l]]);
    EXPECT_EQ(picked[l], classes[idx[l]] < 0 ? 0.5 * idx[l] : -1.0);
    sum += g[l], top = std::max(top, g[l]), low = std::min(low, g[l]);
  }
  EXPECT_EQ(simd::sum(g), sum);
  EXPECT_EQ(simd::max_of(g), top);
  EXPECT_EQ(simd::min_of(g), low);
  EXPECT_EQ(simd::iota()[lanes - 1], lanes - 1);
  // Indices are unsigned 32-bit: the widening must not extend a sign.
  idx[lanes - 1] = 0xFFFFFFF0u;
  EXPECT_EQ(simd::load_index(idx.data())[lanes - 1], std::int64_t{0xFFFFFFF0});
}

template <class K>
void check_lanes(const K&) {
  for (double q0 = 0.0; q0 < K::support + 0.5; q0 += 0.0173 * lanes) {
    vd q;
    for (int l = 0; l < lanes; ++l) q[l] = q0 + 0.0173 * l;
    const vd d = K::shape_derivative(q);
    for (int l = 0; l < lanes; ++l)
      EXPECT_NEAR(d[l], K::shape_derivative(q[l]), 1e-13) << K::name << " at q = " << q[l];
  }
}

TEST(Simd, KernelDerivativesInLanesMatchTheScalarOnes) {
  check_lanes(CubicSpline<3>{});
  check_lanes(CubicSpline<2>{});
  check_lanes(WendlandC2<3>{});
  check_lanes(WendlandC2<1>{});
  check_lanes(QuinticSpline<3>{});
}

}  // namespace
