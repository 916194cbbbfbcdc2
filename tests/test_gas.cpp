// Gas dynamics: the ideal gas and its energy equation, the exact Riemann solver the shock tube is
// measured against, and the shock tube as a user runs it (scene checks, restart).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include "run_sph.hpp"
#include "sph/scene/scene.hpp"
#include "sph/scene/setup.hpp"
#include "sph/shocktube/riemann.hpp"
#include "sph/sim/simulation.hpp"

namespace {

using namespace sph;
namespace fs = std::filesystem;

TEST(Eos, IdealGas) {
  const IdealGas gas{1.4};
  EXPECT_DOUBLE_EQ(gas.pressure(2.0, 3.0), 0.4 * 2.0 * 3.0);
  EXPECT_DOUBLE_EQ(gas.sound_speed(2.5), std::sqrt(1.4 * 0.4 * 2.5));  // sqrt(gamma P / rho)
  EXPECT_DOUBLE_EQ(gas.internal_energy(0.125, 0.1), 2.0);
  EXPECT_EQ(gas.sound_speed(-1.0), 0.0);
}

// Toro 2009, Table 4.2: p* and u* of his five tests (gamma = 1.4), to the five digits printed.
TEST(Riemann, StarRegionsOfToro) {
  struct Case {
    shocktube::State l, r;
    double p, u;
  };
  const Case cases[] = {
      {{1.0, 1.0, 0.0}, {0.125, 0.1, 0.0}, 0.30313, 0.92745},
      {{1.0, 0.4, -2.0}, {1.0, 0.4, 2.0}, 0.00189, 0.0},
      {{1.0, 1000.0, 0.0}, {1.0, 0.01, 0.0}, 460.894, 19.5975},
      {{5.99924, 460.894, 19.5975}, {5.99242, 46.0950, -6.19633}, 1691.64, 8.68975},
      {{1.0, 1000.0, -19.59745}, {1.0, 0.01, -19.59745}, 460.894, 0.0},
  };
  for (const auto& c : cases) {
    const auto s = shocktube::star_region(c.l, c.r, 1.4);
    EXPECT_NEAR(s.p, c.p, 5e-5 * c.p + 5e-6) << c.p;
    EXPECT_NEAR(s.v, c.u, 5e-5 * std::abs(c.u) + 1e-5) << c.p;
  }
  // Two rarefactions that leave a vacuum between them have no star region.
  EXPECT_THROW(shocktube::star_region({1.0, 0.4, -4.0}, {1.0, 0.4, 4.0}, 1.4), std::domain_error);
  EXPECT_THROW(shocktube::star_region({1.0, -1.0, 0.0}, {1.0, 1.0, 0.0}, 1.4), std::domain_error);
}

// The solution sampled at the points of data/reference/sod_exact_t0.20.csv (written by another
// implementation of Toro's solver) agrees with it to its six printed decimals.
TEST(Riemann, ReproducesTheReferenceSodSolution) {
  std::ifstream in(fs::path(SPH_SOURCE_DIR) / "data/reference/sod_exact_t0.20.csv");
  ASSERT_TRUE(in);
  std::string line;
  int rows = 0;
  double worst = 0.0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#' || line[0] == 'x') continue;
    std::stringstream ss(line);
    double v[5];
    char comma;
    ss >> v[0] >> comma >> v[1] >> comma >> v[2] >> comma >> v[3] >> comma >> v[4];
    const auto s = shocktube::sample({1.0, 1.0, 0.0}, {0.125, 0.1, 0.0}, 1.4, 0.0, v[0], 0.2);
    const double e = s.p / (0.4 * s.rho);
    worst = std::max({worst, std::abs(s.rho - v[1]), std::abs(s.v - v[2]), std::abs(s.p - v[3]),
                      std::abs(e - v[4])});
    ++rows;
  }
  EXPECT_EQ(rows, 501);
  EXPECT_LT(worst, 1e-6);
}

TEST(Riemann, L1DifferenceInterpolatesBetweenParticles) {
  // q = 2x on particles at 0, 1, 2; reference points between and outside them.
  const std::vector<double> px{0.0, 1.0, 2.0}, pq{0.0, 2.0, 4.0};
  EXPECT_DOUBLE_EQ(shocktube::l1_difference(px, pq, {0.5, 1.5}, {1.0, 3.0}), 0.0);
  EXPECT_DOUBLE_EQ(shocktube::l1_difference(px, pq, {0.5, 1.5}, {2.0, 3.0}), 0.5);
  EXPECT_DOUBLE_EQ(shocktube::l1_difference(px, pq, {-1.0, 3.0}, {0.0, 4.0}), 0.0);  // nearest
}

// Random gas particles with artificial viscosity and conductivity.
template <int D>
Simulation<D> random_gas(double conductivity, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> box(0.0, 1.0), dv(-0.5, 0.5), du(1.0, 3.0);
  ParticleSet<D> ps;
  const int n = D == 1 ? 200 : D == 2 ? 400 : 800;
  for (int i = 0; i < n; ++i) {
    Vec<D> x, v;
    for (int k = 0; k < D; ++k) x[k] = box(rng), v[k] = dv(rng);
    ps.add(x, v, (0.5 + (i % 5) / 5.0) / n, 1.0);
  }
  ps.u.resize(ps.fluid_count()), ps.du.resize(ps.fluid_count());
  for (auto& u : ps.u) u = du(rng);
  Model<D> m;
  m.h = D == 1 ? 0.02 : D == 2 ? 0.08 : 0.15;
  m.eos = IdealGas{5.0 / 3.0};
  m.viscosity = {1.0, 2.0};
  m.conductivity = conductivity;
  return Simulation<D>(std::move(ps), m, IntegratorKind::leapfrog);
}

// d/dt (sum m (v^2/2 + u)) = sum m (v . a + du/dt) = 0 pair by pair (Monaghan 1992, sec. 2.5),
// conductivity included (antisymmetric in i and j); and du/dt against a direct sum over all pairs
// of the formulas (EnergyEquation).
template <int D>
void energy_equation_checks() {
  for (double alpha_u : {0.0, 1.0}) {
    Simulation<D> sim = random_gas<D>(alpha_u, 7);
    sim.initialise();
    const auto& ps = sim.particles();
    double rate = 0.0, scale = 0.0;
    for (std::size_t i = 0; i < ps.size(); ++i) {
      rate += ps.m[i] * (dot(ps.v[i], ps.a[i]) + ps.du[i]);
      scale += ps.m[i] * (std::abs(dot(ps.v[i], ps.a[i])) + std::abs(ps.du[i]));
    }
    ASSERT_GT(scale, 0.0);
    EXPECT_LT(std::abs(rate), 1e-13 * scale) << D << "D, alpha_u " << alpha_u;
    const CubicSpline<D> W;
    const double h = sim.model().h, g = 5.0 / 3.0, eta2 = 0.01 * h * h;
    double worst = 0.0, du_scale = 0.0;
    for (std::size_t i = 0; i < ps.size(); ++i) {
      double du = 0.0;
      for (std::size_t j = 0; j < ps.size(); ++j) {
        const Vec<D> x = ps.x[i] - ps.x[j];
        const double r = norm(x);
        if (j == i || r >= 2.0 * h) continue;
        const Vec<D> grad = x * (W.derivative(r, h) / r), v = ps.v[i] - ps.v[j];
        const double rbar = 0.5 * (ps.rho[i] + ps.rho[j]), vx = dot(v, x);
        const double mu = vx < 0.0 ? h * vx / (r * r + eta2) : 0.0;  // Monaghan 1992
        const double Pi = (-1.0 * 0.5 * (ps.cs[i] + ps.cs[j]) * mu + 2.0 * mu * mu) / rbar;
        du += ps.m[j] * (ps.p[i] / (ps.rho[i] * ps.rho[i]) + 0.5 * Pi) * dot(v, grad);
        const double u_j = ps.p[j] / ((g - 1.0) * ps.rho[j]);  // = ps.u[j]
        du += ps.m[j] * alpha_u * std::sqrt(std::abs(ps.p[i] - ps.p[j]) / rbar) * (ps.u[i] - u_j) /
              rbar * dot(x * (1.0 / r), grad);  // Price 2008
      }
      worst = std::max(worst, std::abs(du - ps.du[i]));
      du_scale = std::max(du_scale, std::abs(du));
    }
    EXPECT_LT(worst, 1e-12 * du_scale) << D << "D, alpha_u " << alpha_u;
  }
}

TEST(EnergyEquation, ConservesEnergyAndMatchesADirectSum) {
  energy_equation_checks<1>();
  energy_equation_checks<2>();
  energy_equation_checks<3>();
}

TEST(EnergyEquation, TotalEnergyDriftsAtSecondOrderInDt) {
  // The leapfrog integrates u with the trapezoid of du/dt: halving dt quarters the drift.
  auto drift = [](double dt) {
    Simulation<2> sim = random_gas<2>(1.0, 11);
    sim.initialise();
    const double e0 = sim.energies().total();
    double worst = 0.0;
    for (int s = 0; s < static_cast<int>(std::lround(0.02 / dt)); ++s) {
      sim.step(dt);
      worst = std::max(worst, std::abs(sim.energies().total() - e0));
    }
    return worst / e0;
  };
  const double coarse = drift(1e-3), fine = drift(5e-4);
  EXPECT_GT(coarse, 0.0);
  EXPECT_GT(coarse / fine, 3.0) << coarse << " " << fine;
  EXPECT_LT(coarse / fine, 5.5) << coarse << " " << fine;
}

TEST(EnergyEquation, ParticlesMustCarryTheirInternalEnergy) {
  Model<1> m;
  m.h = 0.1;
  m.eos = IdealGas{1.4};
  ParticleSet<1> ps;
  ps.add(Vec<1>{{0.0}}, Vec<1>{}, 1.0, 1.0);
  ps.add(Vec<1>{{0.1}}, Vec<1>{}, 1.0, 1.0);
  EXPECT_THROW(Simulation<1>(ps, m, IntegratorKind::leapfrog), std::invalid_argument);
  ps.u = {1.0, 1.0}, ps.du = {0.0, 0.0};
  m.eos = Polytropic{};
  EXPECT_THROW(Simulation<1>(ps, m, IntegratorKind::leapfrog), std::invalid_argument);
  m.eos = IdealGas{1.4};
  Simulation<1> sim(ps, m, IntegratorKind::leapfrog);
  sim.initialise();
  // A particle added later needs its u too; one that has it is integrated with the rest.
  ParticleSet<1> more;
  more.add(Vec<1>{{0.3}}, Vec<1>{}, 1.0, 1.0);
  EXPECT_THROW(sim.add_particles(more), std::invalid_argument);
  more.u = {-1.0}, more.du = {0.0};
  EXPECT_THROW(sim.add_particles(more), std::invalid_argument);
  more.u = {2.0};
  sim.add_particles(more);
  ASSERT_EQ(sim.particles().u.size(), 3u);
  EXPECT_EQ(sim.particles().u.back(), 2.0);
  // ... and a u given where no gas has one is refused, not ignored.
  Model<1> poly = m;
  poly.eos = Polytropic{};
  ParticleSet<1> plain;
  plain.add(Vec<1>{{0.0}}, Vec<1>{}, 1.0, 1.0);
  plain.add(Vec<1>{{0.1}}, Vec<1>{}, 1.0, 1.0);
  Simulation<1> star(plain, poly, IntegratorKind::leapfrog);
  ParticleSet<1> with_u;
  with_u.add(Vec<1>{{0.3}}, Vec<1>{}, 1.0, 1.0);
  with_u.u = {1.0}, with_u.du = {0.0};
  EXPECT_THROW(star.add_particles(with_u), std::invalid_argument);
  sim.step(1e-3);
  // Negative internal energy is a diagnosis, not a NaN sound speed.
  sim.particles().u[1] = -5.0;
  try {
    sim.step(1e-3);
    FAIL() << "no instability reported";
  } catch (const InstabilityError& e) {
    EXPECT_EQ(e.quantity, "internal energy");
  }
}

std::string setup_error(const std::string& text) {
  try {
    Scene s = Scene::parse(text, "gas.toml", {});
    if (s.integer("scene.dimension") == 1)
      make_setup<1>(s);
    else
      make_setup<2>(s);
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}

TEST(ShockTube, BadScenesAreRefusedWithTheKey) {
  const std::string tube =
      "[scene]\ndimension = 1\nsetup = \"shock_tube\"\n[eos]\ntype = \"ideal_gas\"\ngamma = 1.4\n";
  EXPECT_EQ(setup_error(tube), "");
  auto has = [](const std::string& msg, const std::string& part) {
    return msg.find(part) != std::string::npos;
  };
  // In 2D Sod's right lattice is 3 times coarser (8^(1/2) = 2.83): 800 planes do not divide.
  auto e = setup_error(
      "[scene]\ndimension = 2\nsetup = \"shock_tube\"\n[eos]\ntype = \"ideal_gas\"\ngamma = 1.4\n");
  EXPECT_TRUE(has(e, "shock_tube.particles") && has(e, "a multiple of 3")) << e;
  e = setup_error("[scene]\ndimension = 1\nsetup = \"shock_tube\"\n");
  EXPECT_TRUE(has(e, "eos.type") && has(e, "ideal_gas")) << e;
  e = setup_error(tube + "[shock_tube]\nleft = [1.0, 1.0]\n");
  EXPECT_TRUE(has(e, "gas.toml:8") && has(e, "shock_tube.left") && has(e, "[density, pressure"))
      << e;
  e = setup_error(tube + "[shock_tube]\nright = [0.125, -0.1, 0.0]\n");
  EXPECT_TRUE(has(e, "shock_tube.right") && has(e, "must be > 0")) << e;
  e = setup_error(tube + "[shock_tube]\nleft = [1.0, 0.4, -4.0]\nright = [1.0, 0.4, 4.0]\n");
  EXPECT_TRUE(has(e, "vacuum")) << e;
  e = setup_error(tube + "[shock_tube]\nparticles = 24\n");  // 3 on the right: too few for h
  EXPECT_TRUE(has(e, "shock_tube.particles") && has(e, "at least 28")) << e;
  EXPECT_EQ(setup_error(tube + "[shock_tube]\nparticles = 32\n"), "");
  e = setup_error(tube + "[shock_tube]\nright = [1e30, 0.1, 0.0]\n");  // no overflow
  EXPECT_TRUE(has(e, "shock_tube.right") && has(e, "8e+32 particles")) << e;
  // The ends meet at +-length: there the states face each other the other way round, and two
  // gases rushing apart there leave a vacuum as well.
  e = setup_error(tube + "[shock_tube]\nleft = [1.0, 1.0, 6.0]\nright = [1.0, 1.0, -6.0]\n");
  EXPECT_TRUE(has(e, "vacuum") && has(e, "mirrored interface")) << e;
  e = setup_error(tube + "[kernel]\nh = 0.6\n");
  EXPECT_TRUE(has(e, "kernel.h") && has(e, "half period")) << e;
  e = setup_error(tube + "[density]\nmethod = \"continuity\"\n");
  EXPECT_TRUE(has(e, "density.method") && has(e, "summation")) << e;
  // Tait's default gamma (7) is not taken for a gas.
  e = setup_error("[scene]\ndimension = 1\nsetup = \"shock_tube\"\n[eos]\ntype = \"ideal_gas\"\n");
  EXPECT_TRUE(has(e, "eos.gamma") && has(e, "1.4 for air")) << e;
  e = setup_error(
      "[scene]\ndimension = 1\nsetup = \"shock_tube\"\n[eos]\ntype = \"ideal_gas\"\ngamma = 1.0\n");
  EXPECT_TRUE(has(e, "gas.toml:6") && has(e, "eos.gamma") && has(e, "> 1")) << e;
}

TEST(IdealGas, ExplicitParticlesTakeTheirUFromTheirPressure) {
  const std::string gas =
      "[scene]\ndimension = 1\nsetup = \"particles\"\n[particles]\nposition = [[0.0], [0.1]]\n"
      "mass = [1.0, 1.0]\ndensity = [1.0, 2.0]\n[kernel]\nh = 0.1\n[eos]\ntype = \"ideal_gas\"\n"
      "gamma = 1.4\n[time]\nend = 0.1\n";
  const auto e = setup_error(gas);
  EXPECT_NE(e.find("particles.pressure"), std::string::npos) << e;
  std::string negative = gas;
  negative.insert(negative.find("[kernel]"), "pressure = [1.0, -1.0]\n");
  const auto n = setup_error(negative);
  EXPECT_NE(n.find("P >= 0"), std::string::npos) << n;
  Scene s = Scene::parse(gas, "gas.toml", {"particles.pressure=[1.0, 2.0]"});
  const auto setup = make_setup<1>(s);
  const auto& ps = setup.sim->particles();
  ASSERT_EQ(ps.u.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    const double rho0 = ps.x[i][0] < 0.05 ? 1.0 : 2.0, p0 = ps.x[i][0] < 0.05 ? 1.0 : 2.0;
    EXPECT_DOUBLE_EQ(ps.u[i], p0 / (0.4 * rho0));
  }
}

TEST(ShockTube, BeyondHalfTheLengthTheMirroredProblemIsTheReference) {
  ShockTubeReference tube{{1.0, 1.0, 0.0}, {0.125, 0.1, 0.0}, 1.4, 1.0, 0.0};
  const auto inside = tube.exact(0.3, 0.2), mirrored = tube.exact(0.8, 0.2);
  EXPECT_EQ(inside.rho, shocktube::sample(tube.left, tube.right, 1.4, 0.0, 0.3, 0.2).rho);
  EXPECT_EQ(mirrored.rho, shocktube::sample(tube.right, tube.left, 1.4, 1.0, 0.8, 0.2).rho);
  EXPECT_GT(mirrored.rho, 0.2);  // the mirrored shock runs left into the light gas from x = 1
  EXPECT_LT(tube.exact(-0.9, 0.2).v, 0.0);  // ... and the left gas expands towards -1
  // Sod's fastest wave is the shock, 1.7522 (Toro 2009, Table 4.2's test 1): the reference holds
  // for |x| < 0.5 until 0.5 / 1.7522 = 0.285, and a later time.end is warned about.
  const auto w = shocktube::wave_speeds(tube.left, tube.right, 1.4);
  EXPECT_NEAR(w.right, 1.7522, 1e-4);
  EXPECT_NEAR(w.left, -std::sqrt(1.4), 1e-12);  // the rarefaction's head, -c_L
  Scene s = Scene::parse(
      "[scene]\ndimension = 1\nsetup = \"shock_tube\"\n[eos]\ntype = \"ideal_gas\"\n"
      "gamma = 1.4\n[time]\nend = 0.3\n",
      "gas.toml", {});
  const auto setup = make_setup<1>(s);
  ASSERT_TRUE(setup.shock_tube);
  EXPECT_NEAR(setup.shock_tube->valid_until, 0.5 / 1.7522, 1e-4);
  bool warned = false;
  for (const auto& text : setup.warnings) warned |= text.find("not exact") != std::string::npos;
  EXPECT_TRUE(warned);
}

// A planar tube in 2D and 3D, stepped as `sph run` steps it: the flow stays planar (the lattice
// and its periodic ghosts across are symmetric), energy is conserved, and the shock is where the
// exact solution puts it (within sod_1d's 2 %).
template <int D>
void planar_tube(int planes) {
  Scene s = Scene::load(
      std::string(SPH_SOURCE_DIR) + "/scenes/sod_1d.toml",
      {fmt::format("scene.dimension={}", D), fmt::format("shock_tube.particles={}", planes)});
  auto setup = make_setup<D>(s);
  auto& sim = *setup.sim;
  const double e0 = sim.energies().total();
  double drift = 0.0;
  while (!setup.finished()) {
    sim.step(setup.next_dt());
    drift = std::max(drift, std::abs(sim.energies().total() / e0 - 1.0));
  }
  EXPECT_NEAR(sim.time(), 0.2, 1e-12);
  EXPECT_LT(drift, 1e-4) << D << "D";
  const auto& ps = sim.particles();
  // Where the shock crosses the two lattices' rows the particles feel the coarser lattice, and
  // move across a little (mirror images in opposite senses): net momentum across stays 0, and
  // the kinetic energy across a small part of the flow's.
  double vx = 0.0, ke_x = 0.0, ke_across = 0.0;
  Vec<D> momentum{};
  for (std::size_t i = 0; i < ps.fluid_count(); ++i) {
    vx = std::max(vx, std::abs(ps.v[i][0]));
    ke_x += ps.m[i] * ps.v[i][0] * ps.v[i][0];
    for (int k = 1; k < D; ++k) ke_across += ps.m[i] * ps.v[i][k] * ps.v[i][k];
    momentum += ps.v[i] * ps.m[i];
  }
  EXPECT_GT(vx, 0.8);
  for (int k = 1; k < D; ++k) EXPECT_LT(std::abs(momentum[k]), 1e-14) << D << "D";
  EXPECT_LT(ke_across, 1e-3 * ke_x) << D << "D: the flow left its plane";
  // The shock: where the density, particles sorted by x, falls through (rho*_R + rho_R) / 2
  // beyond the contact (x = 0.186).
  std::vector<std::pair<double, double>> by_x;
  for (std::size_t i = 0; i < ps.fluid_count(); ++i) by_x.emplace_back(ps.x[i][0], ps.rho[i]);
  std::sort(by_x.begin(), by_x.end());
  const auto& tube = *setup.shock_tube;
  const double mid = 0.5 * (tube.exact(0.3, 0.2).rho + tube.right.rho);
  double shock = 0.0;
  for (std::size_t k = 0; k + 1 < by_x.size() && shock == 0.0; ++k)
    if (by_x[k].first > 0.19 && by_x[k].first < 0.5 && by_x[k].second >= mid &&
        by_x[k + 1].second < mid)
      shock = by_x[k].first + (by_x[k].second - mid) / (by_x[k].second - by_x[k + 1].second) *
                                  (by_x[k + 1].first - by_x[k].first);
  EXPECT_NEAR(shock / (1.7522 * 0.2), 1.0, 0.02) << D << "D";  // Toro 2009, Table 4.2
}

TEST(ShockTube, PlanarTubesIn2DAnd3D) {
  planar_tube<2>(99);
  planar_tube<3>(48);
}

TEST(ShockTube, EqualMassesAndTheRightDensity) {
  Scene s = Scene::parse(
      "[scene]\ndimension = 1\nsetup = \"shock_tube\"\n[eos]\ntype = \"ideal_gas\"\n"
      "gamma = 1.4\n[shock_tube]\nparticles = 100\nright = [0.3, 0.1, 0.0]\n",
      "gas.toml", {});
  auto setup = make_setup<1>(s);
  const auto& ps = setup.sim->particles();
  ASSERT_EQ(ps.size(), 130u);  // 100 left, 0.3 x 100 right
  for (double m : ps.m) EXPECT_DOUBLE_EQ(m, 0.01);
  for (std::size_t i = 0; i < ps.size(); ++i)
    EXPECT_NEAR(ps.u[i], ps.x[i][0] < 0.0 ? 1.0 / 0.4 : 0.1 / (0.4 * 0.3), 1e-12);
  // 0.125 x 100 is not whole: the right side's density is what 13 particles give, and said so.
  Scene odd = Scene::parse(
      "[scene]\ndimension = 1\nsetup = \"shock_tube\"\n[eos]\ntype = \"ideal_gas\"\n"
      "gamma = 1.4\n[shock_tube]\nparticles = 100\n",
      "gas.toml", {});
  const auto warned = make_setup<1>(odd);
  ASSERT_FALSE(warned.warnings.empty());
  EXPECT_NE(warned.warnings.back().find("density is 0.13, not 0.125"), std::string::npos)
      << warned.warnings.back();
}

fs::path fresh(const std::string& name) {
  const auto dir = fs::temp_directory_path() / ("sph_gas_" + name);
  fs::remove_all(dir);
  return dir;
}

std::string read(const fs::path& f) {
  std::ifstream in(f, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

TEST(ShockTube, RunsFromTheShippedSceneAndResumesBitForBit) {
  // As the README runs it; then the same run stopped at step 60 (a checkpoint there) and
  // resumed: the final profile must be the same to the last bit (u and du/dt are in the
  // checkpoint).
  const auto whole = fresh("whole"), parts = fresh("parts");
  const std::string common = " --quiet --set output.pictures=false";
  auto r = sph_test::sph("run scenes/sod_1d.toml --output " + whole.string() + common);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("L1 error over |x| < 0.5: density"), std::string::npos) << r.output;
  r = sph_test::sph("run scenes/sod_1d.toml --output " + parts.string() + common +
                    " --set time.steps=60 --set checkpoint.every=60");
  ASSERT_EQ(r.code, 0) << r.output;
  r = sph_test::sph("run --resume " + parts.string() + " --quiet --set time.steps=1000000");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto a = read(whole / "profile.csv"), b = read(parts / "profile.csv");
  EXPECT_GT(a.size(), 10000u);
  EXPECT_TRUE(a == b) << "the resumed run's profile differs";
  // The snapshot carries u for ParaView.
  EXPECT_NE(read(whole / "snapshots" / "particles_000000.vtu").find("internal_energy"),
            std::string::npos);
}

}  // namespace
