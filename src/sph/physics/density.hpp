#pragma once
// Density by kernel summation: rho_i = sum_j m_j W(x_i - x_j, h) (Monaghan 1992, ARA&A 30, sec. 2;
// Mocz 2011, sec. 3), the self term included. Also counts neighbours (j != i inside the support).
#include <cmath>
#include <cstdint>

#include "sph/core/particles.hpp"
#include "sph/kernels/kernels.hpp"
#include "sph/neighbours/batch.hpp"

namespace sph {

template <int D, SmoothingKernel K>
struct DensitySummation {
  ParticleSet<D>& ps;
  K kernel;
  double h;

  struct Acc {
    double rho = 0.0;
    std::int32_t count = 0;
  };
  Acc begin(std::size_t i) const { return {ps.m[i] * kernel.value(0.0, h), 0}; }  // self term
  void pairs(Acc& acc, std::size_t, const NeighbourBatch<D>& b) const {
    const double* __restrict m = ps.m.data();
    const std::uint32_t* __restrict bj = b.j.data();
    const double* __restrict br2 = b.r2.data();
    double rho = 0.0;
    const std::size_t count = b.n;
#pragma omp simd reduction(+ : rho)
    for (std::size_t k = 0; k < count; ++k) rho += m[bj[k]] * kernel.value(std::sqrt(br2[k]), h);
    acc.rho += rho;
    acc.count += static_cast<std::int32_t>(count);
  }
  void finish(std::size_t i, const Acc& acc) const {
    ps.rho[i] = acc.rho;
    ps.neighbours[i] = acc.count;
  }
};

}  // namespace sph
