// Micro-benchmarks of the engine's pieces (Google Benchmark). Run: build/bin/sph_bench
//   --benchmark_filter=Star2D   the linear-scaling check of a 2D toy star (200k vs 400k)
#include <benchmark/benchmark.h>

#include <random>

#include "sph/engine/loops.hpp"
#include "sph/kernels/kernels.hpp"
#include "sph/neighbours/cell_list.hpp"
#include "sph/physics/density.hpp"
#include "sph/sim/simulation.hpp"
#include "sph/toystar/toystar.hpp"

namespace {

using namespace sph;

template <int D>
Simulation<D> star(std::int64_t n, double neighbours = 20.0) {
  ParticleSet<D> ps;
  const double R = 0.75, M = 2.0;
  toystar::add_random_star<D>(ps, n, M, R, Vec<D>{}, Vec<D>{}, 42);
  Model<D> m;
  m.eos = Polytropic{0.1, 1.0};
  m.lambda = toystar::lambda(D, M, R, 0.1, 1.0);
  m.damping = 1.0;
  // h for the target neighbour count at the mean number density (as kernel.h = "auto").
  const double density = static_cast<double>(n) / (toystar::unit_ball_volume(D) * std::pow(R, D));
  m.h = std::pow(neighbours / (density * toystar::unit_ball_volume(D)), 1.0 / D) / 2.0;
  Simulation<D> sim(std::move(ps), m, IntegratorKind::leapfrog);
  sim.initialise();
  return sim;
}

template <int D>
void BM_Star_Step(benchmark::State& state) {
  auto sim = star<D>(state.range(0));
  const double dt = 0.2 * StepCoefficients{}.limit(sim.step_conditions());
  for (auto _ : state) sim.step(dt);
  state.counters["particles"] = static_cast<double>(state.range(0));
  state.counters["particle_steps/s"] = benchmark::Counter(
      static_cast<double>(state.range(0)), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Star_Step<2>)
    ->Name("Star2D_Step")
    ->Arg(200000)
    ->Arg(400000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_Star_Step<3>)
    ->Name("Star3D_Step")
    ->Arg(50000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

template <int D>
void BM_CellListBuild(benchmark::State& state) {
  auto sim = star<D>(state.range(0));
  CellList<D> cells;
  for (auto _ : state) {
    cells.build(sim.particles().x, sim.support_radius());
    benchmark::DoNotOptimize(cells.order().data());
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_CellListBuild<2>)
    ->Name("CellListBuild2D")
    ->Arg(100000)
    ->Arg(400000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CellListBuild<3>)->Name("CellListBuild3D")->Arg(100000)->Unit(benchmark::kMillisecond);

template <int D>
void BM_DensityPass(benchmark::State& state) {
  auto sim = star<D>(state.range(0));
  CellList<D> cells;
  cells.build(sim.particles().x, sim.support_radius());
  auto ps = sim.particles();
  DensitySummation<D, CubicSpline<D>> pass{ps, {}, sim.model().h};
  for (auto _ : state) {
    pair_pass<D>(cells, ps.x, sim.support_radius(), pass);
    benchmark::DoNotOptimize(ps.rho.data());
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_DensityPass<2>)
    ->Name("DensityPass2D")
    ->Arg(100000)
    ->Arg(400000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_DensityPass<3>)
    ->Name("DensityPass3D")
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

template <class K>
void BM_Kernel(benchmark::State& state) {
  const K k{};
  std::vector<double> r(4096);
  std::mt19937_64 rng(1);
  for (auto& x : r) x = std::uniform_real_distribution<double>(0.0, K::support)(rng);
  for (auto _ : state) {
    double s = 0.0;
    for (double x : r) s += k.value(x, 1.0) + k.derivative(x, 1.0);
    benchmark::DoNotOptimize(s);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(r.size()));
}
BENCHMARK(BM_Kernel<CubicSpline<3>>)->Name("Kernel/cubic_spline");
BENCHMARK(BM_Kernel<WendlandC2<3>>)->Name("Kernel/wendland_c2");
BENCHMARK(BM_Kernel<QuinticSpline<3>>)->Name("Kernel/quintic_spline");
BENCHMARK(BM_Kernel<GaussianKernel<3>>)->Name("Kernel/gaussian");

}  // namespace
