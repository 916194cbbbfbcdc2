// Pairing, a zero-energy mode of the kernel (Dehnen & Aly 2012, MNRAS 425, 1068): with many
// neighbours the cubic spline's gradient vanishes too close to the centre, nothing keeps close
// particles apart, and they merge in pairs; Wendland kernels are free of it. A 2D toy star of
// 1000 particles relaxed to t = 8 with about 60 neighbours shows it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "sph/scene/scene.hpp"
#include "sph/scene/setup.hpp"

namespace {

using namespace sph;

struct Pairing {
  double paired =
      0.0;  // fraction of particles whose nearest neighbour is closer than half the spacing
  double nearest = 0.0;  // smallest nearest-neighbour distance over the local spacing
};

Pairing relax(const std::string& kernel, double neighbours) {
  Scene s = Scene::load(
      std::string(SPH_SOURCE_DIR) + "/scenes/toy_star_case2.toml",
      {"star.particles=1000", "kernel.h=\"auto\"",
       "kernel.neighbours=" + std::to_string(neighbours), "kernel.name=\"" + kernel + "\""});
  auto setup = make_setup<2>(s);
  auto& sim = *setup.sim;
  const StepCoefficients coefficients;
  while (sim.time() < 8.0) sim.step(coefficients.limit(sim.step_conditions()));
  // Nearest neighbour of each particle inside 0.6 R, over its local spacing sqrt(m / rho).
  const auto& ps = sim.particles();
  Pairing p;
  p.nearest = std::numeric_limits<double>::infinity();
  int count = 0;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (norm(ps.x[i]) > 0.6 * 0.75) continue;
    double d2 = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < ps.size(); ++j)
      if (j != i) d2 = std::min(d2, norm2(ps.x[i] - ps.x[j]));
    const double ratio = std::sqrt(d2) / std::sqrt(ps.m[i] / ps.rho[i]);
    p.nearest = std::min(p.nearest, ratio);
    p.paired += ratio < 0.5 ? 1.0 : 0.0;
    ++count;
  }
  p.paired /= count;
  return p;
}

TEST(Pairing, CubicSplinePairsWithManyNeighboursWendlandDoesNot) {
  const Pairing cubic = relax("cubic_spline", 60), wendland = relax("wendland_c2", 60);
  EXPECT_GT(cubic.paired, 0.5) << "the cubic spline no longer pairs at 60 neighbours";
  EXPECT_LT(cubic.nearest, 0.1);
  EXPECT_LT(wendland.paired, 0.01);
  EXPECT_GT(wendland.nearest, 0.5);
}

}  // namespace
